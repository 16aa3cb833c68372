"""Step-to-step Linear Inverted Pendulum model of a biped (paper §III-A, DESIGN §2).

State ``x = (x, y, v, theta)`` at foot contact: global CoM position (m), local sagittal
CoM velocity (m/s), heading (rad). Input ``u = (u_f, u_dtheta)``: sagittal foot position
relative to the CoM (m) and heading change (rad).

The paper's velocity update multiplies the foot term by ``cos(theta)``; that is a typo
(the authors' code and the physics have none) and is not reproduced here.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp

from zonojax._checks import finite_real, real_pair, shaped
from zonojax.data import DT
from zonojax.lip._closed_form import next_velocity


@dataclasses.dataclass(frozen=True)
class LIPParams:
    """LIP constants and kinematic bounds (Table II of the paper and the authors' code).

    Hashable, so it can be a static argument of ``jit``. ``step_time``, ``com_height`` and
    ``gravity`` must be finite numbers > 0 (stored as floats); each ``*_bounds`` a pair of
    finite numbers ``(low, high)`` with ``low <= high`` (stored as a tuple of floats, so a
    list is accepted).
    """

    step_time: float = DT  # s, one dataset frame
    com_height: float = 1.02  # m
    gravity: float = 9.81  # m/s^2
    u_f_bounds: tuple[float, float] = (-0.1, 0.4)  # m
    u_dtheta_bounds: tuple[float, float] = (-math.radians(15.0), math.radians(15.0))  # rad
    v_bounds: tuple[float, float] = (-0.1, 1.0)  # m/s

    def __post_init__(self):
        for name in ("step_time", "com_height", "gravity"):
            value = finite_real("LIPParams", name, getattr(self, name), lo=0.0, strict=True)
            object.__setattr__(self, name, value)
        for name in ("u_f_bounds", "u_dtheta_bounds", "v_bounds"):
            object.__setattr__(self, name, real_pair("LIPParams", name, getattr(self, name)))

    @property
    def omega(self) -> float:
        """``sqrt(g / H)`` in 1/s."""
        return math.sqrt(self.gravity / self.com_height)

    @property
    def u_lower(self) -> jax.Array:
        return jnp.array([self.u_f_bounds[0], self.u_dtheta_bounds[0]])

    @property
    def u_upper(self) -> jax.Array:
        return jnp.array([self.u_f_bounds[1], self.u_dtheta_bounds[1]])


def _state(owner: str, name: str, x, batch: bool = True) -> jax.Array:
    """``x`` as a floating array of shape ``(..., 4)`` (``(4,)`` without ``batch``)."""
    x = shaped(f"lip.{owner}", name, x, (4,), batch=batch)
    return x.astype(jnp.result_type(x.dtype, float))


def _inputs(owner: str, name: str, u, trailing=(2,), batch: bool = True) -> jax.Array:
    """``u`` as a floating array of shape ``(..., 2)`` (``trailing`` without ``batch``)."""
    u = shaped(f"lip.{owner}", name, u, trailing, batch=batch)
    return u.astype(jnp.result_type(u.dtype, float))


def sagittal_step(params: LIPParams, v: jax.Array, u_f: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Local sagittal displacement over one step and the next velocity: ``(dx, v+)``
    (m, m/s) for a velocity ``v`` (m/s) and a foot placement ``u_f`` (m).

    ``dx`` is rounded as ``(v sinh(wT)) / w``, not as :func:`step_displacement`'s ``a v``
    (``a = sinh(wT) / w``), which can differ from it in the last bit; kept so that
    :func:`step` and :func:`rollout` give the numbers they always gave.
    """
    wt = params.omega * params.step_time
    dx = v * math.sinh(wt) / params.omega + (1.0 - math.cosh(wt)) * u_f
    return dx, next_velocity(params, v, u_f)


def step(params: LIPParams, x: jax.Array, u: jax.Array) -> jax.Array:
    """One walking step. ``x: (..., 4)``, ``u: (..., 2)`` -> ``(..., 4)`` (array-likes
    accepted; the batch shapes broadcast). ``ValueError`` for other trailing shapes."""
    x, u = _state("step", "x", x), _inputs("step", "u", u)
    px, py, v, theta = x[..., 0], x[..., 1], x[..., 2], x[..., 3]
    dx, v_next = sagittal_step(params, v, u[..., 0])
    return jnp.stack(
        [px + dx * jnp.cos(theta), py + dx * jnp.sin(theta), v_next, theta + u[..., 1]],
        axis=-1,
    )


def rollout(params: LIPParams, x0: jax.Array, us: jax.Array) -> jax.Array:
    """States along a plan: ``x0: (4,)``, ``us: (N, 2)`` -> ``(N + 1, 4)`` (``x0`` first).

    Batch with ``jax.vmap``; ``ValueError`` for other shapes (array-likes accepted).
    """
    x0 = _state("rollout", "x0", x0, batch=False)
    us = _inputs("rollout", "us", us, (None, 2), batch=False)
    dtype = jnp.result_type(x0.dtype, us.dtype)
    x0, us = x0.astype(dtype), us.astype(dtype)

    def body(x, u):
        x_next = step(params, x, u)
        return x_next, x_next

    _, xs = jax.lax.scan(body, x0, us)
    return jnp.concatenate([x0[None], xs], axis=0)


def clip_inputs(params: LIPParams, u: jax.Array) -> jax.Array:
    """Project ``u: (..., 2)`` onto the input box."""
    u = _inputs("clip_inputs", "u", u)
    return jnp.clip(u, params.u_lower, params.u_upper)


def input_violation(params: LIPParams, u: jax.Array) -> jax.Array:
    """Largest bound violation of ``u: (..., 2)`` (0 when inside the box); ``(...)``."""
    u = _inputs("input_violation", "u", u)
    over = jnp.maximum(u - params.u_upper, 0.0)
    under = jnp.maximum(params.u_lower - u, 0.0)
    return jnp.max(jnp.maximum(over, under), axis=-1)


def velocity_violation(params: LIPParams, x: jax.Array) -> jax.Array:
    """How far ``x[..., 2]`` of states ``x: (..., 4)`` lies outside ``v_bounds`` (0 inside);
    ``(...)``."""
    v = _state("velocity_violation", "x", x)[..., 2]
    return jnp.maximum(jnp.maximum(v - params.v_bounds[1], params.v_bounds[0] - v), 0.0)


def validate_inputs(params: LIPParams, u) -> None:
    """Raise ``ValueError`` (outside ``jit``) if concrete inputs leave the bounds."""
    import numpy as np

    u = np.asarray(u, dtype=float)
    if u.ndim < 1 or u.shape[-1] != 2:
        raise ValueError(f"lip.validate_inputs: inputs must have shape (..., 2), got {u.shape}")
    if not np.all(np.isfinite(u)):
        raise ValueError("inputs contain NaN or inf")
    bad = np.asarray(input_violation(params, jnp.asarray(u))) > 1e-12
    if np.any(bad):
        idx = np.argwhere(bad)[0].tolist()
        raise ValueError(
            f"input at index {idx} = {u[tuple(idx)].tolist()} is outside the bounds "
            f"u_f in {params.u_f_bounds} m, u_dtheta in {params.u_dtheta_bounds} rad"
        )
