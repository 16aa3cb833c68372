"""The ESN-MPC nonlinear program (DESIGN §6): the solve-constant context, the zonotope
geometry of a first foot placement, the constraint rows (velocity, containment, pedestrians),
the objective, the input box and the starting plans. The solvers in ``_solver``
(with ``_passes`` and ``_batch``), ``_implicit`` and ``_reference`` all evaluate this one NLP.

The NLP, for inputs ``u = (u_q)_{q<N}`` (``u_q = (u_f, u_dtheta)``) and LIP states
``x_{q+1} = step(x_q, u_q)``::

    min_u  W1 ||(p_N, v_N) - (goal, v_terminal)||^2 + W2 (theta_N - theta_goal)^2
           (W1, W2, v_terminal: MPCProblem's w_pos, w_heading, v_terminal, traced)
    s.t.   u_lower <= u_q <= u_upper                                   (box, kept exactly)
           v_min <= v_{q+1} <= v_max                                   (2 N rows)
           A_q p_{q+1} - b_q <= 0   for every facet pair of Z^ego_q     (6 N rows)
           margin(<c^ego_q, [G^ego_q G^k_q]>, c^k_q) >= safety_margin   (P N rows)

``Z^ego_q = ESN zonotope q (+) body`` and ``Z^k_q`` (PPN zonotope ``q`` of pedestrian
``k``) are evaluated with the robot's first displacement ``dp(u_f0)`` as ``E_nxt`` input
(the coupling), so every network output is a function of ``u_f0``. The pedestrian
constraint is the exact ``max`` of its half-space rows (no smoothing); the containment
constraint is split into its rows, which is the same set and smooth.

With ``MPCConfig.safety_distance`` the pedestrian rows are Definition 1's instead:
``d + prediction_inflation + clearance_growth q + speed_inflation v_k - clearance(p_{q+1},
Z^k_q) <= 0`` (:func:`collision_rows`).
"""

from __future__ import annotations

from functools import partial, wraps
from typing import NamedTuple

import jax
import jax.numpy as jnp

from zonojax import lip as lipmod
from zonojax.mpc._nets import network_outputs, prepare
from zonojax.mpc._problem import (
    MPCConfig,
    MPCProblem,
    WarmStart,
)


class Context(NamedTuple):
    """Everything of one problem that is constant during its solve."""

    x0: jax.Array
    goal: jax.Array
    theta_goal: jax.Array
    prep: object
    mask: jax.Array  # (P,) float, observed and within the sensing radius
    ppn: dict
    esn: dict
    esn_latent: jax.Array
    w_pos: jax.Array  # () the cost weights and target (MPCProblem's, traced)
    w_heading: jax.Array
    v_terminal: jax.Array
    ped_extra: jax.Array  # (P, 1) m, speed_inflation * each pedestrian's observed speed


class Geometry(NamedTuple):
    """Zonotopes of one plan. ego_center ``(N, 2)``, ego_gens ``(N, 2, 6)``,
    ped_center ``(P, N, 2)``, ped_gens ``(P, N, 2, 4)`` (global)."""

    ego_center: jax.Array
    ego_gens: jax.Array
    ped_center: jax.Array
    ped_gens: jax.Array


class Margins(NamedTuple):
    """Constraint values of a plan, each ``<= 0`` when satisfied (m, or m/s for velocity).

    velocity ``(N, 2)``: ``v - v_max`` and ``v_min - v``; containment ``(N,)``:
    ``margin(Z^ego_q, p_{q+1})``; collision ``(P, N)``: the pedestrian rows of
    :func:`collision_rows` (the paper's ``safety_margin - margin(Z^mink, c^k)``, or with
    ``safety_distance`` Definition 1's ``need - clearance``; ``-inf`` for pedestrians not in
    the problem); input ``(N,)``: box violation.
    """

    velocity: jax.Array
    containment: jax.Array
    collision: jax.Array
    input: jax.Array


# the MPC's LIP rollout (``zonojax.mpc.rollout``): the closed form, whose derivatives compile
# to a handful of vectorised operations
rollout = lipmod.closed_form_rollout


def first_displacement(lip, x0, u_f0):
    """The robot's first displacement ``(2,)`` (global axes) as a function of ``u_f0``."""
    dx = lipmod.step_displacement(lip, x0[2], u_f0)
    return dx * jnp.stack([jnp.cos(x0[3]), jnp.sin(x0[3])])


