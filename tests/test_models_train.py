"""Samples, training, evaluation and the train/eval CLI of zonojax.models."""

import json
import shutil

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from test_models_nets import fixture_windows

from zonojax.cli import main
from zonojax.models import (
    TrainConfig,
    baseline_cv,
    baseline_straight_to_goal,
    esn_arrays,
    evaluate_esn,
    load_pretrained,
    loss_fn,
    ppn_arrays,
    train,
    trajectory_metrics,
    weights_path,
)
from zonojax.models._train import rotate_batch
from zonojax.models.losses import LossWeights, l_ade, l_contain, midpoints
from zonojax.zonotope import Zonotope


def test_ppn_samples_definition():
    w = fixture_windows()
    d = ppn_arrays(w)
    assert len(d["past"]) == int(w.neighbors_mask.sum())
    np.testing.assert_array_equal(d["past"][:, -1], 0.0)
    i = 5
    b, k = d["window"][i], d["slot"][i]
    cur = w.neighbors_past[b, k, -1]
    np.testing.assert_allclose(d["future"][i], w.neighbors_future[b, k] - cur, atol=1e-6)
    np.testing.assert_allclose(d["robot_next"][i], w.future[b, 0], atol=1e-6)


def test_esn_samples_use_ppn_and_keep_windows_with_neighbours():
    w = fixture_windows()
    mask = w.neighbors_mask.copy()
    mask[0] = False  # window 0 loses its neighbours: no longer an ESN sample
    w = type(w)(**{**w._asdict(), "neighbors_mask": mask})
    d = esn_arrays(w, load_pretrained("ppn", "univ"))
    assert len(d["goal"]) == len(w) - 1 and d["window"][0] == 1
    np.testing.assert_allclose(d["ego_next"], w.next_disp[1:], atol=1e-6)
    # the neighbour points start with the sum of the neighbours' current positions
    cur = (w.neighbors_past[1:, :, -1] * mask[1:, :, None]).sum(1)
    np.testing.assert_allclose(d["neighbor_points"][:, 0], cur, rtol=1e-5, atol=1e-4)
    with pytest.raises(ValueError):
        esn_arrays(w)


def test_rotation_augmentation_is_a_rotation():
    rng = np.random.default_rng(0)
    batch = {"a": jnp.asarray(rng.normal(size=(4, 8, 2)), jnp.float32),
             "b": jnp.asarray(rng.normal(size=(4, 2)), jnp.float32)}
    ang = jnp.asarray(rng.uniform(0, 6.3, 4), jnp.float32)
    r = rotate_batch(batch, ang)
    np.testing.assert_allclose(jnp.linalg.norm(r["a"], axis=-1),
                               jnp.linalg.norm(batch["a"], axis=-1), rtol=1e-5)
    back = rotate_batch(r, -ang)
    np.testing.assert_allclose(back["b"], batch["b"], atol=1e-5)
    np.testing.assert_allclose(rotate_batch({"x": jnp.array([[1.0, 0.0]])},
                                            jnp.array([np.pi / 2]))["x"], [[0.0, 1.0]],
                               atol=1e-6)
    # the losses do not depend on the frame: rotate a zonotope and its ground truth
    c, g = batch["a"][:, :7], jnp.asarray(rng.normal(size=(4, 7, 2, 4)), jnp.float32)
    t = jnp.asarray(rng.normal(size=(4, 8, 2)), jnp.float32)
    rot = rotate_batch({"c": c, "t": t, "g": jnp.swapaxes(g, -1, -2)}, ang)
    z0, z1 = Zonotope(c, g), Zonotope(rot["c"], jnp.swapaxes(rot["g"], -1, -2))
    for fn in (l_ade, l_contain):
        np.testing.assert_allclose(fn(z0, midpoints(t)), fn(z1, midpoints(rot["t"])),
                                   rtol=1e-4, atol=1e-5)


def _fixture_esn():
    d = esn_arrays(fixture_windows(), load_pretrained("ppn", "univ"))
    return {k: d[k] for k in ("goal", "neighbor_points", "ego_next", "future")}


SHORT = TrainConfig(net="esn", epochs=12, batch_size=16, lr=3e-3, seed=0,
                    weights=LossWeights(contain=1.0), prior_mean_weight=1.0)


