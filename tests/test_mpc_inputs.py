"""Input validation of the MPC API: ``MPCConfig`` fields, ``make_problem`` shapes,
``solve_batch`` on an unbatched problem. Fast: nothing here compiles a solve."""

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from zonojax import mpc

# --------------------------------------------------------------------------- MPCConfig


@pytest.mark.parametrize("bad, exc", [
    ({"ped_penalty": -1.0}, ValueError),
    ({"ped_penalty": 0.0}, ValueError),
    ({"ped_penalty": math.inf}, ValueError),
    ({"ped_penalty": True}, TypeError),
    ({"sensing_radius": -1.0}, ValueError),
    ({"sensing_radius": 0.0}, ValueError),
    ({"sensing_radius": math.nan}, ValueError),
    ({"safety_margin": math.nan}, ValueError),
    ({"safety_margin": math.inf}, ValueError),
    ({"safety_margin": None}, TypeError),
    ({"safety_margin": "0"}, TypeError),
    ({"grid_points": -3}, ValueError),
    ({"grid_points": 2.0}, TypeError),
    ({"rho_growth": 0.0}, ValueError),
    ({"rho_growth": 1.0}, ValueError),
    ({"rho_max": 10.0}, ValueError),  # < rho0 = 100
    ({"rho0": 0.0}, ValueError),
    ({"rho0": math.nan}, ValueError),
    ({"tol_feas": 0.0}, ValueError),
    ({"tol_opt": -1e-4}, ValueError),
    ({"tol_opt": math.nan}, ValueError),
    ({"max_iter": "5"}, TypeError),
    ({"max_iter": 5.0}, TypeError),
    ({"max_iter": True}, TypeError),
    ({"inner_iter": 0}, ValueError),
    ({"infeasible_patience": -1}, ValueError),
    ({"cold_starts": 0}, ValueError),
    ({"cold_starts": 3}, ValueError),
    ({"cold_starts": "2"}, TypeError),
    ({"horizon": 0}, ValueError),
    ({"horizon": 2.0}, TypeError),
    ({"zonotope_index": -1}, ValueError),
    ({"body_half_width": -0.1}, ValueError),
    ({"polish": 1}, TypeError),
    ({"verbose": "yes"}, TypeError),
    ({"lip": None}, TypeError),
])
def test_config_rejects_bad_values_naming_the_field(bad, exc):
    (name, _), = bad.items()
    with pytest.raises(exc, match=rf"MPCConfig\.{name}\b"):
        mpc.MPCConfig(**bad)


def test_config_accepts_documented_values():
    mpc.MPCConfig()
    for kw in ({"ped_penalty": None}, {"ped_penalty": 100.0}, {"ped_penalty": 1},
               {"sensing_radius": None}, {"sensing_radius": 4}, {"safety_margin": 0.05},
               {"safety_margin": -0.01}, {"grid_points": 0}, {"grid_points": 1},
               {"grid_points": 2}, {"infeasible_patience": 0}, {"cold_starts": 2},
               {"rho_max": 100.0}, {"max_iter": np.int64(5)}, {"body_half_width": np.float32(0.2)},
               {"polish": True, "verbose": False}, {"horizon": 7},
               {"tol_opt": 1e-9, "tol_feas": 1e-9, "max_iter": 80, "inner_iter": 20}):
        cfg = mpc.MPCConfig(**kw)
        hash(cfg)  # still a valid static jit argument


def test_config_replace_revalidates():
    cfg = mpc.MPCConfig(max_iter=6, polish=True)
    assert dataclasses.replace(cfg, polish=False).max_iter == 6
    with pytest.raises(ValueError, match="rho_growth"):
        dataclasses.replace(cfg, rho_growth=0.5)


# --------------------------------------------------------------------------- make_problem


@pytest.fixture(scope="module")
def nets():
    """Parameter-tree stand-ins: make_problem only stores them (no network is run here;
    mpc.demo_params would cost ~20 s of flax initialisation)."""
    return {"params": {}}, {"params": {}}


def _hist(n):
    return np.arange(n * 16, dtype=float).reshape(n, 8, 2) * 0.01


def test_make_problem_good_shapes(nets):
    pp, ep = nets
    prob = mpc.make_problem([0.0, 0.0, 0.3, 0.0], [5.0, 1.0], _hist(3), pp, ep,
                            max_pedestrians=5, ppn_latent=np.ones((3, 16)),
                            esn_latent=np.ones(16))
    assert prob.ped_history.shape == (5, 8, 2) and prob.ppn_latent.shape == (5, 16)
    np.testing.assert_array_equal(prob.ped_mask, [True] * 3 + [False] * 2)
    np.testing.assert_array_equal(prob.ppn_latent[3:], 0.0)
    prob = mpc.make_problem([0.0, 0.0, 0.3, 0.0], [5.0, 1.0], _hist(3), pp, ep,
                            max_pedestrians=5, ppn_latent=np.ones((5, 16)))
    assert prob.ppn_latent.shape == (5, 16)
    for empty in (np.zeros((0, 8, 2)), []):  # no pedestrians
        prob = mpc.make_problem([0.0, 0.0, 0.3, 0.0], [5.0, 1.0], empty, pp, ep,
                                max_pedestrians=2)
        assert prob.ped_history.shape == (2, 8, 2) and not np.any(prob.ped_mask)


