"""The closed-loop navigation environment of the paper (§V-B..E, DESIGN §7).

A 14 m x 14 m open space ``[0, 14]^2``; the robot (a LIP biped, :mod:`zonojax.lip`) starts
at ``(0, U[0, 13])`` with heading 0 and speed 0 and walks to the goal ``(10, 10)``; each
trial is 100 steps of 0.4 s; success is reaching within 1 m of the goal. Pedestrians start
with random straight-line 8-step histories (uniform position in the arena, uniform heading,
uniform speed in ``ped_speed``, small Gaussian jitter on the past points) at least
``spawn_clearance`` from the robot's start. Only pedestrians within the 4 m sensing radius of
the robot are given to the planner (the rest are masked out of its observation).

**Arena edge.** The pedestrians' world is the arena grown by ``wrap_margin`` (2 m) on every
side, wrapped as a torus: a pedestrian who walks out across one side re-enters at the
opposite side, with its whole 8-step history and its goal translated by the same offset, so
the crowd density stays constant over the 40 s of a trial and every history the crowd
models and the planner see is a real straight/smooth walk (no jump inside a history). The
margin keeps the re-entry point 2 m outside the arena, so nobody appears next to the robot
inside the arena. The robot itself is not wrapped (it never needs to leave the arena).

Shapes: ``P`` is the (static) crowd size, every array is per trial; ``jax.vmap`` batches
trials. Units: metres, seconds, radians.
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp

from zonojax._checks import finite_real, real_pair, shaped, static_int
from zonojax.data import OBS_LEN
from zonojax.lip import LIPParams


@dataclasses.dataclass(frozen=True)
class EnvConfig:
    """The test environment (paper §V-C; defaults are the paper's where it gives them).

    Attributes:
      n_pedestrians: how many pedestrians walk in the arena.
      max_pedestrians: crowd slots ``P`` (static shape; ``None`` = ``n_pedestrians``); slots
        beyond ``n_pedestrians`` are masked, so several crowd sizes share one compile.
      arena_size: side of the square arena ``[0, arena_size]^2`` (m).
      goal: robot goal (m).
      start_x: robot start abscissa (m).
      start_y: the start ordinate is uniform in this interval (m).
      start_heading: ``theta_0`` (rad).
      start_speed: initial sagittal speed (m/s).
      sensing_radius: pedestrians farther than this from the robot are not observed (m).
      n_steps: walking steps per trial (each ``lip.step_time`` = 0.4 s).
      goal_tolerance: success radius around the goal (m).
      safety_distance: ``d`` of the paper's Definition 1 (m): a *collision* is a robot-to-
        pedestrian centre distance below it. 0.5 m = a pedestrian's body radius (shoulder
        width ~0.45 m, so ~0.25 m) plus the robot's (Digit is ~0.5 m wide at the arms; the
        MPC models its body as two 0.15 m half-width generators, i.e. a 0.3 m box) rounded
        up: below 0.5 m the two bodies touch.
      ped_speed: pedestrians' initial walking speed, uniform in this interval (m/s); ETH/UCY
        walking speeds are mostly 0.5 - 1.5 m/s.
      history_noise: standard deviation of the jitter added to the past points (m).
      spawn_clearance: no pedestrian starts closer than this to the robot's start (m).
      goal_distance: pedestrians' goals (for goal-driven crowd models) lie this far ahead on
        their initial walking direction (m); with the wrap they are never reached in a trial.
      wrap_margin: the pedestrian world is the arena grown by this on every side (m).
      lip: the robot's LIP parameters.

    Checked at construction: counts are ints (``n_pedestrians >= 0``, ``max_pedestrians``
    ``None`` or ``>= n_pedestrians``, ``n_steps >= 1``); ``arena_size``, ``sensing_radius``
    and ``goal_tolerance`` finite and ``> 0``; ``safety_distance``, ``history_noise``,
    ``spawn_clearance``, ``goal_distance`` and ``wrap_margin`` finite and ``>= 0``;
    ``start_x``, ``start_heading``, ``start_speed`` finite; ``goal`` a pair of finite
    numbers, ``start_y`` and ``ped_speed`` pairs ``(low, high)`` with ``low <= high`` (and
    ``ped_speed`` low ``>= 0``). Pairs are stored as tuples of floats (lists are accepted),
    so the config stays hashable (a static ``jit`` argument).
    """

    n_pedestrians: int = 5
    max_pedestrians: int | None = None
    arena_size: float = 14.0
    goal: tuple[float, float] = (10.0, 10.0)
    start_x: float = 0.0
    start_y: tuple[float, float] = (0.0, 13.0)
    start_heading: float = 0.0
    start_speed: float = 0.0
    sensing_radius: float = 4.0
    n_steps: int = 100
    goal_tolerance: float = 1.0
    safety_distance: float = 0.5
    ped_speed: tuple[float, float] = (0.5, 1.3)
    history_noise: float = 0.02
    spawn_clearance: float = 1.5
    goal_distance: float = 100.0
    wrap_margin: float = 2.0
    lip: LIPParams = LIPParams()

    def __post_init__(self):
        o = "EnvConfig"
        setf = lambda name, v: object.__setattr__(self, name, v)  # frozen dataclass
        setf("n_pedestrians", static_int(o, "n_pedestrians", self.n_pedestrians, lo=0))
        if self.max_pedestrians is not None:
            setf("max_pedestrians", static_int(o, "max_pedestrians", self.max_pedestrians,
                                               lo=0))
            if self.max_pedestrians < self.n_pedestrians:
                raise ValueError(f"{o}: max_pedestrians must be None or >= n_pedestrians = "
                                 f"{self.n_pedestrians}, got {self.max_pedestrians}")
        setf("n_steps", static_int(o, "n_steps", self.n_steps, lo=1))
        for name in ("arena_size", "sensing_radius", "goal_tolerance"):
            setf(name, finite_real(o, name, getattr(self, name), lo=0.0, strict=True))
        for name in ("safety_distance", "history_noise", "spawn_clearance", "goal_distance",
                     "wrap_margin"):
            setf(name, finite_real(o, name, getattr(self, name), lo=0.0))
        for name in ("start_x", "start_heading", "start_speed"):
            setf(name, finite_real(o, name, getattr(self, name)))
        setf("goal", real_pair(o, "goal", self.goal, ordered=False))
        setf("start_y", real_pair(o, "start_y", self.start_y))
        setf("ped_speed", real_pair(o, "ped_speed", self.ped_speed))
        if not self.ped_speed[0] >= 0:
            raise ValueError(f"{o}: ped_speed must be (low, high) with 0 <= low <= high, got "
                             f"{self.ped_speed}")
        if not isinstance(self.lip, LIPParams):
            raise TypeError(f"{o}: lip must be a LIPParams, got {type(self.lip).__name__}")

    @property
    def slots(self) -> int:
        """Crowd slots ``P``."""
        return self.n_pedestrians if self.max_pedestrians is None else self.max_pedestrians

    @property
    def dt(self) -> float:
        return self.lip.step_time


class Scenario(NamedTuple):
    """Initial conditions of one trial (what :func:`reset` draws).

    Attributes:
      robot: ``(4,)`` LIP state ``(x, y, v, theta)``.
      robot_history: ``(8, 2)`` the robot's last 8 positions, oldest first (it stood still).
      goal: ``(2,)`` robot goal.
      ped_histories: ``(P, 8, 2)`` pedestrians' last 8 positions, oldest first; the last is
        the current position.
      ped_velocities: ``(P, 2)`` current velocities (m/s).
      ped_goals: ``(P, 2)`` goals for goal-driven crowd models.
      ped_mask: ``(P,)`` bool, which pedestrians exist.
    """

    robot: jax.Array
    robot_history: jax.Array
    goal: jax.Array
    ped_histories: jax.Array
    ped_velocities: jax.Array
    ped_goals: jax.Array
    ped_mask: jax.Array


_SPAWN_TRIES = 32


def reset(config: EnvConfig, key: jax.Array) -> Scenario:
    """Draw one trial's initial conditions. Pure; ``jax.vmap`` over keys for a batch."""
    k_y, k_pos, k_head, k_speed, k_noise = jax.random.split(key, 5)
    s = config.arena_size
    y0 = jax.random.uniform(k_y, (), minval=config.start_y[0], maxval=config.start_y[1])
    robot = jnp.array([config.start_x, 0.0, config.start_speed, config.start_heading])
    robot = robot.at[1].set(y0)
    robot_history = jnp.broadcast_to(robot[:2], (OBS_LEN, 2))
    p = config.slots
    # rejection sampling with a fixed number of tries: the first candidate that keeps the
    # clearance (the last one if none does; with 32 tries and a 1.5 m clearance in a
    # 14 x 14 m arena this never happens in practice)
    cand = jax.random.uniform(k_pos, (p, _SPAWN_TRIES, 2), minval=0.0, maxval=s)
    ok = jnp.linalg.norm(cand - robot[:2], axis=-1) >= config.spawn_clearance
    first = jnp.where(jnp.any(ok, axis=1), jnp.argmax(ok, axis=1), _SPAWN_TRIES - 1)
    pos = jnp.take_along_axis(cand, first[:, None, None], axis=1)[:, 0]
    heading = jax.random.uniform(k_head, (p,), minval=0.0, maxval=2.0 * math.pi)
    speed = jax.random.uniform(k_speed, (p,), minval=config.ped_speed[0],
                               maxval=config.ped_speed[1])
    direction = jnp.stack([jnp.cos(heading), jnp.sin(heading)], axis=-1)
    vel = speed[:, None] * direction
    back = (jnp.arange(OBS_LEN) - (OBS_LEN - 1)) * config.dt  # -2.8 ... 0 s
    hist = pos[:, None, :] + back[None, :, None] * vel[:, None, :]
    noise = config.history_noise * jax.random.normal(k_noise, (p, OBS_LEN, 2))
    noise = noise.at[:, -1].set(0.0)  # the current position is exact
    hist = hist + noise
    goals = pos + config.goal_distance * direction
    return Scenario(
        robot=robot,
        robot_history=robot_history,
        goal=jnp.asarray(config.goal, dtype=robot.dtype),
        ped_histories=hist,
        ped_velocities=vel,
        ped_goals=goals,
        ped_mask=jnp.arange(p) < config.n_pedestrians,
    )


