"""Agreement with the CasADi/IPOPT reference on fixed scenarios (needs the [reference] extra)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from zonojax import lip, models, mpc
from zonojax.mpc import _nlp as NLP  # internals: V_SLACK, the first foot's slack

casadi = pytest.importorskip("casadi")  # installed by the dev/[reference] extras (CI has it)
from mpc_checks import cheapest_feasible_nearby

ReferenceSolver = mpc.ReferenceSolver

P = 10  # pedestrian slots: as the 10-pedestrian scenarios below (one program for all)
CFG = mpc.MPCConfig()
CFG_TWO_STARTS = mpc.MPCConfig(cold_starts=2)
CFG_POLISH = mpc.MPCConfig(polish=True)


def _violation(prob, u):
    m = mpc.plan_margins(prob, CFG, jnp.asarray(u, jnp.float32))
    parts = [np.max(m.velocity), np.max(m.containment), np.max(m.input)]
    if m.collision.size:
        parts.append(np.max(m.collision))
    return max(0.0, max(float(p) for p in parts))


def test_reference_networks_match_jax(  ):
    """The CasADi expressions of PPN/ESN give the same zonotopes as the JAX networks."""
    pp, ep = mpc.demo_params(gain=0.3)
    rng = np.random.default_rng(5)
    prob = mpc.random_problem(rng, pp, ep, 2, 2)
    ref = ReferenceSolver(pp, ep, 2, CFG)
    u = np.array([[0.05, 0.1], [0.1, -0.1], [0.0, 0.2], [0.2, 0.0]])
    g_ref = ref.constraint_values(prob, u)
    m = mpc.plan_margins(prob, CFG, jnp.asarray(u, jnp.float32))
    np.testing.assert_allclose(g_ref["containment"], m.containment, atol=1e-4)
    live = np.isfinite(np.asarray(m.collision))
    np.testing.assert_allclose(g_ref["collision"][live], np.asarray(m.collision)[live], atol=1e-4)


def test_reference_refuses_definition_1_rows():
    """The reference builds the paper's rows only: a config with ``safety_distance`` is an
    error, not a silently different NLP."""
    pp, ep = mpc.demo_params()
    with pytest.raises(ValueError, match="paper's pedestrian rows only"):
        ReferenceSolver(pp, ep, 2, mpc.MPCConfig(safety_distance=0.5))


def test_reference_takes_the_cost_weights_from_each_problem():
    """One built solver serves any weights: they are NLP parameters, read from the problem;
    IPOPT's cost of its plan is our ``plan_cost`` of that plan under the same weights."""
    pp, ep = mpc.demo_params()
    prob = mpc.random_problem(np.random.default_rng(5), pp, ep, 2, 2)
    ref = ReferenceSolver(pp, ep, 2, CFG)
    base = ref.parameters(prob)
    moved = prob.replace(w_pos=jnp.float32(6.0), w_heading=jnp.float32(0.5),
                         v_terminal=jnp.float32(0.4))
    np.testing.assert_array_equal(base[-3:], [3.0, 1.0, 0.0])
    np.testing.assert_allclose(ref.parameters(moved)[-3:], [6.0, 0.5, 0.4], rtol=1e-7)
    np.testing.assert_array_equal(ref.parameters(moved)[:-3], base[:-3])
    costs = []
    for p in (prob, moved):
        r = ref.solve(p)
        ours = float(mpc.plan_cost(p, CFG, jnp.asarray(r["u"], jnp.float32)))
        np.testing.assert_allclose(r["cost"], ours, rtol=1e-4, atol=1e-4)
        costs.append(r["cost"])
    assert costs[0] != pytest.approx(costs[1], rel=1e-3)


def _zero_multipliers(prob):
    n = CFG.horizon
    z = jnp.zeros
    return mpc.Multipliers(z((n, 2)), z((n, CFG.n_rows_ego)), z((prob.max_pedestrians, n)))


