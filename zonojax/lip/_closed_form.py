"""The LIP's step-to-step closed form (DESIGN §2): its coefficients, the foot placements
that reach a speed, and the ``N``-step rollout written as matrix products.

Over one step of ``T`` seconds, with ``w = sqrt(g / H)`` (1/s), a local sagittal velocity
``v`` (m/s) and a foot placement ``u_f`` (m, ahead of the CoM)::

    dx = a v + b u_f              a = sinh(wT) / w (s),   b = 1 - cosh(wT)
    v+ = c v - k u_f              c = cosh(wT),           k = w sinh(wT) (1/s)

Every function here is arithmetic on those Python floats and its arguments, so it accepts
floats, numpy arrays, JAX arrays (traced too) and CasADi expressions alike, and everything
the planners compute with it is the same floating-point expression wherever it is used.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np


class StepCoefficients(NamedTuple):
    """The closed form of one LIP step: ``dx = a v + b u_f``, ``v+ = c v - k u_f``
    (Python floats)."""

    a: float  # s: displacement per unit velocity, sinh(wT) / w
    b: float  # 1: displacement per unit foot placement, 1 - cosh(wT)
    c: float  # 1: next velocity per unit velocity, cosh(wT)
    k: float  # 1/s: next velocity lost per unit foot placement, w sinh(wT)


def step_coefficients(params) -> StepCoefficients:
    """:class:`StepCoefficients` of ``params`` (a :class:`LIPParams`), as Python floats."""
    wt = params.omega * params.step_time
    return StepCoefficients(math.sinh(wt) / params.omega, 1.0 - math.cosh(wt),
                            math.cosh(wt), params.omega * math.sinh(wt))


def step_displacement(params, v, u_f):
    """Local sagittal displacement over one step, ``a v + b u_f`` (m), for a velocity ``v``
    (m/s) and a foot placement ``u_f`` (m)."""
    co = step_coefficients(params)
    return co.a * v + co.b * u_f


def next_velocity(params, v, u_f):
    """Sagittal velocity after one step, ``cosh(wT) v - w sinh(wT) u_f`` (m/s), for a
    velocity ``v`` (m/s) and a foot placement ``u_f`` (m)."""
    co = step_coefficients(params)
    return co.c * v - co.k * u_f


def foot_for_speed(params, v, v_next):
    """The foot placement (m, not clipped to the bounds) after which a velocity ``v`` (m/s)
    becomes ``v_next`` (m/s): ``(cosh(wT) v - v_next) / (w sinh(wT))``, the solution of
    ``next_velocity(params, v, u_f) = v_next``."""
    co = step_coefficients(params)
    return (co.c * v - v_next) / co.k


def steady_foot(params, v):
    """The foot placement (m, not clipped) that keeps the velocity ``v`` (m/s) from step to
    step: ``v (cosh(wT) - 1) / (w sinh(wT))``, the solution of ``next_velocity = v``."""
    co = step_coefficients(params)
    return v * (co.c - 1.0) / co.k


def braking_foot(params, v):
    """The foot placement (m) within ``params.u_f_bounds`` whose next velocity is closest to
    zero, from a velocity ``v`` (m/s): ``cosh(wT) v / (w sinh(wT))``, clipped (a JAX
    array)."""
    co = step_coefficients(params)
    return jnp.clip(co.c * v / co.k, *params.u_f_bounds)


def foot_interval(params, v0, slack=0.0):
    """``(lo, hi)`` (m) of the first foot placement ``u_f0`` that keeps the next velocity
    ``v_1 = cosh(wT) v0 - w sinh(wT) u_f0`` within ``params.v_bounds`` widened by ``slack``
    (m/s) on either side, and ``u_f0`` within ``params.u_f_bounds`` (JAX arrays).

    A non-finite ``v0`` (m/s) counts as 0. The interval is empty only when ``v0`` is already
    outside the range one step can bring back; then both ends are :func:`braking_foot`.
    """
    co = step_coefficients(params)
    c, k = co.c, co.k
    v0 = jnp.where(jnp.isfinite(v0), v0, 0.0)
    lo = jnp.maximum(params.u_f_bounds[0], (c * v0 - params.v_bounds[1] - slack) / k)
    hi = jnp.minimum(params.u_f_bounds[1], (c * v0 - params.v_bounds[0] + slack) / k)
    brake = braking_foot(params, v0)
    empty = lo > hi
    return jnp.where(empty, brake, lo), jnp.where(empty, brake, hi)


def closed_form_rollout(params, x0, u):
    """LIP states ``(N + 1, 4)`` for inputs ``u: (N, 2)`` from ``x0: (4,)`` (``x0`` first;
    positions in m, velocity in m/s, heading in rad), in the dtype of ``u``.

    The numbers of :func:`zonojax.lip.rollout` up to rounding, written in closed form:
    velocities are linear in the foot placements (``v_q = c^q v0 - k sum_{j<q} c^(q-1-j)
    u_f_j``), headings a cumulative sum, positions sums of the rotated displacements, so
    that its derivatives compile to a handful of vectorised operations (the MPC's rollout,
    ``zonojax.mpc.rollout``). No shape checks: it runs inside the solvers' traces.
    """
    n = u.shape[0]
    co = step_coefficients(params)
    c, k, a, b = co.c, co.k, co.a, co.b
    # v_q = c^q v0 - k sum_{j<q} c^(q-1-j) uf_j
    mv = np.zeros((n + 1, n))
    for q in range(1, n + 1):
        for j in range(q):
            mv[q, j] = -k * c ** (q - 1 - j)
    cv = np.array([c**q for q in range(n + 1)])
    low = np.tril(np.ones((n + 1, n)), -1)  # sum over j < q
    dt = u.dtype
    uf, ud = u[:, 0], u[:, 1]
    v = jnp.asarray(cv, dt) * x0[2] + jnp.asarray(mv, dt) @ uf
    th = x0[3] + jnp.asarray(low, dt) @ ud
    dx = a * v[:-1] + b * uf
    low = jnp.asarray(low, dt)
    px = x0[0] + low @ (dx * jnp.cos(th[:-1]))
    py = x0[1] + low @ (dx * jnp.sin(th[:-1]))
    return jnp.stack([px, py, v, th], axis=-1)
