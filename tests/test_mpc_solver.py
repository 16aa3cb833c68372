"""ESN-MPC solver: geometry, feasibility re-checked with zonojax.zonotope, LIP consistency,
KKT residual, no recompilation across crowd sizes, vmap/no-NaN, warm start, sensitivities."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from zonojax import lip, mpc
from zonojax import zonotope as zt
from zonojax.models import esn_predict, ppn_predict
from zonojax.mpc import _batch as B
from zonojax.mpc import _first_foot as FF
from zonojax.mpc import _nlp as NLP

# Pedestrian slots: the same as the fixed 10-pedestrian scenarios of test_mpc_reference.py
# and the scenario of test_mpc_cli.py, so that the default-config programs compile once in
# the suite (the shared compilation cache, tests/conftest.py). Random crowds keep their draws
# of up to 8 pedestrians.
P = 10
N_MAX = 8
CFG = mpc.MPCConfig()


@pytest.fixture(scope="module")
def problems(demo_nets):
    rng = np.random.default_rng(7)
    pp, ep = demo_nets
    return [mpc.random_problem(rng, pp, ep, n, P, goal=(10.0, 5.0))
            for n in (0, 0, 1, 2, 3, 4, 6, 8)]


def test_rollout_matches_lip():
    rng = np.random.default_rng(0)
    p = lip.LIPParams()
    for _ in range(5):
        x0 = jnp.asarray(rng.uniform([-1, -1, -0.1, -3], [1, 1, 1, 3]), jnp.float32)
        u = jnp.asarray(rng.uniform(p.u_lower, p.u_upper, (4, 2)), jnp.float32)
        np.testing.assert_allclose(NLP.rollout(p, x0, u), lip.rollout(p, x0, u), atol=1e-5)
        np.testing.assert_allclose(mpc.first_displacement(p, x0, u[0, 0]),
                                   NLP.rollout(p, x0, u)[1, :2] - x0[:2], atol=1e-6)


def test_network_outputs_match_public_predict(demo_nets, problems):
    pp, ep = demo_nets
    prob = problems[-1]
    ctx = NLP.make_context(prob, mpc.MPCConfig(sensing_radius=None))
    dp = jnp.array([0.3, -0.1])
    from zonojax.mpc._nets import network_outputs
    out = network_outputs(pp, ep, ctx.prep, dp, prob.x0[:2], prob.esn_latent)
    cur = prob.ped_history[:, -1]
    zp, _ = ppn_predict(pp, prob.ped_history - cur[:, None], jnp.broadcast_to(dp, (P, 2)),
                        prob.ppn_latent)
    np.testing.assert_allclose(out.ped_center, zp.center + cur[:, None], atol=1e-5)
    np.testing.assert_allclose(out.ped_gens, zp.generators, atol=1e-5)
    m = prob.ped_mask.astype(jnp.float32)
    pts = jnp.concatenate([cur[:, None], zp.center + cur[:, None]], 1) - prob.x0[:2]
    ze = esn_predict(ep, prob.goal - prob.x0[:2], (pts * m[:, None, None]).sum(0), dp,
                     prob.esn_latent)
    np.testing.assert_allclose(out.ego_center, ze.center + prob.x0[:2], atol=1e-5)
    np.testing.assert_allclose(out.ego_gens, ze.generators, atol=1e-6)


def test_facet_rows_agree_with_zonotope_margin():
    rng = np.random.default_rng(1)
    c = jnp.asarray(rng.normal(size=(200, 2)), jnp.float32)
    g = jnp.asarray(rng.normal(size=(200, 2, 6)) * 0.5, jnp.float32)
    p = jnp.asarray(rng.normal(size=(200, 2)) * 2, jnp.float32)
    ours = jnp.max(NLP.facet_rows(c, g, p), -1)
    ref = zt.margin(zt.Zonotope(c, g), p)
    assert np.all(np.sign(np.asarray(ours)) == np.sign(np.asarray(ref)))
    inside = np.asarray(ref) < 0  # inside: both are minus the distance to the boundary
    np.testing.assert_allclose(np.asarray(ours)[inside], np.asarray(ref)[inside], atol=1e-5)
    verts = zt.vertices(zt.Zonotope(c[:5], g[:5]))  # vertices lie on the boundary
    on = jnp.max(NLP.facet_rows(c[:5, None], g[:5, None], verts), -1)
    assert np.all(np.abs(np.asarray(on)) < 1e-4)


def _check_plan(prob, sol, tol=1e-4):
    """Feasibility re-checked with zonojax.zonotope and LIP consistency."""
    x = np.asarray(sol.x)
    np.testing.assert_allclose(x, lip.rollout(CFG.lip, prob.x0, sol.u), atol=1e-4)
    assert np.all(np.asarray(lip.input_violation(CFG.lip, sol.u)) <= 1e-7)
    viol = [float(np.max(lip.velocity_violation(CFG.lip, sol.x[1:])))]
    # geometry from the networks at the plan's own first displacement
    geo = mpc.plan_geometry(prob, CFG, sol.u[0, 0])
    np.testing.assert_allclose(sol.ego_zonotopes.center, geo.ego_center, atol=1e-5)
    ego = zt.Zonotope(geo.ego_center, geo.ego_gens)
    viol.append(float(np.max(zt.margin(ego, sol.x[1:, :2]))))
    cur = np.asarray(prob.ped_history[:, -1])
    seen = np.asarray(prob.ped_mask) & (np.linalg.norm(cur - x[0, :2], axis=-1) <= 4.0)
    for k in np.nonzero(seen)[0]:
        for q in range(CFG.horizon):
            ped = zt.Zonotope(geo.ped_center[k, q], geo.ped_gens[k, q])
            mink = zt.minkowski_sum(zt.Zonotope(geo.ego_center[q], geo.ego_gens[q]),
                                    zt.Zonotope(jnp.zeros(2), ped.generators))
            viol.append(-float(zt.margin(mink, ped.center)))
    return max(viol)


def test_solutions_feasible_and_lip_consistent(problems):
    statuses = []
    for prob in problems:
        sol = mpc.solve(prob, CFG)
        assert np.all(np.isfinite(np.asarray(sol.u)))
        viol = _check_plan(prob, sol)
        status = int(sol.status)
        statuses.append(status)
        # the reported violation is the exact one
        assert abs(viol - float(sol.stats.max_violation)) < 1e-4 or viol <= 1e-5
        if status in (mpc.SOLVED, mpc.FEASIBLE, mpc.STALLED):
            assert viol <= 1e-4
            assert bool(sol.stats.feasible)
        else:
            assert status == mpc.INFEASIBLE and viol > CFG.tol_feas
    feasible = (mpc.SOLVED, mpc.FEASIBLE, mpc.STALLED)
    assert sum(statuses.count(s) for s in feasible) >= 3, statuses


def test_kkt_residual_small_on_easy_problem(demo_nets):
    """Goal 0.6 m ahead, no pedestrians: the Lagrangian's projected gradient vanishes."""
    pp, ep = demo_nets
    prob = mpc.make_problem([0.0, 0.0, 0.3, 0.0], [0.6, 0.1], np.zeros((0, 8, 2)), pp, ep,
                            max_pedestrians=P)
    sol = mpc.solve(prob, CFG)
    assert int(sol.status) == mpc.SOLVED
    ctx = NLP.make_context(prob, CFG)
    mult = sol.multipliers
    lam = jnp.concatenate([mult.velocity.reshape(-1), mult.containment.reshape(-1)])

    def lagrangian(w):
        xs = NLP.rollout(CFG.lip, ctx.x0, w.reshape(4, 2))
        geo = NLP.geometry(ctx, CFG, w[0])
        g_vel, g_cont, _ = NLP.constraint_parts(ctx, CFG, xs, geo)
        g = jnp.concatenate([g_vel.reshape(-1), g_cont.reshape(-1)])
        return NLP.terminal_cost(ctx, CFG, xs) + lam @ g, g

    w = sol.u.reshape(-1)
    lagrangian = jax.jit(lagrangian)
    grad = jax.jit(jax.grad(lambda w: lagrangian(w)[0]))(w)
    lb, ub = jnp.tile(CFG.lip.u_lower, 4), jnp.tile(CFG.lip.u_upper, 4)
    pg = jnp.max(jnp.abs(w - jnp.clip(w - grad, lb, ub)))
    g = lagrangian(w)[1]
    dcost = jax.jit(jax.grad(lambda w: NLP.terminal_cost(ctx, CFG, NLP.rollout(CFG.lip, ctx.x0,
                                                                     w.reshape(4, 2)))))(w)
    assert float(pg) <= 1e-2 * (1.0 + float(jnp.max(jnp.abs(dcost))))
    assert float(jnp.max(jnp.abs(lam * g))) <= 1e-3  # complementarity
    assert float(jnp.max(g)) <= 1e-4


