"""ESN-MPC solved by an augmented Lagrangian with projected-Newton inner steps (DESIGN §6).

The NLP, for inputs ``u = (u_q)_{q<N}`` (``u_q = (u_f, u_dtheta)``) and LIP states
``x_{q+1} = step(x_q, u_q)``::

    min_u  W1 ||(p_N, v_N) - (goal, v_terminal)||^2 + W2 (theta_N - theta_goal)^2
    s.t.   u_lower <= u_q <= u_upper                                   (box, kept exactly)
           v_min <= v_{q+1} <= v_max                                   (2 N rows)
           A_q p_{q+1} - b_q <= 0   for every half-space of Z^ego_q     (14 N rows)
           margin(<c^ego_q, [G^ego_q G^k_q]>, c^k_q) >= safety_margin   (P N rows)

``Z^ego_q = ESN zonotope q (+) body`` and ``Z^k_q`` (PPN zonotope ``q`` of pedestrian
``k``) are evaluated with the robot's first displacement ``dp(u_f0)`` as ``E_nxt`` input
(the coupling), so every network output is a function of ``u_f0``. The pedestrian
constraint is the exact ``max`` of its half-space rows (no smoothing); the containment
constraint is split into its rows, which is the same set and smooth.

Algorithm (one ``lax.while_loop``, every iteration one Newton step):
  * evaluate the constraints and their Jacobian (forward mode: 8 input tangents through the
    geometry, one ``u_f0`` tangent through the networks) and the exact Hessian of the cost;
  * multiplier estimate ``lam_hat = max(0, lam + rho g)``; stop when the projected gradient
    of ``cost + lam_hat . g`` is below ``tol_opt (1 + |grad cost|)``, the constraint
    violation below ``tol_feas`` and complementarity holds;
  * after an inner phase (projected gradient small, ``inner_iter`` steps, or no progress)
    ``lam <- lam_hat`` and ``rho`` grows tenfold if the violation fell less than 4x;
  * projected Newton step on the box (Bertsekas): the Hessian of the augmented Lagrangian
    (exact for the cost, Gauss-Newton for the constraints) on the free variables, shifted
    past negative curvature; 5 damped / trust-region-limited candidates ranked on a model
    (networks linearised in u_f0), the best one evaluated exactly and accepted if the merit
    fell.
The least-violating (then cheapest) iterate is kept; it is returned if the loop ends
unconverged, and a braking plan replaces anything non-finite.

Before iterating (hard pedestrian constraints), the pedestrian rows, functions of ``u_f0``
alone, are scanned on a grid. If no grid value is feasible the grid is refined around its
least-violating point; if that still violates, no plan can be feasible, so ``u_f0`` is fixed
at the least-violating value and the rest of the plan optimised without the (then constant)
pedestrian rows: the status is ``INFEASIBLE`` with the least possible violation, reached in
about as many iterations as a feasible problem. ``MPCConfig.cold_starts = 2`` solves from a
second initial guess (zero inputs) in the same vmapped loop and keeps the better plan.
"""

from __future__ import annotations

import math
from functools import partial, wraps
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from zonojax import lip as lipmod
from zonojax._checks import static_int
from zonojax.mpc._nets import network_outputs, prepare
from zonojax.mpc._problem import (
    BRAKE,
    FEASIBLE,
    INFEASIBLE,
    RECOVERY,
    SOLVED,
    STALLED,
    MPCConfig,
    MPCProblem,
    Multipliers,
    Solution,
    Stats,
    WarmStart,
    problem_batch_axes,
    zero_multipliers,
)
from zonojax.zonotope import Zonotope

# candidate steps per iteration, evaluated together: (Levenberg-Marquardt damping relative
# to the largest curvature, fraction of the trust radius)
_CANDIDATES = ((1e-7, 1.0), (1e-7, 0.3), (1e-4, 1.0), (1e-3, 1.0), (1e-2, 1.0))
# largest step per input as a fraction of its box width; u_f0 (which moves the networks) less
_TRUST_S, _TRUST = 0.2, 1.0


class _Ctx(NamedTuple):
    x0: jax.Array
    goal: jax.Array
    theta_goal: jax.Array
    prep: object
    mask: jax.Array  # (P,) float, observed and within the sensing radius
    ppn: dict
    esn: dict
    esn_latent: jax.Array
    cost_scale: jax.Array | None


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
    ``margin(Z^ego_q, p_{q+1})``; collision ``(P, N)``: ``safety_margin - margin(Z^mink,
    c^k)`` (``-inf`` for pedestrians not in the problem); input ``(N,)``: box violation.
    """

    velocity: jax.Array
    containment: jax.Array
    collision: jax.Array
    input: jax.Array


def _lip_consts(lip: lipmod.LIPParams):
    wt = lip.omega * lip.step_time
    return math.sinh(wt) / lip.omega, 1.0 - math.cosh(wt)


def rollout(lip: lipmod.LIPParams, x0, u):
    """LIP states ``(N+1, 4)`` for inputs ``u: (N, 2)``, ``x0`` first.

    The same numbers as :func:`zonojax.lip.rollout`, written in closed form (velocities
    are linear in the foot placements, headings a cumulative sum) so that its derivatives
    compile to a handful of vectorised operations.
    """
    n = u.shape[0]
    wt = lip.omega * lip.step_time
    ch, sh = math.cosh(wt), math.sinh(wt)
    a, b = sh / lip.omega, 1.0 - ch
    # v_q = ch^q v0 - omega sh sum_{j<q} ch^(q-1-j) uf_j
    mv = np.zeros((n + 1, n))
    for q in range(1, n + 1):
        for j in range(q):
            mv[q, j] = -lip.omega * sh * ch ** (q - 1 - j)
    cv = np.array([ch**q for q in range(n + 1)])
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


def first_displacement(lip, x0, u_f0):
    """The robot's first displacement ``(2,)`` (global axes) as a function of ``u_f0``."""
    a, b = _lip_consts(lip)
    dx = a * x0[2] + b * u_f0
    return dx * jnp.stack([jnp.cos(x0[3]), jnp.sin(x0[3])])


def _context(problem: MPCProblem, config: MPCConfig) -> _Ctx:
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
    return _Ctx(x0, goal, theta_goal, prep, prep.mask, problem.ppn_params, problem.esn_params,
                problem.esn_latent, problem.cost_scale)


def _geometry(ctx: _Ctx, config: MPCConfig, u_f0) -> Geometry:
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


def _keeps_distance(config: MPCConfig) -> bool:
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


def _collision_rows(config: MPCConfig, geo: Geometry, positions=None):
    """The pedestrian rows ``(P, N)``, ``<= 0`` when satisfied: the paper's
    ``safety_margin - margin(<c_ego, [G_ego G_k]>, c_k)`` (functions of ``u_f0`` alone), or
    with ``safety_distance`` ``d - clearance(geo, p_{q+1})`` (``positions (N, 2)``)."""
    if _keeps_distance(config):
        steps = jnp.arange(positions.shape[0], dtype=positions.dtype)
        need = (config.safety_distance + config.prediction_inflation
                + config.clearance_growth * steps)
        return need - clearance(geo, positions)
    gens = jnp.concatenate(
        [jnp.broadcast_to(geo.ego_gens, geo.ped_gens.shape[:-1] + (6,)), geo.ped_gens], axis=-1)
    marg = jnp.max(facet_rows(geo.ego_center, gens, geo.ped_center), axis=-1)
    return config.safety_margin - marg


def _constraint_parts(ctx: _Ctx, config: MPCConfig, xs, geo: Geometry):
    lip = config.lip
    v = xs[1:, 2]
    g_vel = jnp.stack([v - lip.v_bounds[1], lip.v_bounds[0] - v], axis=-1)  # (N, 2)
    g_cont = facet_rows(geo.ego_center, geo.ego_gens, xs[1:, :2])  # (N, 6)
    return g_vel, g_cont, _collision_rows(config, geo, xs[1:, :2])


def _flat(parts, mask):
    g_vel, g_cont, g_coll = parts
    g_coll = jnp.where(mask[:, None] > 0, g_coll, -1.0)
    return jnp.concatenate([g_vel.reshape(-1), g_cont.reshape(-1), g_coll.reshape(-1)])


def _cost(ctx: _Ctx, config: MPCConfig, xs):
    xn = xs[-1]
    dpos = xn[:2] - ctx.goal
    w_pos, w_heading = config.w_pos, config.w_heading
    if ctx.cost_scale is not None:
        w_pos, w_heading = w_pos * ctx.cost_scale[0], w_heading * ctx.cost_scale[1]
    return (w_pos * (jnp.sum(dpos**2) + (xn[2] - config.v_terminal) ** 2)
            + w_heading * (xn[3] - ctx.theta_goal) ** 2)


class _Eval(NamedTuple):
    f: jax.Array
    df: jax.Array
    g: jax.Array
    jac: jax.Array
    geo0: Geometry
    dgeo: Geometry


class _State(NamedTuple):
    w: jax.Array  # (2N,)
    ev: _Eval  # everything evaluated at w
    lam: jax.Array  # (m,)
    rho: jax.Array
    it: jax.Array
    inner: jax.Array
    outer: jax.Array
    prev_viol: jax.Array
    stall: jax.Array
    done: jax.Array
    kkt: jax.Array
    stalled: jax.Array
    radius: jax.Array
    pg: jax.Array
    best_w: jax.Array
    best_viol: jax.Array
    best_f: jax.Array
    lam_hat: jax.Array
    ref_viol: jax.Array  # least violation when it last fell by 1 %
    viol_age: jax.Array  # iterations since then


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


@precise
def _solve_impl(problem: MPCProblem, config: MPCConfig, warm_start: WarmStart | None,
                polish: bool = True):
    if polish and _polishes(config):
        if warm_start is not None or config.cold_starts == 1:
            return _two_pass_solve(problem, config, warm_start)
        return _polished(problem, config, _solve_starts(problem, config, warm_start))
    return _solve_starts(problem, config, warm_start)