@pytest.mark.slow
def test_short_training_lowers_loss_and_is_deterministic():
    data = _fixture_esn()
    key = jax.random.PRNGKey(7)
    batch = {k: jnp.asarray(v) for k, v in data.items()}
    res = train(data, data, SHORT, log=None)
    res_again = train(data, data, SHORT, log=None)
    from zonojax.models import init_esn
    init = jax.jit(init_esn)(jax.random.split(jax.random.PRNGKey(0))[0])
    lf = jax.jit(loss_fn, static_argnums=(0, 4, 5))
    before = float(lf("esn", init, batch, key, SHORT.weights, 1.0)[0])
    after = float(lf("esn", res.params, batch, key, SHORT.weights, 1.0)[0])
    assert after < 0.8 * before
    assert len(res.history) == 12 and res.history[-1]["loss"] < res.history[0]["loss"]
    assert 1 <= res.best_epoch <= 12
    # same seed: bit-identical parameters
    for a, b in zip(jax.tree_util.tree_leaves(res.params),
                    jax.tree_util.tree_leaves(res_again.params)):
        np.testing.assert_array_equal(a, b)
    # the seed is what fixes them: another seed starts elsewhere
    other = jax.jit(init_esn)(jax.random.split(jax.random.PRNGKey(1))[0])
    flat = lambda p: np.concatenate([np.ravel(a) for a in jax.tree_util.tree_leaves(p)])
    assert not np.allclose(flat(other), flat(init))


def test_baselines_closed_form():
    v = np.array([[0.4, 0.0], [0.0, -0.2]])
    c = baseline_cv(v)
    np.testing.assert_allclose(c[0, :, 0], 0.4 * (np.arange(7) + 1.5))
    np.testing.assert_allclose(c[1, :, 1], -0.2 * (np.arange(7) + 1.5))
    # straight to a goal 1 m ahead at 0.3 m/step: waypoints .3 .6 .9 1 1 ...
    s = baseline_straight_to_goal(np.array([[0.0, 1.0]]), np.array([0.3]))
    wp = np.array([0.3, 0.6, 0.9, 1.0, 1.0, 1.0, 1.0, 1.0])
    np.testing.assert_allclose(s[0, :, 1], 0.5 * (wp[1:] + wp[:-1]), atol=1e-12)
    fut = np.stack([np.arange(1, 9) * 0.4, np.zeros(8)], -1)[None]
    m = trajectory_metrics(baseline_cv(np.array([[0.4, 0.0]])), fut)
    assert m["ade"] == pytest.approx(0.0, abs=1e-12) and len(m["per_horizon"]) == 7


def test_evaluate_esn_against_brute_force():
    data = _fixture_esn()
    pe = load_pretrained("esn", "univ")
    m, preds = evaluate_esn(pe, data, past=fixture_windows().past, n_samples=3)
    c, g, fut = preds["center"], preds["generators"], data["future"]
    mid = 0.5 * (fut[:, 1:] + fut[:, :-1])
    err = [[np.hypot(*(c[n, i] - mid[n, i])) for i in range(7)] for n in range(len(fut))]
    assert m["ade"] == pytest.approx(np.mean(err), rel=1e-5)
    assert m["fde"] == pytest.approx(np.mean(np.asarray(err)[:, -1]), rel=1e-5)
    # containment by the support function over many directions (independent of A, b)
    ang = np.linspace(0, 2 * np.pi, 2000, endpoint=False)
    d = np.stack([np.cos(ang), np.sin(ang)], -1)
    sep = (np.einsum("dk,nik->nid", d, mid - c)
           - np.abs(np.einsum("dk,nikj->nidj", d, g)).sum(-1)).max(-1)
    clear = np.abs(sep) > 1e-4
    inside = np.asarray(m["containment_per_horizon"])
    assert m["containment"] == pytest.approx((sep[clear] <= 0).mean(), abs=2 * (~clear).mean()
                                             + 1e-9)
    assert inside.shape == (7,)
    # area of a zonotope: 4 * sum_{i<j} |det(g_i, g_j)|
    det = np.abs(g[..., 0, :, None] * g[..., 1, None, :] - g[..., 1, :, None] * g[..., 0, None, :])
    assert m["area"] == pytest.approx(2 * det.sum((-1, -2)).mean(), rel=1e-4)
    assert m["best_of_20"]["ade"] <= m["ade"] + 1e-9 or m["best_of_20"]["k"] == 3
    assert m["n_samples"] == 64


