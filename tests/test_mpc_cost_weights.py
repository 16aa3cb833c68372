"""The cost weights W1, W2 and the terminal velocity target are traced problem data
(``MPCProblem.w_pos``, ``w_heading``, ``v_terminal``): a new weight recompiles nothing and
moves the plan, batches and ``vmap`` carry one per problem, derivatives w.r.t. them agree
with re-solving, and ``MPCConfig`` refuses them with a ``TypeError`` naming their place."""

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from zonojax import mpc

# the 10 pedestrian slots of test_mpc_solver.py: the default-config programs are shared
# through the suite's compilation cache
P = 10
CFG = mpc.MPCConfig()


@pytest.fixture(scope="module")
def problem(demo_nets):
    """Three pedestrians, one of them next to the plan; solved at the weights moved below
    (an infeasible problem's least-violating plan would not make a comparison)."""
    pp, ep = demo_nets
    return mpc.random_problem(np.random.default_rng(11), pp, ep, 3, P, goal=(10.0, 5.0))


def test_make_problem_sets_the_paper_weights_as_arrays(demo_nets):
    pp, ep = demo_nets
    prob = mpc.make_problem([0.0, 0.0, 0.3, 0.0], [5.0, 1.0], np.zeros((0, 8, 2)), pp, ep,
                            max_pedestrians=2)
    assert dict(mpc.COST_WEIGHTS) == {"w_pos": 3.0, "w_heading": 1.0, "v_terminal": 0.0}
    for name, value in mpc.COST_WEIGHTS.items():
        leaf = getattr(prob, name)
        assert leaf.shape == () and leaf.dtype == prob.x0.dtype and float(leaf) == value, name
    moved = mpc.make_problem([0.0, 0.0, 0.3, 0.0], [5.0, 1.0], np.zeros((0, 8, 2)), pp, ep,
                             max_pedestrians=2, w_pos=5, w_heading=np.float32(0.5),
                             v_terminal=jnp.asarray(0.2))
    assert (float(moved.w_pos), float(moved.w_heading)) == (5.0, 0.5)
    np.testing.assert_allclose(float(moved.v_terminal), 0.2, rtol=1e-7)
    # inside jit the weights may be tracers
    traced = jax.jit(lambda w: mpc.make_problem([0.0, 0.0, 0.3, 0.0], [5.0, 1.0], [], pp, ep,
                                                w_pos=w).w_pos)
    assert float(traced(jnp.float32(2.5))) == 2.5


@pytest.mark.parametrize("bad, exc, match", [
    ({"w_pos": -1.0}, ValueError, r"make_problem: w_pos must be a finite number >= 0"),
    ({"w_heading": math.nan}, ValueError, r"make_problem: w_heading must be a finite number"),
    ({"v_terminal": math.inf}, ValueError, r"make_problem: v_terminal must be a finite number"),
    ({"w_pos": True}, TypeError, r"make_problem: w_pos must be a number or an array"),
    ({"w_heading": None}, TypeError, r"make_problem: w_heading must be a number"),
    ({"w_pos": np.ones(2)}, ValueError, r"make_problem: w_pos must be a scalar .* got shape"),
])
def test_make_problem_checks_the_weights(demo_nets, bad, exc, match):
    pp, ep = demo_nets
    with pytest.raises(exc, match=match):
        mpc.make_problem([0.0, 0.0, 0.3, 0.0], [5.0, 1.0], [], pp, ep, **bad)


