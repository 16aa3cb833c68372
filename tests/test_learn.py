"""zonojax.learn: planner samples against the raw annotation files, the planner loss's
implicit gradient against central differences of re-solved plans (float64), optimiser steps
that lower it, masked infeasible samples with finite gradients, the held-out scene kept out
of training (file hashes in the card), the CLI's errors.

The float64 tests share one compiled loss-and-gradient program (same config, batch size,
dtype and ``wrt``)."""

import json
import os
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from zonojax import data, learn, mpc
from zonojax.cli import main
from zonojax.learn import _workflow as W
from zonojax.mpc import _implicit as I

DATA = os.environ.get("ZONOJAX_DATA",
                      str(Path(__file__).resolve().parents[2] / "shared/data/eth_ucy"))
P = 10  # the MPC tests' pedestrian slots
B = 4  # the batch of the float64 tests
# the float64 tests' planner: tight tolerances, so that re-solved plans resolve small moves,
# and a 2-step horizon, which compiles in 60 % of the 4-step planner's time (the code is
# the same for any horizon; the 4-step one is what `zonojax train esn-mpc` runs)
CFG64 = mpc.MPCConfig(horizon=2, tol_opt=1e-9, tol_feas=1e-9, max_iter=80, inner_iter=20)
LC = learn.LossConfig()
MASKED = (mpc.INFEASIBLE, mpc.BRAKE, mpc.RECOVERY)


def _f64(tree):
    return jax.tree_util.tree_map(
        lambda a: jnp.asarray(a, jnp.float64) if jnp.issubdtype(a.dtype, jnp.floating) else a,
        tree)


# the three gradient tests share one program: both networks and the cost weights
WRT = ("esn", "ppn", "cost")


def _nets64(univ_nets):
    """The UNIV networks and the paper's cost weights in float64 (call under enable_x64)."""
    return {**_f64(univ_nets), "cost": learn.cost_params(jnp.float64)}


@pytest.fixture(scope="module", autouse=True)
def _one_blas_thread():
    """The KKT solves' LAPACK on one OpenBLAS thread (many-fold faster on a shared CPU,
    zonojax.learn._threads); restored after this module."""
    with learn.openblas_threads(1):
        yield


@pytest.fixture(scope="module")
def val_set():
    return learn.load_planner_samples(DATA, "univ", "val", max_pedestrians=P)


@pytest.fixture(scope="module")
def small(val_set):
    """``B`` fixed validation samples of the univ holdout (of 40 evenly spaced ones: three
    whose ``CFG64`` plan is SOLVED with active network rows, so the networks shape it, and
    one INFEASIBLE), their targets cut to ``CFG64``'s horizon."""
    s = val_set.samples.take(learn.val_subset(len(val_set.samples), 40)[[7, 15, 24, 30]])
    n = CFG64.horizon
    return s.replace(target=s.target[:, :n], ped_future=s.ped_future[:, :, :n])


def _blocked(samples: learn.PlannerSamples, i: int) -> learn.PlannerSamples:
    """Sample ``i`` with three standing neighbours on top of the robot (no feasible plan)."""
    hist = samples.ped_history.copy()
    mask = samples.ped_mask.copy()
    hist[i, :3] = np.array([[0.1, 0.0], [-0.1, 0.1], [0.0, -0.15]])[:, None, :]
    mask[i, :3] = True
    return samples.replace(ped_history=hist, ped_mask=mask)


