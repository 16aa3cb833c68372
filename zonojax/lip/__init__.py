"""Step-to-step LIP model of a biped (DESIGN §2): the model (``_lip``) and its closed form
(``_closed_form``: step coefficients, foot placements for a speed, the closed-form rollout)."""

from zonojax.lip._closed_form import (
    StepCoefficients,
    braking_foot,
    closed_form_rollout,
    foot_for_speed,
    foot_interval,
    next_velocity,
    steady_foot,
    step_coefficients,
    step_displacement,
)
from zonojax.lip._lip import (
    LIPParams,
    clip_inputs,
    input_violation,
    rollout,
    sagittal_step,
    step,
    validate_inputs,
    velocity_violation,
)

__all__ = [
    "LIPParams",
    "StepCoefficients",
    "braking_foot",
    "clip_inputs",
    "closed_form_rollout",
    "foot_for_speed",
    "foot_interval",
    "input_violation",
    "next_velocity",
    "rollout",
    "sagittal_step",
    "steady_foot",
    "step",
    "step_coefficients",
    "step_displacement",
    "validate_inputs",
    "velocity_violation",
]
