"""Social-GAN (Gupta, Johnson, Fei-Fei, Savarese, Alahi, CVPR 2018), written in flax.

Generator (one scene of ``N`` agents, a mask for padding; positions in metres):

- encoder: each agent's relative displacements ``rel_t = x_t - x_{t-1}`` (``rel_0 = 0``)
  -> ``Dense(embed_dim)`` -> ``LSTM(enc_h)`` over the ``obs_len = 8`` observed steps -> ``h_i``;
- pooling module over *all* agents of the scene (the robot included in simulation):
  ``P_i = max_j MLP([Dense(embed_dim)(x_j - x_i), h_j])`` (``mlp_dim -> bottleneck``, ReLU),
  masked agents excluded;
- context ``MLP([h_i, P_i]) -> dec_h - noise_dim`` (ReLU), concatenated with Gaussian noise
  ``z_i ~ N(0, I_noise_dim)`` (one per agent) as the decoder's initial hidden state;
- decoder ``LSTM(dec_h)`` fed the embedded last displacement, ``Dense(2)`` gives the next
  displacement, which is embedded (the same ``Dense(embed_dim)`` as SGAN) and fed back,
  ``pred_len = 12`` steps.

Discriminator: the whole 20-step trajectory's displacements -> ``Dense(embed_dim)`` ->
``LSTM(disc_h)`` -> ``MLP(mlp_dim -> 1)`` real/fake logit per agent (SGAN's "local" one).

Losses (SGAN): discriminator BCE with label smoothing (real ~ U[0.7, 1.2], fake ~ U[0, 0.3]);
generator BCE(D(fake), 1) + ``l2_weight`` * variety loss, the best-of-``best_k`` L2:
``min_k mean_t ||x_t - x^k_t||^2`` per agent. Adam (lr 1e-3), SGAN's.

Compact widths (the SGAN paper's: embedding 16, encoder 16, decoder 32): ours are
``SGANConfig``'s defaults. Training windows: 20 consecutive frames, every start frame, all
pedestrians present through the window form one scene; scenes with at least 2 pedestrians
(SGAN's loader). Best-of-20 ADE/FDE as SGAN's ``evaluate_model.py`` computes them (the min over
the 20 samples of the scene's summed error, per scene) and per agent.
"""

from __future__ import annotations

import dataclasses
import json
import time
from functools import partial
from pathlib import Path

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import serialization, struct

from zonojax._checks import finite_real, static_int
from zonojax.sim.crowds._state import (
    OBS_LEN,
    CrowdState,
    advance,
    check_robot_history,
    check_state,
)

WEIGHTS_DIR = Path(__file__).resolve().parents[2] / "weights" / "sgan"
BUCKETS = (4, 8, 16, 32, 64)


@dataclasses.dataclass(frozen=True)
class SGANConfig:
    """Network widths and training settings (defaults: our compact SGAN).

    Checked at construction: ``obs_len >= 2`` (the decoder starts from the last observed
    displacement), ``pred_len``, the widths ``embed_dim``, ``enc_h``, ``dec_h``, ``mlp_dim``,
    ``bottleneck``, ``disc_h``, ``best_k`` and ``batch_size`` ints ``>= 1``; ``noise_dim`` an
    int with ``0 <= noise_dim < dec_h`` (the decoder's initial state is the context of width
    ``dec_h - noise_dim`` concatenated with the noise); ``iterations`` an int ``>= 0``;
    ``seed`` an int; ``l2_weight >= 0``, ``lr > 0`` and ``clip > 0`` finite numbers.
    """

    obs_len: int = 8
    pred_len: int = 12
    embed_dim: int = 16
    enc_h: int = 32
    dec_h: int = 32
    mlp_dim: int = 64
    bottleneck: int = 8
    noise_dim: int = 8
    disc_h: int = 48
    best_k: int = 20
    l2_weight: float = 1.0
    lr: float = 1e-3
    batch_size: int = 64
    iterations: int = 3000
    clip: float = 1.5
    seed: int = 0

    def __post_init__(self):
        o = "SGANConfig"
        ints = {"obs_len": 2, "pred_len": 1, "embed_dim": 1, "enc_h": 1, "dec_h": 1,
                "mlp_dim": 1, "bottleneck": 1, "noise_dim": 0, "disc_h": 1, "best_k": 1,
                "batch_size": 1, "iterations": 0, "seed": None}
        for name, lo in ints.items():
            object.__setattr__(self, name, static_int(o, name, getattr(self, name), lo=lo))
        if not self.noise_dim < self.dec_h:
            raise ValueError(f"{o}: noise_dim must be < dec_h (the decoder state is the "
                             f"context, width dec_h - noise_dim, plus the noise), got "
                             f"noise_dim={self.noise_dim}, dec_h={self.dec_h}")
        for name, strict in (("l2_weight", False), ("lr", True), ("clip", True)):
            object.__setattr__(self, name, finite_real(o, name, getattr(self, name), lo=0.0,
                                                       strict=strict))


