"""The crowd state shared by every crowd model, and ways to create it.

All models work on one scene with a fixed maximum crowd of ``N`` slots; a boolean ``mask``
says which slots hold a pedestrian. Masked slots never move and never influence anybody.
Batch scenes with ``jax.vmap``. Positions are world coordinates in metres, one step is
``DT = 0.4`` s (one ETH/UCY frame), histories hold the last ``OBS_LEN = 8`` positions, oldest
first, the current position last.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from zonojax._checks import finite_real, static_int
from zonojax.data import DT, OBS_LEN

DEFAULT_SPEED = 1.34  # m/s, Helbing & Molnar (1995): mean desired walking speed


@struct.dataclass
class CrowdState:
    """One scene's crowd (add leading axes with ``jax.vmap`` for batches).

    Attributes:
      history: ``(N, 8, 2)`` m, world positions at the last 8 steps, ``history[:, -1]`` is now.
      velocity: ``(N, 2)`` m/s, the last step's velocity (``(h[-1] - h[-2]) / DT``).
      goal: ``(N, 2)`` m, each pedestrian's destination (used by social force; carried by the
        others).
      speed: ``(N,)`` m/s, preferred walking speed (social force).
      mask: ``(N,)`` bool, which slots hold a pedestrian.
      t: ``()`` int32, steps taken since ``init`` (replay reads its tracks at ``t``).
    """

    history: jax.Array
    velocity: jax.Array
    goal: jax.Array
    speed: jax.Array
    mask: jax.Array
    t: jax.Array

    @property
    def positions(self) -> jax.Array:
        """``(N, 2)`` m, current positions."""
        return self.history[..., -1, :]

    @property
    def max_agents(self) -> int:
        return self.mask.shape[-1]


def _concrete(*xs) -> bool:
    """True when none of ``xs`` is a tracer (value checks run only then)."""
    return not any(isinstance(x, jax.core.Tracer) for x in xs)


def _bad_slots(ok: np.ndarray) -> str:
    idx = np.flatnonzero(~ok)
    return str(idx[:10].tolist())[:-1] + (", ...]" if idx.size > 10 else "]")


def check_state(owner: str, state) -> int:
    """Static shape check of one scene's :class:`CrowdState`; returns ``N``."""
    if not isinstance(state, CrowdState):
        raise TypeError(f"{owner}: state must be a CrowdState, got {type(state).__name__}")
    shape = tuple(jnp.shape(state.history))
    if len(shape) != 3 or shape[1:] != (OBS_LEN, 2):
        hint = (" (a batch of scenes: jax.vmap the step over the leading axes)"
                if len(shape) > 3 and shape[-2:] == (OBS_LEN, 2) else "")
        raise ValueError(f"{owner}: state must be one scene, history (N, {OBS_LEN}, 2), got "
                         f"{shape}{hint}")
    n = shape[0]
    for name, want in (("velocity", (n, 2)), ("goal", (n, 2)), ("speed", (n,)),
                       ("mask", (n,)), ("t", ())):
        got = tuple(jnp.shape(getattr(state, name)))
        if got != want:
            raise ValueError(f"{owner}: state.{name} must have shape {want} (N = {n}), got {got}")
    return n


def init(history, mask=None, goal=None, speed=None) -> CrowdState:
    """A crowd state from observed histories.

    Args:
      history: ``(N, 8, 2)`` m world positions, oldest first. Non-finite entries are allowed
        only in masked slots (they are replaced by 0); a non-finite entry of an unmasked slot
        raises ``ValueError`` (checked when the inputs are concrete, not under ``jit``/``vmap``).
      mask: ``(N,)`` bool, default all true.
      goal: ``(N, 2)`` (or ``(2,)`` for all) m destinations; default: 20 m ahead along the last
        velocity (or the current position for a pedestrian at rest).
      speed: ``(N,)`` or scalar m/s preferred speed, finite and ``>= 0`` for unmasked slots;
        default the last step's speed, or ``DEFAULT_SPEED`` where that is below 0.1 m/s.
    """
    history = jnp.asarray(history)
    if history.ndim != 3 or history.shape[1:] != (OBS_LEN, 2):
        raise ValueError(f"crowds.init: history must be (N, {OBS_LEN}, 2), got {history.shape}")
    if not jnp.issubdtype(history.dtype, jnp.floating):
        history = history.astype(jnp.result_type(float))
    n = history.shape[0]
    mask = jnp.ones((n,), bool) if mask is None else jnp.asarray(mask, bool)
    if mask.shape != (n,):
        raise ValueError(f"crowds.init: mask must be ({n},), got {mask.shape}")
    check = _concrete(history, mask)
    if check:
        m = np.asarray(mask)
        ok = np.isfinite(np.asarray(history)).all(axis=(1, 2)) | ~m
        if not ok.all():
            raise ValueError(f"crowds.init: history has non-finite entries in unmasked slots "
                             f"{_bad_slots(ok)}; only masked slots may hold NaN/inf")
    history = jnp.where(mask[:, None, None] & jnp.isfinite(history), history, 0.0)
    velocity = (history[:, -1] - history[:, -2]) / DT
    vnorm = jnp.linalg.norm(velocity, axis=-1)
    if goal is None:
        heading = velocity / jnp.maximum(vnorm, 1e-9)[:, None]
        goal = history[:, -1] + jnp.where((vnorm > 0.1)[:, None], 20.0 * heading, 0.0)
    else:
        goal = jnp.asarray(goal, history.dtype)
        if goal.shape not in ((2,), (1, 2), (n, 2)):
            raise ValueError(f"crowds.init: goal must have shape (N, 2) = ({n}, 2) (or (2,) "
                             f"for all), got {goal.shape}")
        if check and _concrete(goal):
            ok = np.isfinite(np.broadcast_to(np.asarray(goal), (n, 2))).all(-1) | ~m
            if not ok.all():
                raise ValueError(f"crowds.init: goal has non-finite entries in unmasked slots "
                                 f"{_bad_slots(ok)}")
    goal = jnp.broadcast_to(goal, (n, 2))
    if speed is None:
        speed = jnp.where(vnorm > 0.1, vnorm, DEFAULT_SPEED)
    else:
        speed = jnp.asarray(speed, history.dtype)
        if speed.shape not in ((), (1,), (n,)):
            raise ValueError(f"crowds.init: speed must have shape (N,) = ({n},) or be a "
                             f"scalar, got {speed.shape}")
        if check and _concrete(speed):
            v = np.broadcast_to(np.asarray(speed), (n,))
            ok = (np.isfinite(v) & (v >= 0)) | ~m
            if not ok.all():
                raise ValueError(f"crowds.init: speed must be finite and >= 0 m/s for unmasked "
                                 f"slots; bad slots {_bad_slots(ok)}")
    speed = jnp.broadcast_to(speed, (n,))
    return CrowdState(history, velocity, goal, speed, mask, jnp.zeros((), jnp.int32))


