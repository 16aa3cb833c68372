"""Our Social-GAN: shapes, pooling against a brute-force reference, masks, reactivity to the
robot, a short training run on real data, and the shipped weights' recorded accuracy."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from zonojax.sim import crowds
from zonojax.sim.crowds import _sgan  # internals: the encoder of the pooling reference
from zonojax.sim.crowds import sgan as sg

DATA = "/work/shared/data/eth_ucy"
CFG = sg.SGANConfig()
# every holdout whose weights ship with the package (univ always does)
SHIPPED = sorted(p.stem for p in sg.WEIGHTS_DIR.glob("*.json"))
# Gupta et al. 2018, Table 1, SGAN-20V-20 ADE / FDE (m), typed in independently of the CLI
PAPER_20V_20 = {"eth": [0.81, 1.52], "hotel": [0.72, 1.61], "univ": [0.60, 1.26],
                "zara1": [0.34, 0.69], "zara2": [0.42, 0.84]}


@pytest.fixture(scope="module")
def random_params():
    return crowds.SGANParams(crowds.init_sgan(jax.random.key(0), CFG)[0], CFG)


@pytest.fixture(scope="module")
def shipped():
    return crowds.load_sgan("univ")


def _obs(n, seed=0):
    rng = np.random.default_rng(seed)
    start = rng.uniform(0, 8, (n, 2))
    vel = rng.normal(0, 0.5, (n, 2)) + np.array([0.8, 0.0])
    t = np.arange(8)[:, None, None] * 0.4
    return jnp.asarray(start[None] + t * vel[None], jnp.float32)  # (8, n, 2)


def test_generator_discriminator_shapes(random_params):
    gv = random_params.generator
    _, dv = crowds.init_sgan(jax.random.key(0), CFG)
    obs = _obs(5)
    mask = jnp.ones(5, bool)

    @jax.jit
    def run(obs, key):
        rel = crowds.Generator(CFG).apply(gv, obs, mask, jnp.zeros((5, CFG.noise_dim)))
        fut = crowds.generate(random_params, obs, mask, key)
        logits = crowds.Discriminator(CFG).apply(dv, jnp.concatenate([obs, fut], 0))
        return rel, fut, logits

    rel, fut, logits = run(obs, jax.random.key(0))
    assert rel.shape == (CFG.pred_len, 5, 2)
    assert fut.shape == (12, 5, 2) and np.isfinite(np.asarray(fut)).all()
    assert logits.shape == (5,)
    # future = last observed + cumulative predicted displacements (noise z = 0 vs sampled)
    assert not np.allclose(np.asarray(fut), np.asarray(obs[-1] + jnp.cumsum(rel, 0)))


def test_pooling_matches_brute_force(random_params):
    """Context vector against a plain numpy loop over agent pairs with the same weights."""
    gv = random_params.generator
    p = jax.tree.map(np.asarray, gv["params"])
    obs = _obs(4, seed=3)
    mask = np.array([True, True, False, True])
    ctx = np.asarray(crowds.Generator(CFG).apply(gv, obs, jnp.asarray(mask),
                                                 method=crowds.Generator.context))
    h = np.asarray(_sgan._Encoder(CFG.embed_dim, CFG.enc_h).apply(
        {"params": gv["params"]["encoder"]}, _sgan._rel(obs)))
    relu = lambda x: np.maximum(x, 0)
    dense = lambda x, q: x @ q["kernel"] + q["bias"]
    last = np.asarray(obs[-1])
    for i in range(4):
        if not mask[i]:
            continue
        best = np.full(CFG.bottleneck, -np.inf)
        for j in range(4):
            if mask[j]:
                e = dense(last[j] - last[i], p["pool_embed"])
                m = relu(dense(relu(dense(np.concatenate([e, h[j]]), p["pool_1"])), p["pool_2"]))
                best = np.maximum(best, m)
        c = relu(dense(relu(dense(np.concatenate([h[i], best]), p["ctx_1"])), p["ctx_2"]))
        np.testing.assert_allclose(ctx[i], c, rtol=1e-4, atol=1e-5)


def _state(n_real, n_slots, seed=0):
    obs = np.asarray(_obs(n_slots, seed))
    return crowds.init(np.swapaxes(obs, 0, 1), jnp.arange(n_slots) < n_real)


def _robot(pos, vel=(0.0, 0.0)):
    t = np.arange(-7, 1)[:, None] * 0.4
    return jnp.asarray(np.asarray(pos) + t * np.asarray(vel), jnp.float32)


def test_sgan_step_masks_jit_vmap(random_params):
    st = _state(4, 6)
    moved = st.replace(history=st.history.at[4:].add(1.5))  # masked slots elsewhere
    f = jax.jit(crowds.step)
    robot = _robot((20.0, 20.0))
    a = f(random_params, st, robot, jax.random.key(0))
    b = f(random_params, moved, robot, jax.random.key(0))
    np.testing.assert_allclose(a.positions[:4], b.positions[:4], atol=1e-6)  # no influence
    np.testing.assert_array_equal(a.positions[4:], st.positions[4:])  # never move
    n_compiled = f._cache_size()
    f(random_params, a, robot, jax.random.key(1))
    assert f._cache_size() == n_compiled
    batch = jax.tree.map(lambda x: jnp.stack([x] * 3), st)
    out = jax.jit(jax.vmap(crowds.step, (None, 0, None, 0)))(
        random_params, batch, robot, jax.random.split(jax.random.key(2), 3))
    assert out.history.shape == (3, 6, 8, 2) and np.isfinite(np.asarray(out.history)).all()
    g = jax.jit(jax.grad(lambda r: jnp.sum(crowds.step(random_params, st, r,
                                                       jax.random.key(0)).positions)))(robot)
    assert np.isfinite(np.asarray(g)).all()


def test_sgan_pedestrian_reacts_to_robot_in_its_way(shipped):
    """Same noise; the robot far away vs standing 0.8 m ahead of pedestrian 0."""
    hist = np.stack([np.stack([[0.4 * 1.2 * t, 0.0] for t in range(8)])])  # walking +x
    st = crowds.init(hist)
    x0 = np.asarray(st.positions[0])
    key = jax.random.key(7)
    f = jax.jit(crowds.step)
    free = f(shipped, st, _robot((30.0, 30.0)), key)
    blocked = f(shipped, st, _robot(x0 + np.array([0.8, 0.0])), key)
    d = float(jnp.linalg.norm(free.positions[0] - blocked.positions[0]))
    assert d > 0.02, d
    # and the robot's influence fades with distance: far away is the same as farther away
    farther = f(shipped, st, _robot((60.0, 60.0)), key)
    assert float(jnp.linalg.norm(free.positions[0] - farther.positions[0])) < d


@pytest.mark.parametrize("kw,err,match", [
    ({"embed_dim": 0}, ValueError, "embed_dim must be an int >= 1"),
    ({"noise_dim": 40}, ValueError, "noise_dim must be < dec_h"),
    ({"noise_dim": 32}, ValueError, "noise_dim must be < dec_h"),
    ({"noise_dim": -1}, ValueError, "noise_dim must be an int >= 0"),
    ({"obs_len": -1}, ValueError, "obs_len must be an int >= 2"),
    ({"obs_len": 1}, ValueError, "obs_len must be an int >= 2"),
    ({"pred_len": 0}, ValueError, "pred_len"),
    ({"enc_h": 2.0}, TypeError, "enc_h must be an int"),
    ({"bottleneck": 0}, ValueError, "bottleneck"),
    ({"best_k": 0}, ValueError, "best_k"),
    ({"batch_size": 0}, ValueError, "batch_size"),
    ({"iterations": -1}, ValueError, "iterations"),
    ({"lr": 0.0}, ValueError, "lr must be a finite number > 0"),
    ({"clip": float("nan")}, ValueError, "clip"),
    ({"l2_weight": -1.0}, ValueError, "l2_weight"),
])
def test_sgan_config_is_validated(kw, err, match):
    with pytest.raises(err, match="SGANConfig: " + match):
        sg.SGANConfig(**kw)


def test_every_shipped_card_config_passes_the_checks():
    for holdout in SHIPPED:
        assert sg.SGANConfig(**sg.load_card(holdout)["config"]).obs_len == 8


@pytest.mark.parametrize("obs,mask,steps,match", [
    (np.zeros((1, 3, 2)), np.ones(3, bool), None, r"obs must have shape .*\(8, N, 2\).*\(1, 3, 2\)"),
    (np.zeros((3, 8, 2)), np.ones(3, bool), None, r"obs must .* time first, got \(3, 8, 2\)"),
    (np.zeros((8, 3)), np.ones(3, bool), None, r"obs must have shape"),
    (np.zeros((8, 3, 2)), np.ones(4, bool), None, r"mask must have shape \(N,\) = \(3,\)"),
    (np.zeros((8, 3, 2)), np.ones(3, bool), -1, r"steps must be an int >= 1"),
    (np.zeros((8, 3, 2)), np.ones(3, bool), 0, r"steps must be an int >= 1"),
])
def test_generate_checks_static_shapes(obs, mask, steps, match):
    params = crowds.SGANParams({}, CFG)  # the checks come before any network call
    with pytest.raises(ValueError, match="generate: " + match):
        crowds.generate(params, obs, mask, jax.random.key(0), steps=steps)


def test_generate_accepts_lists_and_sgan_step_wants_one_scene(random_params):
    obs = _obs(3)
    a = crowds.generate(random_params, obs, jnp.ones(3, bool), jax.random.key(0), steps=1)
    b = crowds.generate(random_params, np.asarray(obs).tolist(), [True] * 3,
                        jax.random.key(0), steps=1)
    np.testing.assert_allclose(a, b, atol=1e-6)
    batch = jax.tree.map(lambda x: jnp.stack([x, x]), _state(2, 3))
    with pytest.raises(ValueError, match="sgan_step: state must be one scene.*jax.vmap"):
        crowds.step(random_params, batch, _robot((20.0, 20.0)), jax.random.key(0))
    short = crowds.SGANParams({}, sg.SGANConfig(obs_len=4))
    with pytest.raises(ValueError, match="sgan_step: params.config.obs_len must be 8"):
        crowds.step(short, _state(2, 3), _robot((20.0, 20.0)), jax.random.key(0))


@pytest.mark.slow
def test_short_training_lowers_losses_on_real_data():
    from zonojax.data import read_scene, split_files

    scene = read_scene(split_files(DATA, "univ", "train")[2])  # crowds_zara01_train
    seqs = [s for s in sg.scene_sequences(scene) if s.shape[1] <= 4][:64]
    data = sg.pad_sequences(seqs)
    assert list(data.buckets) == [4]
    cfg = dataclasses.replace(CFG, batch_size=16, best_k=4, iterations=36)
    logs = []
    _, _, hist = sg.train(cfg, data, log=logs.append, log_every=12)
    assert len(hist) == 3 and len(logs) == 3
    assert hist[-1]["variety"] < 0.5 * hist[0]["variety"]
    assert hist[-1]["g"] < hist[0]["g"]
    assert all(np.isfinite(h["d"]) for h in hist)


@pytest.mark.slow
@pytest.mark.parametrize("holdout", SHIPPED)
def test_shipped_weights_reproduce_recorded_subset_accuracy(holdout, tmp_path):
    import json

    from zonojax.cli import main
    from zonojax.cli._sgan import SUBSET_SCENES

    card = sg.load_card(holdout)
    rec = card["metrics"]["subset"]
    test, hashes = sg.load_sequences(DATA, holdout, "test")
    assert hashes == card["data"]["test"]
    out = tmp_path / "m.json"
    assert main(["eval", "sgan", "--holdout", holdout, "--data-dir", DATA, "--subset",
                 str(SUBSET_SCENES), "--seed", str(rec["seed"]), "--json", str(out)]) == 0
    m = json.loads(out.read_text())
    assert m["published"]["sgan_20v_20"] == PAPER_20V_20[holdout]
    assert m["agents"] == rec["agents"] and m["scenes"] == rec["scenes"]
    for k in ("ade", "fde", "ade_agent", "fde_agent", "cv_ade", "cv_fde"):
        assert abs(m[k] - rec[k]) < 2e-3, (k, m[k], rec[k])
    # independent check of the constant-velocity baseline with plain numpy
    num, den = 0.0, 0
    for s in test[:SUBSET_SCENES]:
        d = s[7] - s[6]
        pred = s[7][None] + np.arange(1, 13)[:, None, None] * d[None]
        num += np.linalg.norm(pred - s[8:], axis=-1).mean(0).sum()
        den += s.shape[1]
    assert abs(num / den - m["cv_ade"]) < 1e-4
    # best-of-20 per agent <= best-of-20 per scene <= a single sample
    one = sg.evaluate(sg.load_sgan(holdout), sg.pad_sequences(test[:SUBSET_SCENES]), 1, 0)
    assert m["ade_agent"] <= m["ade"] <= one["ade"] + 1e-6


def test_every_shipped_card_loads_and_names_its_data():
    from zonojax.data import file_sha256, split_files

    cards = sorted(sg.WEIGHTS_DIR.glob("*.json"))
    assert "univ" in [c.stem for c in cards]
    for c in cards:
        card = sg.load_card(c.stem)
        params = sg.load_sgan(c.stem)
        assert params.config == sg.SGANConfig(**card["config"])
        assert f"--holdout {c.stem}" in card["command"] and f"--seed {card['seed']}" in card["command"]
        for part in ("train", "test"):
            files = split_files(DATA, c.stem, part)
            assert card["data"][part] == {f.name: file_sha256(f) for f in files}
        m = card["metrics"]["test"]
        assert m["ade_agent"] <= m["ade"] and m["fde_agent"] <= m["fde"]
