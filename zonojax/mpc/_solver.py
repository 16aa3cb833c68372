"""ESN-MPC solved by an augmented Lagrangian with projected-Newton inner steps (DESIGN §6).

The NLP is in ``_nlp.py``; this module is the iteration, as :class:`ALSolver`
(``init / step / terminate / postprocess``) run by ``_iterate.py``'s loop, per problem or as
a work queue (``_batch.py``); the cold starts and the second pass around it are in
``_passes.py``.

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

from collections.abc import Callable
from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from zonojax.mpc._first_foot import (
    FootScan,
    guarded_scan,
    scans_first_foot,
    tightened_scan,
)
from zonojax.mpc._iterate import iterate
from zonojax.mpc._nlp import (
    Geometry,
    brake_plan,
    collision_rows,
    constraint_parts,
    facet_rows,
    flat_rows,
    geometry,
    initial_guess,
    input_bounds,
    keeps_distance,
    make_context,
    rollout,
    terminal_cost,
)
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
)
from zonojax.mpc._recovery import recovery_plan
from zonojax.zonotope import Zonotope

# candidate steps per iteration, evaluated together: (Levenberg-Marquardt damping relative
# to the largest curvature, fraction of the trust radius)
_CANDIDATES = ((1e-7, 1.0), (1e-7, 0.3), (1e-4, 1.0), (1e-3, 1.0), (1e-2, 1.0))


# largest step per input as a fraction of its box width; u_f0 (which moves the networks) less
_TRUST_S, _TRUST = 0.2, 1.0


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


class _Setup(NamedTuple):
    """What one solve fixes before iterating: the input box ``lb, ub (2N,)`` (``u_f0``
    pinned when no first step avoids every pedestrian), which pedestrian rows are in the
    problem ``coll_live (P,)`` and whether the crowd left no feasible first step."""

    lb: jax.Array
    ub: jax.Array
    coll_live: jax.Array
    grid_infeasible: jax.Array
    u_prev: jax.Array | None = None  # (N, 2) the warm start's plan, with recovery_hysteresis


class ALSolver(NamedTuple):
    """One solve's augmented-Lagrangian iteration, closed over its problem and setup
    (:func:`al_solver`), in the shape :func:`zonojax.mpc._iterate.iterate` runs:
    ``init(w0, lam0, done) -> state``, ``step(state) -> state`` (one projected-Newton
    iteration), ``terminate(state) -> bool`` (converged, stalled, hopeless, non-finite or
    at ``max_iter``), ``postprocess(state) -> Solution`` (the plan, its status and stats)."""

    init: Callable[..., _State]
    step: Callable[[_State], _State]
    terminate: Callable[[_State], jax.Array]
    postprocess: Callable[[_State], Solution]
    evaluate: Callable[[jax.Array], _Eval]  # w -> everything the step needs at w
    primal: Callable  # w -> (cost, g)
    hard_violation: Callable  # g -> largest violation of the hard rows


def solve_from(problem: MPCProblem, config: MPCConfig, warm_start: WarmStart | None,
                start, scan: FootScan | None = None, polish: bool = False, active=None):
    """One solve; without a warm start from cold start number ``start`` (0: keep the
    speed and turn towards the goal, 1: all inputs zero). ``scan``: the first-foot grid
    scan if already done for every start (its ``v_first[start]`` is this start's).
    ``polish``: the second pass (see :func:`start_state`; a bool, or traced); ``active`` (bool,
    traced): ``False`` concludes at the starting point without iterating."""
    setup, st0 = start_state(problem, config, warm_start, start, scan, polish)
    if active is not None:
        st0 = st0._replace(done=st0.done | ~active)
    solver = al_solver(problem, config, setup)
    return solver.postprocess(iterate(solver, st0))


def start_state(problem: MPCProblem, config: MPCConfig, warm_start: WarmStart | None, start,
           scan: FootScan | None = None, polish: bool = False) -> tuple[_Setup, _State]:
    """The setup and the first iterate of one solve (see :func:`solve_from`). ``polish``
    (the second pass; a bool, or traced, then both set-ups are compiled): scan ``u_f0``
    even where the start is feasible and move the ends of its box from the nearest
    infeasible values scanned to within 0.5 micrometre of the feasible interval's ends by
    bisection (:func:`tightened_scan`), so that the pedestrian rows hold inside it."""
    ctx = make_context(problem, config)
    lb, ub = input_bounds(ctx, config)
    soft = config.ped_penalty is not None
    n_local = 2 * config.horizon + config.horizon * config.n_rows_ego
    w0, lam0 = initial_guess(ctx, config, warm_start, start, lb, ub)
    if soft:
        lam0 = lam0.at[n_local:].set(0.0)
    # pedestrian rows in the problem the iterations solve (all observed ones, unless the
    # crowd leaves no feasible first step: see below)
    coll_live = ctx.mask > 0
    grid_infeasible = jnp.bool_(False)
    if scans_first_foot(config):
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
            scan = guarded_scan(ctx, config, lb[0], ub[0], w0[0], force=polish)
            if polish is True:
                scan = tightened_scan(ctx, config, scan)
            elif polish is not False:  # traced (see _two_pass_solve)
                scan = jax.lax.cond(polish, lambda s: tightened_scan(ctx, config, s),
                                    lambda s: s, scan)
            start = 0
        some = ctx.mask.sum() > 0
        u_star = scan.u_star
        grid_infeasible = some & (scan.v_star > config.tol_feas)
        w0 = w0.at[0].set(scan.feet[start])
        if keeps_distance(config):
            # no first step keeps d from every pedestrian: no plan does; the recovery plan
            # (conclude) is the answer, so do not iterate
            lb = lb.at[0].set(jnp.where(grid_infeasible, lb[0], scan.box_lo[start]))
            ub = ub.at[0].set(jnp.where(grid_infeasible, ub[0], scan.box_hi[start]))
        else:
            lb = lb.at[0].set(jnp.where(grid_infeasible, u_star, scan.box_lo[start]))
            ub = ub.at[0].set(jnp.where(grid_infeasible, u_star, scan.box_hi[start]))
            coll_live = coll_live & ~grid_infeasible

    # the previous plan, for the recovery's hysteresis only (static: nothing carried else)
    u_prev = (jnp.asarray(warm_start.u, ctx.x0.dtype)
              if warm_start is not None and config.recovery_hysteresis > 0 else None)
    setup = _Setup(lb, ub, coll_live, grid_infeasible, u_prev)
    st0 = al_solver(problem, config, setup).init(w0, lam0,
                                                 grid_infeasible & keeps_distance(config))
    return setup, st0


def al_solver(problem: MPCProblem, config: MPCConfig, setup: _Setup) -> ALSolver:
    """The iteration of one solve of ``problem`` with the input box and live pedestrian rows
    of ``setup`` (:func:`start_state`)."""
    n = config.horizon
    lip = config.lip
    dt = problem.x0.dtype
    ctx = make_context(problem, config)
    p_max = problem.max_pedestrians
    n_vel, n_cont = 2 * n, n * config.n_rows_ego
    m = n_vel + n_cont + p_max * n
    lb, ub, coll_live, grid_infeasible, _ = setup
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
        geo = geometry(ctx, config, w[0])
        return terminal_cost(ctx, config, xs), flat_rows(constraint_parts(ctx, config, xs, geo), ctx.mask)

    def cost_w(w_):
        return terminal_cost(ctx, config, rollout(lip, ctx.x0, u_of(w_)))

    keeps_d = keeps_distance(config)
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
            gc = collision_rows(config, geo, xs[1:, :2], ctx.ped_extra)
            rows.append(jnp.where(live, gc, -1.0).reshape(-1))
        return jnp.concatenate(rows)

    def evaluate(w) -> _Eval:
        """cost and its gradient; g and its Jacobian (m, 2N), at one point."""
        f, df = jax.value_and_grad(cost_w)(w)
        s0 = w[0]
        geo0, dgeo = jax.jvp(lambda s: geometry(ctx, config, s), (s0,), (jnp.ones((), dt),))
        lin = (geo0, s0)
        gl, jl = g_local(w, lin, dgeo), jax.jacfwd(g_local)(w, lin, dgeo)
        if keeps_d:
            return _Eval(f, df, gl, jl, geo0, dgeo)
        # pedestrians: functions of u_f0 only -> one tangent
        gc, dgc = jax.jvp(lambda gg: collision_rows(config, gg), (geo0,), (dgeo,))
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
            gc = jnp.where(live, collision_rows(config, geo), -1.0).reshape(-1)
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

    def init(w0, lam0, done) -> _State:
        """The first iterate: ``w0 (2N,)``, multipliers ``lam0 (m,)``; ``done`` (bool)
        concludes at ``w0`` without iterating."""
        return _State(w=w0, ev=evaluate(w0), lam=lam0, rho=jnp.asarray(config.rho0, dt),
                      it=jnp.int32(0), inner=jnp.int32(0), outer=jnp.int32(0), prev_viol=big,
                      stall=jnp.int32(0), done=done, kkt=jnp.bool_(False),
                      stalled=jnp.bool_(False), radius=jnp.asarray(0.3, dt), pg=big,
                      best_w=w0, best_viol=big, best_f=big, lam_hat=lam0, ref_viol=big,
                      viol_age=jnp.int32(0))

    def postprocess(st: _State) -> Solution:
        return _conclude(problem, config, st, primal, hard_violation, setup.u_prev)

    return ALSolver(init, body, partial(terminated, config), postprocess, evaluate, primal,
                    hard_violation)


def terminated(config: MPCConfig, st: _State):
    """Whether the solve at ``st`` is over: converged, stalled, hopeless, non-finite, or at
    ``config.max_iter``."""
    return st.done | (st.it >= config.max_iter)


def _conclude(problem: MPCProblem, config: MPCConfig, st: _State, primal,
              hard_violation, u_prev=None) -> Solution:
    """The solution from the last iterate ``st`` of a solve (the best iterate kept if
    the last is worse; a braking plan if nothing finite was found)."""
    ctx = make_context(problem, config)
    u_of = lambda w: w.reshape(-1, 2)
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
    u_fin = jnp.where(ok, u_of(w_fin), brake_plan(ctx, config))
    if keeps_distance(config) and config.ped_penalty is None:
        # no plan found that keeps d: the plan that keeps the most clearance instead (with
        # softened rows the penalty already trades them against the goal: no recovery)
        n_rows = 2 * config.horizon + config.horizon * config.n_rows_ego
        ped_viol = jnp.max(g_fin[n_rows:], initial=-1.0)
        recover = (status == INFEASIBLE) & (ped_viol > config.tol_feas)

        def recovered():
            u = recovery_plan(ctx, config, u_fin, u_prev)
            # a candidate can satisfy every row where the iterations found none: a plan
            # that keeps d, not a recovery
            return u, hard_violation(primal(u.reshape(-1))[1]) <= config.tol_feas

        u_fin, kept = jax.lax.cond(recover, recovered, lambda: (u_fin, jnp.bool_(False)))
        status = jnp.where(recover, jnp.where(kept, FEASIBLE, RECOVERY), status)
        status = status.astype(jnp.int32)
    return _finish(ctx, config, problem, u_fin, status, st, lam_hat=st.lam_hat,
                   converged=converged)


def _finish(ctx, config, problem, u, status, st, lam_hat, converged):
    n = config.horizon
    dt = u.dtype
    xs = rollout(config.lip, ctx.x0, u)
    geo = geometry(ctx, config, u[0, 0])
    parts = constraint_parts(ctx, config, xs, geo)
    g = flat_rows(parts, ctx.mask)
    f = terminal_cost(ctx, config, xs)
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