def test_no_recompilation_across_crowd_sizes(problems, trace_count):
    mpc.solve(problems[0], CFG)
    before = trace_count()
    for prob in problems[1:]:
        mpc.solve(prob, CFG)
    assert trace_count() == before


def test_vmap_no_nan_on_edge_cases(demo_nets):
    pp, ep = demo_nets
    rng = np.random.default_rng(11)
    probs = [mpc.random_problem(rng, pp, ep, int(rng.integers(0, N_MAX + 1)), P,
                                goal=rng.uniform(-5, 15, 2), edge_cases=True)
             for _ in range(48)]
    # plus NaN input: must come back as a braking plan, not NaN
    bad = probs[0].replace(x0=probs[0].x0.at[0].set(jnp.nan))
    probs.append(bad)
    sols = mpc.solve_batch(mpc.stack_problems(probs), CFG)
    assert np.all(np.isfinite(np.asarray(sols.u)))
    assert np.all(np.isfinite(np.asarray(sols.stats.cost[:-1])))
    st = np.asarray(sols.status)
    # the paper's rows (no safety_distance): never a recovery plan
    assert set(st.tolist()) <= {mpc.SOLVED, mpc.FEASIBLE, mpc.INFEASIBLE, mpc.BRAKE, mpc.STALLED}
    assert st[-1] == mpc.BRAKE
    # batched and single solves agree
    one = mpc.solve(probs[3], CFG)
    np.testing.assert_allclose(sols.u[3], one.u, atol=2e-4)


