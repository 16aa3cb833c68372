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
from zonojax.fullorder._figure import plot_tracking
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
from zonojax.fullorder._plans import esn_mpc_plans, pedestrians_on_trial, to_start_frame
from zonojax.fullorder._render import ensure_gl, render_clip, render_frames, write_gif
from zonojax.fullorder._robot import Sim, TrialConfig, make_sim, run_standing
from zonojax.fullorder._sim import TrialResult, default_plans, run_trials, tracking_metrics

__all__ = [
    "ENV_VAR",
    "KEPT_PAIRS",
    "Command",
    "ControllerConfig",
    "CtrlState",
    "LegModel",
    "ModelConfig",
    "Setup",
    "Sim",
    "TrialConfig",
    "TrialResult",
    "adapt_spec",
    "alip_placement",
    "control",
    "default_plans",
    "ensure_gl",
    "esn_mpc_plans",
    "foot_jacobian",
    "foot_pose",
    "ik",
    "init_ctrl_state",
    "leg_model",
    "load_model",
    "load_raw_model",
    "load_spec",
    "make_setup",
    "make_sim",
    "measure",
    "pedestrians_on_trial",
    "plot_tracking",
    "render_clip",
    "render_frames",
    "resolve_model_path",
    "run_standing",
    "run_trials",
    "standing_qpos",
    "to_start_frame",
    "tracking_metrics",
    "write_gif",
]
