"""Closed-loop simulation: crowd models (``zonojax.sim.crowds``), environment and evaluation."""