def test_warm_start_shift(problems):
    prob = problems[2]
    sol = mpc.solve(prob, CFG)
    ws = mpc.shift_warm_start(sol)
    np.testing.assert_allclose(ws.u[:-1], sol.u[1:])
    np.testing.assert_allclose(ws.multipliers.collision[:, :-1], sol.multipliers.collision[:, 1:])
    again = mpc.solve(prob, CFG, mpc.WarmStart(sol.u, sol.multipliers))
    assert int(again.status) in (mpc.SOLVED, mpc.FEASIBLE, mpc.STALLED)
    assert float(again.stats.cost) <= float(sol.stats.cost) + 1e-3
    assert int(again.stats.iterations) <= int(sol.stats.iterations)


@pytest.mark.slow
def test_sensitivities_match_finite_differences(demo_nets):
    """Unrolled forward-mode derivatives of the plan w.r.t. goal, robot state and a
    pedestrian position agree with central differences (same active set)."""
    pp, ep = demo_nets
    hist = np.array([[[2.2 + 0.3 * k, 1.6 - 0.05 * k] for k in range(-7, 1)]])
    prob = mpc.make_problem([0.0, 0.0, 0.4, 0.1], [6.0, 2.0], hist, pp, ep, max_pedestrians=P)
    zero = jax.tree_util.tree_map(jnp.zeros_like, prob)
    eps = 1e-2
    for field, idx in (("goal", (0,)), ("goal", (1,)), ("x0", (2,)), ("ped_history", (0, 7, 1))):
        e = jnp.zeros_like(getattr(prob, field)).at[idx].set(1.0)
        _, du = mpc.plan_jvp(prob, zero.replace(**{field: e}), CFG)
        base = getattr(prob, field)
        up = mpc.solve(prob.replace(**{field: base + eps * e}), CFG).u
        dn = mpc.solve(prob.replace(**{field: base - eps * e}), CFG).u
        fd = (up - dn) / (2 * eps)
        np.testing.assert_allclose(du, fd, atol=0.05 * (1 + float(jnp.max(jnp.abs(fd)))))