def _rel(x):
    """``(T, N, 2)`` positions -> displacements with a zero first row."""
    return jnp.concatenate([jnp.zeros_like(x[:1]), x[1:] - x[:-1]], axis=0)


def _mlp(x, dims, name):
    for i, d in enumerate(dims):
        x = nn.relu(nn.Dense(d, name=f"{name}_{i}")(x))
    return x


class _EncStep(nn.Module):
    embed_dim: int
    hidden: int

    @nn.compact
    def __call__(self, carry, rel_t):
        e = nn.Dense(self.embed_dim, name="embed")(rel_t)
        carry, _ = nn.OptimizedLSTMCell(self.hidden, name="lstm")(carry, e)
        return carry, None


def _scan(fn, **kw):
    return nn.scan(fn, variable_broadcast="params", split_rngs={"params": False}, **kw)


class _Encoder(nn.Module):
    embed_dim: int
    hidden: int

    @nn.compact
    def __call__(self, rel):  # (T, N, 2) -> (N, H)
        n = rel.shape[1]
        carry = (jnp.zeros((n, self.hidden), rel.dtype), jnp.zeros((n, self.hidden), rel.dtype))
        step = _EncStep(self.embed_dim, self.hidden, name="step")
        carry, _ = _scan(lambda m, c, x: m(c, x))(step, carry, rel)
        return carry[1]


class _DecStep(nn.Module):
    """Embed the last displacement, one LSTM step, the next displacement."""

    embed_dim: int
    hidden: int

    @nn.compact
    def __call__(self, carry, _):
        lstm, d = carry
        x = nn.Dense(self.embed_dim, name="embed")(d)
        lstm, y = nn.OptimizedLSTMCell(self.hidden, name="lstm")(lstm, x)
        d = nn.Dense(2, name="out")(y)
        return (lstm, d), d