def _solve_starts(problem: MPCProblem, config: MPCConfig, warm_start: WarmStart | None):
    """The first pass: every start, the best plan kept."""
    if warm_start is not None or config.cold_starts == 1:
        return _solve_from(problem, config, warm_start, jnp.int32(0))
    # cold: solve from every start together (vmapped) and keep the best plan; the grid
    # scan of u_f0 depends on the problem alone, so it is done once for all starts
    starts = jnp.arange(config.cold_starts, dtype=jnp.int32)
    scan = None
    if _scans_first_foot(config):
        ctx = _context(problem, config)
        lb, ub = _input_bounds(ctx, config)
        firsts = _start_feet(ctx, config, None, config.cold_starts, lb, ub)
        scan = _guarded_scan(ctx, config, lb[0], ub[0], firsts)
    sols = jax.vmap(lambda k: _solve_from(problem, config, None, k, scan))(starts)
    return _best_of(sols, config)


def _best_of(sols: Solution, config: MPCConfig) -> Solution:
    """The best of a leading axis of solutions: feasible first, then the lowest objective
    (cost plus any pedestrian penalty), then the least violation."""
    st = sols.stats
    ok = sols.status != BRAKE
    feas = ok & (st.max_violation <= config.tol_feas)
    score = jnp.where(feas, st.objective, jnp.inf)
    viol = jnp.where(ok, st.max_violation, jnp.inf)
    k = jnp.where(jnp.any(feas), jnp.argmin(score), jnp.argmin(viol))
    return jax.tree_util.tree_map(lambda a: a[k], sols)


def _polishes(config: MPCConfig) -> bool:
    return config.polish and _scans_first_foot(config)


def _needs_polish(sol: Solution):
    """A first pass that stopped at the cap with a feasible plan (status ``FEASIBLE``)."""
    return sol.status == FEASIBLE


def _polish_start(sol: Solution) -> WarmStart:
    """The second pass starts from the first pass's plan with zero multipliers."""
    return WarmStart(sol.u, jax.tree_util.tree_map(jnp.zeros_like, sol.multipliers))


def _keep_better(first: Solution, second: Solution, config: MPCConfig) -> Solution:
    """The better of the two passes (feasible first, then the lower objective; the first
    on a tie); ``stats.iterations`` counts both passes' Newton steps."""
    best = _best_of(jax.tree_util.tree_map(lambda a, b: jnp.stack([a, b]), first, second),
                    config)
    total = first.stats.iterations + second.stats.iterations
    return best.replace(stats=best.stats.replace(iterations=total))


def _polished(problem: MPCProblem, config: MPCConfig, sol: Solution) -> Solution:
    """The second pass (``MPCConfig.polish``) of one problem: where the first stopped at the
    cap with a feasible plan, solve again from that plan with ``u_f0`` boxed to the
    pedestrian-feasible interval it lies in, and keep the better. A ``lax.cond`` (under
    ``vmap`` both branches run, the second pass iterating only where it is needed); used
    after two vmapped cold starts, one start takes :func:`_two_pass_solve`."""
    need = _needs_polish(sol)

    def run():
        again = _solve_from(problem, config, _polish_start(sol), jnp.int32(0), polish=True,
                            active=need)
        return _keep_better(sol, again, config)

    return jax.lax.cond(need, run, lambda: sol)


@partial(jax.jit, static_argnames=("config",))
def _one_pass(problem: MPCProblem, config: MPCConfig, second, warm_start: WarmStart, active):
    """One pass of :func:`_two_pass_solve` (``second``, traced: the second pass). A ``jit``
    of its own so that the shape query and the loop body share one trace."""
    return _solve_from(problem, config, warm_start, jnp.int32(0), polish=second, active=active)


def _two_pass_solve(problem: MPCProblem, config: MPCConfig,
                    warm_start: WarmStart | None) -> Solution:
    """``MPCConfig.polish`` for one start: the first pass, then (where it stopped at the cap
    with a feasible plan) the second, as the two iterations of one loop, so that the solver
    is compiled once, not twice (the same passes as :func:`_polished`; a second copy of the
    solver cost about 4 s of a 16 s first call at P = 30, 2026-12-18). Under ``vmap`` the
    loop runs while any problem needs its next pass; the others wait at their result."""
    if warm_start is None:  # cold start 0 is this warm start's first iterate
        warm_start = WarmStart(_cold_start(_context(problem, config), config),
                               zero_multipliers(problem, config))
    warm_start = jax.tree_util.tree_map(lambda a: jnp.asarray(a, problem.x0.dtype), warm_start)
    out = jax.eval_shape(_one_pass, problem, config, jnp.bool_(False), warm_start,
                         jnp.bool_(True))
    sols = jax.tree_util.tree_map(lambda a: jnp.zeros((2,) + a.shape, a.dtype), out)

    def first_of(sols):
        return jax.tree_util.tree_map(lambda a: a[0], sols)

    def go_on(carry):  # the first pass, then the second where the first needs it
        k, sols = carry
        return (k == 0) | ((k == 1) & _needs_polish(first_of(sols)))

    def next_pass(carry):
        k, sols = carry
        ws = jax.tree_util.tree_map(lambda a, b: jnp.where(k == 0, a, b), warm_start,
                                    _polish_start(first_of(sols)))
        sol = _one_pass(problem, config, k == 1, ws, go_on(carry))
        return k + 1, jax.tree_util.tree_map(lambda all_, one: all_.at[k].set(one), sols, sol)

    k, sols = jax.lax.while_loop(go_on, next_pass, (jnp.int32(0), sols))
    both = _keep_better(first_of(sols), jax.tree_util.tree_map(lambda a: a[1], sols), config)
    return jax.tree_util.tree_map(lambda a, b: jnp.where(k == 2, a, b), both, first_of(sols))


class _Setup(NamedTuple):
    """What one solve fixes before iterating: the input box ``lb, ub (2N,)`` (``u_f0``
    pinned when no first step avoids every pedestrian), which pedestrian rows are in the
    problem ``coll_live (P,)`` and whether the crowd left no feasible first step."""

    lb: jax.Array
    ub: jax.Array
    coll_live: jax.Array
    grid_infeasible: jax.Array


class _Ops(NamedTuple):
    """The functions of one solve, closed over its problem and setup."""

    evaluate: object  # w -> _Eval
    body: object  # _State -> _State, one Newton iteration
    primal: object  # w -> (cost, g)
    hard_violation: object  # g -> largest violation of the hard rows


def _solve_from(problem: MPCProblem, config: MPCConfig, warm_start: WarmStart | None,
                start, scan: _FootScan | None = None, polish: bool = False, active=None):
    """One solve; without a warm start from cold start number ``start`` (0: keep the
    speed and turn towards the goal, 1: all inputs zero). ``scan``: the first-foot grid
    scan if already done for every start (its ``v_first[start]`` is this start's).
    ``polish``: the second pass (see :func:`_start`; a bool, or traced); ``active`` (bool,
    traced): ``False`` concludes at the starting point without iterating."""
    setup, st0 = _start(problem, config, warm_start, start, scan, polish)
    if active is not None:
        st0 = st0._replace(done=st0.done | ~active)
    body = _ops(problem, config, setup).body
    st = jax.lax.while_loop(lambda s: (~s.done) & (s.it < config.max_iter), body, st0)
    return _conclude(problem, config, setup, st)


def _start(problem: MPCProblem, config: MPCConfig, warm_start: WarmStart | None, start,
           scan: _FootScan | None = None, polish: bool = False) -> tuple[_Setup, _State]:
    """The setup and the first iterate of one solve (see :func:`_solve_from`). ``polish``
    (the second pass; a bool, or traced, then both set-ups are compiled): scan ``u_f0``
    even where the start is feasible and move the ends of its box from the nearest
    infeasible values scanned to within 0.5 micrometre of the feasible interval's ends by
    bisection (:func:`_tightened`), so that the pedestrian rows hold inside it."""
    dt = problem.x0.dtype
    ctx = _context(problem, config)
    lb, ub = _input_bounds(ctx, config)
    soft = config.ped_penalty is not None
    n_local = 2 * config.horizon + config.horizon * config.n_rows_ego
    big = jnp.asarray(1e30, dt)
    w0, lam0 = _initial_guess(ctx, config, warm_start, start, lb, ub)
    if soft:
        lam0 = lam0.at[n_local:].set(0.0)
    # pedestrian rows in the problem the iterations solve (all observed ones, unless the
    # crowd leaves no feasible first step: see below)
    coll_live = ctx.mask > 0
    grid_infeasible = jnp.bool_(False)
    if _scans_first_foot(config):
        # The pedestrian constraints depend on u_f0 only. Scan it on a grid (only when the
        # initial u_f0 violates one), refined twice around the least-violating point where
        # the grid has no feasible value; start from a feasible value (the initial one if
        # feasible, else the least-violating grid value nearest it, else the refined one)
        # and keep u_f0, by its box, between the nearest infeasible values scanned either
        # side, so that the iterations cannot leave the pedestrian-feasible interval they
        # start in (an interval a few mm wide, say) for a region they cannot come back
        # from. The box lies on the scanned infeasible values, so inside it the pedestrian
        # rows, not the box, are what is active at the solution. If even the refined
        # minimum violates, no plan is feasible: fix u_f0 at that minimiser (the least
        # possible violation of every pedestrian constraint together) and optimise the
        # rest with the then constant pedestrian rows left out; the status stays
        # INFEASIBLE.
        if scan is None:
            scan = _guarded_scan(ctx, config, lb[0], ub[0], w0[0], force=polish)
            if polish is True:
                scan = _tightened(ctx, config, scan)
            elif polish is not False:  # traced (see _two_pass_solve)
                scan = jax.lax.cond(polish, lambda s: _tightened(ctx, config, s),
                                    lambda s: s, scan)
            start = 0
        some = ctx.mask.sum() > 0
        u_star = scan.u_star
        grid_infeasible = some & (scan.v_star > config.tol_feas)
        w0 = w0.at[0].set(scan.feet[start])
        if _keeps_distance(config):
            # no first step keeps d from every pedestrian: no plan does; the recovery plan
            # (_conclude) is the answer, so do not iterate
            lb = lb.at[0].set(jnp.where(grid_infeasible, lb[0], scan.box_lo[start]))
            ub = ub.at[0].set(jnp.where(grid_infeasible, ub[0], scan.box_hi[start]))
        else:
            lb = lb.at[0].set(jnp.where(grid_infeasible, u_star, scan.box_lo[start]))
            ub = ub.at[0].set(jnp.where(grid_infeasible, u_star, scan.box_hi[start]))
            coll_live = coll_live & ~grid_infeasible

    setup = _Setup(lb, ub, coll_live, grid_infeasible)
    evaluate = _ops(problem, config, setup).evaluate
    st0 = _State(w=w0, ev=evaluate(w0), lam=lam0, rho=jnp.asarray(config.rho0, dt),
                 it=jnp.int32(0), inner=jnp.int32(0), outer=jnp.int32(0), prev_viol=big,
                 stall=jnp.int32(0), done=grid_infeasible & _keeps_distance(config),
                 kkt=jnp.bool_(False),
                 stalled=jnp.bool_(False), radius=jnp.asarray(0.3, dt), pg=big,
                 best_w=w0, best_viol=big, best_f=big, lam_hat=lam0, ref_viol=big,
                 viol_age=jnp.int32(0))
    return setup, st0