def test_first_step_velocity_bound_kept_exactly_even_when_infeasible(demo_nets):
    """Whatever the status, the applied first step keeps v_1 within the LIP bounds (+ the
    solver's 0.02 m/s slack) for any v_0 in them (checked with zonojax.lip.step), so a
    closed loop cannot run away."""
    pp, ep = demo_nets
    rng = np.random.default_rng(11)
    probs = []
    for v0 in np.linspace(CFG.lip.v_bounds[0], CFG.lip.v_bounds[1], 6):
        # a dense crowd right around the robot: mostly infeasible
        prob = mpc.random_problem(rng, pp, ep, 8, P, goal=(10.0, 5.0))
        probs.append(prob.replace(x0=prob.x0.at[2].set(v0)))
    batch = mpc.stack_problems(probs)
    sols = mpc.solve_batch(batch, CFG)
    for i, prob in enumerate(probs):
        x1 = lip.step(CFG.lip, prob.x0, sols.u[i, 0])
        lo, hi = CFG.lip.v_bounds
        assert lo - 0.02 - 1e-5 <= float(x1[2]) <= hi + 0.02 + 1e-5, (i, int(sols.status[i]),
                                                                      float(x1[2]))


def test_unavoidable_collision_returns_least_violating_first_step(demo_nets):
    """A crowd standing on the robot: no first step is feasible. The solver stops early
    with INFEASIBLE, and its plan's worst pedestrian violation matches the brute-force
    minimum over 2001 first foot placements (the pedestrian rows depend on u_f0 alone)."""
    pp, ep = demo_nets
    rng = np.random.default_rng(5)
    prob = mpc.random_problem(rng, pp, ep, 4, P, goal=(10.0, 5.0))
    p0 = np.asarray(prob.x0[:2])
    offsets = np.array([[0.1, 0.0], [-0.1, 0.1], [0.0, -0.15], [0.2, 0.2]])
    hist = np.asarray(prob.ped_history).copy()
    hist[:4] = (p0 + offsets)[:, None, :]  # standing still around the robot
    prob = prob.replace(ped_history=jnp.asarray(hist, prob.ped_history.dtype))
    sol = mpc.solve(prob, CFG)
    assert int(sol.status) == mpc.INFEASIBLE
    assert int(sol.stats.iterations) < CFG.max_iter

    lo, hi = lip.foot_interval(CFG.lip, prob.x0[2], NLP.V_SLACK)
    feet = jnp.linspace(lo, hi, 2001)

    @jax.jit
    def worst(uf0):
        u = jnp.zeros((CFG.horizon, 2), prob.x0.dtype).at[0, 0].set(uf0)
        return jnp.max(mpc.plan_margins(prob, CFG, u).collision)

    brute = float(jnp.min(jax.vmap(worst)(feet)))
    ours = float(np.max(mpc.plan_margins(prob, CFG, sol.u).collision))
    assert brute > 0.05  # the scenario really is infeasible
    assert brute - 1e-4 <= ours <= brute + 2e-3, (ours, brute)
    np.testing.assert_allclose(float(sol.stats.max_violation), max(ours, 0.0), atol=1e-5)


@pytest.mark.parametrize("bad", [{"cold_starts": 0}, {"cold_starts": 3},
                                 {"infeasible_patience": -1}, {"max_iter": 0},
                                 {"horizon": 8}])
def test_config_rejects_bad_values(bad):
    with pytest.raises(ValueError, match=next(iter(bad))):
        mpc.MPCConfig(**bad)