def make_context(problem: MPCProblem, config: MPCConfig) -> Context:
    x0, goal = problem.x0, problem.goal
    p0 = x0[:2]
    mask = jnp.asarray(problem.ped_mask, bool)
    if config.sensing_radius is not None:
        d = jnp.linalg.norm(problem.ped_history[:, -1, :] - p0, axis=-1)
        mask = mask & (d <= config.sensing_radius)
    dgoal = goal - p0
    bearing = jnp.arctan2(dgoal[1], dgoal[0])
    # unwrap to within pi of the current heading (smooth in u, no 2 pi jumps)
    theta_goal = x0[3] + jnp.arctan2(jnp.sin(bearing - x0[3]), jnp.cos(bearing - x0[3]))
    prep = prepare(problem.ppn_params, problem.esn_params, problem.ped_history, mask, p0, goal,
                   problem.ppn_latent)
    return Context(x0, goal, theta_goal, prep, prep.mask, problem.ppn_params, problem.esn_params,
                   problem.esn_latent, problem.w_pos, problem.w_heading, problem.v_terminal,
                   _speed_extra(prep, config))


def geometry(ctx: Context, config: MPCConfig, u_f0) -> Geometry:
    n, i0 = config.horizon, config.zonotope_index
    dp = first_displacement(config.lip, ctx.x0, u_f0)
    out = network_outputs(ctx.ppn, ctx.esn, ctx.prep, dp, ctx.x0[:2], ctx.esn_latent)
    body = config.body_half_width * jnp.eye(2, dtype=out.ego_gens.dtype)
    ego_g = out.ego_gens[i0:i0 + n]
    ego_g = jnp.concatenate([ego_g, jnp.broadcast_to(body, (n, 2, 2))], axis=-1)
    return Geometry(out.ego_center[i0:i0 + n], ego_g, out.ped_center[:, i0:i0 + n],
                    out.ped_gens[:, i0:i0 + n])


def _facets(center, gens):
    """Unit facet normals of ``<center, gens>`` and the support values along them.

    For each generator ``g_i`` the normal ``n_i = (-g_i[1], g_i[0]) / |g_i|`` and
    ``h_i = sum_j |n_i . g_j|``; a point ``p`` is inside iff ``|n_i . (p - c)| <= h_i`` for
    every valid ``i`` (Althoff's half-spaces ``A p - b <= 0`` with each row paired with its
    negative). Zero generators have no facet (``ok`` false). Shapes: ``gens (..., 2, k)``
    -> ``n (..., k, 2)``, ``h (..., k)``, ``ok (..., k)``.
    """
    # Every contraction here is written out as sums of elementwise products: as
    # dot_generals or reductions over these 2- and k-long axes they become XLA:CPU library
    # calls on hundreds of tiny blocks, which made this the slowest part of the solver.
    gx, gy = gens[..., 0, :], gens[..., 1, :]
    sq = gx * gx + gy * gy
    ok = sq > 1e-18
    inv = 1.0 / jnp.sqrt(jnp.where(ok, sq, 1.0))
    n0, n1 = -gy * inv, gx * inv
    h = sum(jnp.abs(n0 * gx[..., j, None] + n1 * gy[..., j, None]) for j in range(gens.shape[-1]))
    return jnp.stack([n0, n1], axis=-1), h, ok


def facet_rows(center, gens, p):
    """``|n_i . (p - c)| - h_i`` per facet pair, ``-1`` (m) for absent facets: ``(..., k)``.

    ``max`` over the last axis is ``<= 0`` exactly when ``p`` is in the zonotope (it is
    the ``margin`` of :func:`zonojax.zonotope.margin` without its redundant end-cap rows,
    which only matter for flat zonotopes; every zonotope here contains the robot body, so
    none is flat).
    """
    nrm, h, ok = _facets(center, gens)
    d = p - center
    val = jnp.abs(nrm[..., 0] * d[..., None, 0] + nrm[..., 1] * d[..., None, 1]) - h
    return jnp.where(ok, val, -1.0)


def keeps_distance(config: MPCConfig) -> bool:
    """Definition 1 rows (``MPCConfig.safety_distance``) instead of the paper's."""
    return config.safety_distance is not None


def clearance(geo: Geometry, positions):
    """Clearance (m) of the planned positions ``positions (N, 2)`` (``p_{q+1}``) from each
    pedestrian's predicted zonotope ``Z^k_q``: ``(P, N)``, the largest slab distance
    ``max_i |n_i . (p - c)| - h_i`` over the zonotope's facet pairs (positive outside; at
    most the Euclidean distance to the zonotope, equal to it where the nearest point lies
    on a facet, so a clearance ``>= d`` guarantees distance ``>= d``)."""
    rows = facet_rows(geo.ped_center, geo.ped_gens, positions[None, :, :])
    return jnp.max(rows, axis=-1)