class Generator(nn.Module):
    cfg: SGANConfig

    def setup(self):
        c = self.cfg
        self.encoder = _Encoder(c.embed_dim, c.enc_h)
        self.pool_embed = nn.Dense(c.embed_dim)
        self.pool_1 = nn.Dense(c.mlp_dim)
        self.pool_2 = nn.Dense(c.bottleneck)
        self.ctx_1 = nn.Dense(c.mlp_dim)
        self.ctx_2 = nn.Dense(c.dec_h - c.noise_dim)
        self.decoder = _DecStep(c.embed_dim, c.dec_h)

    def context(self, obs, mask):
        """``obs (obs_len, N, 2)`` m, ``mask (N,)`` -> ``(N, dec_h - noise_dim)``."""
        h = self.encoder(_rel(obs))
        last = obs[-1]
        dp = last[None, :, :] - last[:, None, :]  # (i, j, 2) = x_j - x_i
        e = self.pool_embed(dp)
        hj = jnp.broadcast_to(h[None], (h.shape[0],) + h.shape)
        m = nn.relu(self.pool_2(nn.relu(self.pool_1(jnp.concatenate([e, hj], -1)))))
        m = jnp.where(mask[None, :, None], m, -jnp.inf)
        pooled = jnp.max(m, axis=1)
        pooled = jnp.where(mask.any(), pooled, 0.0)
        pooled = jnp.where(jnp.isfinite(pooled), pooled, 0.0)
        return nn.relu(self.ctx_2(nn.relu(self.ctx_1(jnp.concatenate([h, pooled], -1)))))

    def decode(self, ctx, z, last_rel, steps: int):
        """``ctx (N, .)``, noise ``z (N, noise_dim)``, ``last_rel (N, 2)`` -> ``(steps, N, 2)``
        predicted displacements."""
        h = jnp.concatenate([ctx, z], -1)
        carry = ((jnp.zeros_like(h), h), last_rel)
        _, out = _scan(lambda m, c, x: m(c, x), length=steps)(self.decoder, carry, None)
        return out

    def __call__(self, obs, mask, z, steps: int | None = None):
        steps = self.cfg.pred_len if steps is None else steps
        ctx = self.context(obs, mask)
        return self.decode(ctx, z, obs[-1] - obs[-2], steps)


class Discriminator(nn.Module):
    cfg: SGANConfig

    @nn.compact
    def __call__(self, traj):  # (T, N, 2) positions -> (N,) logits
        h = _Encoder(self.cfg.embed_dim, self.cfg.disc_h, name="encoder")(_rel(traj))
        h = nn.relu(nn.Dense(self.cfg.mlp_dim, name="mlp_0")(h))
        return nn.Dense(1, name="mlp_1")(h)[:, 0]


@struct.dataclass
class SGANParams:
    """Generator variables and config: the crowd model's parameters."""

    generator: dict
    config: SGANConfig = struct.field(pytree_node=False, default=SGANConfig())


def init_sgan(key, cfg: SGANConfig = SGANConfig()):
    """Fresh ``(generator_vars, discriminator_vars)``."""
    if not isinstance(cfg, SGANConfig):
        raise TypeError(f"init_sgan: cfg must be an SGANConfig, got {type(cfg).__name__}")
    return _init_sgan(key, cfg)


@jax.jit(static_argnums=1)
def _init_sgan(key, cfg):
    kg, kd = jax.random.split(key)
    n = 3
    obs = jnp.zeros((cfg.obs_len, n, 2))
    g = Generator(cfg).init(kg, obs, jnp.ones((n,), bool), jnp.zeros((n, cfg.noise_dim)))
    d = Discriminator(cfg).init(kd, jnp.zeros((cfg.obs_len + cfg.pred_len, n, 2)))
    return g, d


def generate(params: SGANParams, obs, mask, key, steps: int | None = None):
    """Sample future positions: ``obs (obs_len, N, 2)`` m (time first; lists accepted),
    ``mask (N,)`` bool -> ``(steps, N, 2)`` m (``steps``: an int ``>= 1``, default
    ``pred_len``). One scene: ``jax.vmap`` for batches."""
    if not isinstance(params, SGANParams):
        raise TypeError(f"generate: params must be SGANParams, got {type(params).__name__}")
    cfg = params.config
    obs = jnp.asarray(obs)
    if obs.ndim != 3 or obs.shape[0] != cfg.obs_len or obs.shape[2] != 2:
        raise ValueError(f"generate: obs must have shape (obs_len, N, 2) = ({cfg.obs_len}, N, "
                         f"2), time first, got {obs.shape}")
    if not jnp.issubdtype(obs.dtype, jnp.floating):
        obs = obs.astype(jnp.result_type(float))
    mask = jnp.asarray(mask)
    if mask.shape != (obs.shape[1],):
        raise ValueError(f"generate: mask must have shape (N,) = ({obs.shape[1]},), got "
                         f"{mask.shape}")
    mask = mask.astype(bool)
    if steps is not None:
        steps = static_int("generate", "steps", steps, lo=1)
    z = jax.random.normal(key, (obs.shape[1], cfg.noise_dim), obs.dtype)
    rel = Generator(cfg).apply(params.generator, obs, mask, z, steps)
    return obs[-1] + jnp.cumsum(rel, axis=0)