def _ops(problem: MPCProblem, config: MPCConfig, setup: _Setup) -> _Ops:
    n = config.horizon
    lip = config.lip
    dt = problem.x0.dtype
    ctx = _context(problem, config)
    p_max = problem.max_pedestrians
    n_vel, n_cont = 2 * n, n * config.n_rows_ego
    m = n_vel + n_cont + p_max * n
    lb, ub, coll_live, grid_infeasible = setup
    soft = config.ped_penalty is not None
    is_coll = jnp.arange(m) >= n_vel + n_cont
    hard = ~is_coll if soft else jnp.ones((m,), bool)
    big = jnp.asarray(1e30, dt)

    def rho_vec(rho):
        if soft:
            return jnp.where(is_coll, 2.0 * config.ped_penalty, rho)
        return jnp.broadcast_to(rho, (m,))

    def u_of(w):
        return w.reshape(n, 2)

    def primal(w):
        xs = rollout(lip, ctx.x0, u_of(w))
        geo = _geometry(ctx, config, w[0])
        return _cost(ctx, config, xs), _flat(_constraint_parts(ctx, config, xs, geo), ctx.mask)

    def cost_w(w_):
        return _cost(ctx, config, rollout(lip, ctx.x0, u_of(w_)))

    keeps_d = _keeps_distance(config)
    live = coll_live[:, None]

    def g_local(w_, geo0, dgeo, peds=True):
        """Velocity and containment rows (with ``safety_distance`` and ``peds`` the
        pedestrian rows too, which then depend on the positions); networks linearised in
        u_f0 around ``geo0``."""
        s0 = geo0[1]
        geo = jax.tree_util.tree_map(lambda a, d: a + d * (w_[0] - s0), geo0[0], dgeo)
        xs = rollout(lip, ctx.x0, u_of(w_))
        v = xs[1:, 2]
        g_vel = jnp.stack([v - lip.v_bounds[1], lip.v_bounds[0] - v], axis=-1)
        g_cont = facet_rows(geo.ego_center, geo.ego_gens, xs[1:, :2])
        rows = [g_vel.reshape(-1), g_cont.reshape(-1)]
        if keeps_d and peds:
            gc = _collision_rows(config, geo, xs[1:, :2])
            rows.append(jnp.where(live, gc, -1.0).reshape(-1))
        return jnp.concatenate(rows)

    def evaluate(w) -> _Eval:
        """cost and its gradient; g and its Jacobian (m, 2N), at one point."""
        f, df = jax.value_and_grad(cost_w)(w)
        s0 = w[0]
        geo0, dgeo = jax.jvp(lambda s: _geometry(ctx, config, s), (s0,), (jnp.ones((), dt),))
        lin = (geo0, s0)
        gl, jl = g_local(w, lin, dgeo), jax.jacfwd(g_local)(w, lin, dgeo)
        if keeps_d:
            return _Eval(f, df, gl, jl, geo0, dgeo)
        # pedestrians: functions of u_f0 only -> one tangent
        gc, dgc = jax.jvp(lambda gg: _collision_rows(config, gg), (geo0,), (dgeo,))
        gc = jnp.where(live, gc, -1.0).reshape(-1)
        dgc = jnp.where(live, dgc, 0.0).reshape(-1)
        g = jnp.concatenate([gl, gc])
        jc = jnp.zeros((gc.shape[0], 2 * n), dt).at[:, 0].set(dgc)
        jac = jnp.concatenate([jl, jc], axis=0)
        return _Eval(f, df, g, jac, geo0, dgeo)

    def lagrangian_hessian(w, lam_local, ev):
        """Exact Hessian of ``cost + lam . g_local`` over the velocity and containment rows
        (networks linearised); the pedestrian rows enter by Gauss-Newton only."""
        lin = (ev.geo0, w[0])
        return jax.hessian(lambda w_: cost_w(w_) + lam_local @ g_local(w_, lin, ev.dgeo,
                                                                       peds=False))(w)

    def penalty(g, lam, rho):
        r = rho_vec(rho)
        return jnp.sum((jnp.maximum(0.0, lam + r * g) ** 2 - lam**2) / (2.0 * r))

    def hard_violation(g):
        return jnp.max(jnp.where(hard, jnp.maximum(g, 0.0), 0.0))

    def body(st: _State) -> _State:
        w, lam, rho, ev = st.w, st.lam, st.rho, st.ev
        f, df, g, jac = ev.f, ev.df, ev.g, ev.jac
        viol = hard_violation(g)
        finite = jnp.isfinite(f) & jnp.all(jnp.isfinite(g)) & jnp.all(jnp.isfinite(jac))
        # keep the least-violating, then cheapest iterate
        feas, best_feas = viol <= config.tol_feas, st.best_viol <= config.tol_feas
        better = finite & jnp.where(feas, ~best_feas | (f < st.best_f),
                                    ~best_feas & (viol < st.best_viol))
        best_w = jnp.where(better, w, st.best_w)
        best_viol = jnp.where(better, viol, st.best_viol)
        best_f = jnp.where(better, f, st.best_f)
        # local infeasibility: the least violation has stopped falling although the
        # multipliers were updated and the penalty raised
        fell = best_viol < 0.99 * st.ref_viol
        ref_viol = jnp.where(fell, best_viol, st.ref_viol)
        viol_age = jnp.where(fell, 0, st.viol_age + 1)
        hopeless = ((grid_infeasible | keeps_d) & (config.infeasible_patience > 0)
                    & (best_viol > config.tol_feas)
                    & (viol_age >= config.infeasible_patience) & (st.outer >= 2))

        def multiplier_estimate(lam, rho):
            r = rho_vec(rho)
            lam_hat = jnp.maximum(0.0, lam + r * g)
            return lam_hat, df + jac.T @ lam_hat, (lam + r * g > 0).astype(dt) * r

        scale = 1.0 + jnp.max(jnp.abs(df))
        lam_hat, grad, act = multiplier_estimate(lam, rho)
        # projected step of the scaled gradient (input units): scaling after the
        # projection would let a large gradient clipped by the box pass as stationary
        pg = jnp.max(jnp.abs(w - jnp.clip(w - grad / scale, lb, ub)))
        comp = jnp.max(jnp.where(hard, jnp.abs(jnp.minimum(lam_hat, -g)), 0.0))
        kkt = finite & feas & (pg <= config.tol_opt) & (comp <= config.tol_feas)
        # no progress twice running and the trust region collapsed
        stalled = finite & feas & (st.stall >= 2) & (st.radius <= 1e-3)
        # outer (multiplier) update
        inner_tol = jnp.maximum(config.tol_opt, 1e-2 * 0.2 ** st.outer.astype(dt))
        do_outer = (pg <= inner_tol) | (st.inner >= config.inner_iter) | (st.stall >= 1)
        do_outer = do_outer & ~kkt
        lam_n = jnp.where(do_outer & hard, lam_hat, lam)
        grow = do_outer & (viol > 0.25 * st.prev_viol)
        rho_n = jnp.where(grow, jnp.minimum(rho * config.rho_growth, config.rho_max), rho)
        prev_viol = jnp.where(do_outer, viol, st.prev_viol)
        lam_hat_n, grad, act = multiplier_estimate(lam_n, rho_n)
        n_local = 2 * n + n * config.n_rows_ego
        hf = lagrangian_hessian(w, lam_hat_n[:n_local], ev)
        # projected Newton direction on the free variables
        eps = 1e-7
        at_lb, at_ub = w <= lb + eps, w >= ub - eps
        free = ~((at_lb & (grad > 0)) | (at_ub & (grad < 0)))
        h = hf + (jac * act[:, None]).T @ jac
        ff = free[:, None] & free[None, :]
        h = jnp.where(ff, h, 0.0) + jnp.diag(jnp.where(free, 0.0, 1.0))
        h = jnp.where(jnp.isfinite(h), h, 0.0)
        # The step's matrix is frozen for differentiation: eigh's JVP divides by eigenvalue
        # gaps (NaN for repeated eigenvalues), and at a converged iterate the unrolled
        # derivative of u - M grad(u, theta) is -H^-1 d grad/d theta whatever M is.
        evals, evecs = jnp.linalg.eigh(jax.lax.stop_gradient(h))
        lmax = jnp.max(jnp.abs(evals))
        # trust-region path (More-Sorensen): shift past the most negative curvature
        evals = evals + jnp.maximum(0.0, -jnp.min(evals))
        gfree = jnp.where(free, grad, 0.0)
        gv = evecs.T @ gfree
        width = jnp.maximum(ub - lb, 1e-6)
        trust = jnp.asarray(np.concatenate([[_TRUST_S], np.full(2 * n - 1, _TRUST)]), dt)

        def direction(mu, radius):  # damped projected Newton step in a box trust region
            d = -(evecs @ (gv / (evals + mu)))
            d = jnp.where(free, d, 0.0)
            return d * jnp.minimum(1.0, radius / jnp.maximum(jnp.max(jnp.abs(d) / (trust * width)),
                                                             1e-30))

        radii = [st.radius * r for _, r in _CANDIDATES]
        cands = jnp.stack([jnp.clip(w + direction(c * (1.0 + lmax), r), lb, ub)
                           for (c, _), r in zip(_CANDIDATES, radii)])
        phi0 = f + penalty(g, lam_n, rho_n)
        # rank the candidates on a model: LIP, cost and zonotope geometry exact, the network
        # outputs linearised in u_f0 around w (exact for a ReLU net within its linear piece);
        # then evaluate only the best one exactly and accept it if the merit decreased
        def model_merit(c):
            lin = (ev.geo0, w[0])
            if keeps_d:
                return cost_w(c) + penalty(g_local(c, lin, ev.dgeo), lam_n, rho_n)
            geo = jax.tree_util.tree_map(lambda a_, d_: a_ + d_ * (c[0] - w[0]), ev.geo0, ev.dgeo)
            gc = jnp.where(live, _collision_rows(config, geo), -1.0).reshape(-1)
            gm = jnp.concatenate([g_local(c, lin, ev.dgeo), gc])
            return cost_w(c) + penalty(gm, lam_n, rho_n)

        phis = jax.vmap(model_merit)(cands)
        phis = jnp.where(jnp.isfinite(phis), phis, big)
        k = jnp.argmin(phis)
        ev_k = evaluate(cands[k])
        phi_k = ev_k.f + penalty(ev_k.g, lam_n, rho_n)
        phi_k = jnp.where(jnp.isfinite(phi_k), phi_k, big)
        accept = phi_k < phi0
        idx = jnp.where(accept, k, -1)
        moved = accept & ~kkt & ~stalled
        # trust region: grow after a full-radius step, else shrink to what worked
        rk = jnp.stack(radii)[k]
        full = jnp.asarray([r == 1.0 for _, r in _CANDIDATES])[k]
        radius = jnp.where(accept, jnp.where(full, 2.0 * st.radius, rk), 0.25 * rk)
        radius = jnp.clip(radius, 1e-4, 1.0)
        w_new = jnp.where(moved, cands[k], w)
        ev_new = jax.tree_util.tree_map(lambda a_, b_: jnp.where(moved, a_, b_), ev_k, ev)
        if config.verbose:
            jax.debug.print("it {i} f {f:.5f} viol {v:.2e} pg {pg:.2e} comp {c:.2e} rho {r:.1e} "
                            "outer {o} idx {k} phi0 {p0:.5f} phis {ps}", i=st.it, f=f, v=viol,
                            pg=pg, c=comp, r=rho_n, o=do_outer, k=idx, p0=phi0, ps=phis)
        step = jnp.max(jnp.abs(w_new - w))
        gain = phi0 - jnp.where(moved, phi_k, phi0)
        tiny = (step <= 1e-6 * (1.0 + jnp.max(jnp.abs(w)))) | (gain <= 1e-6 * (1.0 + jnp.abs(phi0)))
        return _State(
            w=w_new, ev=ev_new, lam=lam_n, rho=rho_n, it=st.it + 1,
            inner=jnp.where(do_outer, 0, st.inner + 1),
            outer=st.outer + do_outer.astype(jnp.int32), prev_viol=prev_viol,
            stall=jnp.where(tiny, st.stall + 1, 0), done=kkt | stalled | hopeless | ~finite, kkt=kkt,
            stalled=stalled, radius=radius,
            pg=pg, best_w=best_w, best_viol=best_viol, best_f=best_f, lam_hat=lam_hat,
            ref_viol=ref_viol, viol_age=viol_age)

    return _Ops(evaluate, body, primal, hard_violation)