def test_far_goal_not_accepted_at_the_cold_start():
    """A 9 m goal, no pedestrians: the cost gradient w.r.t. u_f0 is ~1000 and clipped by the
    input box. The stationarity test once divided the clipped step by the gradient's size and
    accepted the cold start after one iteration (+17 % cost); now the plan is a local minimum
    (brute force: no feasible plan within 0.02 of it is cheaper by 0.1 %) well below the cold
    start."""
    from mpc_checks import cheapest_feasible_nearby

    pp, ep = mpc.demo_params()
    prob = mpc.make_problem([0.49, 1.56, 0.05, 1.34], [10.0, 10.0], np.zeros((0, 8, 2)), pp, ep,
                            max_pedestrians=P)
    sol = mpc.solve(prob, CFG)
    cold = NLP.cold_start(NLP.make_context(prob, CFG), CFG)
    cold_cost = float(mpc.plan_cost(prob, CFG, cold))
    cost = float(sol.stats.cost)
    assert int(sol.status) in (mpc.SOLVED, mpc.FEASIBLE, mpc.STALLED)
    assert int(sol.stats.iterations) > 1
    assert cost < 0.95 * cold_cost
    # within 0.1 %: the stop is at tol_opt on a gradient of ~1000 (float32), not exact
    assert cheapest_feasible_nearby(prob, CFG, sol.u) >= cost * (1 - 1e-3)


def _f64(tree):
    return jax.tree_util.tree_map(
        lambda a: jnp.asarray(a, jnp.float64) if jnp.issubdtype(a.dtype, jnp.floating) else a,
        tree)


# Cold starts are covered by "two_starts": the queue runs the same start code for any number
# of starts (one start as float32 in test_narrow_feasible_interval_solved_like_ipopt and the
# closed loop's test_esn_mpc_work_queue_step_matches_per_trial_solves); each mode costs two
# batched compilations (~60 s here).
@pytest.mark.parametrize("mode", ["two_starts", "warm"])
def test_work_queue_matches_vmap(demo_nets, mode):
    """``solve_batch(lanes=L)`` (lanes refilled as solves stop) gives at least 90 % of the
    problems the lockstep vmap's plan within 1e-8 (float64; batched kernels reassociate
    sums, which can move a hard problem's path), with the same status and iteration count:
    no problem lost, swapped or solved twice; and every returned state is the LIP rollout
    of that problem's own initial state. Warm mode passes ``active`` with a third of the
    problems off: the others as above, those not iterated at all. A 2-step horizon and 4
    pedestrian slots keep the compilations short; the queue's bookkeeping does not depend
    on either."""
    p_max = 4
    with jax.enable_x64(True):
        pp, ep = _f64(demo_nets)
        rng = np.random.default_rng(21)
        probs = [mpc.random_problem(rng, pp, ep, int(rng.integers(0, p_max + 1)), p_max,
                                    goal=rng.uniform(-5, 15, 2), dtype=jnp.float64)
                 for _ in range(17)]
        batch = mpc.stack_problems(probs)
        cfg = mpc.MPCConfig(horizon=2, cold_starts=2 if mode == "two_starts" else 1)
        warm = None
        if mode == "warm":  # random inputs in the box and zero multipliers as the guess
            lo, hi = np.asarray(cfg.lip.u_lower), np.asarray(cfg.lip.u_upper)
            u = rng.uniform(lo, hi, (len(probs), cfg.horizon, 2))
            mult = jax.vmap(lambda q: mpc.zero_multipliers(q, cfg),
                            in_axes=(mpc.problem_batch_axes(),))(batch)
            warm = mpc.WarmStart(jnp.asarray(u), mult)
        ref = mpc.solve_batch(batch, cfg, warm)
        # 4 lanes for 17 (or 34) solves: every lane is refilled several times, unevenly.
        # Warm: only the active problems are iterated (the closed loop passes ~done)
        active = np.arange(len(probs)) % 3 != 1 if mode == "warm" else np.ones(len(probs), bool)
        got = mpc.solve_batch(batch, cfg, warm, lanes=4,
                              active=jnp.asarray(active) if mode == "warm" else None)
        u, u_ref = np.asarray(got.u), np.asarray(ref.u)
        same = (np.abs(u - u_ref).max(axis=(1, 2)) <= 1e-8) & active
        assert same.sum() >= 0.9 * active.sum(), np.abs(u - u_ref).max(axis=(1, 2))
        np.testing.assert_array_equal(np.asarray(got.status)[same], np.asarray(ref.status)[same])
        its = np.asarray(got.stats.iterations)
        np.testing.assert_array_equal(its[same], np.asarray(ref.stats.iterations)[same])
        assert np.all(its[~active] == 0) and np.all(np.asarray(ref.stats.iterations) > 0)
        for i, prob in enumerate(probs):
            np.testing.assert_allclose(got.x[i], NLP.rollout(cfg.lip, prob.x0, got.u[i]),
                                       atol=1e-9)
        assert np.all(np.isfinite(u))
        if mode == "warm":
            with pytest.raises(ValueError, match="active"):
                mpc.solve_batch(batch, cfg, warm, lanes=4, active=jnp.asarray(active[:-1]))
        if mode == "two_starts":  # other crowds, same shapes: no recompilation
            before = B._solve_batch_jit._cache_size()
            other = mpc.stack_problems([mpc.random_problem(rng, pp, ep, 3, p_max,
                                                           goal=(8.0, 2.0), dtype=jnp.float64)
                                        for _ in range(17)])
            assert np.all(np.isfinite(np.asarray(mpc.solve_batch(other, cfg, lanes=4).u)))
            assert B._solve_batch_jit._cache_size() == before