def sgan_step(params: SGANParams, state: CrowdState, robot_history, key) -> CrowdState:
    """One 0.4 s step: every pedestrian's next position is the generator's first predicted
    displacement from its last 8 positions, pooled over all pedestrians *and the robot*
    (an extra, always-present agent); fresh noise each step."""
    check_state("crowds.sgan_step", state)
    if params.config.obs_len != OBS_LEN:
        raise ValueError(f"crowds.sgan_step: params.config.obs_len must be {OBS_LEN} (the crowd "
                         f"state's history), got {params.config.obs_len}")
    rh = check_robot_history(robot_history).astype(state.history.dtype)
    hist = jnp.concatenate([state.history, rh[None]], 0)  # (N + 1, 8, 2)
    mask = jnp.concatenate([state.mask, jnp.ones((1,), bool)])
    nxt = generate(params, jnp.swapaxes(hist, 0, 1), mask, key, steps=1)[0]
    return advance(state, nxt[:-1])


# ------------------------------------------------------------------------- data
def scene_sequences(scene, seq_len: int = 20, min_agents: int = 2, max_agents: int = 64):
    """Every window of ``seq_len`` consecutive frames of a :class:`zonojax.data.Scene`, with
    the pedestrians present through it (at least ``min_agents``; at most ``max_agents``, the
    lowest ids first). Returns a list of ``(seq_len, n, 2)`` arrays."""
    p = scene.present
    cs = np.concatenate([np.zeros((1, p.shape[1]), np.int64), np.cumsum(p, 0)], 0)
    out = []
    for t0 in range(max(p.shape[0] - seq_len + 1, 0)):
        full = np.flatnonzero(cs[t0 + seq_len] - cs[t0] == seq_len)
        if len(full) >= min_agents:
            out.append(scene.positions[t0:t0 + seq_len, full[:max_agents]])
    return out


@dataclasses.dataclass
class SceneBatches:
    """Sequences padded into buckets: ``buckets[n] = (traj (M, seq, n, 2), mask (M, n))``."""

    buckets: dict
    count: int
    agents: int


def pad_sequences(seqs, buckets=BUCKETS) -> SceneBatches:
    groups: dict = {}
    for s in seqs:
        n = s.shape[1]
        b = next(b for b in buckets if b >= n)
        groups.setdefault(b, []).append(s)
    out = {}
    for b, g in sorted(groups.items()):
        traj = np.zeros((len(g), g[0].shape[0], b, 2), np.float32)
        mask = np.zeros((len(g), b), bool)
        for i, s in enumerate(g):
            traj[i, :, : s.shape[1]] = s
            mask[i, : s.shape[1]] = True
        # padded agents sit on the first agent's track (finite, masked out everywhere)
        traj = np.where(mask[:, None, :, None], traj, traj[:, :, :1])
        out[b] = (traj, mask)
    return SceneBatches(out, len(seqs), int(sum(s.shape[1] for s in seqs)))


def load_sequences(data_dir, holdout: str, part: str, seq_len: int = 20):
    from zonojax.data import file_sha256, read_scene, split_files

    files = split_files(data_dir, holdout, part)
    seqs, hashes = [], {}
    for f in files:
        seqs += scene_sequences(read_scene(f), seq_len)
        hashes[f.name] = file_sha256(f)
    return seqs, hashes


# ------------------------------------------------------------------------- losses
def _bce(logits, target):
    return optax.sigmoid_binary_cross_entropy(logits, target)


def _masked_mean(x, mask):
    return jnp.sum(jnp.where(mask, x, 0.0)) / jnp.maximum(jnp.sum(mask), 1)