def _write_toy_dataset(root, holdout="univ"):
    """A small ETH/UCY-format folder: pedestrians walking straight lines in pairs."""
    rng = np.random.default_rng(0)
    for part, n_groups in (("train", 6), ("val", 2), ("test", 2)):
        folder = root / holdout / part
        folder.mkdir(parents=True)
        lines = []
        pid = 0
        for gi in range(n_groups):
            t0 = 10 * rng.integers(0, 5)
            base = rng.uniform(-3, 3, 2)
            v_group = rng.uniform(0.2, 0.5, 2) * rng.choice([-1, 1], 2)
            for _ in range(2):
                pid += 1
                v = v_group + rng.uniform(-0.05, 0.05, 2)
                start = base + rng.uniform(-1, 1, 2)
                for f in range(22):
                    x, y = start + f * v
                    lines.append(f"{t0 + 10 * (f + 30 * gi)}\t{pid}\t{x:.3f}\t{y:.3f}")
        (folder / f"toy_{part}.txt").write_text("\n".join(lines) + "\n")


@pytest.mark.slow
def test_cli_train_and_eval_end_to_end(tmp_path, capsys):
    _write_toy_dataset(tmp_path / "data")
    out = tmp_path / "weights"
    (out / "ppn").mkdir(parents=True)
    for ext in (".msgpack", ".json"):  # ESN trains on the shipped PPN's predictions
        shutil.copy(weights_path("ppn", "univ").with_suffix(ext), out / "ppn" / f"univ{ext}")
    assert main(["train", "esn", "--holdout", "univ", "--data-dir", str(tmp_path / "data"),
                 "--epochs", "2", "--batch-size", "16", "--out-dir", str(out)]) == 0
    assert (out / "esn" / "univ.msgpack").is_file() and (out / "ppn" / "univ.json").is_file()
    js, dump = tmp_path / "m.json", tmp_path / "p.npz"
    assert main(["eval", "esn", "--holdout", "univ", "--data-dir", str(tmp_path / "data"),
                 "--weights-dir", str(out), "--json", str(js), "--dump", str(dump),
                 "--samples", "2"]) == 0
    m = json.loads(js.read_text())
    for key in ("ade", "fde", "containment", "n_samples"):
        assert key in m
    assert set(m["best_of_20"]) >= {"ade", "fde"}
    assert m["n_samples"] > 0 and m["best_of_20"]["k"] == 2
    p = np.load(dump)
    assert p["center"].shape == (m["n_samples"], 7, 2)
    assert p["generators"].shape == (m["n_samples"], 7, 2, 4)
    assert p["future"].shape == (m["n_samples"], 8, 2)
    assert "cv_next" in capsys.readouterr().out
    # a clear error for a missing data folder
    assert main(["eval", "ppn", "--holdout", "univ", "--data-dir",
                 str(tmp_path / "nope"), "--weights-dir", str(out)]) == 2


# -- argument checks ---------------------------------------------------------------------

def _synthetic_esn(n, seed=0):
    rng = np.random.default_rng(seed)
    fut = np.cumsum(rng.normal(0.4, 0.1, (n, 8, 2)), axis=1).astype(np.float32)
    return {"goal": fut[:, -1] * 1.5, "neighbor_points": rng.normal(size=(n, 8, 2)),
            "ego_next": fut[:, 0], "future": fut}


_TR, _VA = _synthetic_esn(64), _synthetic_esn(32, 1)
_TINY = TrainConfig(epochs=1, batch_size=32)


