"""Gradient sensitivity studies of ESN-MPC plans (the differentiable stack's showcase)."""

from zonojax.sensitivity._study import (
    StudyOutputs,
    as_float64,
    example_problem,
    finite_difference,
    goal_sensitivity,
    heatmap,
    layer_names,
    layer_sensitivity,
    outputs,
    pedestrian_sensitivity,
    scale_module,
    weight_sensitivity,
)

__all__ = [
    "StudyOutputs",
    "as_float64",
    "example_problem",
    "finite_difference",
    "goal_sensitivity",
    "heatmap",
    "layer_names",
    "layer_sensitivity",
    "outputs",
    "pedestrian_sensitivity",
    "scale_module",
    "weight_sensitivity",
]