def make_losses(cfg: SGANConfig):
    gen, disc = Generator(cfg), Discriminator(cfg)
    o = cfg.obs_len

    def fake_future(gv, traj, mask, z):
        rel = gen.apply(gv, traj[:o], mask, z)
        return traj[o - 1] + jnp.cumsum(rel, 0)

    def d_loss(dv, gv, traj, mask, key):
        """One scene: traj ``(20, N, 2)``, mask ``(N,)``."""
        kz, kr, kf = jax.random.split(key, 3)
        z = jax.random.normal(kz, (traj.shape[1], cfg.noise_dim))
        fake = jax.lax.stop_gradient(fake_future(gv, traj, mask, z))
        fake_traj = jnp.concatenate([traj[:o], fake], 0)
        n = traj.shape[1]
        y_real = jax.random.uniform(kr, (n,), minval=0.7, maxval=1.2)
        y_fake = jax.random.uniform(kf, (n,), minval=0.0, maxval=0.3)
        lr = _bce(disc.apply(dv, traj), y_real)
        lf = _bce(disc.apply(dv, fake_traj), y_fake)
        return _masked_mean(lr + lf, mask)

    def g_loss(gv, dv, traj, mask, key):
        z = jax.random.normal(key, (cfg.best_k, traj.shape[1], cfg.noise_dim))
        ctx = gen.apply(gv, traj[:o], mask, method=Generator.context)
        last_rel = traj[o - 1] - traj[o - 2]
        rel = jax.vmap(lambda zz: gen.apply(gv, ctx, zz, last_rel, cfg.pred_len,
                                            method=Generator.decode))(z)  # (k, T, N, 2)
        fut = traj[o - 1] + jnp.cumsum(rel, 1)
        err = jnp.mean(jnp.sum((fut - traj[o:][None]) ** 2, -1), 1)  # (k, N)
        variety = _masked_mean(jnp.min(err, 0), mask)
        adv = _masked_mean(_bce(disc.apply(dv, jnp.concatenate([traj[:o], fut[0]], 0)), 1.0),
                           mask)
        return adv + cfg.l2_weight * variety, (adv, variety)

    return d_loss, g_loss


def make_train_step(cfg: SGANConfig):
    d_loss, g_loss = make_losses(cfg)
    opt = optax.chain(optax.clip_by_global_norm(cfg.clip), optax.adam(cfg.lr))

    def batch_d(dv, gv, traj, mask, keys):
        return jnp.mean(jax.vmap(d_loss, (None, None, 0, 0, 0))(dv, gv, traj, mask, keys))

    def batch_g(gv, dv, traj, mask, keys):
        tot, (adv, var) = jax.vmap(g_loss, (None, None, 0, 0, 0))(gv, dv, traj, mask, keys)
        return jnp.mean(tot), (jnp.mean(adv), jnp.mean(var))

    @jax.jit
    def train_step(carry, traj, mask, key):
        gv, dv, g_opt, d_opt = carry
        kd, kg = jax.random.split(key)
        b = traj.shape[0]
        ld, gd = jax.value_and_grad(batch_d)(dv, gv, traj, mask, jax.random.split(kd, b))
        upd, d_opt = opt.update(gd, d_opt, dv)
        dv = optax.apply_updates(dv, upd)
        (lg, (adv, var)), gg = jax.value_and_grad(batch_g, has_aux=True)(
            gv, dv, traj, mask, jax.random.split(kg, b))
        upd, g_opt = opt.update(gg, g_opt, gv)
        gv = optax.apply_updates(gv, upd)
        return (gv, dv, g_opt, d_opt), {"d": ld, "g": lg, "adv": adv, "variety": var}

    return opt, train_step


