"""Training PPN and ESN: optax Adam, one jitted ``lax.scan`` per epoch, validation every
epoch, best-on-validation parameters. Deterministic from the seed (initialisation, batch
order and the CVAE's noise all come from ``jax.random.PRNGKey(seed)``).
"""

from __future__ import annotations

import dataclasses
import functools
import time
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np
import optax

from zonojax.models._networks import (
    ESN,
    LATENT_DIM,
    PPN,
    esn_predict,
    init_esn,
    init_ppn,
    ppn_predict,
)
from zonojax.models.losses import LossWeights, l_ade, l_fde, midpoints, total_loss

__all__ = ["TrainConfig", "TrainResult", "default_config", "loss_fn", "train"]

NETS = ("ppn", "esn")


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """Hyper-parameters of one training run.

    ``epochs`` passes over the training samples in batches of ``batch_size`` (the last
    partial batch of each shuffled epoch is dropped); Adam with a cosine decay from
    ``lr`` to ``lr * lr_final_ratio``, gradients clipped to global norm ``clip``. The
    returned parameters are those of the epoch with the lowest validation ``ADE + FDE``
    (prior-mean latent). ``rotate``: each training sample is rotated by a uniform random
    angle about the agent's current position (all its 2-D inputs and targets together;
    the losses and networks' outputs are rotation-equivariant, the data's headings are not
    -- each scene has its own walkways). ``prior_mean_weight``: weight of an extra
    ``L_ADE + L_FDE`` of the prior-mean (``z = 0``) decoding, the test-time prediction. ``scale_range``: each sample is also scaled by a
    uniform factor in this range (all distances, hence speeds; ``(1, 1)``: off).
    """

    net: str = "esn"
    epochs: int = 150
    batch_size: int = 512
    lr: float = 3e-3
    lr_final_ratio: float = 0.01
    clip: float = 1.0
    seed: int = 0
    prior_mean_weight: float = 0.0
    rotate: bool = True
    scale_range: tuple = (1.0, 1.0)
    weights: LossWeights = LossWeights()  # noqa: RUF009 (frozen, immutable)

    def __post_init__(self):
        if self.net not in NETS:
            raise ValueError(f"net must be one of {NETS}, got {self.net!r}")
        if self.epochs < 1 or self.batch_size < 1:
            raise ValueError("epochs and batch_size must be positive")

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


def default_config(net: str, seed: int = 0, **overrides) -> TrainConfig:
    """The configuration the shipped weights were trained with."""
    if net == "ppn":
        base = {"net": "ppn", "epochs": 20, "batch_size": 1024, "lr": 3e-3,
                "prior_mean_weight": 1.0, "weights": LossWeights(contain=1.0)}
    elif net == "esn":
        base = {"net": "esn", "epochs": 100, "batch_size": 512, "lr": 3e-3,
                "prior_mean_weight": 1.0, "weights": LossWeights(contain=2.0)}
    else:
        raise ValueError(f"net must be one of {NETS}, got {net!r}")
    base.update(seed=seed, **overrides)
    return TrainConfig(**base)


def loss_fn(net: str, params, batch: dict, key: jax.Array, weights: LossWeights,
            prior_mean_weight: float = 0.0):
    """Training loss of one batch (posterior latent, reparameterised): ``(loss, terms)``.

    With ``prior_mean_weight > 0`` it adds that times ``L_ADE + L_FDE`` of the prior-mean
    decoding (``z = 0``), reported as term ``"pm"``.
    """
    if net == "ppn":
        z, end_hat, mu, logvar = PPN().apply(
            params, batch["past"], batch["robot_next"], batch["future"][..., -1, :], key)
        loss, terms = total_loss(z, batch["future"], mu, logvar, weights, end_hat=end_hat)
    else:
        z, mu, logvar = ESN().apply(params, batch["goal"], batch["neighbor_points"],
                                    batch["ego_next"], batch["future"], key)
        loss, terms = total_loss(z, batch["future"], mu, logvar, weights)
    if prior_mean_weight:
        zm = predict_prior_mean(net, params, batch)
        t_mid = midpoints(batch["future"])
        pm = jnp.mean(l_ade(zm, t_mid) + l_fde(zm, t_mid))
        loss = loss + prior_mean_weight * pm
        terms = {**terms, "pm": pm}
    return loss, terms


def predict_prior_mean(net: str, params, batch: dict):
    """Zonotopes with ``z = 0`` for a batch of samples."""
    n = batch["future"].shape[:-2]
    z = jnp.zeros(n + (LATENT_DIM,), batch["future"].dtype)
    if net == "ppn":
        return ppn_predict(params, batch["past"], batch["robot_next"], z)[0]
    return esn_predict(params, batch["goal"], batch["neighbor_points"], batch["ego_next"], z)


def rotate_batch(batch: dict, angle: jax.Array) -> dict:
    """Rotate every ``(B, ..., 2)`` array of ``batch`` by ``angle (B,)`` (radians, CCW)."""
    c, s = jnp.cos(angle), jnp.sin(angle)
    rot = jnp.stack([jnp.stack([c, -s], -1), jnp.stack([s, c], -1)], -2)  # (B, 2, 2)

    def one(a):
        r = rot.reshape((a.shape[0],) + (1,) * (a.ndim - 2) + (2, 2))
        return jnp.einsum("...ij,...j->...i", r, a)

    return {k: one(v) for k, v in batch.items()}


def _val_metrics(net, params, val):
    zon = predict_prior_mean(net, params, val)
    err = jnp.linalg.norm(zon.center - midpoints(val["future"]), axis=-1)
    return jnp.mean(err), jnp.mean(err[..., -1])


