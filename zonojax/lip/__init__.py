"""Step-to-step LIP model of a biped (DESIGN §2)."""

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
    "clip_inputs",
    "input_violation",
    "rollout",
    "sagittal_step",
    "step",
    "validate_inputs",
    "velocity_violation",
]