def test_samples_are_the_real_people_of_the_files(val_set):
    """Recount from the raw annotation files: the robot's state from the person's last
    observed displacement, its goal the person's last position in the file, the targets
    their next 4 annotated positions, each neighbour's history and future its own."""
    s = val_set.samples
    assert s.x0.shape == (len(s), 4) and s.ped_history.shape == (len(s), P, 8, 2)
    assert s.target.shape == (len(s), 4, 2) and s.ped_future.shape == (len(s), P, 4, 2)
    assert np.all(s.ped_mask.any(axis=1))  # every sample has a neighbour
    files = data.split_files(DATA, "univ", "val")
    scenes = {f.stem: data.read_annotations(f) for f in files}
    assert tuple(f.stem for f in files) == val_set.scene_names
    assert val_set.file_hashes == {f.name: data.file_sha256(f) for f in files}
    rng = np.random.default_rng(0)
    for i in rng.choice(len(s), 25, replace=False):
        rows = scenes[val_set.scene_names[s.scene[i]]]
        frame, pid = int(s.frame[i]), int(s.ped_id[i])

        def at(ped, fr, rows=rows):
            hit = rows[(rows[:, 0] == fr) & (rows[:, 1] == ped)]
            assert len(hit) == 1
            return hit[0, 2:]

        origin = at(pid, frame)
        np.testing.assert_allclose(s.origin[i], origin, atol=1e-5)
        disp = origin - at(pid, frame - 10)
        speed = np.clip(np.linalg.norm(disp) / 0.4, -0.1, 1.0)
        np.testing.assert_allclose(s.x0[i], [0, 0, speed, np.arctan2(disp[1], disp[0])],
                                   atol=1e-5)
        own = rows[rows[:, 1] == pid]
        np.testing.assert_allclose(s.goal[i], own[np.argmax(own[:, 0]), 2:] - origin, atol=1e-4)
        for q in range(4):
            np.testing.assert_allclose(s.target[i, q], at(pid, frame + 10 * (q + 1)) - origin,
                                       atol=1e-4)
        now = rows[rows[:, 0] == frame]
        for k in np.flatnonzero(s.ped_mask[i]):
            cur = s.ped_history[i, k, -1] + origin
            match = now[np.linalg.norm(now[:, 2:] - cur, axis=1) < 1e-4]
            assert len(match) == 1 and match[0, 1] != pid
            assert np.linalg.norm(cur - origin) <= 4.0 + 1e-5  # the sensing radius
            nb = int(match[0, 1])
            for t in range(8):
                np.testing.assert_allclose(s.ped_history[i, k, t] + origin,
                                           at(nb, frame - 10 * (7 - t)), atol=1e-4)
            for q in range(4):
                np.testing.assert_allclose(s.ped_future[i, k, q] + origin,
                                           at(nb, frame + 10 * (q + 1)), atol=1e-4)
        assert not np.any(s.ped_history[i, ~s.ped_mask[i]])  # padded slots are zeros


def test_equilibrated_solve_keeps_zero_columns_finite():
    """A KKT matrix with an all-zero column (an active row that depends only on an input
    held at its bound): the minimum-norm solution, finite in both modes (the row and column
    scaling used to overflow to inf there and return NaN)."""
    rng = np.random.default_rng(1)
    a = rng.normal(size=(6, 6))
    a[:, 4] = 0.0
    a[4, :] = 0.0
    b = rng.normal(size=6)
    x = np.asarray(I._equilibrated_solve(jnp.asarray(a, jnp.float32), jnp.asarray(b, jnp.float32)))
    ref = np.linalg.lstsq(a, b, rcond=None)[0]
    np.testing.assert_allclose(x, ref, rtol=1e-3, atol=1e-3)
    _, vjp = jax.vjp(lambda v: I._equilibrated_solve(jnp.asarray(a, jnp.float32), v),
                     jnp.zeros(6, jnp.float32))
    assert np.all(np.isfinite(np.asarray(vjp(jnp.zeros(6, jnp.float32))[0])))


@pytest.mark.slow
def test_loss_gradient_matches_central_differences(small, univ_nets):
    """The batched gradient w.r.t. ESN, PPN and the cost weights along random directions
    against central differences of the loss with re-solved plans (float64; ``h`` small
    enough that no sample changes its active set or status)."""
    with jax.enable_x64(True):
        n64 = _nets64(univ_nets)
        batch = learn.as_batch(small, jnp.float64)
        (loss, aux), grad = learn.planner_loss_and_grad(n64, batch, CFG64, LC, WRT)
        valid = np.asarray(aux.valid)
        assert valid.sum() >= 2
        for leaf in jax.tree_util.tree_leaves(grad):
            assert np.all(np.isfinite(np.asarray(leaf)))
        keys = iter(jax.random.split(jax.random.PRNGKey(3), 200))
        checked = 0
        for which in (("esn",), ("esn",), ("ppn",), ("cost",)):
            direction = {}
            for k in n64:
                leaves, tdef = jax.tree_util.tree_flatten(n64[k])
                direction[k] = jax.tree_util.tree_unflatten(tdef, [
                    jax.random.normal(next(keys), a.shape, a.dtype) if k in which
                    else jnp.zeros_like(a) for a in leaves])
            along = sum(float(jnp.vdot(g, d)) for k in grad
                        for g, d in zip(jax.tree_util.tree_leaves(grad[k]),
                                        jax.tree_util.tree_leaves(direction[k])))
            # larger steps along the networks change some samples' active sets; along the
            # cost weights (order 1, a small slope) 1e-5 is in the solver's noise
            h = 1e-3 if which == ("cost",) else 1e-5

            def at(eps, direction=direction):
                moved = jax.tree_util.tree_map(lambda x, t: x + eps * t, n64, direction)
                (lv, ax), _ = learn.planner_loss_and_grad(moved, batch, CFG64, LC, WRT)
                np.testing.assert_array_equal(np.asarray(ax.valid), valid)
                return float(lv)

            fd = (at(h) - at(-h)) / (2 * h)
            np.testing.assert_allclose(along, fd, rtol=1e-3, atol=1e-6)
            checked += abs(fd) > 1e-3
            if which == ("cost",):  # the weights reach the problems (sample_problems)
                assert abs(fd) > 1e-3
        assert checked >= 3  # the directions do move the loss
        # the batch loss is the mean of the unmasked samples' terms (a recount)
        per = np.asarray(aux.ade) + LC.clearance_weight * np.asarray(aux.hinge)
        np.testing.assert_allclose(float(loss), per[valid].mean(), rtol=1e-12)