@pytest.mark.slow
def test_agrees_with_ipopt_on_fixed_scenarios():
    """Local optimality checked independently: no feasible plan sampled around ours is
    cheaper (brute force), and started at IPOPT's plan our solver keeps IPOPT's cost. From the cold starts the two may end in different local minima of this
    nonconvex problem: that global agreement is measured over 200 scenarios by
    ``experiments/bench_mpc.py --agreement 200`` (BENCHMARKS.md), not asserted here."""
    pp, ep = mpc.demo_params()
    rng = np.random.default_rng(3)
    ref = ReferenceSolver(pp, ep, P, CFG)
    both = 0
    for n in (0, 1, 2, 3, 4, 5):
        prob = mpc.random_problem(rng, pp, ep, n, P, goal=(10.0, 5.0))
        r = ref.solve(prob)
        ours = mpc.solve(prob, CFG)
        two = mpc.solve(prob, CFG_TWO_STARTS)
        v_ref, v_ours = _violation(prob, r["u"]), _violation(prob, ours.u)
        assert abs(v_ours - float(ours.stats.max_violation)) < 1e-5
        # stalled: the constraints hold, the iterations stopped short of the stationarity
        # test; the brute-force and warm-start checks below hold for those plans too
        if r["success"] and v_ref <= 1e-4 and int(ours.status) in (mpc.SOLVED, mpc.STALLED):
            both += 1
            cost = float(ours.stats.cost)
            assert v_ours <= 1e-4 and _violation(prob, two.u) <= 1e-4
            assert float(two.stats.cost) <= cost * (1 + 1e-5)  # the best of both starts
            # ours is a local minimum (brute force): no feasible plan nearby is cheaper
            assert cheapest_feasible_nearby(prob, CFG, ours.u) >= cost * (1 - 1e-4), n
            # IPOPT's minimum is one of ours: started there, we keep its cost
            ws = mpc.WarmStart(jnp.asarray(r["u"], jnp.float32), _zero_multipliers(prob))
            at_ref = mpc.solve(prob, CFG, ws)
            assert _violation(prob, at_ref.u) <= 1e-4
            assert float(at_ref.stats.cost) <= r["cost"] * (1 + 2e-3), (n, at_ref.stats.cost, r)
    assert both >= 3


# Scenario 186 of `experiments/bench_mpc.py --agreement 200` (shipped UNIV networks, 10
# pedestrians walking straight): the only first steps that avoid every pedestrian lie in a
# u_f0 interval about 5 mm wide, inside one grid spacing. IPOPT finds a plan there; before
# the scan boxed u_f0 between the nearest infeasible values it tried, our solver left the
# interval and ended infeasible.
NARROW_X0 = [0.692169309, 3.84783387, 0.0853762031, -0.48162964]
NARROW_OLDEST = [[-1.63494837, 4.63285255], [3.26596475, 1.80907261],
                 [1.61032188, 4.00814962], [0.873584747, -1.73585582],
                 [2.61766005, 8.08582783], [-1.85765862, 6.93906927],
                 [3.1464138, 5.84196901], [0.111773096, 3.76142454],
                 [3.97912288, 0.624337673], [-2.91164827, -1.42007959]]
NARROW_STEP = [[0.455566168, 0.00826025009], [0.0407300336, 0.170100502],
               [0.00756650312, -0.00713409696], [-0.300418769, 0.448172126],
               [-0.0572565624, -0.0918613843], [0.143191065, -0.21677603],
               [-0.0433243683, -0.0404143333], [0.490589777, -0.288756354],
               [-0.299165726, 0.349245991], [0.0858549731, 0.457979134]]


def test_narrow_feasible_interval_solved_like_ipopt():
    """Where the pedestrian-feasible ``u_f0`` form one interval narrower than half a grid
    spacing (brute force over 4001 values), the cold solve ends feasible (re-checked) with
    its ``u_f0`` in that interval and costs at most 1 % more than IPOPT's plan, itself
    feasible; the work queue returns the same first step and cost."""
    pp, ep = models.load_pretrained("ppn"), models.load_pretrained("esn")
    oldest, step = np.asarray(NARROW_OLDEST), np.asarray(NARROW_STEP)
    hist = oldest[:, None, :] + step[:, None, :] * np.arange(8)[None, :, None]
    prob = mpc.make_problem(np.asarray(NARROW_X0), np.array([10.0, 10.0]), hist, pp, ep,
                            max_pedestrians=len(hist))
    lo, hi = lip.foot_interval(CFG.lip, prob.x0[2], NLP.V_SLACK)
    feet = np.linspace(float(lo), float(hi), 4001)

    def worst(uf0):
        u = jnp.zeros((CFG.horizon, 2), prob.x0.dtype).at[0, 0].set(uf0)
        return jnp.max(mpc.plan_margins(prob, CFG, u).collision)

    brute = np.asarray(jax.jit(jax.vmap(worst))(jnp.asarray(feet, prob.x0.dtype)))
    inside = feet[brute <= 0.0]
    spacing = (CFG.lip.u_f_bounds[1] - CFG.lip.u_f_bounds[0]) / (CFG.grid_points - 1)
    assert inside.size and inside.max() - inside.min() < 0.5 * spacing
    assert np.all(np.diff(np.nonzero(brute <= 0.0)[0]) == 1)  # one interval

    sol = mpc.solve(prob, CFG)
    assert mpc.STATUS_NAMES[int(sol.status)] in ("solved", "feasible", "stalled")
    assert _violation(prob, sol.u) <= 1e-4
    step_f = feet[1] - feet[0]
    assert inside.min() - step_f <= float(sol.u[0, 0]) <= inside.max() + step_f

    r = ReferenceSolver(pp, ep, len(hist), CFG).solve(prob)
    assert _violation(prob, r["u"]) <= 1e-4
    assert float(sol.stats.cost) <= 1.01 * r["cost"], (float(sol.stats.cost), r["cost"])

    # the work queue scans with its own code: the same plan up to float32 rounding (the
    # cost is flat along the later inputs here)
    sols = mpc.solve_batch(mpc.stack_problems([prob, prob]), CFG, lanes=1)
    assert _violation(prob, sols.u[1]) <= 1e-4
    np.testing.assert_allclose(sols.u[1, 0], sol.u[0], atol=1e-5)
    np.testing.assert_allclose(sols.stats.cost[1], sol.stats.cost, rtol=1e-5)