def init_random(key, n_agents: int, max_agents: int | None = None, size: float = 14.0,
                speed_mean: float = DEFAULT_SPEED, speed_std: float = 0.26,
                min_separation: float = 0.5) -> CrowdState:
    """Random crowd in a ``size x size`` m square (DESIGN §7): ``n_agents`` pedestrians at
    uniform random positions, each walking in a straight line at a normal random speed
    (``speed_mean``, ``speed_std``, clipped to [0.5, 1.8] m/s) towards a uniform random goal in
    the square; its 8-step history is that straight line extrapolated backwards. Slots beyond
    ``n_agents`` (up to ``max_agents``) are masked. ``min_separation`` pushes apart starting
    points closer than that (by re-drawing once from a jittered grid).

    ``n_agents``, ``max_agents``: ints, ``0 <= n_agents <= max_agents``; ``size`` a finite
    number > 0; ``speed_mean`` finite; ``speed_std`` and ``min_separation`` finite, >= 0."""
    owner = "crowds.init_random"
    n_agents = static_int(owner, "n_agents", n_agents, lo=0)
    max_agents = n_agents if max_agents is None else static_int(owner, "max_agents",
                                                                 max_agents, lo=0)
    if not n_agents <= max_agents:
        raise ValueError(f"{owner}: need 0 <= n_agents <= max_agents, got {n_agents}, "
                         f"{max_agents}")
    size = finite_real(owner, "size", size, lo=0.0, strict=True)
    speed_mean = finite_real(owner, "speed_mean", speed_mean)
    speed_std = finite_real(owner, "speed_std", speed_std, lo=0.0)
    min_separation = finite_real(owner, "min_separation", min_separation, lo=0.0)
    k_grid, k_jit, k_goal, k_speed = jax.random.split(key, 4)
    # jittered grid cells guarantee a minimum separation without rejection sampling
    g = int(jnp.ceil(jnp.sqrt(max(max_agents, 1))))
    cell = size / g
    cells = jax.random.permutation(k_grid, g * g)[:max_agents]
    centre = jnp.stack([cells % g, cells // g], -1) * cell + cell / 2
    slack = jnp.maximum(cell - min_separation, 0.0) / 2
    pos = centre + jax.random.uniform(k_jit, (max_agents, 2), minval=-slack, maxval=slack)
    goal = jax.random.uniform(k_goal, (max_agents, 2), minval=0.0, maxval=size)
    speed = jnp.clip(speed_mean + speed_std * jax.random.normal(k_speed, (max_agents,)), 0.5, 1.8)
    d = goal - pos
    e = d / jnp.maximum(jnp.linalg.norm(d, axis=-1, keepdims=True), 1e-9)
    back = jnp.arange(OBS_LEN - 1, -1, -1, dtype=pos.dtype) * DT  # 7*DT ... 0
    history = pos[:, None, :] - back[None, :, None] * (speed[:, None] * e)[:, None, :]
    mask = jnp.arange(max_agents) < n_agents
    return init(history, mask, goal, speed)


def advance(state: CrowdState, new_pos) -> CrowdState:
    """Append ``new_pos`` ``(N, 2)`` to the histories (masked slots keep their place)."""
    n = check_state("crowds.advance", state)
    new_pos = jnp.asarray(new_pos)
    if new_pos.shape != (n, 2):
        raise ValueError(f"crowds.advance: new_pos must have shape (N, 2) = ({n}, 2), got "
                         f"{new_pos.shape}")
    new_pos = jnp.where(state.mask[:, None], new_pos, state.positions)
    history = jnp.concatenate([state.history[:, 1:], new_pos[:, None]], axis=1)
    velocity = jnp.where(state.mask[:, None], (new_pos - state.positions) / DT, 0.0)
    return state.replace(history=history, velocity=velocity, t=state.t + 1)


def check_robot_history(robot_history) -> jax.Array:
    """``robot_history`` as an ``(8, 2)`` array (lists accepted), else ``ValueError``."""
    robot_history = jnp.asarray(robot_history)
    if robot_history.shape != (OBS_LEN, 2):
        raise ValueError(f"robot_history must be ({OBS_LEN}, 2) world metres, got "
                         f"{robot_history.shape} (vmap over scenes for batches)")
    return robot_history
