"""Constant velocity and social force crowd models.

Both share ``step(params, state, robot_history, key) -> state`` (one 0.4 s step, one scene;
``jax.vmap`` for batches), see :mod:`zonojax.sim.crowds._state`.
"""

from __future__ import annotations

import numbers

import jax
import jax.numpy as jnp
from flax import struct

from zonojax._checks import finite_real, static_int
from zonojax.sim.crowds._state import DT, CrowdState, advance, check_robot_history, check_state


# ---------------------------------------------------------------- constant velocity
@struct.dataclass
class ConstantVelocityParams:
    """No parameters: every pedestrian repeats its last displacement (non-reactive)."""

def constant_velocity_step(params: ConstantVelocityParams, state: CrowdState, robot_history,
                           key) -> CrowdState:
    """Each pedestrian moves by its last observed displacement ``h[-1] - h[-2]``."""
    del params, key
    check_state("crowds.constant_velocity_step", state)
    check_robot_history(robot_history)
    h = state.history
    return advance(state, h[:, -1] + (h[:, -1] - h[:, -2]))

# ---------------------------------------------------------------- social force
@struct.dataclass
class SocialForceParams:
    """Social force model (Helbing & Molnar, Phys. Rev. E 51, 4282, 1995).

    ``dv/dt = (v0 e - v) / tau + sum_b w(e, -f_ab) f_ab + f_robot`` with
    ``f_ab = -grad_r V0 exp(-b / sigma)`` and the elliptical distance
    ``2 b = sqrt((|r| + |r - v_b dt_ell e_b|)^2 - (v_b dt_ell)^2)``, ``r = x_a - x_b``.
    Values from Helbing & Molnar (1995): ``tau = 0.5 s``, ``V0 = 2.1 m^2/s^2``,
    ``sigma = 0.3 m``, ``dt_ell = 2 s``, field of view ``2 phi = 200 deg`` with weight
    ``c = 0.5`` outside it, maximum speed ``1.3 v0``; mean desired speed 1.34 m/s (sd 0.26)
    is what :func:`init_random` draws. The robot is one more agent ``b`` with its own
    strength ``robot_v0`` (default: the pedestrians' ``V0``) and the same elliptical
    potential, moving at the constant velocity of its last history step during the step.
    ``substeps`` explicit Euler sub-steps per 0.4 s step (semi-implicit: velocity first).
    Near its goal a pedestrian's desired speed drops to ``distance / tau`` (it stops there).

    Ranges (``substeps`` is checked at construction; the other fields when a step, or
    ``check_values``, reads them as Python/numpy numbers: array or traced leaves are not
    checked, and construction stays free of checks because ``jax.tree.map`` and
    transformations rebuild this pytree with arbitrary leaves, e.g. ``0`` in ``in_axes``
    specs or parameter differences): ``tau > 0`` s,
    ``v0 >= 0`` m^2/s^2 (0: no interaction), ``sigma > 0`` m, ``dt_ellipse >= 0`` s,
    ``0 <= fov_deg <= 360``, ``0 <= c_out <= 1``, ``max_speed_factor > 0``,
    ``robot_v0 >= 0``, ``substeps`` an int ``>= 1``.
    """

    tau: float = 0.5
    v0: float = 2.1
    sigma: float = 0.3
    dt_ellipse: float = 2.0
    fov_deg: float = 200.0
    c_out: float = 0.5
    max_speed_factor: float = 1.3
    robot_v0: float = 2.1
    substeps: int = struct.field(pytree_node=False, default=4)

    def __post_init__(self):
        static_int("SocialForceParams", "substeps", self.substeps, lo=1)  # static: kept by rebuilds

    def check_values(self) -> SocialForceParams:
        """``self`` if every number-valued field lies in its range, else ``ValueError`` /
        ``TypeError`` naming the field (array and traced fields are skipped)."""
        for name, lo, strict, hi in _SF_RANGES:
            value = getattr(self, name)
            if isinstance(value, (bool, str, bytes, complex)):
                raise TypeError(f"SocialForceParams: {name} must be a finite number, got "
                                f"{value!r}")
            if isinstance(value, numbers.Real):  # not arrays/tracers/pytree placeholders
                finite_real("SocialForceParams", name, value, lo=lo, strict=strict)
                if hi is not None and not value <= hi:
                    raise ValueError(f"SocialForceParams: {name} must be a finite number in "
                                     f"[{lo}, {hi}], got {value!r}")
        return self