def wrap_offset(config: EnvConfig, positions: jax.Array) -> jax.Array:
    """Offset that brings ``positions: (..., 2)`` back into the wrapped pedestrian world.

    Zero for points inside ``[-wrap_margin, arena_size + wrap_margin]^2``; otherwise a
    multiple of the world's side per axis.
    """
    positions = shaped("env.wrap_offset", "positions", jnp.asarray(positions), (2,))
    lo = -config.wrap_margin
    side = config.arena_size + 2.0 * config.wrap_margin
    return -side * jnp.floor((positions - lo) / side)


def wrap_crowd(config: EnvConfig, crowd):
    """Apply the torus wrap to a :class:`zonojax.sim.crowds.CrowdState` (fields
    ``history (P, 8, 2)``, ``goal (P, 2)``, property ``positions``).

    The whole history and the goal move with the pedestrian, so a wrapped history stays a
    smooth walk (and the velocity is unchanged).
    """
    off = wrap_offset(config, crowd.positions)
    return _replace(crowd, history=crowd.history + off[:, None, :], goal=crowd.goal + off)


def _replace(obj, **updates):
    if hasattr(obj, "replace"):
        return obj.replace(**updates)
    if hasattr(obj, "_replace"):
        return obj._replace(**updates)
    return dataclasses.replace(obj, **updates)


