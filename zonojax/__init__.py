"""zonojax: differentiable zonotope networks and MPC for bipedal social navigation."""

__version__ = "0.1.0"
