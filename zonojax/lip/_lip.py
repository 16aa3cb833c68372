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


@dataclasses.dataclass(frozen=True)
class LIPParams:
    """LIP constants and kinematic bounds (Table II of the paper and the authors' code).

    Hashable, so it can be a static argument of ``jit``.
    """

    step_time: float = 0.4  # s, one dataset frame
    com_height: float = 1.02  # m
    gravity: float = 9.81  # m/s^2
    u_f_bounds: tuple[float, float] = (-0.1, 0.4)  # m
    u_dtheta_bounds: tuple[float, float] = (-math.radians(15.0), math.radians(15.0))  # rad
    v_bounds: tuple[float, float] = (-0.1, 1.0)  # m/s

    def __post_init__(self):
        for name in ("step_time", "com_height", "gravity"):
            if not getattr(self, name) > 0:
                raise ValueError(f"LIPParams.{name} must be positive, got {getattr(self, name)}")
        for name in ("u_f_bounds", "u_dtheta_bounds", "v_bounds"):
            lo, hi = getattr(self, name)
            if not lo <= hi:
                raise ValueError(f"LIPParams.{name} must be (low, high) with low <= high")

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


def sagittal_step(params: LIPParams, v: jax.Array, u_f: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Local sagittal displacement over one step and the next velocity: ``(dx, v+)``."""
    wt = params.omega * params.step_time
    dx = v * math.sinh(wt) / params.omega + (1.0 - math.cosh(wt)) * u_f
    v_next = math.cosh(wt) * v - params.omega * math.sinh(wt) * u_f
    return dx, v_next


def step(params: LIPParams, x: jax.Array, u: jax.Array) -> jax.Array:
    """One walking step. ``x: (..., 4)``, ``u: (..., 2)`` -> ``(..., 4)``."""
    px, py, v, theta = x[..., 0], x[..., 1], x[..., 2], x[..., 3]
    dx, v_next = sagittal_step(params, v, u[..., 0])
    return jnp.stack(
        [px + dx * jnp.cos(theta), py + dx * jnp.sin(theta), v_next, theta + u[..., 1]],
        axis=-1,
    )


def rollout(params: LIPParams, x0: jax.Array, us: jax.Array) -> jax.Array:
    """States along a plan: ``x0: (4,)``, ``us: (N, 2)`` -> ``(N + 1, 4)`` (``x0`` first).

    Batch with ``jax.vmap``.
    """

    def body(x, u):
        x_next = step(params, x, u)
        return x_next, x_next

    _, xs = jax.lax.scan(body, x0, us)
    return jnp.concatenate([x0[None], xs], axis=0)


def clip_inputs(params: LIPParams, u: jax.Array) -> jax.Array:
    """Project ``u: (..., 2)`` onto the input box."""
    return jnp.clip(u, params.u_lower, params.u_upper)


def input_violation(params: LIPParams, u: jax.Array) -> jax.Array:
    """Largest bound violation of ``u: (..., 2)`` (0 when inside the box); ``(...)``."""
    over = jnp.maximum(u - params.u_upper, 0.0)
    under = jnp.maximum(params.u_lower - u, 0.0)
    return jnp.max(jnp.maximum(over, under), axis=-1)


def velocity_violation(params: LIPParams, x: jax.Array) -> jax.Array:
    """How far ``x[..., 2]`` lies outside ``v_bounds`` (0 inside); ``(...)``."""
    v = x[..., 2]
    return jnp.maximum(jnp.maximum(v - params.v_bounds[1], params.v_bounds[0] - v), 0.0)


def validate_inputs(params: LIPParams, u) -> None:
    """Raise ``ValueError`` (outside ``jit``) if concrete inputs leave the bounds."""
    import numpy as np

    u = np.asarray(u, dtype=float)
    if u.shape[-1] != 2:
        raise ValueError(f"inputs must have shape (..., 2), got {u.shape}")
    if not np.all(np.isfinite(u)):
        raise ValueError("inputs contain NaN or inf")
    bad = np.asarray(input_violation(params, jnp.asarray(u))) > 1e-12
    if np.any(bad):
        idx = np.argwhere(bad)[0].tolist()
        raise ValueError(
            f"input at index {idx} = {u[tuple(idx)].tolist()} is outside the bounds "
            f"u_f in {params.u_f_bounds} m, u_dtheta in {params.u_dtheta_bounds} rad"
        )
