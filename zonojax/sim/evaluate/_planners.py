"""Planners for the closed loop that need no optimiser: a social-force robot and a LIP
speed/heading tracker (shared by the planners that output a desired velocity).

A planner here is a :class:`zonojax.sim.evaluate.Planner`; see that module for the
interface.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from zonojax._checks import finite_real, static_int
from zonojax.lip import LIPParams, clip_inputs, foot_for_speed


def check_capacity(owner: str, capacity) -> int | None:
    """A planner's ``capacity``: ``None`` (the whole crowd) or an int ``>= 0``."""
    return None if capacity is None else static_int(owner, "capacity", capacity, lo=0)


def _wrap_angle(a):
    return jnp.arctan2(jnp.sin(a), jnp.cos(a))


def lip_track(params: LIPParams, x: jax.Array, v_des: jax.Array, heading_des: jax.Array
              ) -> jax.Array:
    """The LIP input that steers toward ``heading_des`` and reaches speed ``v_des`` in one
    step, clipped to the input box.

    ``u_dtheta`` = heading error wrapped to ``(-pi, pi]`` (then clipped to +-15 deg); ``u_f``
    solves ``v+ = cosh(wT) v - w sinh(wT) u_f`` for ``v+ = v_des``.
    """
    v_des = jnp.clip(v_des, params.v_bounds[0], params.v_bounds[1])
    u_f = foot_for_speed(params, x[2], v_des)
    err = _wrap_angle(heading_des - x[3])
    return clip_inputs(params, jnp.stack([u_f, err]))


@dataclasses.dataclass(frozen=True)
class SocialForceRobotConfig:
    """A Helbing-Molnar-style robot: goal attraction plus exponential repulsion from the
    observed pedestrians, turned into a LIP step by :func:`lip_track`.

    Desired velocity ``w = v0 e_goal + sum_k A exp(-(d_k - r) / B) n_k`` (``n_k`` the unit
    vector from pedestrian ``k`` to the robot, ``d_k`` their distance, current positions);
    heading = direction of ``w``, speed = ``min(|w|, v0) * max(cos(heading error), 0)`` and
    at most ``slow_gain`` times the distance to the goal (so it stops there).
    ``A = 2.1`` m/s and ``B = 0.3`` m are Helbing et al. (2000)'s repulsion strength and range
    (their 2000 N / 80 kg ~ 25 m/s^2 over the 0.5 s relaxation time is 12 m/s; we scale it
    to a velocity term and keep the range), ``r = 0.5`` m the safety distance.
    """

    v0: float = 0.8
    strength: float = 2.1
    range: float = 0.3
    radius: float = 0.5
    slow_gain: float = 1.0
    lip: LIPParams = LIPParams()


def social_force_robot(config: SocialForceRobotConfig = SocialForceRobotConfig(),
                       capacity: int | None = None):
    """The social-force robot as a :class:`Planner` (no warm start: the carry is empty).
    ``capacity``: ``None`` (the whole crowd) or an int ``>= 0``."""
    from zonojax.sim.evaluate._loop import Planner, plan_info

    if not isinstance(config, SocialForceRobotConfig):
        raise TypeError(f"social_force_robot: config must be a SocialForceRobotConfig, got "
                        f"{type(config).__name__}")
    capacity = check_capacity("social_force_robot", capacity)

    def init(obs):
        return jnp.zeros((0,))

    def plan(carry, obs, key):
        p = obs.robot[:2]
        to_goal = obs.goal - p
        dist_goal = jnp.linalg.norm(to_goal)
        e_goal = to_goal / jnp.maximum(dist_goal, 1e-9)
        rel = p - obs.ped_histories[:, -1]
        d = jnp.linalg.norm(rel, axis=-1)
        n = rel / jnp.maximum(d, 1e-9)[:, None]
        mag = config.strength * jnp.exp(-(d - config.radius) / config.range)
        rep = jnp.sum(jnp.where(obs.ped_mask[:, None], mag[:, None] * n, 0.0), axis=0)
        w = config.v0 * e_goal + rep
        heading = jnp.arctan2(w[1], w[0])
        err = _wrap_angle(heading - obs.robot[3])
        speed = jnp.minimum(jnp.linalg.norm(w), config.v0) * jnp.maximum(jnp.cos(err), 0.0)
        speed = jnp.minimum(speed, config.slow_gain * dist_goal)
        u = lip_track(config.lip, obs.robot, speed, heading)
        return u, carry, plan_info(0, 1, 0.0, dist_goal)

    return Planner("social_force_robot", capacity, init, plan)


def goal_tracker(v0: float = 0.8, lip: LIPParams = LIPParams()):
    """Walk straight to the goal, ignoring everybody (a sanity reference, not a baseline).
    ``v0``: walking speed (m/s), a finite number ``>= 0``."""
    from zonojax.sim.evaluate._loop import Planner, plan_info

    v0 = finite_real("goal_tracker", "v0", v0, lo=0.0)
    if not isinstance(lip, LIPParams):
        raise TypeError(f"goal_tracker: lip must be a LIPParams, got {type(lip).__name__}")

    def init(obs):
        return jnp.zeros((0,))

    def plan(carry, obs, key):
        to_goal = obs.goal - obs.robot[:2]
        dist = jnp.linalg.norm(to_goal)
        heading = jnp.arctan2(to_goal[1], to_goal[0])
        err = _wrap_angle(heading - obs.robot[3])
        speed = jnp.minimum(v0, dist) * jnp.maximum(jnp.cos(err), 0.0)
        return lip_track(lip, obs.robot, speed, heading), carry, plan_info(0, 1, 0.0, dist)

    return Planner("goal_tracker", 0, init, plan)