def _conclude(problem: MPCProblem, config: MPCConfig, setup: _Setup, st: _State) -> Solution:
    """The solution from the last iterate ``st`` of a solve (the best iterate kept if
    the last is worse; a braking plan if nothing finite was found)."""
    ctx = _context(problem, config)
    ops = _ops(problem, config, setup)
    hard_violation, primal, u_of = ops.hard_violation, ops.primal, lambda w: w.reshape(-1, 2)
    # the last iterate vs the best one kept
    f_last, g_last = st.ev.f, st.ev.g
    viol_last = hard_violation(g_last)
    last_ok = jnp.isfinite(f_last) & jnp.all(jnp.isfinite(g_last))
    last_feas = viol_last <= config.tol_feas
    best_feas = st.best_viol <= config.tol_feas
    take_last = last_ok & (st.kkt | st.stalled | jnp.where(
        last_feas, ~best_feas | (f_last <= st.best_f), ~best_feas & (viol_last <= st.best_viol)))
    w_fin = jnp.where(take_last, st.w, st.best_w)
    f_fin, g_fin = primal(w_fin)
    viol_fin = hard_violation(g_fin)
    ok = jnp.all(jnp.isfinite(w_fin)) & jnp.isfinite(f_fin) & jnp.all(jnp.isfinite(g_fin))
    converged = st.kkt & take_last & ok
    stalled = st.stalled & take_last & ok
    status = jnp.where(viol_fin > config.tol_feas, INFEASIBLE,
                       jnp.where(converged, SOLVED, jnp.where(stalled, STALLED, FEASIBLE)))
    status = jnp.where(ok, status, BRAKE).astype(jnp.int32)
    u_fin = jnp.where(ok, u_of(w_fin), _brake(ctx, config))
    if _keeps_distance(config) and config.ped_penalty is None:
        # no plan found that keeps d: the plan that keeps the most clearance instead (with
        # softened rows the penalty already trades them against the goal: no recovery)
        n_rows = 2 * config.horizon + config.horizon * config.n_rows_ego
        ped_viol = jnp.max(g_fin[n_rows:], initial=-1.0)
        recover = (status == INFEASIBLE) & (ped_viol > config.tol_feas)

        def recovered():
            u = recovery_plan(ctx, config, u_fin)
            # a candidate can satisfy every row where the iterations found none: a plan
            # that keeps d, not a recovery
            return u, hard_violation(primal(u.reshape(-1))[1]) <= config.tol_feas

        u_fin, kept = jax.lax.cond(recover, recovered, lambda: (u_fin, jnp.bool_(False)))
        status = jnp.where(recover, jnp.where(kept, FEASIBLE, RECOVERY), status)
        status = status.astype(jnp.int32)
    return _finish(ctx, config, problem, u_fin, status, st, lam_hat=st.lam_hat,
                   converged=converged)


# recovery candidates: target speeds (m/s; None = the current one, -1 = the slowest allowed,
# backing away), turn rates as fractions of the heading-change bound
_RECOVERY_SPEEDS = (-1.0, 0.0, None, 0.5, 1.0)
_RECOVERY_TURNS = (-1.0, -0.5, 0.0, 0.5, 1.0)
_RECOVERY_MAX_TURN = math.pi / 2  # a candidate stops turning once it has turned this far
_RECOVERY_V_TOL = 1e-3  # m/s
_RECOVERY_TURN_FIRST_SPEEDS = (0.5, 1.0)  # m/s, walked after turning on the spot
# m: a recovery's next step counts as keeping d where it keeps d less this from the
# predictions (a conservative slab distance): a strict d lets a robot that passes a standing
# pedestrian a few mm too close pause forever (each plan "pause, then walk")
_RECOVERY_FIRST_SLACK = 0.05


def _speed_plan(lip: lipmod.LIPParams, v0, targets):
    """Foot placements ``(len(targets),)``: at each step the one that brings the velocity
    closest to that step's target speed the box allows."""
    wt = lip.omega * lip.step_time
    c, k = math.cosh(wt), lip.omega * math.sinh(wt)
    v, out = v0, []
    for v_target in targets:
        uf = jnp.clip((c * v - v_target) / k, *lip.u_f_bounds)
        out.append(uf)
        v = c * v - k * uf
    return jnp.stack(out)


def _recovery_steps(config: MPCConfig) -> int:
    """Steps the recovery candidates are scored over (``M >= N``)."""
    return max(config.recovery_horizon, config.horizon)


def recovery_candidates(ctx: _Ctx, config: MPCConfig, u_best):
    """Plans ``(S, T, M, 2)`` tried when no plan keeps the safety distance, over the
    recovery horizon ``M = max(recovery_horizon, horizon)`` (the first ``N`` steps are the
    plan); each row ``s`` shares its first foot placement, so its pedestrian predictions.

    * Walk on: for each target speed (back away at the lowest speed allowed, stop, keep
      the current speed, 0.5 m/s, 1 m/s, each clipped to the velocity bounds and reached
      as fast as the foot box allows) a turn at each rate in ``_RECOVERY_TURNS`` (``T``)
      until the heading has changed by 90 degrees.
    * Turn first: brake while turning on the spot at the full rate, left or right, until
      the heading has changed by 45 or 90 degrees (or pause one step, straight), then walk
      straight at 0.5 or 1 m/s (the way past a pedestrian the robot stands beside).
    * ``u_best`` (the solver's least-violating plan, repeated ``T`` times; beyond step
      ``N`` it holds its last speed and heading).
    """
    lip, n, m = config.lip, config.horizon, _recovery_steps(config)
    v0 = jnp.clip(jnp.where(jnp.isfinite(ctx.x0[2]), ctx.x0[2], 0.0), *lip.v_bounds)
    rate = lip.u_dtheta_bounds[1]
    lo_v, hi_v = lip.v_bounds

    def target(f):
        if f is None:
            return v0
        return lo_v if f < 0 else min(max(f, lo_v), hi_v)

    def row(feet_of, turn_of):  # (T, M, 2)
        return jnp.stack([jnp.stack([feet_of(f), jnp.asarray(turn_of(f), v0.dtype)], axis=-1)
                          for f in _RECOVERY_TURNS])

    def walk_turn(f):
        k = m if f == 0 else min(m, max(1, int(_RECOVERY_MAX_TURN / (abs(f) * rate) + 1e-9)))
        return np.where(np.arange(m) < k, f * rate, 0.0)

    def spot_steps(f):  # steps turned on the spot: 90 degrees (f = +-1), 45 (+-0.5), pause
        return 1 if f == 0 else max(1, round(abs(f) * _RECOVERY_MAX_TURN / rate))

    rows = [row(lambda f, sp=sp: _speed_plan(lip, v0, [target(sp)] * m), walk_turn)
            for sp in _RECOVERY_SPEEDS]
    for sp in _RECOVERY_TURN_FIRST_SPEEDS:
        rows.append(row(
            lambda f, sp=sp: _speed_plan(lip, v0, [0.0] * min(m, spot_steps(f))
                                         + [target(sp)] * (m - min(m, spot_steps(f)))),
            lambda f: np.where(np.arange(m) < spot_steps(f), np.sign(f) * rate, 0.0)))
    plans = jnp.clip(jnp.stack(rows), lip.u_lower, lip.u_upper)
    u_best = u_best.astype(plans.dtype)
    if m > n:  # hold the plan's last speed and heading
        v_n = rollout(lip, ctx.x0, u_best)[-1, 2]
        hold = jnp.stack([jnp.clip(_steady_foot(lip, v_n), *lip.u_f_bounds),
                          jnp.zeros_like(v_n)])
        u_best = jnp.concatenate([u_best, jnp.broadcast_to(hold, (m - n, 2))], axis=0)
    best = jnp.broadcast_to(u_best, (1, len(_RECOVERY_TURNS), m, 2))
    return jnp.concatenate([plans, best], axis=0)


