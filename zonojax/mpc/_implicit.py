"""Implicit differentiation of ESN-MPC plans at their KKT point.

:func:`solve_implicit` runs the same solver as :func:`zonojax.mpc.solve` with the problem
held constant, then attaches derivatives by the implicit function theorem at the returned
plan ``w* = u*.ravel()`` (``2N`` inputs) and its multipliers ``lam*`` (``m`` rows). With
``A`` the active rows, ``B`` the inputs at their box bounds and ``F`` the free ones, the
KKT conditions ::

    grad_w [cost + lam . g](w, theta)_F = 0,   g_A(w, theta) = 0,
    w_B = bound,                                lam_j = 0   (j not in A)

are differentiated in ``theta`` (every float field of the problem: pedestrian histories,
goal, robot state, latents, network parameters, the cost weights)::

    [[H_FF  G_AF^T] [dw_F ]     [d_theta grad_w L_F]
     [G_AF  0     ]] [dlam_A] = -[d_theta g_A        ]

with ``H`` the exact Hessian of the Lagrangian and ``G`` the exact constraint Jacobian (the
pedestrian rows' ``max`` over facets differentiated on its argmax facet). The system is
written at full, fixed size (inactive rows ``dlam_j = 0``, bound inputs ``dw_i = 0``) and
solved by the pseudo-inverse, so a degenerate active set (two rows pinning ``u_f0`` at
once, say) gives the minimum-norm derivative, never NaN.

Why: the unrolled derivative (:func:`zonojax.mpc.plan_jacobian`) differentiates every
solver iteration; this one traces the solver once, without tangents, plus one linear
solve, and supports reverse mode (``jax.grad``/``jax.vjp``: a gradient w.r.t. every
network weight at the cost of one transposed solve).

What it means: the derivative of the local solution map of the NLP at ``w*`` with its
active set held, exact at a KKT point that is strictly complementary and where the active
rows are linearly independent (generic). For plans that are not KKT points (status
``INFEASIBLE``, ``BRAKE``, ``RECOVERY``) there is no solution map to differentiate and the
derivative is zero; ``FEASIBLE`` and ``STALLED`` plans (stopped at the cap, or for lack of
progress) are treated as if they were KKT points.
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp

from zonojax.mpc._nlp import (
    constraint_parts,
    flat_rows,
    geometry,
    make_context,
    precise,
    rollout,
    terminal_cost,
)
from zonojax.mpc._passes import solve_impl
from zonojax.mpc._problem import (
    FEASIBLE,
    SOLVED,
    STALLED,
    MPCConfig,
    MPCProblem,
    Solution,
    WarmStart,
)
from zonojax.zonotope import Zonotope

# A row is active where its multiplier is positive or it is within this of zero (m or
# m/s): the solver stops at violations below tol_feas (1e-5) and the polish pass leaves
# u_f0's box 0.5 micrometre past a pedestrian row, so a row the box holds can have a zero
# multiplier at g ~ -5e-7.
_G_ACTIVE = 1e-6
# inputs within this fraction of their box width of a bound are held there
_AT_BOUND = 1e-6


def _lagrangian_parts(problem: MPCProblem, config: MPCConfig, w):
    """``(objective, g (m,))`` of the plan ``w (2N,)``: the cost (plus the soft pedestrian
    penalty if ``ped_penalty`` is set) and every constraint row, exact (no smoothing)."""
    n = config.horizon
    ctx = make_context(problem, config)
    xs = rollout(config.lip, ctx.x0, w.reshape(n, 2))
    geo = geometry(ctx, config, w[0])
    g = flat_rows(constraint_parts(ctx, config, xs, geo), ctx.mask)
    f = terminal_cost(ctx, config, xs)
    if config.ped_penalty is not None:
        n_local = 2 * n + n * config.n_rows_ego
        f = f + config.ped_penalty * jnp.sum(jnp.maximum(g[n_local:], 0.0) ** 2)
        g = g.at[n_local:].set(-1.0)  # not constraints: their cost is in f
    return f, g


def _flat_multipliers(sol: Solution) -> jax.Array:
    m = sol.multipliers
    return jnp.concatenate([m.velocity.reshape(-1), m.containment.reshape(-1),
                            m.collision.reshape(-1)])


@partial(jax.custom_jvp, nondiff_argnums=(0,))
def _kkt_point(config: MPCConfig, problem: MPCProblem, w, lam, status):
    """``w`` itself; its tangent is the implicit derivative (module docstring)."""
    del problem, lam, status
    return w


@_kkt_point.defjvp
@precise
def _kkt_point_jvp(config, primals, tangents):
    problem, w, lam, status = primals
    dproblem = tangents[0]  # w and lam come from a solve of the held problem: no tangent
    n2 = w.shape[0]
    lip = config.lip

    def stationarity_and_constraints(w_, p):
        """``(grad_w L (2N,), g (m,))`` from one evaluation of the cost and constraints."""
        def lagrangian(v):
            f, g = _lagrangian_parts(p, config, v)
            return f + lam @ g, g
        return jax.grad(lagrangian, has_aux=True)(w_)

    # one forward pass each: the Hessian with the constraint Jacobian, then the primal
    # values with their derivative along the problem's tangent
    hess, jac = jax.jacfwd(stationarity_and_constraints)(w, problem)
    (_, g), (d_grad, d_g) = jax.jvp(lambda p: stationarity_and_constraints(w, p),
                                    (problem,), (dproblem,))

    m = g.shape[0]
    active = ((lam > 0.0) | (g > -_G_ACTIVE)) & (g > -0.5)  # masked rows sit at -1
    lo = jnp.tile(jnp.asarray(lip.u_lower, w.dtype), n2 // 2)
    hi = jnp.tile(jnp.asarray(lip.u_upper, w.dtype), n2 // 2)
    tol = _AT_BOUND * (hi - lo)
    held = (w <= lo + tol) | (w >= hi - tol)
    eye_w, eye_m = jnp.eye(n2, dtype=w.dtype), jnp.eye(m, dtype=w.dtype)
    top = jnp.where(held[:, None], jnp.concatenate([eye_w, jnp.zeros((n2, m), w.dtype)], 1),
                    jnp.concatenate([hess, jac.T], 1))
    bottom = jnp.where(active[:, None], jnp.concatenate([jac, jnp.zeros((m, m), w.dtype)], 1),
                       jnp.concatenate([jnp.zeros((m, n2), w.dtype), eye_m], 1))
    kkt = jnp.concatenate([top, bottom], 0)
    rhs = -jnp.concatenate([jnp.where(held, 0.0, d_grad), jnp.where(active, d_g, 0.0)])
    # (the tangent rhs is not masked by isfinite: that would not be linear in it, and
    # reverse mode could not transpose it)
    kkt = jnp.where(jnp.isfinite(kkt), kkt, 0.0)
    dw = _equilibrated_solve(kkt, rhs)[:n2]
    is_kkt_point = (status == SOLVED) | (status == FEASIBLE) | (status == STALLED)
    return w, jnp.where(is_kkt_point, dw, 0.0)


def _equilibrated_solve(a, b, sweeps: int = 4):
    """``a x = b`` by the pseudo-inverse of ``a`` equilibrated by row and column scaling
    (Ruiz): the cost's curvature along ``u_f`` is ~1e4 times that along ``u_dtheta`` and a
    float32 pseudo-inverse of the raw matrix would drop the small directions."""
    r = jnp.ones(a.shape[0], a.dtype)
    c = jnp.ones(a.shape[1], a.dtype)

    def factor(largest):
        # an all-zero row or column keeps its scale: dividing by a floored 0 grew it by
        # 1e15 a sweep, to inf in float32 after three, and 0 * inf made the whole solve
        # NaN (an active pedestrian row at step 0 is a function of u_f0 alone, so with
        # u_f0 held at its bound its multiplier's column is zero)
        return jnp.where(largest > 0.0, 1.0 / jnp.sqrt(jnp.where(largest > 0.0, largest, 1.0)),
                         1.0)

    for _ in range(sweeps):
        s = a * r[:, None] * c[None, :]
        r = r * factor(jnp.max(jnp.abs(s), axis=1))
        s = a * r[:, None] * c[None, :]
        c = c * factor(jnp.max(jnp.abs(s), axis=0))
    scaled = a * r[:, None] * c[None, :]
    return c * (jnp.linalg.pinv(scaled) @ (r * b))


@precise
def solve_implicit_impl(problem: MPCProblem, config: MPCConfig, warm_start):
    held = jax.lax.stop_gradient(problem)
    if warm_start is not None:
        warm_start = jax.lax.stop_gradient(warm_start)
    sol = solve_impl(held, config, warm_start)
    n = config.horizon
    w = _kkt_point(config, problem, sol.u.reshape(-1), _flat_multipliers(sol), sol.status)
    u = w.reshape(n, 2)
    # what depends on the plan, recomputed from it so that it carries the derivative (the
    # same values _finish computed)
    ctx = make_context(problem, config)
    xs = rollout(config.lip, ctx.x0, u)
    geo = geometry(ctx, config, u[0, 0])
    return sol.replace(u=u, x=xs, ego_zonotopes=Zonotope(geo.ego_center, geo.ego_gens),
                       ped_zonotopes=Zonotope(geo.ped_center, geo.ped_gens))


_solve_implicit_jit = jax.jit(solve_implicit_impl, static_argnames=("config",))


def solve_implicit(problem: MPCProblem, config: MPCConfig = MPCConfig(),
                   warm_start: WarmStart | None = None) -> Solution:
    """:func:`zonojax.mpc.solve`, differentiable by implicit differentiation at the KKT
    point (this module's docstring): ``jax.jvp``, ``jax.jacfwd``, ``jax.grad``,
    ``jax.jacrev`` and ``jax.vmap`` of it work w.r.t. any float field of ``problem``.

    The values are those of :func:`zonojax.mpc.solve`. Derivatives flow through ``u``,
    ``x`` and the zonotopes (recomputed from ``u``); ``multipliers``, ``status`` and
    ``stats`` are constants to differentiation. Zero derivative for ``INFEASIBLE`` and
    ``BRAKE`` plans. ``warm_start`` is held constant.
    """
    return _solve_implicit_jit(problem, config, warm_start)