# (field, lower bound, strict, upper bound)
_SF_RANGES = (("tau", 0.0, True, None), ("v0", 0.0, False, None), ("sigma", 0.0, True, None),
              ("dt_ellipse", 0.0, False, None), ("fov_deg", 0.0, False, 360.0),
              ("c_out", 0.0, False, 1.0), ("max_speed_factor", 0.0, True, None),
              ("robot_v0", 0.0, False, None))

def _safe_norm(x, eps=1e-12):
    return jnp.sqrt(jnp.sum(x * x, axis=-1) + eps)

def _potential(r, step_b, p: SocialForceParams):
    """``V0 exp(-b/sigma)`` for relative position ``r`` (2,) and ``b``'s step ``step_b`` (2,)."""
    rn = _safe_norm(r)
    rs = _safe_norm(r - step_b)
    sn2 = jnp.sum(step_b * step_b)
    b = 0.5 * jnp.sqrt(jnp.maximum((rn + rs) ** 2 - sn2, 0.0) + 1e-12)
    return jnp.exp(-b / p.sigma)

_grad_potential = jax.grad(_potential)

def _pair_forces(xa, ea, xb, vb, strength, valid, p: SocialForceParams):
    """Forces on agents ``a`` (Na,) from agents ``b`` (Nb,): ``(Na, 2)``."""
    r = xa[:, None, :] - xb[None, :, :]  # (Na, Nb, 2)
    step_b = jnp.broadcast_to(vb[None] * p.dt_ellipse, r.shape)
    g = jax.vmap(jax.vmap(lambda rr, ss: _grad_potential(rr, ss, p)))(r, step_b)
    f = -strength[None, :, None] * g  # (Na, Nb, 2)
    fn = _safe_norm(f)
    in_view = jnp.sum(ea[:, None, :] * -f, axis=-1) >= fn * jnp.cos(jnp.deg2rad(p.fov_deg / 2))
    w = jnp.where(in_view, 1.0, p.c_out)
    return jnp.sum(jnp.where(valid[..., None], w[..., None] * f, 0.0), axis=1)

def social_force_step(params: SocialForceParams, state: CrowdState, robot_history,
                      key) -> CrowdState:
    """One 0.4 s step of the social force model (deterministic; ``key`` unused)."""
    del key
    p = params.check_values()
    n = check_state("crowds.social_force_step", state)
    rh = check_robot_history(robot_history)
    dt = DT / p.substeps
    r_vel = (rh[-1] - rh[-2]) / DT
    mask = state.mask
    pair_valid = mask[:, None] & mask[None, :] & ~jnp.eye(n, dtype=bool)
    strength = jnp.full((n,), p.v0, state.history.dtype)

    def sub(carry, i):
        x, v = carry
        d = state.goal - x
        dist = _safe_norm(d)
        e = d / dist[:, None]
        v_des = jnp.minimum(state.speed, dist / p.tau)[:, None] * e
        f = (v_des - v) / p.tau
        f = f + _pair_forces(x, e, x, v, strength, pair_valid, p)
        xr = (rh[-1] + r_vel * (i * dt))[None]
        f = f + _pair_forces(x, e, xr, r_vel[None], jnp.full((1,), p.robot_v0, x.dtype),
                             mask[:, None], p)
        v = v + dt * f
        vmax = p.max_speed_factor * state.speed
        sp = _safe_norm(v)
        v = v * jnp.minimum(1.0, vmax / sp)[:, None]
        x = x + dt * v
        return (x, v), None

    v0 = jnp.where(mask[:, None], state.velocity, 0.0)
    (x, _), _ = jax.lax.scan(sub, (state.positions, v0), jnp.arange(p.substeps))
    return advance(state, x)
