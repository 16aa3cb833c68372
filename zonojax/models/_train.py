"""Training PPN and ESN: optax Adam, one jitted ``lax.scan`` per epoch, validation every
epoch, best-on-validation parameters. Deterministic from the seed (initialisation, batch
order and the CVAE's noise all come from ``jax.random.PRNGKey(seed)``).
"""

from __future__ import annotations

import dataclasses
import functools
import time
from collections.abc import Callable, Mapping

import jax
import jax.numpy as jnp
import numpy as np
import optax

from zonojax._checks import finite_real, real_pair, static_bool, static_int
from zonojax.models._networks import (
    ESN,
    FUTURE_LEN,
    LATENT_DIM,
    OBS_LEN,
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
    ``L_ADE + L_FDE`` of the prior-mean (``z = 0``) decoding, the test-time prediction.
    ``scale_range``: each sample is also scaled by a uniform factor in this range (all
    distances, hence speeds; ``(1, 1)``: off).

    Checked on construction: ``net`` in ``("ppn", "esn")``; ``epochs``, ``batch_size`` ints
    >= 1, ``seed`` an int; ``lr``, ``clip`` finite > 0; ``lr_final_ratio``,
    ``prior_mean_weight`` finite >= 0; ``rotate`` a bool; ``scale_range`` a pair ``(low,
    high)`` with ``0 < low <= high`` (a list is stored as a tuple); ``weights`` a
    :class:`LossWeights` (a mapping of its fields, as in a weight card's ``config``, is
    converted). Numbers are stored as Python ints/floats, so the config stays hashable.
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
        own = "TrainConfig"
        if not isinstance(self.net, str) or self.net not in NETS:
            raise ValueError(f"{own}: net must be one of {NETS}, got {self.net!r}")
        fields = {
            "epochs": static_int(own, "epochs", self.epochs, lo=1),
            "batch_size": static_int(own, "batch_size", self.batch_size, lo=1),
            "seed": static_int(own, "seed", self.seed),
            "lr": finite_real(own, "lr", self.lr, lo=0.0, strict=True),
            "lr_final_ratio": finite_real(own, "lr_final_ratio", self.lr_final_ratio, lo=0.0),
            "clip": finite_real(own, "clip", self.clip, lo=0.0, strict=True),
            "prior_mean_weight": finite_real(own, "prior_mean_weight", self.prior_mean_weight,
                                             lo=0.0),
            "scale_range": real_pair(own, "scale_range", self.scale_range),
        }
        if not fields["scale_range"][0] > 0:
            raise ValueError(f"{own}: scale_range must be (low, high) with 0 < low <= high, "
                             f"got {self.scale_range!r}")
        fields["rotate"] = static_bool(own, "rotate", self.rotate)
        weights = self.weights
        if isinstance(weights, Mapping):
            try:
                weights = LossWeights(**weights)
            except TypeError as err:
                raise TypeError(f"{own}: weights: {err}") from None
        if not isinstance(weights, LossWeights):
            raise TypeError(f"{own}: weights must be a LossWeights, got {weights!r}")
        fields["weights"] = weights
        for name, value in fields.items():
            object.__setattr__(self, name, value)

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


def default_config(net: str, seed: int = 0, **overrides) -> TrainConfig:
    """The configuration the shipped weights were trained with (``overrides``: other
    :class:`TrainConfig` fields)."""
    if net == "ppn":
        base = {"net": "ppn", "epochs": 20, "batch_size": 1024, "lr": 3e-3,
                "prior_mean_weight": 1.0, "weights": LossWeights(contain=1.0)}
    elif net == "esn":
        base = {"net": "esn", "epochs": 100, "batch_size": 512, "lr": 3e-3,
                "prior_mean_weight": 1.0, "weights": LossWeights(contain=2.0)}
    else:
        raise ValueError(f"default_config: net must be one of {NETS}, got {net!r}")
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


_SAMPLE_SHAPES = {  # trailing shape of each sample array
    "ppn": {"past": (OBS_LEN, 2), "robot_next": (2,), "future": (FUTURE_LEN, 2)},
    "esn": {"goal": (2,), "neighbor_points": (FUTURE_LEN, 2), "ego_next": (2,),
            "future": (FUTURE_LEN, 2)},
}


def _inputs(net: str, data: dict, which: str) -> dict:
    """The ``net`` sample arrays of ``data`` as float32 jax arrays, checked: each ``(N,) +``
    its trailing shape with one ``N``, and every value finite (``which``: ``"train_data"``
    or ``"val_data"``, for the messages)."""
    own = "models.train"
    if not isinstance(data, Mapping):
        raise TypeError(f"{own}: {which} must be a dict of sample arrays, "
                        f"got {type(data).__name__}")
    shapes = _SAMPLE_SHAPES[net]
    keys = tuple(shapes)
    missing = [k for k in keys if k not in data]
    if missing:
        raise ValueError(f"{own}: {net} samples need arrays {keys}; {which} misses {missing}")
    out = {}
    for k in keys:
        a = data[k]
        if isinstance(a, jax.core.Tracer):
            raise TypeError(f"{own}: {which}[{k!r}] must be concrete (train is not traceable)")
        a = np.asarray(a, np.float32)
        want = shapes[k]
        if a.ndim != 1 + len(want) or a.shape[1:] != want:
            raise ValueError(f"{own}: {which}[{k!r}] must have shape (N, "
                             f"{', '.join(map(str, want))}), got {a.shape}")
        out[k] = a
    lengths = {k: len(a) for k, a in out.items()}
    if len(set(lengths.values())) > 1:
        common = max(set(lengths.values()), key=list(lengths.values()).count)
        odd = [k for k, n in lengths.items() if n != common]
        raise ValueError(f"{own}: {which}[{odd[0]!r}] has {lengths[odd[0]]} rows, the other "
                         f"arrays {common}: every array needs one row per sample (rows: "
                         f"{lengths})")
    for k, a in out.items():
        bad = ~np.isfinite(a).reshape(len(a), -1).all(axis=1) if a.size else np.zeros(0, bool)
        if bad.any():
            raise ValueError(f"{own}: {which}[{k!r}] has {int(bad.sum())} sample(s) with NaN "
                             f"or inf (first: row {int(np.flatnonzero(bad)[0])})")
        out[k] = jnp.asarray(a)
    return out


def _avals(tree) -> tuple:
    """Structure, shapes and dtypes (weak types included) of a pytree: what a compiled
    executable is specialised to."""
    leaves, treedef = jax.tree_util.tree_flatten(tree)
    return treedef, tuple(jax.typeof(a) for a in leaves)


_EXECUTABLES: dict = {}  # compiled epochs by (config without seed, input shapes and dtypes)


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
    ``esn_arrays``). ``log`` gets one progress line per epoch (``None``: silent).

    ``ValueError`` for samples of the wrong shapes (each array ``(N, ...)`` with one ``N``
    per dict; see ``ppn_arrays`` / ``esn_arrays``) or with NaN/inf, and when no epoch gave a
    finite validation score (training diverged: no parameters are returned, so none can be
    saved)."""
    if not isinstance(config, TrainConfig):
        raise TypeError(f"models.train: config must be a TrainConfig, got {config!r}")
    net, cfg = config.net, config
    tr, va = _inputs(net, train_data, "train_data"), _inputs(net, val_data, "val_data")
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
    cache_key = (cfg0, n, bs, _avals(tr), _avals(va), _avals(params))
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
    if best_epoch < 0:
        last = history[-1]
        raise ValueError(
            f"models.train: no epoch of {cfg.epochs} gave a finite validation score (last: "
            f"loss {last['loss']:.4g}, val ade {last['val_ade']:.4g}, fde "
            f"{last['val_fde']:.4g}): training diverged (lr = {cfg.lr:g}: try a lower one) "
            f"or init_params are not finite; no parameters returned")
    return TrainResult(best, best_epoch, best_val, history, time.perf_counter() - t0, compile_s)