# Scenario 9 of `experiments/bench_mpc.py --agreement 200` (shipped UNIV networks, 10
# pedestrians walking straight): the cold start is feasible, but the first pass's iterations
# step out of the pedestrian-feasible u_f0 interval (about [-0.019, 0.030] m) into a region
# where the violation is flat in u_f0, stall there at the cap, and return the best feasible
# iterate, 8.7 % above IPOPT's plan (a straight segment between the two is feasible and
# descending: not a local minimum).
WANDER_X0 = [0.4192536175, 3.4438574314, 0.0158870183, -0.0224914439]
WANDER_OLDEST = [[-3.776943922, 4.512082100], [0.835741460, 3.156220198],
                 [-0.617575645, -0.483222544], [-1.255752206, 5.802413940],
                 [1.122469544, 5.585446358], [0.448624313, 2.884736538],
                 [-2.173455477, 1.879212141], [1.763041615, 4.673463821],
                 [-0.767396271, 6.525748253], [-5.207948685, 1.186997294]]
WANDER_STEP = [[0.182101250, 0.045045376], [-0.116584361, 0.099277973],
               [0.046704173, 0.445217557], [0.180373549, -0.117805004],
               [0.052078009, -0.004952908], [0.218682706, -0.039745808],
               [-0.135759592, 0.141505241], [-0.278297305, -0.328075886],
               [0.170714736, -0.088026047], [0.406197071, 0.090560079]]


def test_polish_recovers_a_first_pass_that_wandered_out_of_its_interval():
    """The second pass (``MPCConfig(polish=True)``) restarts such a capped
    ``FEASIBLE`` first pass from its plan with ``u_f0`` boxed to the feasible interval: the
    returned plan is feasible (re-checked), within 1 % of IPOPT's cost and no worse than the
    first pass; ``stats.iterations`` counts both passes; ``solve_batch`` in lockstep returns
    the same plan (as a work queue: ``test_polish_never_worse_than_the_first_pass``)."""
    pp, ep = models.load_pretrained("ppn"), models.load_pretrained("esn")
    oldest, step = np.asarray(WANDER_OLDEST), np.asarray(WANDER_STEP)
    hist = oldest[:, None, :] + step[:, None, :] * np.arange(8)[None, :, None]
    prob = mpc.make_problem(np.asarray(WANDER_X0), np.array([10.0, 10.0]), hist, pp, ep,
                            max_pedestrians=len(hist))
    r = ReferenceSolver(pp, ep, len(hist), CFG).solve(prob)
    assert _violation(prob, r["u"]) <= 1e-4

    first = mpc.solve(prob, CFG)
    assert int(first.status) == mpc.FEASIBLE and int(first.stats.iterations) == CFG.max_iter
    assert float(first.stats.cost) > 1.05 * r["cost"]  # what the second pass is for

    sol = mpc.solve(prob, CFG_POLISH)
    assert mpc.STATUS_NAMES[int(sol.status)] in ("solved", "feasible", "stalled")
    assert _violation(prob, sol.u) <= 1e-4
    assert abs(_violation(prob, sol.u) - float(sol.stats.max_violation)) < 1e-5
    assert float(sol.stats.cost) <= 1.01 * r["cost"], (float(sol.stats.cost), r["cost"])
    assert float(sol.stats.cost) <= float(first.stats.cost)
    assert int(sol.stats.iterations) > int(first.stats.iterations)

    sols = mpc.solve_batch(mpc.stack_problems([prob, prob]), CFG_POLISH)
    assert _violation(prob, sols.u[1]) <= 1e-4
    np.testing.assert_allclose(sols.stats.cost[1], sol.stats.cost, rtol=1e-4)