@dataclasses.dataclass
class TrainResult:
    params: dict
    best_epoch: int
    best_val: dict
    history: list
    train_seconds: float
    compile_seconds: float


def _inputs(net: str, data: dict) -> dict:
    keys = (("past", "robot_next", "future") if net == "ppn"
            else ("goal", "neighbor_points", "ego_next", "future"))
    missing = [k for k in keys if k not in data]
    if missing:
        raise ValueError(f"{net} samples need arrays {keys}; missing {missing}")
    return {k: jnp.asarray(data[k], jnp.float32) for k in keys}


_EXECUTABLES: dict = {}  # compiled epochs by (config without seed, sizes)


@functools.lru_cache(maxsize=16)
def _compiled_epoch(config: TrainConfig, n: int, bs: int):
    """``(epoch, opt)`` for ``config`` (seed excluded) and data sizes, built once: repeated
    trainings of the same shapes reuse the compilation."""
    net, cfg = config.net, config
    n_batches = n // bs
    sched = optax.cosine_decay_schedule(cfg.lr, cfg.epochs * n_batches, cfg.lr_final_ratio)
    opt = optax.chain(optax.clip_by_global_norm(cfg.clip), optax.adam(sched))

    def epoch(params, opt_state, key, tr, va):
        def step(carry, idx):
            params, opt_state, key = carry
            key, sub = jax.random.split(key)
            batch = jax.tree_util.tree_map(lambda a: a[idx], tr)
            if cfg.rotate:
                key, k_rot = jax.random.split(key)
                batch = rotate_batch(batch, jax.random.uniform(k_rot, (bs,), maxval=2 * jnp.pi))
            lo, hi = cfg.scale_range
            if (lo, hi) != (1.0, 1.0):
                key, k_s = jax.random.split(key)
                f = jax.random.uniform(k_s, (bs,), minval=lo, maxval=hi)
                batch = {k: v * f.reshape((bs,) + (1,) * (v.ndim - 1)) for k, v in batch.items()}
            (loss, terms), grads = jax.value_and_grad(
                lambda p: loss_fn(net, p, batch, sub, cfg.weights, cfg.prior_mean_weight),
                has_aux=True)(params)
            updates, opt_state = opt.update(grads, opt_state, params)
            return (optax.apply_updates(params, updates), opt_state, key), (loss, terms)

        key, k_perm = jax.random.split(key)
        perm = jax.random.permutation(k_perm, n)[: n_batches * bs].reshape(n_batches, bs)
        (params, opt_state, key), (loss, terms) = jax.lax.scan(
            step, (params, opt_state, key), perm)
        val = _val_metrics(net, params, va)
        return (params, opt_state, key, jnp.mean(loss),
                jax.tree_util.tree_map(jnp.mean, terms), val)

    return jax.jit(epoch), opt


def train(train_data: dict, val_data: dict, config: TrainConfig,
          log: Callable[[str], None] | None = print, init_params=None) -> TrainResult:
    """Train ``config.net`` on sample dicts (``zonojax.models.ppn_arrays`` /
    ``esn_arrays``). ``log`` gets one progress line per epoch (``None``: silent)."""
    net, cfg = config.net, config
    tr, va = _inputs(net, train_data), _inputs(net, val_data)
    n = tr["future"].shape[0]
    if n == 0:
        raise ValueError(f"no {net} training samples (the training split has no windows "
                         f"with a neighbour)")
    if va["future"].shape[0] == 0:
        raise ValueError(f"no {net} validation samples (the validation split has no windows "
                         f"with a neighbour)")
    bs = min(cfg.batch_size, n)
    key = jax.random.PRNGKey(cfg.seed)
    k_init, k_run = jax.random.split(key)
    params = init_params if init_params is not None else (
        init_ppn(k_init) if net == "ppn" else init_esn(k_init))
    cfg0 = dataclasses.replace(cfg, seed=0)
    epoch, opt = _compiled_epoch(cfg0, n, bs)
    opt_state = opt.init(params)

    t0 = time.perf_counter()
    cache_key = (cfg0, n, bs, va["future"].shape[0], init_params is None)
    compiled = _EXECUTABLES.get(cache_key)
    if compiled is None:
        compiled = epoch.lower(params, opt_state, k_run, tr, va).compile()
        _EXECUTABLES[cache_key] = compiled
    compile_s = time.perf_counter() - t0
    best, best_score, best_epoch, best_val, history = params, np.inf, -1, {}, []
    t0 = time.perf_counter()
    key = k_run
    for e in range(cfg.epochs):
        params, opt_state, key, loss, terms, (vade, vfde) = compiled(
            params, opt_state, key, tr, va)
        vade, vfde = float(vade), float(vfde)
        rec = {"epoch": e + 1, "loss": float(loss),
               **{k: float(v) for k, v in terms.items()}, "val_ade": vade, "val_fde": vfde}
        history.append(rec)
        if np.isfinite(vade + vfde) and vade + vfde < best_score:
            best, best_score, best_epoch = params, vade + vfde, e + 1
            best_val = {"ade": vade, "fde": vfde}
        if log is not None:
            tt = " ".join(f"{k} {float(v):.3f}" for k, v in terms.items())
            log(f"[{net} {e + 1:4d}/{cfg.epochs}] loss {float(loss):.4f} | {tt} | "
                f"val ade {vade:.4f} fde {vfde:.4f}{' *' if best_epoch == e + 1 else ''} "
                f"| {time.perf_counter() - t0:6.1f}s")
    return TrainResult(best, best_epoch, best_val, history, time.perf_counter() - t0, compile_s)
