"""Implicit differentiation of ESN-MPC plans at their KKT point (zonojax.mpc.solve_implicit,
and plan_jacobian / plan_jvp with implicit=True): forward and reverse mode agree with central
finite differences of re-solved problems; zero derivative where there is no KKT point; vmap;
no recompilation when the crowd changes. (The unrolled derivative, plan_jacobian / plan_jvp
by default, is checked in test_sensitivity.py and test_mpc_solver.py.)"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from zonojax import mpc

# on test_sensitivity.py's xdist worker: the same example problem and solver programs
pytestmark = pytest.mark.xdist_group("sensitivity")

CFG = mpc.MPCConfig()
H = 1e-2  # finite-difference step (m, m/s, rad)


def _central_difference(solve_at, x, h=H):
    """``d u / d x`` by central differences: ``(N, 2) + x.shape``."""
    x = np.asarray(x)
    cols = []
    for j in range(x.size):
        e = np.zeros(x.size)
        e[j] = h
        e = e.reshape(x.shape)
        cols.append((np.asarray(solve_at(x + e)) - np.asarray(solve_at(x - e))) / (2 * h))
    return np.stack(cols, -1).reshape(cols[0].shape + x.shape)


def _well_determined(jac):
    """The entries of a plan ``(N, 2)`` or of its Jacobian ``(N, 2, ...)`` that re-solving
    resolves: every input of the first two steps and
    ``u_f`` of all steps. The heading inputs of steps 2-3 move by ~1e-5 rad per metre of
    goal (the cost barely constrains them) and re-solved differences there are noise."""
    return np.concatenate([jac[:2].reshape(-1), jac[2:, 0].reshape(-1)])


def _crowd_on_the_robot(problem):
    p0 = np.asarray(problem.x0[:2])
    hist = np.asarray(problem.ped_history).copy()
    hist[:3] = (p0 + np.array([[0.1, 0.0], [-0.1, 0.1], [0.0, -0.15]]))[:, None, :]
    return problem.replace(ped_history=jnp.asarray(hist, problem.ped_history.dtype))


def _zero_tangent(problem):
    return jax.tree_util.tree_map(jnp.zeros_like, problem)


def test_plan_jacobian_and_jvp_check_their_arguments(example_problem):
    with pytest.raises(ValueError, match="expected one of goal, x0"):
        mpc.plan_jacobian(example_problem, CFG, "robot")
    with pytest.raises(TypeError, match="plan_jacobian: implicit must be a bool"):
        mpc.plan_jacobian(example_problem, CFG, "goal", implicit="yes")
    with pytest.raises(TypeError, match="plan_jvp: implicit must be a bool"):
        mpc.plan_jvp(example_problem, _zero_tangent(example_problem), CFG, implicit=1)


@pytest.mark.slow
def test_vmapped_jacobians_match_fd_and_are_zero_without_a_kkt_point(example_problem):
    """d u / d goal and d u / d x0 of a solved plan and of an INFEASIBLE one, in one vmapped
    jacfwd: central differences of re-solved plans for the first, exact zeros for the
    second."""
    blocked = _crowd_on_the_robot(example_problem)
    assert int(mpc.solve(example_problem, CFG).status) == mpc.SOLVED
    assert int(mpc.solve(blocked, CFG).status) == mpc.INFEASIBLE

    def plan_and_jacobians(p):
        def u_of(goal, x0):
            sol = mpc.solve_implicit(p.replace(goal=goal, x0=x0), CFG)
            return sol.u, (sol.u, sol.stats.cost)
        jac, (u, cost) = jax.jacfwd(u_of, argnums=(0, 1), has_aux=True)(p.goal, p.x0)
        return u, cost, jac

    fn = jax.jit(jax.vmap(plan_and_jacobians, in_axes=(mpc.problem_batch_axes(),)))
    u, cost, (j_goal, j_x0) = fn(mpc.stack_problems([example_problem, blocked]))
    u, j_goal, j_x0 = np.asarray(u), np.asarray(j_goal), np.asarray(j_x0)
    assert j_goal.shape == (2, CFG.horizon, 2, 2) and j_x0.shape == (2, CFG.horizon, 2, 4)
    assert np.all(np.isfinite(j_goal)) and np.all(np.isfinite(j_x0))
    # the values are those of mpc.solve up to float32 rounding (vmap compiles another
    # program), which the nearly flat late headings amplify to ~1e-3 rad: those are held
    # to the same cost instead
    for i, p in enumerate((example_problem, blocked)):
        ref = mpc.solve(p, CFG)
        np.testing.assert_allclose(_well_determined(u[i]), _well_determined(np.asarray(ref.u)),
                                   atol=1e-4)
        np.testing.assert_allclose(u[i], np.asarray(ref.u), atol=5e-3)
        np.testing.assert_allclose(float(cost[i]), float(ref.stats.cost), rtol=1e-4, atol=1e-6)
    # no solution map at an INFEASIBLE plan
    np.testing.assert_array_equal(j_goal[1], 0.0)
    np.testing.assert_array_equal(j_x0[1], 0.0)

    for field, jac in (("goal", j_goal[0]), ("x0", j_x0[0])):
        base = getattr(example_problem, field)
        fd = _central_difference(
            lambda v, field=field, base=base: mpc.solve(
                example_problem.replace(**{field: jnp.asarray(v, base.dtype)}), CFG).u,
            base)
        np.testing.assert_allclose(_well_determined(jac), _well_determined(fd),
                                   rtol=0.05, atol=4e-3, err_msg=field)
    assert np.abs(j_goal[0, :2]).max() > 0.05  # the goal does move the first two steps
    # plan_jacobian's implicit route is this derivative, one problem at a time
    np.testing.assert_allclose(mpc.plan_jacobian(example_problem, CFG, "goal", implicit=True),
                               j_goal[0], atol=1e-4)
    assert np.abs(j_x0[0, 0]).max() > 0.1  # and so does the robot's state

    # a smaller crowd is a different mask, not a different program
    fewer = example_problem.replace(ped_mask=example_problem.ped_mask.at[2].set(False))
    u2, _, _ = fn(mpc.stack_problems([fewer, blocked]))
    assert np.all(np.isfinite(np.asarray(u2)))
    assert fn._cache_size() == 1


@pytest.mark.slow
def test_reverse_mode_gradient_wrt_network_weights_matches_finite_differences(example_problem):
    """``jax.grad`` w.r.t. every ESN weight (what the unrolled while_loop cannot do): its
    inner product with a random direction equals the central difference of re-solved plans
    along that direction."""
    weights = np.array([[1.0, 3.0], [0.0, 1.0]])  # a scalar of the first two steps

    def objective(esn_params, solver):
        u = solver(example_problem.replace(esn_params=esn_params), CFG).u
        return jnp.sum(u[:2] * weights)

    grad = jax.jit(jax.grad(lambda ep: objective(ep, mpc.solve_implicit)))(example_problem.esn_params)
    leaves, treedef = jax.tree_util.tree_flatten(example_problem.esn_params)
    keys = jax.random.split(jax.random.PRNGKey(0), len(leaves))
    direction = jax.tree_util.tree_unflatten(
        treedef, [0.01 * jax.random.normal(k, x.shape, x.dtype) for k, x in zip(keys, leaves)])
    along = sum(float(jnp.vdot(g, d)) for g, d in
                zip(jax.tree_util.tree_leaves(grad), jax.tree_util.tree_leaves(direction)))
    assert all(np.all(np.isfinite(np.asarray(g))) for g in jax.tree_util.tree_leaves(grad))

    def shifted(eps):
        return jax.tree_util.tree_map(lambda a, d: a + eps * d, example_problem.esn_params, direction)

    eps = 0.5  # a 0.005-scale change of every weight
    fd = (float(objective(shifted(eps), mpc.solve)) - float(objective(shifted(-eps), mpc.solve))) / (2 * eps)
    assert abs(fd) > 1e-3  # the direction does move the plan
    np.testing.assert_allclose(along, fd, rtol=0.02, atol=2e-4)
    # forward mode of the same rule (plan_jvp's implicit route) gives the same number
    _, du = mpc.plan_jvp(example_problem, _zero_tangent(example_problem).replace(esn_params=direction), CFG,
                         implicit=True)
    np.testing.assert_allclose(float(jnp.sum(du[:2] * weights)), along, rtol=1e-3, atol=1e-6)