def test_work_queue_rejects_bad_lanes(demo_nets):
    pp, ep = demo_nets
    prob = mpc.random_problem(np.random.default_rng(3), pp, ep, 2, P, goal=(8.0, 2.0))
    with pytest.raises(ValueError, match="lanes"):
        mpc.solve_batch(mpc.stack_problems([prob, prob]), CFG, lanes=0)
    with pytest.raises(TypeError, match="solve_batch: lanes must be an int"):
        mpc.solve_batch(mpc.stack_problems([prob, prob]), CFG, lanes=2.7)  # not 2


def test_feasible_guess_kept_when_the_grid_misses_its_interval(demo_nets):
    """Pedestrians leave a feasible first step only inside a ``u_f0`` interval that the
    grid misses (2 grid values, the interval's ends infeasible; brute force over 401
    values). Started from a guess inside the interval, the solver must not pin ``u_f0`` at
    the grid's least violating value: it returns a plan that is feasible when re-checked
    with zonojax.zonotope. The same with two cold starts, of which only the first lies in
    the interval (the scan shared by the starts must not pin both): alone and in the work
    queue (its own scan code)."""
    pp, ep = demo_nets
    cfg = mpc.MPCConfig(grid_points=2)
    prob = mpc.random_problem(np.random.default_rng(151), pp, ep, 5, P, goal=(10.0, 5.0))
    lo, hi = lip.foot_interval(cfg.lip, prob.x0[2], NLP.V_SLACK)
    feet = np.linspace(float(lo), float(hi), 401)

    @jax.jit
    def worst(uf0):
        u = jnp.zeros((cfg.horizon, 2), prob.x0.dtype).at[0, 0].set(uf0)
        return jnp.max(mpc.plan_margins(prob, cfg, u).collision)

    brute = np.asarray(jax.vmap(worst)(jnp.asarray(feet, prob.x0.dtype)))
    assert brute[0] > 0.01 and brute[-1] > 0.01  # the grid's two values both collide
    inside = feet[brute < -0.01]
    assert inside.size and inside.max() - inside.min() < 0.5 * (hi - lo)
    guess = jnp.zeros((cfg.horizon, 2), prob.x0.dtype).at[0, 0].set(float(np.median(inside)))
    warm = mpc.WarmStart(guess, mpc.zero_multipliers(prob, cfg))
    sol = mpc.solve(prob, cfg, warm)
    assert int(sol.status) in (mpc.SOLVED, mpc.FEASIBLE, mpc.STALLED), int(sol.status)
    assert _check_plan(prob, sol) <= 1e-4

    two = dataclasses.replace(cfg, cold_starts=2)
    ctx = NLP.make_context(prob, two)
    lb, ub = NLP.input_bounds(ctx, two)
    firsts = np.asarray(FF.start_feet(ctx, two, None, 2, lb, ub))
    v_firsts = np.asarray(jax.vmap(worst)(jnp.asarray(firsts, prob.x0.dtype)))
    assert v_firsts[0] <= 0.0 < v_firsts[1], v_firsts  # start 0 inside, start 1 not
    sol2 = mpc.solve(prob, two)
    assert int(sol2.status) in (mpc.SOLVED, mpc.FEASIBLE, mpc.STALLED), int(sol2.status)
    assert _check_plan(prob, sol2) <= 1e-4
    sols = mpc.solve_batch(mpc.stack_problems([prob, prob]), two, lanes=1)
    np.testing.assert_array_less(np.asarray(sols.stats.max_violation), 1e-4)
    np.testing.assert_allclose(sols.u[0], sol2.u, atol=1e-5)