class Observation(NamedTuple):
    """What the planner is given at one step.

    Attributes:
      robot: ``(4,)`` LIP state.
      robot_history: ``(8, 2)`` the robot's last 8 positions, oldest first.
      goal: ``(2,)``.
      ped_histories: ``(K, 8, 2)`` the sensed pedestrians' last 8 positions (world frame).
      ped_mask: ``(K,)`` bool: slot holds a pedestrian inside the sensing radius.
      ped_index: ``(K,)`` int32: which crowd slot each observation slot came from.
    """

    robot: jax.Array
    robot_history: jax.Array
    goal: jax.Array
    ped_histories: jax.Array
    ped_mask: jax.Array
    ped_index: jax.Array


def observe(config: EnvConfig, robot: jax.Array, robot_history: jax.Array, goal: jax.Array,
            ped_histories: jax.Array, ped_mask: jax.Array, capacity: int | None = None
            ) -> Observation:
    """The planner's view: pedestrians within the sensing radius, nearest first if the
    planner takes fewer (``capacity``) than there are pedestrians.

    ``ped_histories: (P, 8, 2)``, ``ped_mask: (P,)``. With ``capacity`` ``None`` or ``>= P``
    the slots keep the crowd's order (``ped_index = arange(P)``, padded with masked slots
    up to ``capacity``). One trial (``jax.vmap`` for batches): ``robot (4,)``,
    ``robot_history (8, 2)``, ``goal (2,)``; array-likes are accepted. ``capacity``: ``None``
    or an int ``>= 0``.
    """
    o = "env.observe"
    robot = shaped(o, "robot", jnp.asarray(robot), (4,), batch=False)
    robot_history = shaped(o, "robot_history", jnp.asarray(robot_history), (OBS_LEN, 2),
                           batch=False)
    goal = shaped(o, "goal", jnp.asarray(goal), (2,), batch=False)
    ped_histories = shaped(o, "ped_histories", jnp.asarray(ped_histories), (None, OBS_LEN, 2),
                           batch=False)
    p = ped_histories.shape[0]
    ped_mask = shaped(o, "ped_mask", jnp.asarray(ped_mask), (p,), batch=False).astype(bool)
    if capacity is not None:
        capacity = static_int(o, "capacity", capacity, lo=0)
    dist = jnp.linalg.norm(ped_histories[:, -1] - robot[:2], axis=-1)
    sensed = ped_mask & (dist <= config.sensing_radius)
    k = p if capacity is None else int(capacity)
    if k == 0 or p == 0:  # nobody to observe: all slots empty
        return Observation(robot, robot_history, goal, jnp.zeros((k, OBS_LEN, 2), robot.dtype),
                           jnp.zeros((k,), bool), jnp.zeros((k,), jnp.int32))
    if k >= p:
        pad = k - p
        idx = jnp.concatenate([jnp.arange(p), jnp.zeros((pad,), int)]).astype(jnp.int32)
        mask = jnp.concatenate([sensed, jnp.zeros((pad,), bool)])
        hist = ped_histories[idx]
    else:
        score = jnp.where(sensed, -dist, -jnp.inf)
        _, idx = jax.lax.top_k(score, k)
        idx = idx.astype(jnp.int32)
        mask = sensed[idx]
        hist = ped_histories[idx]
    return Observation(robot, robot_history, goal, hist, mask, idx)


def robot_step(config: EnvConfig, robot: jax.Array, u: jax.Array) -> jax.Array:
    """The robot's LIP step with the input clipped to its box."""
    from zonojax import lip

    return lip.step(config.lip, robot, lip.clip_inputs(config.lip, u))


def push_history(history: jax.Array, position: jax.Array) -> jax.Array:
    """Drop the oldest of ``history: (8, 2)`` and append ``position: (2,)`` (array-likes
    accepted)."""
    o = "env.push_history"
    history = shaped(o, "history", jnp.asarray(history), (OBS_LEN, 2), batch=False)
    position = shaped(o, "position", jnp.asarray(position), (2,), batch=False)
    return jnp.concatenate([history[1:], position[None]], axis=0)
