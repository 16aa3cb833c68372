"""PPN/ESN networks: shapes, output parameterisation, jit/vmap/grad, shipped weights."""


import jax
import jax.numpy as jnp
import numpy as np
import pytest
from flax.core import unfreeze

from zonojax.data import Windows
from zonojax.models import (
    LATENT_DIM,
    check_subset,
    esn_arrays,
    esn_predict,
    evaluate_esn,
    evaluate_ppn,
    init_esn,
    init_ppn,
    load_card,
    load_pretrained,
    ppn_arrays,
    ppn_predict,
    predict_neighbors,
    sample_latent,
)

HOLDOUTS = ("eth", "hotel", "univ", "zara1", "zara2")
_FIXTURE_CACHE = {}


def fixture_windows() -> Windows:
    """The 64 fixed UNIV test windows whose metrics the weight cards record, read from
    $ZONOJAX_DATA (the data is never committed; CI sets the variable)."""
    if "w" not in _FIXTURE_CACHE:
        from zonojax.data import load_split

        w = load_split(None, "univ", "test").windows.with_neighbors()
        sub = w.take(check_subset(len(w)))
        k = int(sub.neighbors_mask.sum(1).max())
        _FIXTURE_CACHE["w"] = Windows(*(a[:, :k] if name.startswith("neighbors") else a
                                        for name, a in zip(Windows._fields, sub)))
    return _FIXTURE_CACHE["w"]


def _zero_last(params, module, layer):
    p = unfreeze(params)
    last = p["params"][module][layer]
    last["kernel"] = jnp.zeros_like(last["kernel"])
    last["bias"] = jnp.zeros_like(last["bias"])
    return p


_ppn = jax.jit(ppn_predict)
_esn = jax.jit(esn_predict)


def test_shapes_and_pytree():
    pp = jax.eval_shape(init_ppn, jax.random.PRNGKey(0))
    pe = jax.eval_shape(init_esn, jax.random.PRNGKey(1))
    assert set(pp["params"]) == {"E_ped", "E_end", "E_nxt", "E_latent", "D_latent", "P_future"}
    assert set(pe["params"]) == {"E_goal", "E_future", "E_nxt", "E_traj", "E_latent",
                                 "D_latent"}
    # Table I widths
    assert pp["params"]["P_future"]["dense_0"]["kernel"].shape == (50, 32)
    assert pp["params"]["E_latent"]["dense_0"]["kernel"].shape == (48, 8)
    assert pe["params"]["D_latent"]["dense_0"]["kernel"].shape == (36, 128)
    assert pe["params"]["D_latent"]["dense_3"]["kernel"].shape == (128, 70)
    zon, end = jax.eval_shape(ppn_predict, pp, jnp.zeros((3, 5, 8, 2)), jnp.zeros((3, 5, 2)),
                              jnp.zeros((3, 5, LATENT_DIM)))
    assert zon.center.shape == (3, 5, 7, 2) and zon.generators.shape == (3, 5, 7, 2, 4)
    assert end.shape == (3, 5, 2)
    ze = jax.eval_shape(esn_predict, pe, jnp.zeros((4, 2)), jnp.zeros((4, 8, 2)),
                        jnp.zeros((4, 2)), jnp.zeros((4, LATENT_DIM)))
    assert ze.center.shape == (4, 7, 2) and ze.generators.shape == (4, 7, 2, 4)