@pytest.mark.parametrize("kw, match", [
    ({"ped_history": np.zeros((4, 4, 2))}, r"ped_history must have shape \(n, 8, 2\).*\(4, 4, 2\)"),
    ({"ped_history": np.zeros((2, 8, 3))}, r"ped_history must have shape \(n, 8, 2\).*\(2, 8, 3\)"),
    ({"ped_history": np.zeros((3, 7, 2))}, r"ped_history .*\(3, 7, 2\)"),
    ({"ped_history": np.zeros((16, 2))}, r"ped_history .*\(16, 2\)"),
    ({"ped_mask": np.ones(3, bool)}, r"ped_mask must have shape \(2,\)"),
    ({"ppn_latent": np.zeros((2, 8))}, r"ppn_latent must have shape \(2, 16\) or \(4, 16\)"),
    ({"ppn_latent": np.zeros((3, 16))}, r"ppn_latent .*\(3, 16\)"),
    ({"ppn_latent": np.zeros(16)}, r"ppn_latent .*\(16,\)"),
    ({"esn_latent": np.zeros((1, 16))}, r"esn_latent must have shape \(16,\)"),
    ({"esn_latent": np.zeros(8)}, r"esn_latent .*\(8,\)"),
    ({"x0": [0.0, 0.0, 0.3]}, r"x0 must have shape \(4,"),
    ({"goal": [5.0, 1.0, 0.0]}, r"goal must have shape \(2,\)"),
    ({"max_pedestrians": 1}, r"2 pedestrians do not fit max_pedestrians=1"),
])
def test_make_problem_rejects_bad_shapes(nets, kw, match):
    pp, ep = nets
    args = {"x0": [0.0, 0.0, 0.3, 0.0], "goal": [5.0, 1.0], "ped_history": _hist(2),
            "max_pedestrians": 4}
    args.update(kw)
    x0, goal, hist = args.pop("x0"), args.pop("goal"), args.pop("ped_history")
    with pytest.raises(ValueError, match=match):
        mpc.make_problem(x0, goal, hist, pp, ep, **args)


@pytest.mark.parametrize("which", ["ppn_params", "esn_params"])
@pytest.mark.parametrize("value", [None, {"kernel": 1.0}])
def test_make_problem_rejects_missing_networks(nets, which, value):
    params = dict(zip(("ppn_params", "esn_params"), nets))
    params[which] = value
    with pytest.raises(TypeError, match=which):
        mpc.make_problem([0.0, 0.0, 0.3, 0.0], [5.0, 1.0], _hist(1), **params)


def test_make_problem_rejects_non_int_max_pedestrians(nets):
    pp, ep = nets
    for bad in ("5", 5.5, True):
        with pytest.raises(TypeError, match="max_pedestrians"):
            mpc.make_problem([0.0, 0.0, 0.3, 0.0], [5.0, 1.0], _hist(1), pp, ep,
                             max_pedestrians=bad)


def test_make_problem_under_jit_and_vmap(nets):
    """Only static shapes are checked, so make_problem traces (jit, vmap)."""
    pp, ep = nets

    def build(x0, hist):
        return mpc.make_problem(x0, jnp.array([5.0, 1.0]), hist, pp, ep, max_pedestrians=4)

    x0 = jnp.array([0.0, 0.0, 0.3, 0.0])
    hist = jnp.asarray(_hist(2))
    prob = jax.jit(build)(x0, hist)
    assert prob.ped_history.shape == (4, 8, 2)
    batch = jax.vmap(build)(jnp.stack([x0, x0 + 1]), jnp.stack([hist, hist]))
    assert batch.ped_history.shape == (2, 4, 8, 2) and batch.x0.shape == (2, 4)
    with pytest.raises(ValueError, match="ped_history"):
        jax.jit(build)(x0, jnp.zeros((4, 4, 2)))


# --------------------------------------------------------------------------- batches


def test_solve_batch_rejects_a_single_problem(nets):
    pp, ep = nets
    prob = mpc.make_problem([0.0, 0.0, 0.3, 0.0], [5.0, 1.0], _hist(1), pp, ep,
                            max_pedestrians=2)
    with pytest.raises(ValueError, match="got a single problem, use solve"):
        mpc.solve_batch(prob)


def test_stack_problems_checks_its_inputs(nets):
    pp, ep = nets
    a = mpc.make_problem([0.0, 0.0, 0.3, 0.0], [5.0, 1.0], _hist(1), pp, ep, max_pedestrians=2)
    b = mpc.make_problem([0.0, 0.0, 0.3, 0.0], [5.0, 1.0], _hist(1), pp, ep, max_pedestrians=3)
    assert mpc.stack_problems([a, a]).x0.shape == (2, 4)
    with pytest.raises(ValueError, match="max_pedestrians"):
        mpc.stack_problems([a, b])
    with pytest.raises(ValueError, match="at least one"):
        mpc.stack_problems([])
    with pytest.raises(ValueError, match="already batched"):
        mpc.stack_problems([mpc.stack_problems([a, a])])


def test_stack_problems_matches_a_plain_stack(nets):
    """Host-side stacking (distinct problems once, repeats gathered) gives what
    ``jnp.stack`` of every field gives, dtypes included, and works on traced problems."""
    pp, ep = nets
    rng = np.random.default_rng(4)
    base = [mpc.random_problem(rng, pp, ep, k, 3) for k in (0, 2, 3)]
    probs = [base[i] for i in (2, 0, 0, 1, 2, 2, 1)]
    out = mpc.stack_problems(probs)
    for name in ("x0", "goal", "ped_history", "ped_mask", "ppn_latent", "esn_latent"):
        ref = jnp.stack([getattr(p, name) for p in probs])
        got = getattr(out, name)
        assert got.dtype == ref.dtype and got.shape == ref.shape, name
        np.testing.assert_array_equal(np.asarray(got), np.asarray(ref), err_msg=name)
    traced = jax.jit(lambda x0: mpc.stack_problems(
        [base[0].replace(x0=x0)] + base[1:]).x0)
    np.testing.assert_array_equal(np.asarray(traced(base[0].x0)), np.asarray(
        jnp.stack([p.x0 for p in base])))