def _speed_extra(prep, config: MPCConfig):
    """``speed_inflation * v_k`` (m) per pedestrian, ``(P, 1)``: ``v_k`` its last observed
    speed (m/s); zeros without a speed term."""
    last = prep.ped_past[:, -2, :]  # previous position relative to the current one
    if not config.speed_inflation:
        return jnp.zeros_like(last[:, :1])
    # + 1e-12: a finite gradient for a standing pedestrian
    speed = jnp.sqrt(jnp.sum(last * last, axis=-1) + 1e-12) / config.lip.step_time
    return (config.speed_inflation * speed)[:, None]


def collision_rows(config: MPCConfig, geo: Geometry, positions=None, extra=0.0):
    """The pedestrian rows ``(P, N)``, ``<= 0`` when satisfied: the paper's
    ``safety_margin - margin(<c_ego, [G_ego G_k]>, c_k)`` (functions of ``u_f0`` alone), or
    with ``safety_distance`` ``d + extra - clearance(geo, p_{q+1})`` (``positions (N, 2)``;
    ``extra`` the per-pedestrian ``Context.ped_extra``)."""
    if keeps_distance(config):
        steps = jnp.arange(positions.shape[0], dtype=positions.dtype)
        need = (config.safety_distance + config.prediction_inflation
                + config.clearance_growth * steps) + extra
        return need - clearance(geo, positions)
    gens = jnp.concatenate(
        [jnp.broadcast_to(geo.ego_gens, geo.ped_gens.shape[:-1] + (6,)), geo.ped_gens], axis=-1)
    marg = jnp.max(facet_rows(geo.ego_center, gens, geo.ped_center), axis=-1)
    return config.safety_margin - marg


def constraint_parts(ctx: Context, config: MPCConfig, xs, geo: Geometry):
    lip = config.lip
    v = xs[1:, 2]
    g_vel = jnp.stack([v - lip.v_bounds[1], lip.v_bounds[0] - v], axis=-1)  # (N, 2)
    g_cont = facet_rows(geo.ego_center, geo.ego_gens, xs[1:, :2])  # (N, 6)
    return g_vel, g_cont, collision_rows(config, geo, xs[1:, :2], ctx.ped_extra)


def flat_rows(parts, mask):
    g_vel, g_cont, g_coll = parts
    g_coll = jnp.where(mask[:, None] > 0, g_coll, -1.0)
    return jnp.concatenate([g_vel.reshape(-1), g_cont.reshape(-1), g_coll.reshape(-1)])


def terminal_cost(ctx: Context, config: MPCConfig, xs):
    """``W1 (|p_N - goal|^2 + (v_N - v_terminal)^2) + W2 (theta_N - theta_goal)^2``, the
    weights from the problem (traced).

    The heading term is written ``(W2 d) d``, not ``W2 d^2``: XLA:CPU contracts a product
    feeding an addition into one fused multiply-add, and ``W2 d^2`` has a third product
    that the compiler may fuse instead of ``W1 a`` (it did in the batched solver's
    candidate ranking), rounding the batched and the single solves differently;
    ``(W2 d) d`` keeps two products, and with the paper's weights rounds exactly as the
    weights-as-constants form ``W1 a + d d`` that the committed results were run with."""
    xn = xs[-1]
    dpos = xn[:2] - ctx.goal
    d = xn[3] - ctx.theta_goal
    return (ctx.w_pos * (jnp.sum(dpos**2) + (xn[2] - ctx.v_terminal) ** 2)
            + (ctx.w_heading * d) * d)


def precise(fn):
    """``fn`` traced with float32 matrix products at full precision: on GPUs JAX's default
    runs them in TF32/bf16, which the Newton steps and eigendecompositions do not survive
    (on an H200 a third of the closed loop's solves then ended infeasible); on a CPU
    nothing changes."""
    @wraps(fn)
    def wrapped(*args, **kwargs):
        with jax.default_matmul_precision("highest"):
            return fn(*args, **kwargs)

    return wrapped


