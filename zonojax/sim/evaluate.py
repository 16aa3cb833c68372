"""Batched, sharded closed-loop trials, planners and baselines; see
:mod:`zonojax.sim._evaluate`."""

from zonojax.sim._evaluate import (
    CrowdModel,
    LoopState,
    PlanInfo,
    Planner,
    Result,
    StepRecord,
    compile_cache_size,
    crowd_from_scenario,
    initial_state,
    last_sharding_devices,
    load_trajectory,
    loop_step,
    plan_info,
    reset_batch,
    run_trials,
    save_npz,
    time_planner,
    trial_keys,
)
from zonojax.sim._evaluate_planners import (
    SocialForceRobotConfig,
    goal_tracker,
    lip_track,
    social_force_robot,
)

__all__ = [
    "CrowdModel",
    "LoopState",
    "PlanInfo",
    "Planner",
    "Result",
    "SocialForceRobotConfig",
    "StepRecord",
    "compile_cache_size",
    "crowd_from_scenario",
    "goal_tracker",
    "initial_state",
    "last_sharding_devices",
    "lip_track",
    "load_trajectory",
    "loop_step",
    "plan_info",
    "reset_batch",
    "run_trials",
    "save_npz",
    "social_force_robot",
    "time_planner",
    "trial_keys",
]
