"""Full-order Digit v3 in MuJoCo / MJX: model adaptation, ALIP walking controller, tracking."""

from zonojax.fullorder._controller import (
    Command,
    ControllerConfig,
    CtrlState,
    Setup,
    alip_placement,
    control,
    init_ctrl_state,
    make_setup,
    measure,
    standing_qpos,
)
from zonojax.fullorder._kinematics import LegModel, foot_jacobian, foot_pose, ik, leg_model
from zonojax.fullorder._model import (
    ENV_VAR,
    KEPT_PAIRS,
    ModelConfig,
    adapt_spec,
    load_model,
    load_raw_model,
    load_spec,
    resolve_model_path,
)

__all__ = [
    "Command",
    "ControllerConfig",
    "CtrlState",
    "ENV_VAR",
    "KEPT_PAIRS",
    "LegModel",
    "ModelConfig",
    "Setup",
    "adapt_spec",
    "alip_placement",
    "control",
    "foot_jacobian",
    "foot_pose",
    "ik",
    "init_ctrl_state",
    "leg_model",
    "load_model",
    "load_raw_model",
    "load_spec",
    "make_setup",
    "measure",
    "resolve_model_path",
    "standing_qpos",
]