def _extended(geo: Geometry, m: int) -> Geometry:
    """``geo``'s pedestrian zonotopes over ``m >= N`` steps: beyond the last predicted step
    each moves on at its last predicted step's velocity, generators unchanged (a constant
    velocity extrapolation of the prediction)."""
    n = geo.ped_center.shape[1]
    if m == n:
        return geo
    c = geo.ped_center
    vel = c[:, -1] - c[:, -2] if n >= 2 else jnp.zeros_like(c[:, -1])
    ahead = jnp.arange(1, m - n + 1, dtype=c.dtype)
    more = c[:, -1:, :] + ahead[None, :, None] * vel[:, None, :]
    gens = jnp.concatenate([geo.ped_gens, jnp.broadcast_to(
        geo.ped_gens[:, -1:], (c.shape[0], m - n) + geo.ped_gens.shape[2:])], axis=1)
    return geo._replace(ped_center=jnp.concatenate([c, more], axis=1), ped_gens=gens)


def recovery_plan(ctx: _Ctx, config: MPCConfig, u_best):
    """The recovery plan ``(N, 2)``: the first ``N`` steps of the
    :func:`recovery_candidates` plan (``M`` steps, ``M = max(recovery_horizon, horizon)``)
    that keeps the velocity bounds and loses the least clearance, scored against the
    predicted zonotopes and, beyond step ``N``, their constant-velocity extrapolation.

    Each step ``q`` must keep ``need_q = safety_distance + prediction_inflation +
    clearance_growth * min(q, N - 1)`` from pedestrian ``k``, or, for a robot already
    closer than that, the clearance it has now (at least ``safety_distance``): a robot
    beside a standing pedestrian may walk on past it. The next step (the one that will be
    taken) must keep ``safety_distance - 0.05`` m: the inflation may be spent there, and the
    slack stops a robot a few mm too close from pausing forever. Keys, lexicographic, each
    clipped at 0 where met (so among candidates that keep every row the cheapest wins,
    i.e. progress): the next step's smallest spare clearance, then the smallest over the
    later steps, then the total shortfall over every step and pedestrian, then the lowest
    cost of the whole ``M``-step rollout."""
    plans = recovery_candidates(ctx, config, u_best)  # (S, T, M, 2)
    n, m = config.horizon, _recovery_steps(config)
    live = ctx.mask[:, None] > 0
    lip = config.lip
    steps = jnp.minimum(jnp.arange(m), n - 1).astype(plans.dtype)
    need = (config.safety_distance + config.prediction_inflation
            + config.clearance_growth * steps)

    def score(geo, u):
        xs = rollout(lip, ctx.x0, u)
        # what each step must keep: the next one d itself from the predictions (the
        # inflation may be spent), the later ones what the rows need or, for a robot
        # already inside that, the clearance it has (at least d): walking on at it ties
        # with backing off and the cheaper one, progress, wins (measured against the full
        # need, a robot beside a standing pedestrian never moves again)
        first_step = geo._replace(ped_center=geo.ped_center[:, :1],
                                  ped_gens=geo.ped_gens[:, :1])
        now = clearance(first_step, ctx.x0[None, :2])  # (P, 1)
        keep = jnp.minimum(need, jnp.maximum(now, config.safety_distance))
        keep = keep.at[:, 0].set(config.safety_distance - _RECOVERY_FIRST_SLACK)
        spare = jnp.where(live, clearance(geo, xs[1:, :2]) - keep, jnp.inf)  # (P, M)
        shortfall = jnp.sum(jnp.minimum(spare, 0.0))
        # the closed-form rollout's roundoff over M steps reaches ~1e-4 m/s in float32:
        # a speed held at a bound is within it
        v, tol = xs[1:, 2], max(config.tol_feas, _RECOVERY_V_TOL)
        v_ok = jnp.all((v <= lip.v_bounds[1] + tol) & (v >= lip.v_bounds[0] - tol))
        first = jnp.where(v_ok, jnp.min(spare[:, 0], initial=jnp.inf), -jnp.inf)
        worst = jnp.where(v_ok, jnp.min(spare[:, 1:], initial=jnp.inf), -jnp.inf)
        return first, worst, shortfall, _cost(ctx, config, xs)

    geos = jax.vmap(lambda u: _extended(_geometry(ctx, config, u[0, 0, 0]), m))(plans)
    first, worst, short, cost = (a.reshape(-1) for a in jax.vmap(
        lambda g, us: jax.vmap(lambda u: score(g, u))(us))(geos, plans))
    # candidates that keep a row set (the iterations may have failed on the others, the
    # ESN containment, say) count as equal there: among plans that keep every pedestrian
    # row the cheapest wins, i.e. progress
    tie = jnp.ones_like(worst, bool)
    for key in (first, worst, short):
        key = jnp.where(key >= -config.tol_feas, 0.0, key)
        key = jnp.where(tie, key, -jnp.inf)
        tie = tie & (key >= jnp.max(key) - 1e-6)
    k = jnp.argmin(jnp.where(tie & jnp.isfinite(cost), cost, jnp.inf))
    return plans.reshape(-1, m, 2)[k, :n]


def _input_bounds(ctx: _Ctx, config: MPCConfig):
    """Box ``(lb, ub)`` of the flattened inputs ``(2N,)``."""
    n, lip, dt = config.horizon, config.lip, ctx.x0.dtype
    lb = jnp.tile(jnp.asarray(lip.u_lower, dt), n)
    ub = jnp.tile(jnp.asarray(lip.u_upper, dt), n)
    # The first step's velocity bound is also a box on u_f0 given v0, kept exactly by the
    # projection: no returned plan (solved, infeasible or least-violating) takes the robot
    # more than _V_SLACK outside [v_min, v_max], past which the LIP cannot recover within
    # the input box. Widened by _V_SLACK so that it stays inactive while the multipliers do
    # their job (a duplicate active constraint slows the augmented Lagrangian down).
    lo0, hi0 = _first_foot_box(lip, ctx.x0[2], _V_SLACK)
    return lb.at[0].set(lo0.astype(dt)), ub.at[0].set(hi0.astype(dt))


def _initial_guess(ctx: _Ctx, config: MPCConfig, warm_start: WarmStart | None, start, lb, ub):
    """``(w0 (2N,), lam0 (m,))``: the warm start, else cold start number ``start``."""
    n, lip, dt = config.horizon, config.lip, ctx.x0.dtype
    if warm_start is None:
        m = 2 * n + n * config.n_rows_ego + ctx.mask.shape[0] * n
        lam0 = jnp.zeros((m,), dt)
        u0 = _cold_start(ctx, config)
        u0 = jnp.where(start == 0, u0, jnp.clip(jnp.zeros_like(u0), lip.u_lower, lip.u_upper))
    else:
        mult = warm_start.multipliers
        coll = jnp.where(ctx.mask[:, None] > 0, mult.collision, 0.0)
        lam0 = jnp.concatenate([mult.velocity.reshape(-1), mult.containment.reshape(-1),
                                coll.reshape(-1)]).astype(dt)
        lam0 = jnp.where(jnp.isfinite(lam0), jnp.maximum(lam0, 0.0), 0.0)
        u0 = warm_start.u.astype(dt)
        u0 = jnp.where(jnp.isfinite(u0), u0, _cold_start(ctx, config))
    return jnp.clip(u0.reshape(-1), lb, ub), lam0


class _FootScan(NamedTuple):
    """The pedestrian rows scanned over ``u_f0``: ``grid (K,)`` and its largest violation
    ``violation (K,)``; ``v_first (S,)`` the violation at each start's own ``u_f0``;
    ``(u_star, v_star)`` the least-violating ``u_f0`` found (refined if the grid had no
    feasible value; the starts' own values count too) and its violation (m); ``feet (S,)``
    the ``u_f0`` each start begins from and ``box_lo, box_hi (S,)`` its box (the nearest
    infeasible values scanned either side, else the input bounds)."""

    grid: jax.Array
    violation: jax.Array
    v_first: jax.Array
    u_star: jax.Array
    v_star: jax.Array
    feet: jax.Array
    box_lo: jax.Array
    box_hi: jax.Array


def _scans_first_foot(config: MPCConfig) -> bool:
    return config.grid_points > 1 and config.ped_penalty is None


def _start_feet(ctx, config, warm_start, n_starts: int, lb, ub):
    """Each start's initial ``u_f0``: ``(n_starts,)`` (one with a warm start)."""
    starts = jnp.arange(n_starts, dtype=jnp.int32)
    return jax.vmap(lambda k: _initial_guess(ctx, config, warm_start, k, lb, ub)[0][0])(starts)