def test_output_is_residual_around_constant_velocity():
    """With the last layers zeroed, centres are the constant-velocity midpoints."""
    rng = np.random.default_rng(0)
    pp = _zero_last(load_pretrained("ppn", "univ"), "P_future", "dense_3")
    pp = _zero_last(pp, "D_latent", "dense_3")
    past = jnp.asarray(rng.normal(size=(6, 8, 2)), jnp.float32)
    v = np.asarray(past[:, -1] - past[:, -2])
    zon, end = _ppn(pp, past, jnp.ones((6, 2)), jnp.zeros((6, LATENT_DIM)))
    ref = (np.arange(7)[None, :, None] + 1.5) * v[:, None]
    np.testing.assert_allclose(zon.center, ref, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(end, 8 * v, rtol=1e-5, atol=1e-6)
    assert float(jnp.abs(zon.generators).max()) == 0.0
    pe = _zero_last(load_pretrained("esn", "univ"), "D_latent", "dense_3")
    nxt = jnp.asarray(rng.normal(size=(6, 2)), jnp.float32)
    ze = _esn(pe, jnp.ones((6, 2)), jnp.ones((6, 8, 2)), nxt, jnp.zeros((6, 16)))
    np.testing.assert_allclose(ze.center, (np.arange(7)[None, :, None] + 1.5)
                               * np.asarray(nxt)[:, None], rtol=1e-5, atol=1e-6)


def test_jit_vmap_and_no_recompile():
    pe = load_pretrained("esn", "univ")
    traces = []

    @jax.jit
    def f(goal, pts, nxt):
        traces.append(1)
        return esn_predict(pe, goal, pts, nxt, jnp.zeros(goal.shape[:-1] + (16,))).center

    rng = np.random.default_rng(0)
    g, p, n = (jnp.asarray(rng.normal(size=s), jnp.float32)
               for s in ((5, 2), (5, 8, 2), (5, 2)))
    a = f(g, p, n)
    b = f(g + 1, p, n)
    assert len(traces) == 1 and not np.allclose(a, b)
    one = jax.vmap(lambda gg, pp_, nn: f(gg[None], pp_[None], nn[None])[0])(g, p, n)
    np.testing.assert_allclose(one, a, rtol=1e-5, atol=1e-6)


def test_gradients_through_mpc_inputs():
    """d(ESN output)/d(ego step), through PPN's neighbour predictions too: finite,
    non-zero, and matching central finite differences (float64)."""
    w = fixture_windows().take(np.arange(3))
    pp, pe = load_pretrained("ppn", "univ"), load_pretrained("esn", "univ")
    with jax.enable_x64(True):
        pp64 = jax.tree_util.tree_map(lambda a: jnp.asarray(a, jnp.float64), pp)
        pe64 = jax.tree_util.tree_map(lambda a: jnp.asarray(a, jnp.float64), pe)
        nb_past = jnp.asarray(w.neighbors_past, jnp.float64)
        mask = jnp.asarray(w.neighbors_mask)
        goal = jnp.asarray(w.goal, jnp.float64)

        def out(step):
            zons, pts = predict_neighbors(pp64, nb_past, mask, step)
            ze = esn_predict(pe64, goal, pts, step, jnp.zeros((3, 16), jnp.float64))
            return jnp.sum(ze.center ** 2) + jnp.sum(ze.generators) + jnp.sum(zons.center)

        step = jnp.asarray(w.next_disp, jnp.float64)
        g = jax.jit(jax.grad(out))(step)
        assert np.all(np.isfinite(g)) and float(jnp.abs(g).min()) > 0
        eps = 1e-6
        basis = jnp.eye(6, dtype=jnp.float64).reshape(6, 3, 2) * eps
        fd = jax.jit(jax.vmap(lambda e: (out(step + e) - out(step - e)) / (2 * eps)))(basis)
        np.testing.assert_allclose(g, np.asarray(fd).reshape(3, 2), rtol=1e-4, atol=1e-6)
        # every ESN input the MPC may move gets a non-zero gradient
        pts = predict_neighbors(pp64, nb_past, mask, step)[1]
        grads = jax.jit(jax.grad(
            lambda *a: jnp.sum(esn_predict(pe64, *a, jnp.zeros((3, 16))).center),
            argnums=(0, 1, 2)))(goal, pts, step)
        for gi in grads:
            assert np.all(np.isfinite(gi)) and float(jnp.abs(gi).sum()) > 0
    # PPN w.r.t. the robot's step, float32, no NaN
    gp = jax.jit(jax.grad(lambda r: jnp.sum(ppn_predict(
        pp, jnp.asarray(w.neighbors_past[:, 0]), r, jnp.zeros((3, 16)))[0].center)))(
        jnp.asarray(w.next_disp))
    assert np.all(np.isfinite(gp)) and float(jnp.abs(gp).sum()) > 0


def test_predict_neighbors_matches_per_neighbour_loop():
    w = fixture_windows().take(np.arange(4))
    pp = load_pretrained("ppn", "univ")
    zons, pts = jax.jit(predict_neighbors)(pp, jnp.asarray(w.neighbors_past),
                                           jnp.asarray(w.neighbors_mask),
                                           jnp.asarray(w.next_disp))
    for b in range(4):
        ref = np.zeros((8, 2))
        for k in np.flatnonzero(w.neighbors_mask[b]):
            cur = w.neighbors_past[b, k, -1]
            zk, _ = _ppn(pp, jnp.asarray(w.neighbors_past[b, k] - cur),
                         jnp.asarray(w.next_disp[b]), jnp.zeros(16))
            c = np.asarray(zk.center) + cur
            np.testing.assert_allclose(zons.center[b, k], c, rtol=1e-5, atol=1e-5)
            ref += np.concatenate([cur[None], c])
        np.testing.assert_allclose(pts[b], ref, rtol=1e-5, atol=1e-4)


def test_sample_latent():
    z = sample_latent(jax.random.PRNGKey(0), (20000,), scale=1.3)
    assert z.shape == (20000, LATENT_DIM)
    np.testing.assert_allclose(np.std(np.asarray(z)), 1.3, rtol=0.02)
    assert float(jnp.abs(sample_latent(jax.random.PRNGKey(0), (3,), scale=0.0)).max()) == 0


@pytest.mark.parametrize("net", ["ppn", "esn"])
@pytest.mark.parametrize("holdout", HOLDOUTS)
def test_shipped_weights_load_without_data(net, holdout, monkeypatch):
    monkeypatch.delenv("ZONOJAX_DATA", raising=False)
    params = load_pretrained(net, holdout)
    ref = jax.eval_shape(init_ppn if net == "ppn" else init_esn, jax.random.PRNGKey(0))
    assert jax.tree_util.tree_structure(params) == jax.tree_util.tree_structure(ref)
    leaves = jax.tree_util.tree_leaves(params)
    assert all(np.all(np.isfinite(a)) for a in leaves)
    card = load_card(net, holdout)
    assert card["net"] == net and card["holdout"] == holdout and card["seed"] == 0
    assert set(card["data_files"]) == {"train", "val", "test"}
    assert all(len(h) == 64 for part in card["data_files"].values() for h in part.values())
    tm = card["test_metrics"]
    for key in ("ade", "fde", "containment", "n_samples", "best_of_20", "baselines"):
        assert key in tm
    assert card["train_seconds"] > 0


def test_shipped_univ_reproduces_recorded_metrics():
    """The cards' metrics on the fixed 64-window UNIV test subset are reproduced."""
    w = fixture_windows()
    card = load_card("esn", "univ")
    assert len(w) == card["check_subset"]["n_samples"] == 64
    assert len(check_subset(card["test_metrics"]["windows_with_neighbors"])) == 64
    pp, pe = load_pretrained("ppn", "univ"), load_pretrained("esn", "univ")
    m, _ = evaluate_esn(pe, esn_arrays(w, pp), n_samples=1)
    for key in ("ade", "fde", "containment"):
        np.testing.assert_allclose(m[key], card["check_subset"][key], rtol=2e-3, atol=2e-4)
    pcard = load_card("ppn", "univ")
    m, _ = evaluate_ppn(pp, ppn_arrays(w), n_samples=1)
    assert m["n_samples"] == pcard["check_subset"]["n_samples"] == int(w.neighbors_mask.sum())
    for key in ("ade", "fde", "containment"):
        np.testing.assert_allclose(m[key], pcard["check_subset"][key], rtol=2e-3, atol=2e-4)
    # and the headline: ESN on UNIV meets the paper's numbers, beating the baselines
    tm = card["test_metrics"]
    assert tm["ade"] <= 0.229 and tm["fde"] <= 0.52
    for b in tm["baselines"].values():
        assert tm["ade"] < b["ade"] and tm["fde"] < b["fde"]


# -- argument checks ---------------------------------------------------------------------

_PP = jax.eval_shape(init_ppn, jax.random.PRNGKey(0))
_PE = jax.eval_shape(init_esn, jax.random.PRNGKey(0))
_Z = jnp.zeros


@pytest.mark.parametrize("call, match", [
    (lambda: ppn_predict(_PP, _Z((4, 4)), _Z(2), _Z(16)),
     r"ppn_predict: past must have shape \(\.\.\., 8, 2\), got \(4, 4\)"),
    (lambda: ppn_predict(_PP, _Z((8, 2)), _Z(3), _Z(16)), r"ppn_predict: robot_next"),
    (lambda: ppn_predict(_PP, _Z((8, 2)), _Z(2), _Z(8)), r"ppn_predict: z must have"),
    (lambda: ppn_predict(_PP, _Z((3, 8, 2)), _Z((2, 2)), _Z((3, 16))),
     r"ppn_predict: the arguments must share their leading \(batch\) shape"),
    (lambda: esn_predict(_PE, _Z(2), _Z((2, 8)), _Z(2), _Z(16)),
     r"esn_predict: neighbor_points must have shape \(\.\.\., 8, 2\), got \(2, 8\)"),
    (lambda: esn_predict(_PE, _Z(3), _Z((8, 2)), _Z(2), _Z(16)), r"esn_predict: goal"),
    (lambda: esn_predict(_PE, _Z((5, 2)), _Z((5, 8, 2)), _Z((5, 2)), _Z(16)),
     r"esn_predict: the arguments must share"),
    (lambda: predict_neighbors(_PP, _Z((2, 3, 2, 8)), _Z((2, 3)), _Z((2, 2))),
     r"predict_neighbors: neighbors_past must have shape \(\.\.\., n, 8, 2\)"),
    (lambda: predict_neighbors(_PP, _Z((2, 3, 8, 2)), _Z((2, 4)), _Z((2, 2))),
     r"predict_neighbors: neighbors_mask shape \(2, 4\) does not broadcast"),
    (lambda: predict_neighbors(_PP, _Z((2, 3, 8, 2)), _Z((2, 3)), _Z((3, 2))),
     r"predict_neighbors: ego_next's batch shape \(3,\)"),
    (lambda: predict_neighbors(_PP, _Z((2, 3, 8, 2)), _Z((2, 3)), _Z((2, 2)), _Z((2, 16))),
     r"predict_neighbors: z must have shape \(2, 3, 16\)"),
])
def test_network_argument_shapes_checked(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_array_likes_accepted():
    pp = load_pretrained("ppn", "univ")
    past = np.cumsum(np.full((8, 2), 0.3), axis=0) - 2.4
    zl, el = ppn_predict(pp, past.tolist(), [0.1, 0.0], [0.0] * 16)
    za, ea = ppn_predict(pp, jnp.asarray(past, jnp.float32), jnp.array([0.1, 0.0]), _Z(16))
    np.testing.assert_allclose(zl.center, za.center)
    np.testing.assert_allclose(el, ea)
    ze = esn_predict(load_pretrained("esn", "univ"), [[1.0, 0.0]], [[[0.0, 0.0]] * 8],
                     [[0.1, 0.0]], [[0.0] * 16])
    assert ze.center.shape == (1, 7, 2)


def test_empty_batches_give_empty_outputs():
    pp = load_pretrained("ppn", "univ")
    past = np.cumsum(np.full((8, 2), 0.3), axis=0) - 2.4
    ze, _ = ppn_predict(pp, _Z((0, 8, 2)), _Z((0, 2)), _Z((0, 16)))
    assert ze.center.shape == (0, 7, 2) and ze.generators.shape == (0, 7, 2, 4)
    # an empty crowd: empty zonotopes and a zero neighbour sum, like a fully masked one
    zons, pts = predict_neighbors(pp, _Z((0, 8, 2)), _Z((0,), bool), _Z(2))
    assert zons.center.shape == (0, 7, 2) and zons.generators.shape == (0, 7, 2, 4)
    masked = predict_neighbors(pp, jnp.asarray(np.stack([past, past + 1.0])),
                               jnp.zeros(2, bool), jnp.array([0.1, 0.0]))[1]
    np.testing.assert_array_equal(pts, masked)
    assert pts.shape == (8, 2) and float(jnp.abs(pts).max()) == 0.0
    zons, pts = predict_neighbors(pp, _Z((3, 0, 8, 2)), _Z((3, 0), bool), _Z((3, 2)))
    assert zons.center.shape == (3, 0, 7, 2) and pts.shape == (3, 8, 2)


def test_sample_latent_arguments():
    assert sample_latent(jax.random.PRNGKey(0), 3).shape == (3, LATENT_DIM)
    assert sample_latent(jax.random.PRNGKey(0), [2, 1]).shape == (2, 1, LATENT_DIM)
    # concrete integer arrays, as from np.shape arithmetic
    assert sample_latent(jax.random.PRNGKey(0), np.array([3])).shape == (3, LATENT_DIM)
    assert sample_latent(jax.random.PRNGKey(0), np.array(2)).shape == (2, LATENT_DIM)
    with pytest.raises(TypeError, match=r"sample_latent: shape\[0\] must be an int"):
        sample_latent(jax.random.PRNGKey(0), np.array([1.5]))
    with pytest.raises(TypeError, match="sample_latent: shape must be an int or a tuple"):
        sample_latent(jax.random.PRNGKey(0), "3")
    with pytest.raises(TypeError, match=r"sample_latent: shape\[0\] must be an int"):
        sample_latent(jax.random.PRNGKey(0), (2.5,))


def test_unused_network_configs_are_not_exported():
    import zonojax.models as M

    assert not hasattr(M, "PPNConfig") and not hasattr(M, "ESNConfig")


def test_esn_arrays_checks_neighbor_points():
    w = fixture_windows()
    esn_arrays(w, neighbor_points=np.zeros((len(w), 8, 2)))  # the right shape passes
    for bad in ((len(w), 2, 8), (len(w), 7, 2), (len(w) - 1, 8, 2)):
        with pytest.raises(ValueError, match=r"esn_arrays: neighbor_points must have shape "
                                             rf"\({len(w)}, 8, 2\)"):
            esn_arrays(w, neighbor_points=np.zeros(bad))


def test_check_subset_bounds():
    np.testing.assert_array_equal(check_subset(10), np.arange(10))  # all, each once
    np.testing.assert_array_equal(check_subset(64), np.arange(64))
    big = check_subset(27175)
    assert len(big) == 64 and big[0] == 0 and big[-1] == 27174 and np.all(np.diff(big) > 0)
    with pytest.raises(ValueError, match="check_subset: n_windows_with_neighbors must be >= 1"):
        check_subset(0)
    with pytest.raises(ValueError, match="check_subset: size must be an int >= 1"):
        check_subset(10, 0)


def test_load_pretrained_names_a_bad_file(tmp_path):
    from flax import serialization

    from zonojax.models import weights_path

    (tmp_path / "esn").mkdir()
    (tmp_path / "ppn").mkdir()
    ppn_bytes = weights_path("ppn", "univ").read_bytes()
    (tmp_path / "esn" / "univ.msgpack").write_bytes(ppn_bytes)  # a PPN stored as ESN
    (tmp_path / "ppn" / "univ.msgpack").write_bytes(ppn_bytes[: len(ppn_bytes) // 2])
    for net in ("esn", "ppn"):
        path = tmp_path / net / "univ.msgpack"
        with pytest.raises(ValueError, match=rf"load_pretrained: {path} is not a flax msgpack "
                                             rf"of the {net.upper()} parameter tree"):
            load_pretrained(net, "univ", tmp_path)
    # right keys, wrong shapes
    p = unfreeze(load_pretrained("ppn", "univ"))
    p["params"]["E_ped"]["dense_0"]["kernel"] = np.zeros((3, 32), np.float32)
    (tmp_path / "ppn" / "univ.msgpack").write_bytes(serialization.to_bytes(p))
    with pytest.raises(ValueError, match=r"parameter shapes differ: .*E_ped.*\(3, 32\) "
                                         r"\(expected \(16, 32\)\)"):
        load_pretrained("ppn", "univ", tmp_path)


# -- weight sets: pretrained | finetuned ---------------------------------------------------

def _leaves_equal(a, b) -> bool:
    la, lb = jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b)
    return len(la) == len(lb) > 0 and all(
        np.asarray(x).shape == np.asarray(y).shape and np.array_equal(x, y)
        for x, y in zip(la, lb))


@pytest.fixture
def finetuned_root(tmp_path, monkeypatch):
    """An empty fine-tuned root in place of the package's ``weights/finetuned``."""
    import zonojax.models._pretrained as P

    root = tmp_path / "finetuned"
    monkeypatch.setattr(P, "FINETUNED_DIR", root)
    return root


def _moved(params, delta):
    return jax.tree_util.tree_map(lambda x: np.asarray(x) + np.float32(delta), params)


def test_finetuned_weights_are_read_from_the_finetuned_root(finetuned_root):
    from zonojax.models import (
        load_networks,
        save_weights,
        weight_set_root,
        weights_path,
        weights_source,
    )

    assert weight_set_root("finetuned") == finetuned_root
    esn = _moved(load_pretrained("esn", "univ"), 0.01)
    card = {"net": "esn-mpc", "holdout": "univ", "val_loss": 0.25}
    path = save_weights("esn", "univ", esn, card, finetuned_root)  # as `train esn-mpc` does
    assert path == weights_path("esn", "univ", weights="finetuned")
    got = load_pretrained("esn", "univ", weights="finetuned")
    assert _leaves_equal(got, esn)
    assert not _leaves_equal(got, load_pretrained("esn", "univ"))
    assert load_card("esn", "univ", weights="finetuned") == card
    # no PPN in the set: the pretrained PPN (and its card)
    assert weights_source("ppn", "univ", "finetuned") == "pretrained"
    assert weights_source("esn", "univ", "finetuned") == "finetuned"
    ppn = load_pretrained("ppn", "univ", weights="finetuned")
    assert _leaves_equal(ppn, load_pretrained("ppn", "univ"))
    assert load_card("ppn", "univ", weights="finetuned") == load_card("ppn", "univ")
    nets = load_networks("univ", "finetuned")
    assert _leaves_equal(nets["esn"], esn) and _leaves_equal(nets["ppn"], ppn)
    # a set with its own PPN uses it
    own = _moved(ppn, -0.02)
    save_weights("ppn", "univ", own, card, finetuned_root)
    assert weights_source("ppn", "univ", "finetuned") == "finetuned"
    assert _leaves_equal(load_pretrained("ppn", "univ", weights="finetuned"), own)
    assert _leaves_equal(load_networks("univ", "finetuned")["ppn"], own)
    # the default is unchanged: the pretrained set
    assert _leaves_equal(load_networks("univ")["esn"], load_pretrained("esn", "univ"))
    # an explicit root wins over weights
    from zonojax.models import WEIGHTS_DIR

    assert _leaves_equal(load_pretrained("esn", "univ", WEIGHTS_DIR, weights="finetuned"),
                         load_pretrained("esn", "univ"))
    assert weights_path("esn", "univ", WEIGHTS_DIR, "finetuned") == weights_path("esn", "univ")


def test_missing_finetuned_esn_names_the_file_and_the_command(finetuned_root):
    from zonojax.models import load_networks

    want = finetuned_root / "esn" / "zara1.msgpack"
    cmd = f"`zonojax train esn-mpc --holdout zara1 --out {finetuned_root}`"
    for load in (lambda: load_pretrained("esn", "zara1", weights="finetuned"),
                 lambda: load_networks("zara1", "finetuned")):
        with pytest.raises(FileNotFoundError) as err:
            load()
        msg = str(err.value)
        assert msg.startswith(f"no fine-tuned ESN weights at {want};") and cmd in msg, msg
    with pytest.raises(FileNotFoundError, match="no fine-tuned ESN weight card at "
                                                + str(want.with_suffix(".json"))):
        load_card("esn", "zara1", weights="finetuned")
    # PPN alone never fails for a missing set: it is the pretrained one
    assert _leaves_equal(load_pretrained("ppn", "zara1", weights="finetuned"),
                         load_pretrained("ppn", "zara1"))
    # with an explicit root there is no fallback and no fine-tuning hint
    with pytest.raises(FileNotFoundError, match=r"no weights at .*ppn/univ.msgpack; train "
                                                r"them with `zonojax train ppn"):
        load_pretrained("ppn", "univ", finetuned_root, weights="finetuned")


def test_unknown_weight_set_lists_the_choices(tmp_path):
    from zonojax.models import WEIGHT_SETS, load_networks, weight_set_root, weights_path

    assert WEIGHT_SETS == ("pretrained", "finetuned")
    msg = r"unknown weights 'tuned'; expected one of \('pretrained', 'finetuned'\)"
    for call in (lambda: load_pretrained("esn", "univ", weights="tuned"),
                 lambda: load_pretrained("esn", "univ", tmp_path, weights="tuned"),
                 lambda: load_card("ppn", "univ", weights="tuned"),
                 lambda: load_networks("univ", "tuned"),
                 lambda: weights_path("esn", "univ", weights="tuned"),
                 lambda: weight_set_root("tuned")):
        with pytest.raises(ValueError, match=msg):
            call()
