"""Agreement with the CasADi/IPOPT reference on fixed scenarios (needs the [reference] extra)."""

import jax.numpy as jnp
import numpy as np
import pytest

from zonojax import mpc

casadi = pytest.importorskip("casadi")  # installed by the dev/[reference] extras (CI has it)
from zonojax.mpc._reference import ReferenceSolver

from mpc_checks import cheapest_feasible_nearby

P = 8
CFG = mpc.MPCConfig()
CFG_TWO_STARTS = mpc.MPCConfig(cold_starts=2)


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
        if r["success"] and v_ref <= 1e-4 and int(ours.status) == mpc.SOLVED:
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