def _grid_values(config, lo, hi, dtype):
    """The ``config.grid_points`` values of ``u_f0`` scanned: across its bounds, clipped to
    ``[lo, hi]`` (``lo, hi`` scalars or ``(B, 1)``)."""
    lip = config.lip
    grid = jnp.linspace(lip.u_f_bounds[0], lip.u_f_bounds[1], config.grid_points, dtype=dtype)
    return jnp.clip(grid, lo, hi)


def _with_starts(u_star, v_star, firsts, v_first):
    """The least-violating value found, the starts' own ``u_f0`` (``firsts (..., S)``)
    counted among the values tried: a start inside a feasible interval narrower than the
    grid spacing (which the grid and its refinement can miss) is then not pinned at the
    grid's infeasible best."""
    j = jnp.argmin(v_first, axis=-1)[..., None]
    u_s = jnp.take_along_axis(firsts, j, -1)[..., 0]
    v_s = jnp.take_along_axis(v_first, j, -1)[..., 0]
    better = v_s < v_star
    return jnp.where(better, u_s, u_star), jnp.where(better, v_s, v_star)


def _scan_result(config, lo, hi, grid, gviol, firsts, v_first, u_star, v_star, tried, v_tried,
                 some) -> _FootScan:
    """The scan of one problem from its values: the grid, the starts' own ``u_f0``
    (``firsts, v_first (S,)``), the refinement's best ``(u_star, v_star)`` and every value
    of ``u_f0`` it tried (``tried, v_tried (R,)``); ``some``: any pedestrian observed."""
    tol = config.tol_feas
    u_star, v_star = _with_starts(u_star, v_star, firsts, v_first)
    gmin = jnp.min(gviol)
    # the least-violating grid value nearest each start's own (where that one violates more)
    near = jnp.abs(grid[None, :] - firsts[:, None])
    score = jnp.where(gviol[None, :] <= gmin + 1e-6, near, jnp.inf)
    s_best = grid[jnp.argmin(score, axis=1)]
    keep_own = v_first <= jnp.maximum(gmin, tol) + 1e-6
    feet = jnp.where(keep_own | ~some, firsts, s_best)
    feasible = ~some | jnp.where(keep_own, v_first <= tol, gmin <= tol)
    feet = jnp.where(feasible, feet, u_star)
    values = jnp.concatenate([grid, tried, firsts])
    bad = jnp.concatenate([gviol, v_tried, v_first]) > tol
    below = bad[None, :] & (values[None, :] < feet[:, None])
    above = bad[None, :] & (values[None, :] > feet[:, None])
    # a search aid, not part of the problem: no derivative flows through it
    box_lo = jax.lax.stop_gradient(jnp.max(jnp.where(below, values[None, :], lo), axis=1))
    box_hi = jax.lax.stop_gradient(jnp.min(jnp.where(above, values[None, :], hi), axis=1))
    return _FootScan(grid, gviol, v_first, u_star, v_star, feet, box_lo, box_hi)


def _guarded_scan(ctx, config, lo, hi, firsts, force: bool = False) -> _FootScan:
    """The scan for the starts whose ``u_f0`` are ``firsts (S,)`` (or a scalar, one start):
    skipped (a ``lax.cond``) when each of them already satisfies every pedestrian
    constraint, since the grid would then change nothing (every start keeps its ``u_f0``
    and its whole box); under ``vmap`` both branches run. ``force`` (a bool, or traced):
    skipped only when no pedestrian is observed (the second pass, which wants the box)."""
    firsts = jnp.reshape(firsts, (-1,))
    v0 = _foot_violation(ctx, config, firsts)

    def keep():
        grid = _grid_values(config, lo, hi, ctx.x0.dtype)
        j = jnp.argmin(v0)
        full = jnp.ones_like(firsts)
        return _FootScan(grid, jnp.broadcast_to(v0[j], grid.shape), v0, firsts[j], v0[j],
                         firsts, lo * full, hi * full)

    def scan():  # the second pass starts feasible: no refinement needed
        refine = (not force) if isinstance(force, bool) else ~force
        return _scan_first_foot(ctx, config, lo, hi, firsts, v0, refine=refine)

    skip = jnp.all(v0 <= config.tol_feas)
    if force is not False:  # True, or traced
        skip = skip & ((ctx.mask.sum() == 0) | ~jnp.asarray(force))
    return jax.lax.cond(skip, keep, scan)


_BISECTIONS = 16  # halvings of a box end's gap: 33 mm grid spacing -> about 0.5 micrometre


def _tightened(ctx, config, scan: _FootScan) -> _FootScan:
    """``scan`` with each start's box ends moved from the nearest infeasible values scanned
    to the nearest infeasible value of a bisection between them and the start's (feasible)
    ``u_f0``, within 0.5 micrometre of the feasible interval's end; an end that is itself
    feasible (an input bound) stays, as the bisection then never moves it. Inside the box
    the pedestrian rows then hold (but for that sliver and what a 33 mm grid can miss), so
    the iterations cannot step into a pedestrian's set while they fix the other rows; the
    ends stay infeasible, so at the plan a pedestrian row, not the box, is active (the box
    carries no derivative)."""
    ctx = jax.tree_util.tree_map(jax.lax.stop_gradient, ctx)
    tol = config.tol_feas
    ends = jax.lax.stop_gradient(jnp.stack([scan.box_lo, scan.box_hi]))  # (2, S)
    feet = jax.lax.stop_gradient(jnp.broadcast_to(scan.feet, ends.shape))

    def feasible(u):
        return _foot_violation(ctx, config, u.reshape(-1)).reshape(u.shape) <= tol

    def halve(_, io):
        inner, outer = io
        mid = 0.5 * (inner + outer)
        ok = feasible(mid)
        return jnp.where(ok, mid, inner), jnp.where(ok, outer, mid)

    _, outer = jax.lax.fori_loop(0, _BISECTIONS, halve, (feet, ends))
    return scan._replace(box_lo=outer[0], box_hi=outer[1])


def _scan_first_foot(ctx, config, lo, hi, firsts, v_first, refine: bool = True) -> _FootScan:
    """The grid scan for the starts' ``u_f0`` ``firsts (S,)`` of violation ``v_first``
    (``refine`` false, a bool or traced: never refined, for starts known to be feasible)."""
    grid = _grid_values(config, lo, hi, ctx.x0.dtype)
    gviol = _foot_violation(ctx, config, grid)
    # refined only when the grid found no feasible value (a lax.cond: skipped when this
    # runs unbatched, as in a single solve or once for all cold starts; under vmap, e.g.
    # solve_batch, both branches run)
    if refine is not False:  # True, or traced
        u_star, v_star, tried, v_tried = jax.lax.cond(
            (jnp.min(gviol) > config.tol_feas) & refine,
            lambda: _least_violating_foot(ctx, config, lo, hi, grid, gviol),
            lambda: _unrefined(config, grid, gviol))
    else:
        u_star, v_star, tried, v_tried = _unrefined(config, grid, gviol)
    return _scan_result(config, lo, hi, grid, gviol, firsts, v_first, u_star, v_star, tried,
                        v_tried, ctx.mask.sum() > 0)


def _unrefined(config, grid, gviol):
    """``_least_violating_foot``'s result when no refinement is needed: the grid's best,
    and the grid itself standing for the values tried (same shapes)."""
    i = jnp.argmin(gviol)
    return grid[i], gviol[i], jnp.tile(grid, _REFINEMENTS), jnp.tile(gviol, _REFINEMENTS)


def _foot_violation(ctx, config, feet):
    """Largest pedestrian-constraint violation (m) for each first foot placement ``feet:
    (K,)``; ``-1`` with no pedestrian, ``1e30`` where non-finite."""
    if _keeps_distance(config):
        # only the first step's rows are functions of u_f0 alone: p_1 = p_0 + dp(u_f0)
        def rows(s):
            geo = _geometry(ctx, config, s)
            p1 = ctx.x0[:2] + first_displacement(config.lip, ctx.x0, s)
            first = Geometry(geo.ego_center[:1], geo.ego_gens[:1], geo.ped_center[:, :1],
                             geo.ped_gens[:, :1])
            return _collision_rows(config, first, p1[None, :])
    else:
        def rows(s):
            return _collision_rows(config, _geometry(ctx, config, s))
    gc = jax.vmap(rows)(feet)
    v = jnp.max(jnp.where(ctx.mask[None, :, None] > 0, gc, -1.0), axis=(1, 2), initial=-1.0)
    return jnp.where(jnp.isfinite(v), v, 1e30)


_REFINEMENTS = 2  # rounds of refinement of the u_f0 grid


def _least_violating_foot(ctx, config, lo, hi, grid, gviol):
    """Refine the grid's least-violating ``u_f0`` by ``_REFINEMENTS`` rounds of
    ``grid_points`` values spanning one grid spacing either side; returns ``(u_f0,
    violation)``, the best of every value tried, then the values tried and their violations
    (``(_REFINEMENTS * K,)`` each)."""
    k = config.grid_points
    width = (config.lip.u_f_bounds[1] - config.lip.u_f_bounds[0]) / (k - 1)
    i = jnp.argmin(gviol)
    best_u, best_v = grid[i], gviol[i]
    offsets = jnp.linspace(-1.0, 1.0, k, dtype=grid.dtype)
    tried, v_tried = [], []
    for _ in range(_REFINEMENTS):
        feet = jnp.clip(best_u + width * offsets, lo, hi)
        v = _foot_violation(ctx, config, feet)
        j = jnp.argmin(v)
        better = v[j] < best_v
        best_u, best_v = jnp.where(better, feet[j], best_u), jnp.where(better, v[j], best_v)
        width = 2.0 * width / (k - 1)
        tried.append(feet)
        v_tried.append(v)
    return best_u, best_v, jnp.concatenate(tried), jnp.concatenate(v_tried)


