"""The closed-loop navigation environment (DESIGN §7); see :mod:`zonojax.sim._env`."""

from zonojax.sim._env import (
    OBS_LEN,
    EnvConfig,
    Observation,
    Scenario,
    observe,
    push_history,
    reset,
    robot_step,
    wrap_crowd,
    wrap_offset,
)

__all__ = [
    "OBS_LEN",
    "EnvConfig",
    "Observation",
    "Scenario",
    "observe",
    "push_history",
    "reset",
    "robot_step",
    "wrap_crowd",
    "wrap_offset",
]
