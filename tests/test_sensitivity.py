"""Gradient sensitivity study: forward-mode derivatives through the solver's iterations (goal,
pedestrians, network modules, cost weights) agree with finite differences (re-solving with
perturbed inputs); training-only encoders have exactly zero influence on a plan. (The implicit
derivatives at the KKT point are tested in test_mpc_implicit.py.)"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from zonojax import mpc
from zonojax import sensitivity as sens

# one xdist worker with notebooks 03 and 05 (tests/test_notebooks.py: GROUPS) and
# test_mpc_implicit.py
pytestmark = pytest.mark.xdist_group("sensitivity")

# The paper's defaults, as in notebook 05 (which calls the same functions on the same problem:
# with the suite's shared compilation cache whichever runs second reuses the other's
# programs). Finite differences re-solve perturbed problems, and one that stopped at the cap
# off the converged branch would differentiate nothing; the default cap of 50 iterations
# (the earlier 60 dated from a default of 30) passes every comparison below.
CFG = mpc.MPCConfig()
H = 1e-2  # finite-difference step (m, or relative scale for modules)


def _flat(p, cfg=CFG):
    o = sens.outputs(p, cfg)
    return np.concatenate([np.asarray(o.u0), [float(o.clearance)]])


def _close(jac, fd):
    # Tolerance: 5 % of the largest derivative plus 0.05 absolute; the solver stops at a
    # tolerance, so re-solved finite differences carry O(tol / h) noise.
    np.testing.assert_allclose(jac, fd, atol=0.05 * (1 + float(np.max(np.abs(fd)))))


def test_finite_difference_helper_on_closed_form():
    f = lambda x: np.array([np.sin(x[0]) * x[1], x[0] ** 2])
    x = np.array([0.3, -1.2])
    want = np.array([[np.cos(0.3) * -1.2, np.sin(0.3)], [0.6, 0.0]])
    np.testing.assert_allclose(sens.finite_difference(f, x, 1e-5), want, atol=1e-8)


@pytest.mark.slow
def test_goal_and_pedestrian_derivatives_match_finite_differences(example_problem):
    sol = mpc.solve(example_problem, CFG)
    assert int(sol.status) in (0, 1)  # a solved plan: the derivative is that of a KKT point
    jg = np.asarray(sens.goal_sensitivity(example_problem, CFG))
    assert jg.shape == (3, 2) and np.all(np.isfinite(jg))
    fd_g = sens.finite_difference(
        lambda g: _flat(example_problem.replace(goal=jnp.asarray(g, example_problem.goal.dtype))),
        np.asarray(example_problem.goal), H)
    _close(jg, fd_g)
    assert np.abs(jg[:2]).max() > 1e-3  # the goal does move the first step

    jp = np.asarray(sens.pedestrian_sensitivity(example_problem, CFG))
    assert jp.shape == (3, example_problem.ped_history.shape[0], 2)
    np.testing.assert_array_equal(jp[:, 3:], 0.0)  # the masked slot has no influence
    fd_p = sens.finite_difference(
        lambda s: _flat(example_problem.replace(
            ped_history=example_problem.ped_history.at[:3].add(
                jnp.asarray(s, example_problem.ped_history.dtype)[:, None, :]))),
        np.zeros((3, 2)), H)
    _close(jp[:, :3], fd_p)


@pytest.mark.slow
def test_layer_sensitivity_zero_for_training_encoders_and_matches_fd(example_problem):
    layers = {f"{n}.{m}": np.asarray(v) for (n, m), v in sens.layer_sensitivity(example_problem, CFG).items()}
    # posterior encoders (training only); PPN's E_end also encodes the predicted endpoint
    for unused in ("ppn.E_latent", "esn.E_traj", "esn.E_latent"):
        np.testing.assert_array_equal(layers[unused], 0.0, err_msg=unused)
    used = [k for k in layers if np.abs(layers[k][:2]).max() > 1e-4]
    assert "esn.D_latent" in used and "ppn.P_future" in used
    check = max(layers, key=lambda k: np.abs(layers[k][:2]).max())
    net, mod = check.split(".")

    def scaled(e):
        return _flat(sens.scale_module(example_problem, net, mod, 1 + e))

    _close(layers[check], (scaled(H) - scaled(-H)) / (2 * H))


@pytest.mark.slow
def test_weight_sensitivity_matches_resolving(example_problem, trace_count):
    """d plan / d W1, W2 (forward mode w.r.t. the traced ``MPCProblem.w_pos`` /
    ``w_heading``) against re-solving with the weights moved by +-0.01 (one compiled solver
    for every weight), in float64 with tight solver tolerances (float32 re-solves
    carry O(tol / h) noise that swamps these derivatives). In the study's scenario the plan
    is nearly insensitive to the weights (the heading term is met exactly, the rest is
    pinned by active constraints): both methods must agree on that to 3e-3 per unit weight.
    (The pedestrian-free far-goal variant sits next to a switch between two local optima
    under a 0.01 change of W1, where central differences are meaningless; the study reports
    it, the test does not use it.)"""
    cfg = mpc.MPCConfig(tol_opt=1e-9, tol_feas=1e-9, max_iter=80, inner_iter=20)
    with jax.enable_x64(True):
        q = sens.as_float64(example_problem)
        assert (float(q.w_pos), float(q.w_heading)) == (3.0, 1.0)  # the paper's W1, W2
        w = sens.weight_sensitivity(q, cfg)
        assert set(w) == {"W1", "W2"}
        fields = (("W1", "w_pos"), ("W2", "w_heading"))
        moved = {name: [q.replace(**{field: getattr(q, field) + s}) for s in (0.01, -0.01)]
                 for name, field in fields}
        mpc.solve(q, cfg)
        before = trace_count()
        for name, _ in fields:
            up, dn = (mpc.solve(p, cfg) for p in moved[name])
            # both re-solves at a KKT point: solved, or stalled that close to one (the trust
            # region can collapse short of tol_opt = 1e-9 on some CPUs); 1e-6 moves u by far
            # less than the 6e-5 the difference quotient below resolves
            for sol in (up, dn):
                assert int(sol.status) in (mpc.SOLVED, mpc.STALLED)
                assert float(sol.stats.stationarity) <= 1e-6
                assert float(sol.stats.max_violation) <= 1e-9
            fd = (np.asarray(up.u) - np.asarray(dn.u)) / 0.02
            assert w[name]["u"].shape == (cfg.horizon, 2)
            assert np.all(np.isfinite(w[name]["u"])) and np.all(np.isfinite(w[name]["outputs"][:2]))
            np.testing.assert_allclose(w[name]["u"], fd, atol=3e-3)
        assert trace_count() == before  # the re-solves reused the compiled solver


@pytest.mark.slow
def test_heatmap_values_equal_direct_solves(example_problem):
    # a 5 x 5 grid, as notebook 05's small settings: one compilation for both
    xs, ys = np.linspace(1.5, 3.5, 5), np.linspace(3.5, 6.5, 5)
    hm = sens.heatmap(example_problem, CFG, 0, xs, ys)
    for key in ("u_f", "u_dtheta", "clearance", "grad_norm", "status"):
        assert hm[key].shape == (5, 5)
    assert np.all(np.isfinite(hm["u_f"])) and np.all(np.isfinite(hm["grad_norm"]))
    for i, j in [(0, 0), (2, 4), (4, 1)]:  # (row = y, column = x)
        hist = example_problem.ped_history.at[0].set(
            jnp.broadcast_to(jnp.array([xs[j], ys[i]], example_problem.ped_history.dtype), (8, 2)))
        want = _flat(example_problem.replace(ped_history=hist))
        np.testing.assert_allclose([hm["u_f"][i, j], hm["u_dtheta"][i, j],
                                    hm["clearance"][i, j]], want, atol=1e-4)


@pytest.mark.parametrize("kwargs, err, match", [
    ({"index": 10}, ValueError, r"heatmap: index must be in \[-P, P\) = \[-4, 4\) .* got 10"),
    ({"index": -5}, ValueError, r"heatmap: index must be in \[-P, P\)"),
    ({"index": 1.0}, TypeError, r"heatmap: index must be an int"),
    ({"xs": []}, ValueError, r"heatmap: xs must be a non-empty 1-D"),
    ({"ys": [[5.0]]}, ValueError, r"heatmap: ys must be a non-empty 1-D"),
    ({"velocity": (1.0, 2.0, 3.0)}, ValueError, r"heatmap: velocity must have shape \(2,\)"),
])
def test_heatmap_arguments_checked(example_problem, kwargs, err, match):
    args = {"index": 0, "xs": [1.0], "ys": [5.0], **kwargs}
    with pytest.raises(err, match=match):
        sens.heatmap(example_problem, CFG, args.pop("index"), args.pop("xs"), args.pop("ys"), **args)


def test_scale_module_and_finite_difference_arguments_checked(example_problem):
    with pytest.raises(ValueError, match=r"scale_module: net must be one of \('ppn', 'esn'\)"):
        sens.scale_module(example_problem, "foo", "D_latent", 2.0)
    with pytest.raises(ValueError, match=r"esn has no module 'D_latnt'; .*'D_latent'"):
        sens.scale_module(example_problem, "esn", "D_latnt", 2.0)
    q = sens.scale_module(example_problem, "esn", "D_latent", 2.0)
    np.testing.assert_allclose(q.esn_params["params"]["D_latent"]["dense_0"]["bias"],
                               2.0 * example_problem.esn_params["params"]["D_latent"]["dense_0"]["bias"])
    for h in (0.0, -1e-3, float("nan")):
        with pytest.raises(ValueError, match="finite_difference: h must be a finite number > 0"):
            sens.finite_difference(lambda x: x, np.zeros(2), h)
    with pytest.raises(ValueError, match="finite_difference: x must be non-empty"):
        sens.finite_difference(lambda x: x, np.zeros(0))