def input_bounds(ctx: Context, config: MPCConfig):
    """Box ``(lb, ub)`` of the flattened inputs ``(2N,)``."""
    n, lip, dt = config.horizon, config.lip, ctx.x0.dtype
    lb = jnp.tile(jnp.asarray(lip.u_lower, dt), n)
    ub = jnp.tile(jnp.asarray(lip.u_upper, dt), n)
    # The first step's velocity bound is also a box on u_f0 given v0, kept exactly by the
    # projection: no returned plan (solved, infeasible or least-violating) takes the robot
    # more than V_SLACK outside [v_min, v_max], past which the LIP cannot recover within
    # the input box. Widened by V_SLACK so that it stays inactive while the multipliers do
    # their job (a duplicate active constraint slows the augmented Lagrangian down).
    lo0, hi0 = lipmod.foot_interval(lip, ctx.x0[2], V_SLACK)
    return lb.at[0].set(lo0.astype(dt)), ub.at[0].set(hi0.astype(dt))


def initial_guess(ctx: Context, config: MPCConfig, warm_start: WarmStart | None, start, lb, ub):
    """``(w0 (2N,), lam0 (m,))``: the warm start, else cold start number ``start``."""
    n, lip, dt = config.horizon, config.lip, ctx.x0.dtype
    if warm_start is None:
        m = 2 * n + n * config.n_rows_ego + ctx.mask.shape[0] * n
        lam0 = jnp.zeros((m,), dt)
        u0 = cold_start(ctx, config)
        u0 = jnp.where(start == 0, u0, jnp.clip(jnp.zeros_like(u0), lip.u_lower, lip.u_upper))
    else:
        mult = warm_start.multipliers
        coll = jnp.where(ctx.mask[:, None] > 0, mult.collision, 0.0)
        lam0 = jnp.concatenate([mult.velocity.reshape(-1), mult.containment.reshape(-1),
                                coll.reshape(-1)]).astype(dt)
        lam0 = jnp.where(jnp.isfinite(lam0), jnp.maximum(lam0, 0.0), 0.0)
        u0 = warm_start.u.astype(dt)
        u0 = jnp.where(jnp.isfinite(u0), u0, cold_start(ctx, config))
    return jnp.clip(u0.reshape(-1), lb, ub), lam0


V_SLACK = 0.02  # m/s


def cold_start(ctx: Context, config: MPCConfig):
    """Keep the current speed (clipped to the bounds) and turn towards the goal."""
    lip = config.lip
    v = jnp.clip(jnp.where(jnp.isfinite(ctx.x0[2]), ctx.x0[2], 0.0), *lip.v_bounds)
    dth = jnp.where(jnp.isfinite(ctx.theta_goal - ctx.x0[3]), ctx.theta_goal - ctx.x0[3], 0.0)
    u_dth = jnp.clip(dth / config.horizon, *lip.u_dtheta_bounds)
    u = jnp.stack([lipmod.steady_foot(lip, v) * jnp.ones(()), u_dth])
    u = jnp.broadcast_to(u, (config.horizon, 2))
    return jnp.clip(u, lip.u_lower, lip.u_upper)


def brake_plan(ctx: Context, config: MPCConfig):
    """Foot placements that bring the sagittal velocity to zero as fast as the box allows."""
    lip = config.lip
    v = jnp.where(jnp.isfinite(ctx.x0[2]), ctx.x0[2], 0.0)
    us = []
    for _ in range(config.horizon):
        uf = lipmod.braking_foot(lip, v)
        us.append(jnp.stack([uf, jnp.zeros_like(uf)]))
        v = lipmod.next_velocity(lip, v, uf)
    return jnp.stack(us)


@partial(jax.jit, static_argnames=("config",))
@precise
def plan_margins(problem: MPCProblem, config: MPCConfig, u) -> Margins:
    """Every constraint value of the plan ``u: (N, 2)`` (exact, no smoothing)."""
    ctx = make_context(problem, config)
    xs = rollout(config.lip, ctx.x0, u)
    geo = geometry(ctx, config, u[0, 0])
    g_vel, g_cont, g_coll = constraint_parts(ctx, config, xs, geo)
    g_coll = jnp.where(ctx.mask[:, None] > 0, g_coll, -jnp.inf)
    return Margins(g_vel, jnp.max(g_cont, axis=-1), g_coll,
                   lipmod.input_violation(config.lip, u))


@partial(jax.jit, static_argnames=("config",))
@precise
def plan_geometry(problem: MPCProblem, config: MPCConfig, u_f0) -> Geometry:
    """The zonotopes for a first foot placement ``u_f0`` (what the constraints use)."""
    return geometry(make_context(problem, config), config, u_f0)


@partial(jax.jit, static_argnames=("config",))
@precise
def plan_cost(problem: MPCProblem, config: MPCConfig, u):
    """Terminal cost of the plan ``u: (N, 2)`` (without any pedestrian penalty)."""
    ctx = make_context(problem, config)
    return terminal_cost(ctx, config, rollout(config.lip, ctx.x0, u))