def _batch_plan(data: SceneBatches, cfg: SGANConfig, rng):
    """An endless, seeded stream of ``(bucket, indices)`` batches: each epoch shuffles every
    bucket, cuts it into batches of ``batch_size`` (the last one topped up with random
    repeats) and shuffles the batch order."""
    while True:
        plan = []
        for b, (traj, _) in data.buckets.items():
            m = traj.shape[0]
            perm = rng.permutation(m)
            nb = -(-m // cfg.batch_size)
            pad = nb * cfg.batch_size - m
            perm = np.concatenate([perm, rng.integers(0, m, pad)])
            plan += [(b, perm[i * cfg.batch_size:(i + 1) * cfg.batch_size]) for i in range(nb)]
        for j in rng.permutation(len(plan)):
            yield plan[j]


def _print(msg):
    print(msg, flush=True)


def train(cfg: SGANConfig, train_data: SceneBatches, log=_print, log_every: int = 250,
          init_vars=None, max_seconds: float | None = None):
    """Train for ``cfg.iterations`` steps from seed ``cfg.seed`` (or until ``max_seconds``,
    checked at each log line). Returns
    ``(generator_vars, discriminator_vars, history)`` (history: per-``log_every`` mean
    losses)."""
    key = jax.random.key(cfg.seed)
    k_init, key = jax.random.split(key)
    gv, dv = init_sgan(k_init, cfg) if init_vars is None else init_vars
    opt, train_step = make_train_step(cfg)
    carry = (gv, dv, opt.init(gv), opt.init(dv))
    rng = np.random.default_rng(cfg.seed)
    dev = {b: (jnp.asarray(t), jnp.asarray(m)) for b, (t, m) in train_data.buckets.items()}
    history, acc = [], []
    t0 = time.perf_counter()
    plan = _batch_plan(train_data, cfg, rng)
    for it in range(cfg.iterations):
        b, idx = next(plan)
        traj, mask = dev[b]
        carry, m = train_step(carry, traj[idx], mask[idx], jax.random.fold_in(key, it))
        acc.append(m)
        if (it + 1) % log_every == 0 or it + 1 == cfg.iterations:
            mean = {k: float(np.mean([float(a[k]) for a in acc])) for k in acc[0]}
            mean["iteration"] = it + 1
            mean["seconds"] = time.perf_counter() - t0
            history.append(mean)
            acc = []
            log(f"  it {it + 1:5d}/{cfg.iterations}  d {mean['d']:.3f}  g {mean['g']:.3f}  "
                f"adv {mean['adv']:.3f}  variety {mean['variety']:.3f} m^2  "
                f"{mean['seconds']:.0f} s")
            if max_seconds is not None and mean["seconds"] > max_seconds:
                break
    return carry[0], carry[1], history


# ------------------------------------------------------------------------- evaluation
def _cv_future(obs, pred_len):
    d = obs[-1] - obs[-2]
    return obs[-1] + jnp.arange(1, pred_len + 1)[:, None, None] * d


def _scene_errors(params: SGANParams, traj, mask, key, num_samples: int) -> dict:
    """One padded scene's summed best-of-``num_samples`` errors (m) over its agents."""
    cfg = params.config
    o, pl = cfg.obs_len, cfg.pred_len
    keys = jax.random.split(key, num_samples)
    fut = jax.vmap(lambda k: generate(params, traj[:o], mask, k))(keys)  # (S, T, N, 2)
    d = jnp.linalg.norm(fut - traj[o:][None], axis=-1)  # (S, T, N)
    ade, fde = jnp.mean(d, 1), d[:, -1]  # (S, N)
    cv = jnp.linalg.norm(_cv_future(traj[:o], pl) - traj[o:], axis=-1)
    m = mask[None]
    return {
        "ade": jnp.min(jnp.sum(jnp.where(m, ade, 0), -1)),
        "fde": jnp.min(jnp.sum(jnp.where(m, fde, 0), -1)),
        "ade_agent": jnp.sum(jnp.where(mask, jnp.min(ade, 0), 0)),
        "fde_agent": jnp.sum(jnp.where(mask, jnp.min(fde, 0), 0)),
        "cv_ade": jnp.sum(jnp.where(mask, jnp.mean(cv, 0), 0)),
        "cv_fde": jnp.sum(jnp.where(mask, cv[-1], 0)),
    }


@partial(jax.jit, static_argnames=("num_samples",))
def _scenes_errors(params: SGANParams, traj, mask, keys, num_samples: int) -> dict:
    # the parameters are an argument, not constants: one program per shape serves every
    # holdout (and every call)
    return jax.vmap(lambda t, m, k: _scene_errors(params, t, m, k, num_samples))(
        traj, mask, keys)


def _chunk_size(scenes: int, chunk: int) -> int:
    """Scenes per call: ``chunk``, or the next power of two for fewer scenes (few shapes)."""
    return min(chunk, 1 << max(scenes - 1, 0).bit_length())


def evaluate(params: SGANParams, data: SceneBatches, num_samples: int = 20, seed: int = 0,
             chunk: int = 64) -> dict:
    """Best-of-``num_samples`` ADE/FDE (m) of the generator and constant velocity on padded
    scenes. ``ade``/``fde``: SGAN's protocol (per scene, the sample with the least summed
    error over the scene's agents); ``ade_agent``/``fde_agent``: the best sample per agent."""
    cfg = params.config
    o, pl = cfg.obs_len, cfg.pred_len
    tot = {k: 0.0 for k in ("ade", "fde", "ade_agent", "fde_agent", "cv_ade", "cv_fde")}
    base = jax.random.key(seed)
    scene_no = 0
    for traj, mask in data.buckets.values():
        size = _chunk_size(traj.shape[0], chunk)
        for s in range(0, traj.shape[0], size):
            t, m = traj[s:s + size], mask[s:s + size]
            real = t.shape[0]
            if real < size:  # top up with fully masked copies (they add nothing)
                t = np.concatenate([t, np.repeat(t[:1], size - real, 0)])
                m = np.concatenate([m, np.zeros((size - real,) + m.shape[1:], bool)])
            keys = jax.vmap(lambda i: jax.random.fold_in(base, i))(
                jnp.arange(scene_no, scene_no + size))
            scene_no += real
            out = _scenes_errors(params, jnp.asarray(t), jnp.asarray(m), keys,
                                 num_samples=num_samples)
            for k in tot:
                tot[k] += float(jnp.sum(out[k]))
    n = max(data.agents, 1)
    res = {k: v / n for k, v in tot.items()}
    res.update(scenes=data.count, agents=data.agents, num_samples=num_samples,
               obs_len=o, pred_len=pl, seed=seed)
    return res


# ------------------------------------------------------------------------- files
def save_sgan(path_stem, generator_vars, card: dict) -> tuple[Path, Path]:
    stem = Path(path_stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    w, c = stem.with_suffix(".msgpack"), stem.with_suffix(".json")
    w.write_bytes(serialization.to_bytes(jax.device_get(generator_vars)))
    c.write_text(json.dumps(card, indent=2, sort_keys=True) + "\n")
    return w, c


def load_card(holdout: str = "univ", weights_dir=None) -> dict:
    d = Path(weights_dir) if weights_dir else WEIGHTS_DIR
    path = d / f"{holdout}.json"
    if not path.exists():
        raise FileNotFoundError(f"no SGAN card {path}; train one with "
                                f"`zonojax train sgan --holdout {holdout}`")
    return json.loads(path.read_text())


def load_sgan(holdout: str = "univ", weights_dir=None) -> SGANParams:
    """Shipped (or ``weights_dir``'s) SGAN generator for ``holdout``."""
    d = Path(weights_dir) if weights_dir else WEIGHTS_DIR
    card = load_card(holdout, d)
    cfg = SGANConfig(**card["config"])
    template, _ = init_sgan(jax.random.key(0), cfg)
    gv = serialization.from_bytes(template, (d / f"{holdout}.msgpack").read_bytes())
    return SGANParams(jax.tree.map(jnp.asarray, gv), cfg)