def _finish(ctx, config, problem, u, status, st, lam_hat, converged):
    n = config.horizon
    dt = u.dtype
    xs = rollout(config.lip, ctx.x0, u)
    geo = _geometry(ctx, config, u[0, 0])
    parts = _constraint_parts(ctx, config, xs, geo)
    g = _flat(parts, ctx.mask)
    f = _cost(ctx, config, xs)
    viol = jnp.maximum(jnp.max(g), 0.0)
    obj = f
    if config.ped_penalty is not None:
        obj = f + config.ped_penalty * jnp.sum(jnp.maximum(g[-problem.max_pedestrians * n:], 0) ** 2)
    n_vel, n_cont = 2 * n, n * config.n_rows_ego
    lam_hat = jnp.where(jnp.isfinite(lam_hat), lam_hat, 0.0)
    mult = Multipliers(lam_hat[:n_vel].reshape(n, 2),
                       lam_hat[n_vel:n_vel + n_cont].reshape(n, config.n_rows_ego),
                       lam_hat[n_vel + n_cont:].reshape(problem.max_pedestrians, n))
    if config.ped_penalty is not None:
        mult = mult.replace(collision=jnp.zeros_like(mult.collision))
    stats = Stats(iterations=st.it, outer_iterations=st.outer,
                  max_violation=jnp.where(jnp.isfinite(viol), viol, jnp.inf).astype(dt),
                  cost=f, objective=obj, stationarity=st.pg, converged=converged,
                  feasible=viol <= config.tol_feas, rho=st.rho)
    return Solution(u=u, x=xs, ego_zonotopes=Zonotope(geo.ego_center, geo.ego_gens),
                    ped_zonotopes=Zonotope(geo.ped_center, geo.ped_gens), multipliers=mult,
                    status=status, stats=stats)


_V_SLACK = 0.02  # m/s


def _braking_foot(lip, v):
    """The ``u_f`` (clipped to its bounds) that brings ``v_1`` closest to zero."""
    wt = lip.omega * lip.step_time
    return jnp.clip(math.cosh(wt) * v / (lip.omega * math.sinh(wt)), *lip.u_f_bounds)


def _first_foot_box(lip, v0, slack=0.0):
    """``[lo, hi]`` of ``u_f0`` that keeps ``v_1 = cosh(wT) v0 - w sinh(wT) u_f0`` within
    ``lip.v_bounds`` widened by ``slack`` and ``u_f0`` within its own bounds. Empty only
    when ``v0`` is already outside the recoverable range; then the braking foot (closest to
    ``v_1 = 0``)."""
    wt = lip.omega * lip.step_time
    c, k = math.cosh(wt), lip.omega * math.sinh(wt)
    v0 = jnp.where(jnp.isfinite(v0), v0, 0.0)
    lo = jnp.maximum(lip.u_f_bounds[0], (c * v0 - lip.v_bounds[1] - slack) / k)
    hi = jnp.minimum(lip.u_f_bounds[1], (c * v0 - lip.v_bounds[0] + slack) / k)
    brake = _braking_foot(lip, v0)
    empty = lo > hi
    return jnp.where(empty, brake, lo), jnp.where(empty, brake, hi)


def _steady_foot(lip, v):
    wt = lip.omega * lip.step_time
    return v * (math.cosh(wt) - 1.0) / (lip.omega * math.sinh(wt))


def _cold_start(ctx: _Ctx, config: MPCConfig):
    """Keep the current speed (clipped to the bounds) and turn towards the goal."""
    lip = config.lip
    v = jnp.clip(jnp.where(jnp.isfinite(ctx.x0[2]), ctx.x0[2], 0.0), *lip.v_bounds)
    dth = jnp.where(jnp.isfinite(ctx.theta_goal - ctx.x0[3]), ctx.theta_goal - ctx.x0[3], 0.0)
    u_dth = jnp.clip(dth / config.horizon, *lip.u_dtheta_bounds)
    u = jnp.stack([_steady_foot(lip, v) * jnp.ones(()), u_dth])
    u = jnp.broadcast_to(u, (config.horizon, 2))
    return jnp.clip(u, lip.u_lower, lip.u_upper)


def _brake(ctx: _Ctx, config: MPCConfig):
    """Foot placements that bring the sagittal velocity to zero as fast as the box allows."""
    lip = config.lip
    wt = lip.omega * lip.step_time
    v = jnp.where(jnp.isfinite(ctx.x0[2]), ctx.x0[2], 0.0)
    us = []
    for _ in range(config.horizon):
        uf = _braking_foot(lip, v)
        us.append(jnp.stack([uf, jnp.zeros_like(uf)]))
        v = math.cosh(wt) * v - lip.omega * math.sinh(wt) * uf
    return jnp.stack(us)


@partial(jax.jit, static_argnames=("config",))
def _solve_jit(problem, config, warm_start):
    return _solve_impl(problem, config, warm_start)


def solve(problem: MPCProblem, config: MPCConfig = MPCConfig(),
          warm_start: WarmStart | None = None) -> Solution:
    """Solve one ESN-MPC problem; one ``jit`` (compiled once per config and crowd size P).

    Args:
      problem: :class:`MPCProblem` (fixed maximum crowd ``P`` plus mask).
      config: :class:`MPCConfig` (static).
      warm_start: :class:`WarmStart` (e.g. ``shift_warm_start(previous)``) or ``None``
        (cold start: keep the speed, turn towards the goal).
    Returns:
      :class:`Solution`; ``status`` tells solved / feasible / infeasible / brake.
    """
    return _solve_jit(problem, config, warm_start)


def solve_batch(problems: MPCProblem, config: MPCConfig = MPCConfig(),
                warm_start: WarmStart | None = None, lanes: int | None = None,
                active=None) -> Solution:
    """``solve`` over a leading batch axis of everything but the network params.

    Args:
      problems: stacked :class:`MPCProblem` (``stack_problems``), batch ``B``.
      config: :class:`MPCConfig` (static).
      warm_start: stacked :class:`WarmStart` ``(B, ...)`` or ``None``.
      lanes: ``None`` (default): ``jax.vmap`` of ``solve``; the batch iterates in lockstep,
        so every member costs as many iterations as the slowest one (up to
        ``config.max_iter``). An int (static): a work queue of ``lanes`` solves that
        iterate together, each lane taking the next unsolved problem as soon as its own
        has stopped, so the work is the total of the iterations actually needed plus one
        tail. Each problem follows the same iterations either way (the same plans up to
        floating-point reassociation in the batched kernels). With ``cold_starts > 1``
        every start is its own queue entry. Worth it when ``B`` is several times
        ``lanes``; ``lanes >= B * starts`` is the plain vmap.
      active: optional ``(B,)`` bool (traced): only the problems where it is true are
        solved; the others are set up but not iterated, and their entries are their
        starting point, concluded as usual (``status`` and ``stats`` describe that point,
        ``stats.iterations`` is 0). Given, the batch always runs as a work queue (``lanes``
        or, with ``lanes=None``, one lane per problem and start), so the inactive problems
        cost no iterations. The closed loop uses it for the trials that have arrived.
    With ``MPCConfig(polish=True)`` the second pass then runs as a work queue over
    the (active) problems whose first pass ended ``FEASIBLE`` at the cap, an eighth of the
    batch's lanes wide.
    Returns:
      :class:`Solution` with a leading axis ``B``.
    """
    if jnp.ndim(problems.x0) != 2:
        raise ValueError("solve_batch expects stacked problems (stack_problems), x0 (B, 4); "
                         + ("got a single problem, use solve" if jnp.ndim(problems.x0) == 1
                            else f"got x0 {jnp.shape(problems.x0)}"))
    if lanes is not None:
        lanes = static_int("solve_batch", "lanes", lanes, lo=1)
    if active is not None:
        b = problems.x0.shape[0]
        active = jnp.asarray(active)
        if active.shape != (b,) or active.dtype != jnp.bool_:
            raise ValueError(f"active must be a ({b},) bool array, got {active.shape} "
                             f"{active.dtype}")
    return _solve_batch_jit(problems, config, warm_start, lanes, active)


@partial(jax.jit, static_argnames=("config", "lanes"))
@precise
def _solve_batch_jit(problems, config, warm_start, lanes=None, active=None):
    sols = _solve_batch_pass(problems, config, warm_start, lanes, active)
    if _polishes(config):
        sols = _polish_batch(problems, config, sols, lanes, active)
    return sols


def _polish_batch(problems: MPCProblem, config: MPCConfig, sols: Solution, lanes,
                  active=None) -> Solution:
    """``MPCConfig.polish`` over a batch: the second pass as a work queue over the (active)
    problems that need it only, ``_polish_lanes`` of them at a time."""
    b = problems.x0.shape[0]
    need = _needs_polish(sols)
    if active is not None:
        need = need & active
    again = _solve_queue(problems, config, _polish_start(sols), _polish_lanes(b, lanes), 1,
                         need, polish=True)
    better = jax.vmap(lambda f, s: _keep_better(f, s, config))(sols, again)
    return jax.tree_util.tree_map(
        lambda x, y: jnp.where(need.reshape((-1,) + (1,) * (x.ndim - 1)), x, y), better, sols)