@pytest.mark.slow
def test_infeasible_samples_are_masked_counted_and_give_finite_gradients(small, univ_nets):
    """A sample with the crowd on the robot ends INFEASIBLE: it is left out of the mean and
    counted (recounted from the statuses of plain ``mpc.solve``), every gradient entry is
    finite; a batch of such samples only has loss 0 and a gradient of exact zeros."""
    with jax.enable_x64(True):
        n64 = _nets64(univ_nets)
        blocked = _blocked(small, 1)
        batch = learn.as_batch(blocked, jnp.float64)
        (loss, aux), grad = learn.planner_loss_and_grad(n64, batch, CFG64, LC, WRT)
        status = np.array([int(mpc.solve(learn.sample_problems(n64, jax.tree_util.tree_map(
            lambda a, i=i: a[i], batch)), CFG64).status) for i in range(B)])
        np.testing.assert_array_equal(np.asarray(aux.status), status)
        assert status[1] == mpc.INFEASIBLE
        masked = np.isin(status, MASKED)
        assert int(aux.n_masked) == masked.sum() and int(aux.n_valid) == B - masked.sum()
        np.testing.assert_array_equal(np.asarray(aux.valid), ~masked)
        for leaf in jax.tree_util.tree_leaves(grad):
            assert np.all(np.isfinite(np.asarray(leaf)))
        per = np.asarray(aux.loss)
        np.testing.assert_allclose(float(loss), per[~masked].mean(), rtol=1e-12)
        # every sample blocked: zero loss, zero (finite) gradient, all counted
        allb = blocked
        for i in range(B):
            allb = _blocked(allb, i)
        (l0, a0), g0 = learn.planner_loss_and_grad(n64, learn.as_batch(allb, jnp.float64),
                                                   CFG64, LC, WRT)
        assert int(a0.n_masked) == B and float(l0) == 0.0
        for leaf in jax.tree_util.tree_leaves(g0):
            np.testing.assert_array_equal(np.asarray(leaf), 0.0)


@pytest.mark.slow
def test_a_few_adam_steps_lower_the_loss_on_a_fixed_batch(small, univ_nets):
    """Five Adam steps on one fixed batch (the batch is the whole training set) lower its
    loss, re-evaluated independently before and after; the run is deterministic; the cost
    weights move and stay non-negative."""
    with jax.enable_x64(True):
        n64 = _nets64(univ_nets)
        cfg = learn.PlannerTrainConfig(steps=5, batch_size=B, lr=3e-4, seed=0, train_ppn=True,
                                       train_cost=True, loss=LC)
        assert cfg.wrt == WRT
        res = learn.train_planner(small, n64, CFG64, cfg, log=None)
        again = learn.train_planner(small, n64, CFG64, cfg, log=None)
        np.testing.assert_array_equal(res.losses, again.losses)

        def loss_of(nn):
            (lv, _), _ = learn.planner_loss_and_grad(nn, learn.as_batch(small, jnp.float64),
                                                     CFG64, LC, WRT)
            return float(lv)

        before, after = loss_of(n64), loss_of(res.nets)
        assert res.losses.shape == (5,) and np.all(np.isfinite(res.losses))
        np.testing.assert_allclose(res.losses[0], before, rtol=1e-9)  # step 1 saw this batch
        assert after < before - 1e-3
        moved = {k: float(res.nets["cost"][k]) - float(n64["cost"][k]) for k in n64["cost"]}
        assert any(abs(v) > 1e-5 for v in moved.values()), moved
        assert float(res.nets["cost"]["w_pos"]) >= 0 and float(res.nets["cost"]["w_heading"]) >= 0
        assert res.seconds_per_step > 0 and res.train_seconds > 0


