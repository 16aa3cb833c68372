"""Gradient sensitivity studies of ESN-MPC plans (the differentiable stack's showcase)."""

from zonojax.sensitivity._study import (
    StudyOutputs,
    example_problem,
    finite_difference,
    goal_sensitivity,
    heatmap,
    layer_names,
    layer_sensitivity,
    outputs,
    pedestrian_sensitivity,
    weight_sensitivity,
)

__all__ = [
    "StudyOutputs",
    "example_problem",
    "finite_difference",
    "goal_sensitivity",
    "heatmap",
    "layer_names",
    "layer_sensitivity",
    "outputs",
    "pedestrian_sensitivity",
    "weight_sensitivity",
]