def test_polish_never_worse_than_the_first_pass(demo_nets):
    """``MPCConfig(polish=True)`` against the default (no second pass) on random problems
    with a cap of 6 Newton steps, so that many first passes stop at the cap ``FEASIBLE``:
    where the first pass is not ``FEASIBLE`` the status and the iterations are the same and
    the plan the same to float32 rounding (the polished program runs its first pass inside
    the loop over passes, which XLA fuses differently; in float64 such plans agreed to 1e-8
    and every status and iteration count matched on 40 problems, cold and warm); where it
    is, the returned plan is feasible (re-checked with ``zonojax.zonotope``), costs no more
    and ``stats.iterations`` counts both passes. ``solve_batch`` as a work queue returns each
    problem's single-solve status and cost (to 2e-3: its batched float32 kernels
    reassociate sums, which moves a capped problem's path a little; see
    ``test_work_queue_matches_vmap`` for the float64 comparison). The lockstep batch runs
    the same second pass (``_polish_batch``) after a vmapped first pass:
    ``test_polish_recovers_a_first_pass_that_wandered_out_of_its_interval`` covers it, so
    each batched compilation (~45 s here) is done once in the suite."""
    pp, ep = demo_nets
    rng = np.random.default_rng(31)
    probs = [mpc.random_problem(rng, pp, ep, int(rng.integers(0, N_MAX + 1)), P,
                                goal=rng.uniform(-5, 15, 2)) for _ in range(12)]
    cfg = mpc.MPCConfig(max_iter=6, polish=True)
    plain = dataclasses.replace(cfg, polish=False)
    polished = 0
    for prob in probs:
        first, sol = mpc.solve(prob, plain), mpc.solve(prob, cfg)
        if int(first.status) != mpc.FEASIBLE:
            np.testing.assert_allclose(np.asarray(sol.u), np.asarray(first.u), atol=1e-4)
            assert int(sol.status) == int(first.status)
            assert int(sol.stats.iterations) == int(first.stats.iterations)
            continue
        polished += 1
        assert mpc.STATUS_NAMES[int(sol.status)] in ("solved", "feasible", "stalled")
        assert _check_plan(prob, sol) <= 1e-4
        assert float(sol.stats.cost) <= float(first.stats.cost) * (1 + 1e-6)
        assert int(sol.stats.iterations) > int(first.stats.iterations)
    assert polished >= 3
    batch = mpc.stack_problems(probs)
    singles = [mpc.solve(p, cfg) for p in probs]
    got = mpc.solve_batch(batch, cfg, lanes=3)
    np.testing.assert_array_equal(np.asarray(got.status), [int(s.status) for s in singles])
    np.testing.assert_allclose(np.asarray(got.stats.cost),
                               [float(s.stats.cost) for s in singles], rtol=2e-3)