def test_heldout_scene_never_in_training(tmp_path, monkeypatch, univ_nets):
    """The job reads only the other scenes: the card's training and validation file hashes
    are disjoint from the held-out test files' (hashed here independently), the samples the
    trainer receives index only those files, and a held-out file smuggled into the training
    data is refused."""
    seen = {}

    def fake_train(train, nets_, mpc_config, config, val, log=None):
        seen["train"], seen["val"] = train, val
        return learn.PlannerTrainResult(nets_, np.zeros(config.steps), np.zeros(config.steps, int),
                                        np.zeros(config.steps), [], 0.0, 0.0, 0.0)

    monkeypatch.setattr(W, "train_planner", fake_train)
    for holdout in ("univ", "zara1"):
        out = tmp_path / holdout
        _, card, paths = learn.train_esn_mpc(holdout, DATA, steps=2, batch_size=4, out=out,
                                             log=None)
        test_hashes = {data.file_sha256(f) for f in data.split_files(DATA, holdout, "test")}
        test_stems = [f.stem for f in data.split_files(DATA, holdout, "test")]
        assert set(card["heldout_test_files"].values()) == test_hashes
        for part in ("train", "val"):
            files = data.split_files(DATA, holdout, part)
            assert card["data_files"][part] == {f.name: data.file_sha256(f) for f in files}
            assert not test_hashes & set(card["data_files"][part].values())
            assert not [n for n in card["data_files"][part] for s in test_stems
                        if n.startswith(s)]
        assert set(card["train_scenes"]) == {Path(n).stem for n in card["data_files"]["train"]}
        assert not set(card["train_scenes"]) & set(test_stems)
        assert len(seen["train"]) == card["n_train"] and seen["train"].scene.max() < len(
            card["train_scenes"])
        # the card and the (here unchanged) weights land under --out, not the package
        assert paths == [out / "esn" / f"{holdout}.msgpack"]
        assert json.loads((out / "esn" / f"{holdout}.json").read_text())["holdout"] == holdout
    bad = learn.load_planner_samples(DATA, "univ", "test", max_pedestrians=P)
    test_files = {f.name: data.file_sha256(f) for f in data.split_files(DATA, "univ", "test")}
    with pytest.raises(ValueError, match="held-out scene"):
        learn.check_holdout_excluded([bad], test_files)


def test_cli_errors(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        main(["train", "esn-mpc", "--holdout", "mars"])
    assert e.value.code == 2
    assert "invalid choice: 'mars'" in capsys.readouterr().err
    missing = tmp_path / "nowhere"
    rc = main(["train", "esn-mpc", "--holdout", "univ", "--data-dir", str(missing),
               "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 2 and "does not exist" in err and str(missing) in err
    (tmp_path / "empty").mkdir()
    rc = main(["train", "esn-mpc", "--holdout", "univ", "--data-dir", str(tmp_path / "empty")])
    assert rc == 2 and "missing folder" in capsys.readouterr().err
    rc = main(["train", "esn-mpc", "--holdout", "univ", "--lr", "0"])
    assert rc == 2 and "--lr must be > 0" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["train", "esn-mpc", "--holdout", "univ", "--steps", "-1"])
    assert "must be >= 0" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()
    with pytest.raises(ValueError, match="unknown planner"):
        learn.planner_config("fast")
    with pytest.raises(ValueError, match="wrt must name"):
        learn.planner_loss_and_grad({}, None, CFG64, LC, ("sgan",))
    with pytest.raises(ValueError, match="no 'cost' entry"):
        learn.planner_loss_and_grad({}, None, CFG64, LC, ("cost",))
    with pytest.raises(TypeError, match="unknown cost weight"):
        learn.cost_params(w_goal=1.0)
    with pytest.raises(ValueError, match="w_pos must be a finite number >= 0"):
        learn.cost_params(w_pos=-1.0)