@pytest.mark.parametrize("kwargs, err, match", [
    ({"scale_range": (1.2, 0.8, 3.0)}, TypeError, "TrainConfig: scale_range must be a pair"),
    ({"scale_range": (1.2, 0.8)}, ValueError, "TrainConfig: scale_range must be .* low <= high"),
    ({"scale_range": (0.0, 1.0)}, ValueError, "TrainConfig: scale_range must be .* 0 < low"),
    ({"epochs": 2.5}, TypeError, "TrainConfig: epochs must be an int"),
    ({"batch_size": 0}, ValueError, "TrainConfig: batch_size must be an int >= 1"),
    ({"seed": 1.5}, TypeError, "TrainConfig: seed must be an int"),
    ({"lr": -1.0}, ValueError, "TrainConfig: lr must be a finite number > 0"),
    ({"lr": float("nan")}, ValueError, "TrainConfig: lr"),
    ({"clip": 0}, ValueError, "TrainConfig: clip must be a finite number > 0"),
    ({"lr_final_ratio": -0.1}, ValueError, "TrainConfig: lr_final_ratio"),
    ({"prior_mean_weight": "1"}, TypeError, "TrainConfig: prior_mean_weight"),
    ({"rotate": "yes"}, TypeError, "TrainConfig: rotate must be a bool"),
    ({"net": "cnn"}, ValueError, "TrainConfig: net must be one of"),
    ({"weights": 1.0}, TypeError, "TrainConfig: weights must be a LossWeights"),
])
def test_train_config_checked(kwargs, err, match):
    with pytest.raises(err, match=match):
        TrainConfig(**kwargs)


def test_train_config_coerced_and_cards_pass():
    from zonojax.models import default_config, load_card

    c = TrainConfig(scale_range=[0.8, 1.2])
    assert c.scale_range == (0.8, 1.2) and isinstance(c.scale_range, tuple)
    hash(c)  # a static jit / lru_cache key
    for net in ("ppn", "esn"):  # every shipped card's recorded config is a valid config
        for holdout in ("eth", "hotel", "univ", "zara1", "zara2"):
            assert TrainConfig(**load_card(net, holdout)["config"]) == default_config(net)


@pytest.mark.parametrize("tr, va, match", [
    ({**_TR, "goal": _TR["goal"][:10]}, _VA,
     r"train_data\['goal'\] has 10 rows, the other arrays 64"),
    (_TR, {**_VA, "future": _VA["future"][:, :7]},
     r"val_data\['future'\] must have shape \(N, 8, 2\), got \(32, 7, 2\)"),
    ({**_TR, "neighbor_points": np.swapaxes(_TR["neighbor_points"], 1, 2)}, _VA,
     r"train_data\['neighbor_points'\] must have shape \(N, 8, 2\)"),
    ({**_TR, "goal": _TR["goal"] * np.nan}, _VA,
     r"train_data\['goal'\] has 64 sample\(s\) with NaN or inf \(first: row 0\)"),
    (_TR, {**_VA, "future": np.where(np.arange(32)[:, None, None] == 5, np.inf, _VA["future"])},
     r"val_data\['future'\] has 1 sample\(s\) with NaN or inf \(first: row 5\)"),
])
def test_train_rejects_bad_samples(tr, va, match):
    with pytest.raises(ValueError, match=match):
        train(tr, va, _TINY, log=None)


def test_executable_cache_key_holds_the_input_shapes():
    from zonojax.models._train import _avals

    a = {"goal": jnp.zeros((10, 2)), "future": jnp.zeros((10, 8, 2))}
    assert _avals(a) == _avals({k: v + 1 for k, v in a.items()})
    assert _avals(a) != _avals({**a, "goal": jnp.zeros((64, 2))})
    assert _avals(a) != _avals({**a, "goal": jnp.zeros((10, 2), jnp.float16)})


def test_train_after_a_rejected_call_and_no_finite_epoch_raises():
    """The audit's sequence: a call with a short ``goal`` (rejected now; it used to train on
    clamped gathers and leave a cached executable of the wrong shapes), then a correct one;
    then parameters that give no finite validation score raise instead of being returned."""
    with pytest.raises(ValueError, match="train_data"):
        train({**_TR, "goal": _TR["goal"][:10]}, _VA, _TINY, log=None)
    res = train(_TR, _VA, _TINY, log=None)
    assert res.best_epoch == 1 and np.isfinite(res.best_val["ade"])
    nan_init = jax.tree_util.tree_map(lambda a: a * np.nan, res.params)
    with pytest.raises(ValueError, match="no epoch of 1 gave a finite validation score"):
        train(_TR, _VA, _TINY, log=None, init_params=nan_init)