def test_cost_weights_broadcasts_for_batches():
    out = mpc.cost_weights((3,), jnp.float32, w_pos=jnp.array([1.0, 2.0, 3.0]))
    assert set(out) == set(mpc.COST_WEIGHTS)
    np.testing.assert_array_equal(out["w_pos"], [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(out["w_heading"], [1.0, 1.0, 1.0])
    assert all(v.shape == (3,) and v.dtype == jnp.float32 for v in out.values())
    with pytest.raises(ValueError, match=r"w_pos must be a scalar or broadcast to shape \(3,\)"):
        mpc.cost_weights((3,), w_pos=jnp.ones(2))


@pytest.mark.parametrize("name", ["w_pos", "w_heading", "v_terminal"])
def test_config_refuses_the_weights_naming_their_place(name):
    with pytest.raises(TypeError, match=rf"MPCConfig does not take {name}: .*make_problem"):
        mpc.MPCConfig(**{name: 1.0})
    with pytest.raises(TypeError, match=rf"MPCConfig does not take {name}"):
        dataclasses.replace(CFG, **{name: 1.0})
    assert not hasattr(CFG, name)
    assert name not in {f.name for f in dataclasses.fields(mpc.MPCConfig)}
    hash(CFG)


def test_a_new_weight_recompiles_nothing_and_moves_the_plan(problem, trace_count):
    base = mpc.solve(problem, CFG)
    mpc.plan_cost(problem, CFG, base.u)  # compiled once, as the solve
    before = trace_count()
    plans = {}
    for name, value in (("w_pos", 8.0), ("w_heading", 4.0), ("v_terminal", 0.6)):
        moved = problem.replace(**{name: jnp.asarray(value, problem.x0.dtype)})
        sol = mpc.solve(moved, CFG)
        plans[name] = np.asarray(sol.u)
        assert np.all(np.isfinite(plans[name])), name
        assert not np.array_equal(plans[name], np.asarray(base.u)), name
        # the reported cost is the moved problem's
        np.testing.assert_allclose(float(sol.stats.cost),
                                   float(mpc.plan_cost(moved, CFG, sol.u)), rtol=1e-6)
    assert trace_count() == before, "a weight change recompiled"


def test_batches_and_vmap_carry_one_weight_per_problem(problem, trace_count):
    ws = jnp.asarray([1.0, 3.0, 9.0], problem.x0.dtype)
    moved = [problem.replace(w_pos=w) for w in ws]
    single = [np.asarray(mpc.solve(p, CFG).u) for p in moved]
    assert not np.allclose(single[0], single[2])
    batch = mpc.stack_problems(moved)
    assert batch.w_pos.shape == (3,) and batch.v_terminal.shape == (3,)
    for lanes in (None, 2):  # lockstep vmap and the work queue
        sols = mpc.solve_batch(batch, CFG, lanes=lanes)
        for i in range(3):
            np.testing.assert_allclose(np.asarray(sols.u[i]), single[i], atol=2e-5,
                                       err_msg=f"lanes={lanes}, problem {i}")
    heavier = batch.replace(w_heading=jnp.asarray([2.0, 2.0, 2.0], batch.w_heading.dtype))
    before = trace_count()
    mpc.solve_batch(heavier, CFG, lanes=2)
    assert trace_count() == before
    vmapped = jax.vmap(lambda w: mpc.solve(problem.replace(w_pos=w), CFG).u)(ws)
    assert np.all(np.isfinite(np.asarray(vmapped)))
    for i in range(3):
        np.testing.assert_allclose(np.asarray(vmapped[i]), single[i], atol=2e-5)


@pytest.mark.slow
def test_weight_gradient_of_the_plan_cost_matches_finite_differences(demo_nets):
    """In float64 with tight tolerances, on a problem where the weights trade the goal
    against the heading and the speed (the robot at 0.6 m/s, the goal 2.7 m away at 22
    degrees; every solve below ends ``SOLVED``): ``jax.grad`` (reverse mode, the implicit
    derivative at the KKT point) of the optimal plan's cost w.r.t. ``(w_pos, w_heading,
    v_terminal)`` against central differences of re-solves, and against the envelope
    theorem (the constraints do not depend on the weights, so at a KKT point the total
    derivative is the partial one); the plan's forward-mode derivative through the solver's
    iterations (``plan_jacobian(..., "w_pos")``; ``test_sensitivity.py`` has ``jax.jacfwd``
    w.r.t. ``w_pos`` and ``w_heading`` in float32) against the re-solved plans (``vmap``
    of this gradient over samples, the cost weights among its parameters, is
    ``test_learn.py``'s)."""
    pp, ep = demo_nets
    cfg = mpc.MPCConfig(tol_opt=1e-10, tol_feas=1e-10, max_iter=80, inner_iter=20)
    names = ("w_pos", "w_heading", "v_terminal")
    with jax.enable_x64(True):
        q = mpc.make_problem([0.0, 0.0, 0.6, 0.0], [2.5, 1.0], np.zeros((0, 8, 2)), pp, ep,
                             max_pedestrians=P, dtype=jnp.float64)

        def with_weights(w):
            return q.replace(**dict(zip(names, w)))

        def optimal_cost(w):
            p = with_weights(w)
            return mpc.plan_cost(p, cfg, mpc.solve_implicit(p, cfg).u)

        w0 = jnp.stack([q.w_pos, q.w_heading, q.v_terminal])
        sol = mpc.solve(q, cfg)
        assert int(sol.status) == mpc.SOLVED
        grad = np.asarray(jax.jit(jax.grad(optimal_cost))(w0))
        jac = np.asarray(mpc.plan_jacobian(q, cfg, "w_pos"))
        assert jac.shape == (cfg.horizon, 2) and np.all(np.isfinite(jac))
        h = 1e-4
        fd_cost, fd_u = np.zeros(3), np.zeros((cfg.horizon, 2, 3))
        for j in range(3):
            step = h * np.eye(3)[j]
            up, dn = (mpc.solve(with_weights(w0 + s), cfg) for s in (step, -step))
            assert int(up.status) == int(dn.status) == mpc.SOLVED
            fd_cost[j] = (float(up.stats.cost) - float(dn.stats.cost)) / (2 * h)
            fd_u[..., j] = (np.asarray(up.u) - np.asarray(dn.u)) / (2 * h)
        assert np.max(np.abs(fd_u)) > 1e-2  # the weights do move this plan
        np.testing.assert_allclose(jac, fd_u[..., 0], atol=1e-5 * (1 + np.max(np.abs(fd_u))))
        assert np.all(np.isfinite(grad)) and np.max(np.abs(grad)) > 0.1
        np.testing.assert_allclose(grad, fd_cost, rtol=1e-5, atol=1e-7)
        partial = jax.grad(lambda w: mpc.plan_cost(with_weights(w), cfg, sol.u))(w0)
        np.testing.assert_allclose(grad, np.asarray(partial), rtol=1e-6, atol=1e-9)
        xn = np.asarray(sol.x[-1])
        assert float(partial[2]) == pytest.approx(-2.0 * 3.0 * xn[2], rel=1e-12)
