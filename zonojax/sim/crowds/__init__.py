"""Crowd models for closed-loop simulation (one scene per call; ``jax.vmap`` for batches).

Every model has the same pure step ``step(params, state, robot_history, key) -> state``
advancing a :class:`CrowdState` by one 0.4 s frame, with the robot's last 8 world positions
``robot_history`` ``(8, 2)``:

- ``"sgan"``: our Social-GAN generator (reactive to pedestrians and the robot, stochastic);
- ``"social_force"``: Helbing & Molnar social force (reactive, deterministic);
- ``"constant_velocity"``: repeat the last displacement (non-reactive);
- ``"replay"``: recorded ETH/UCY motion (non-reactive).

Example::

    from zonojax.sim import crowds
    params = crowds.default_params("social_force")
    state = crowds.init_random(jax.random.key(0), n_agents=5, max_agents=8)
    state = jax.jit(crowds.step)(params, state, robot_history, jax.random.key(1))
"""

from zonojax.sim.crowds._registry import (
    CrowdModelType,
    default_params,
    get_model,
    model_names,
    register_model,
    step,
)
from zonojax.sim.crowds._replay import ReplayParams, init_replay, replay_state, replay_step
from zonojax.sim.crowds._sgan import (
    Discriminator,
    Generator,
    SGANConfig,
    SGANParams,
    generate,
    init_sgan,
    load_sgan,
    sgan_step,
)
from zonojax.sim.crowds._simple import (
    ConstantVelocityParams,
    SocialForceParams,
    constant_velocity_step,
    social_force_step,
)
from zonojax.sim.crowds._state import (
    DEFAULT_SPEED,
    DT,
    OBS_LEN,
    CrowdState,
    advance,
    init,
    init_random,
)

__all__ = [
    "DEFAULT_SPEED",
    "DT",
    "OBS_LEN",
    "ConstantVelocityParams",
    "CrowdModelType",
    "CrowdState",
    "Discriminator",
    "Generator",
    "ReplayParams",
    "SGANConfig",
    "SGANParams",
    "SocialForceParams",
    "advance",
    "constant_velocity_step",
    "default_params",
    "generate",
    "get_model",
    "init",
    "init_random",
    "init_replay",
    "init_sgan",
    "load_sgan",
    "model_names",
    "register_model",
    "replay_state",
    "replay_step",
    "sgan_step",
    "social_force_step",
    "step",
]