def _polish_lanes(b: int, lanes: int | None) -> int:
    """Lanes of the second pass over a batch of ``b``: an eighth of the batch (at least 1),
    at most ``lanes``. Few problems need the pass (3-6 % of the benchmark's random cold
    problems), and a lane costs a full iteration whether or not it has a problem."""
    return max(1, min(lanes or b, -(-b // 8)))


def _solve_batch_pass(problems, config, warm_start, lanes=None, active=None):
    """The first pass of ``solve_batch`` (every start, the best kept)."""
    axes = problem_batch_axes()
    n_starts = 1 if (warm_start is not None or config.cold_starts == 1) else config.cold_starts
    n_entries = problems.x0.shape[0] * n_starts
    if active is not None:
        return _solve_queue(problems, config, warm_start, min(lanes or n_entries, n_entries),
                            n_starts, active)
    if lanes is not None and lanes < n_entries:
        return _solve_queue(problems, config, warm_start, lanes, n_starts)
    if warm_start is None:
        return jax.vmap(lambda p: _solve_impl(p, config, None, polish=False),
                        in_axes=(axes,))(problems)
    return jax.vmap(lambda p, w: _solve_impl(p, config, w, polish=False), in_axes=(axes, 0))(
        problems, warm_start)


_PER_PROBLEM = ("x0", "goal", "ped_history", "ped_mask", "ppn_latent", "esn_latent")


def _take_problems(problems: MPCProblem, idx) -> MPCProblem:
    """The problems at ``idx`` (the network parameters are shared, not indexed)."""
    return problems.replace(**{k: getattr(problems, k)[idx] for k in _PER_PROBLEM})


def _take(tree, idx):
    return jax.tree_util.tree_map(lambda a: a[idx], tree)


def _on_subset(problems: MPCProblem, need, width: int, fn, args, out):
    """``out`` with ``fn(problem, *args)`` written into the rows where ``need`` is true,
    computed ``width`` rows at a time (gathered, so the rows not needed cost nothing:
    a vmapped ``lax.cond`` would compute every row). ``args`` and ``out`` are pytrees with a
    leading problem axis; ``fn`` is batched over it."""
    b = need.shape[0]
    order = jnp.argsort(~need, stable=True)  # the needed rows first
    count = jnp.sum(need, dtype=jnp.int32)

    def chunk(carry):
        c, out = carry
        pos = c * width + jnp.arange(width, dtype=jnp.int32)
        idx = order[jnp.minimum(pos, b - 1)]
        res = fn(_take_problems(problems, idx), *_take(args, idx))
        to = jnp.where(pos < count, idx, b)
        return c + 1, jax.tree_util.tree_map(lambda o, r: o.at[to].set(r, mode="drop"), out, res)

    return jax.lax.while_loop(lambda c: c[0] * width < count, chunk, (jnp.int32(0), out))[1]


def _queue_scans(problems: MPCProblem, config: MPCConfig, warm_start, lanes: int,
                 active=None, polish: bool = False) -> _FootScan:
    """The first-foot scan of every problem, as ``_guarded_scan`` computes it, each stage
    run only for the problems that need it, gathered ``lanes`` at a time: the grid where
    some start's ``u_f0`` violates a pedestrian constraint, its refinement where the grid
    has no feasible value either; then each start's ``u_f0`` and box."""
    axes = problem_batch_axes()
    b = problems.x0.shape[0]
    width = min(lanes, b)
    n_starts = 1 if warm_start is not None else config.cold_starts
    k = config.grid_points

    def firsts_of(p, w):
        ctx = _context(p, config)
        lb, ub = _input_bounds(ctx, config)
        firsts = _start_feet(ctx, config, w, n_starts, lb, ub)
        return firsts, _foot_violation(ctx, config, firsts), lb[0], ub[0], ctx.mask.sum() > 0

    warm_axis = None if warm_start is None else 0
    firsts, v_first, lo, hi, some = jax.vmap(firsts_of, in_axes=(axes, warm_axis))(
        problems, warm_start)
    # problems whose every start is feasible keep their starts (as _guarded_scan's keep),
    # except in the second pass, which wants their boxes
    need_grid = jnp.any(v_first > config.tol_feas, axis=1)
    if polish:
        need_grid = need_grid | some
    if active is not None:
        need_grid = need_grid & active
    grid = _grid_values(config, lo[:, None], hi[:, None], problems.x0.dtype)
    gviol = jnp.broadcast_to(jnp.min(v_first, axis=1, keepdims=True), (b, k))

    def grid_of(p, g):
        return jax.vmap(lambda p1, g1: _foot_violation(_context(p1, config), config, g1),
                        in_axes=(axes, 0))(p, g)

    gviol = _on_subset(problems, need_grid, width, grid_of, (grid,), gviol)
    best = jnp.argmin(gviol, axis=1)
    u_star = jnp.take_along_axis(grid, best[:, None], 1)[:, 0]
    v_star = jnp.min(gviol, axis=1)
    need_refine = need_grid & (v_star > config.tol_feas)

    def refine(p, g, v, lo_, hi_):
        def one(p1, g1, v1, l1, h1):
            return _least_violating_foot(_context(p1, config), config, l1, h1, g1, v1)
        return jax.vmap(one, in_axes=(axes, 0, 0, 0, 0))(p, g, v, lo_, hi_)

    tried0, v_tried0 = jax.vmap(lambda g, v: _unrefined(config, g, v)[2:])(grid, gviol)
    u_star, v_star, tried, v_tried = _on_subset(
        problems, need_refine, width, refine, (grid, gviol, lo, hi),
        (u_star, v_star, tried0, v_tried0))
    scans = jax.vmap(lambda *a: _scan_result(config, *a))(
        lo, hi, grid, gviol, firsts, v_first, u_star, v_star, tried, v_tried, some)
    if not polish:
        return scans

    def tighten(p, sc):
        return jax.vmap(lambda p1, s1: _tightened(_context(p1, config), config, s1),
                        in_axes=(axes, 0))(p, sc)

    return _on_subset(problems, need_grid, width, tighten, (scans,), scans)


def _solve_queue(problems: MPCProblem, config: MPCConfig, warm_start, lanes: int,
                 n_starts: int, active=None, polish: bool = False) -> Solution:
    """``solve_batch`` as a work queue (see its ``lanes`` and ``active``).

    Every (problem, start) pair is set up first (the grid scan once per problem, its
    refinement only where the grid found no feasible value), then ``lanes`` of them
    iterate together; after each Newton iteration a lane whose solve has
    stopped stores its state and loads the next pair. Only the active pairs enter the
    queue (lanes walk a permutation that puts them first). One ``lax.while_loop`` with
    fixed shapes, so it compiles once and runs inside ``jit``/``scan``."""
    axes = problem_batch_axes()
    b = problems.x0.shape[0]

    warm_axis = None if warm_start is None else 0
    scans = _queue_scans(problems, config, warm_start, lanes, active, polish) \
        if _scans_first_foot(config) else None

    def set_up(p, w, scan):
        if n_starts == 1:
            return _take(_start(p, config, w, jnp.int32(0), scan), None)  # starts axis of 1
        starts = jnp.arange(n_starts, dtype=jnp.int32)
        return jax.vmap(lambda k: _start(p, config, None, k, scan))(starts)

    setups, st0 = jax.vmap(set_up, in_axes=(axes, warm_axis, 0))(problems, warm_start, scans)
    n_entries = b * n_starts
    flat = lambda a: a.reshape((n_entries,) + a.shape[2:])
    setups, st0 = jax.tree_util.tree_map(flat, (setups, st0))
    if active is None:
        order, n_todo = jnp.arange(n_entries, dtype=jnp.int32), n_entries
    else:
        todo = jnp.repeat(active, n_starts)
        order = jnp.argsort(~todo, stable=True).astype(jnp.int32)  # the active entries first
        n_todo = jnp.sum(todo, dtype=jnp.int32)

    def entry(pos):  # queue position -> entry (positions past the end: idle lanes)
        return order[jnp.minimum(pos, n_entries - 1)]

    def still_going(st):
        return (~st.done) & (st.it < config.max_iter)

    def iterate(p, setup, st):
        new = _ops(p, config, setup).body(st)
        return jax.tree_util.tree_map(lambda a, o: jnp.where(still_going(st), a, o), new, st)

    def round_(carry):
        # owner: each lane's queue position; positions >= n_todo are idle lanes, which
        # recompute some entry and store nothing
        owner, lane_st, nxt, final = carry
        idx = entry(owner)
        lane_st = jax.vmap(iterate, in_axes=(axes, 0, 0))(
            _take_problems(problems, idx // n_starts), _take(setups, idx), lane_st)
        stopped = (owner < n_todo) & ~still_going(lane_st)
        final = jax.tree_util.tree_map(
            lambda f, s: f.at[jnp.where(stopped, idx, n_entries)].set(s, mode="drop"),
            final, lane_st)
        rank = jnp.cumsum(stopped, dtype=jnp.int32) - 1
        owner = jnp.where(stopped, jnp.minimum(nxt + rank, n_entries), owner)
        fresh = _take(st0, entry(owner))
        lane_st = jax.tree_util.tree_map(lambda a, o: jnp.where(
            stopped.reshape((-1,) + (1,) * (a.ndim - 1)), a, o), fresh, lane_st)
        return owner, lane_st, nxt + jnp.sum(stopped, dtype=jnp.int32), final

    owner0 = jnp.arange(lanes, dtype=jnp.int32)
    carry = (owner0, _take(st0, entry(owner0)), jnp.int32(lanes), st0)
    _, _, _, final = jax.lax.while_loop(lambda c: jnp.any(c[0] < n_todo), round_, carry)
    entry_problems = _take_problems(problems, jnp.arange(n_entries, dtype=jnp.int32) // n_starts)
    sols = jax.vmap(lambda p, su, s: _conclude(p, config, su, s), in_axes=(axes, 0, 0))(
        entry_problems, setups, final)
    if n_starts == 1:
        return sols
    sols = jax.tree_util.tree_map(lambda a: a.reshape((b, n_starts) + a.shape[1:]), sols)
    return jax.vmap(lambda s: _best_of(s, config))(sols)


@partial(jax.jit, static_argnames=("config",))
@precise
def plan_margins(problem: MPCProblem, config: MPCConfig, u) -> Margins:
    """Every constraint value of the plan ``u: (N, 2)`` (exact, no smoothing)."""
    ctx = _context(problem, config)
    xs = rollout(config.lip, ctx.x0, u)
    geo = _geometry(ctx, config, u[0, 0])
    g_vel, g_cont, g_coll = _constraint_parts(ctx, config, xs, geo)
    g_coll = jnp.where(ctx.mask[:, None] > 0, g_coll, -jnp.inf)
    return Margins(g_vel, jnp.max(g_cont, axis=-1), g_coll,
                   lipmod.input_violation(config.lip, u))


@partial(jax.jit, static_argnames=("config",))
@precise
def plan_geometry(problem: MPCProblem, config: MPCConfig, u_f0) -> Geometry:
    """The zonotopes for a first foot placement ``u_f0`` (what the constraints use)."""
    return _geometry(_context(problem, config), config, u_f0)


@partial(jax.jit, static_argnames=("config",))
@precise
def plan_cost(problem: MPCProblem, config: MPCConfig, u):
    """Terminal cost of the plan ``u: (N, 2)`` (without any pedestrian penalty)."""
    ctx = _context(problem, config)
    return _cost(ctx, config, rollout(config.lip, ctx.x0, u))
