"""End-to-end jobs behind ``zonojax train`` and ``zonojax eval``: load a holdout's splits,
build the samples, train / evaluate, write weights and cards."""

from __future__ import annotations

import platform
import time

import jax
import numpy as np

from zonojax._checks import static_int
from zonojax.data import load_split, resolve_data_dir
from zonojax.models._eval import evaluate_esn, evaluate_ppn
from zonojax.models._pretrained import load_pretrained, save_weights, weights_path
from zonojax.models._samples import esn_arrays, ppn_arrays
from zonojax.models._train import TrainConfig, default_config, train

__all__ = ["CHECK_SUBSET_SIZE", "check_subset", "evaluate_holdout", "train_holdout"]

CHECK_SUBSET_SIZE = 64


def check_subset(n_windows_with_neighbors: int, size: int = CHECK_SUBSET_SIZE) -> np.ndarray:
    """The fixed small subset recorded in the cards: ``size`` evenly spaced indices into a
    test split's windows-with-neighbours (``Windows.with_neighbors()`` order), first and
    last included, increasing and distinct.

    With fewer than ``size`` windows (``n_windows_with_neighbors < size``) the subset is
    all of them, ``arange(n)``, each once (evenly spaced indices would repeat windows).
    ``ValueError`` for ``n < 1`` (no windows: nothing to check) or ``size < 1``.
    """
    n = static_int("models.check_subset", "n_windows_with_neighbors", n_windows_with_neighbors)
    size = static_int("models.check_subset", "size", size, lo=1)
    if n < 1:
        raise ValueError(f"models.check_subset: n_windows_with_neighbors must be >= 1 (the "
                         f"subset indexes a split's windows with neighbours), got {n}")
    if n <= size:
        return np.arange(n, dtype=np.int64)
    return np.linspace(0, n - 1, size).round().astype(np.int64)


def _no_windows(split, holdout: str, data_dir, what: str) -> ValueError:
    """The error for a split with no windows with neighbours (no PPN/ESN samples)."""
    where = f"<data>/{holdout}/{split.part}"
    try:
        where = repr(str(resolve_data_dir(data_dir) / holdout / split.part))
    except ValueError:  # a prepared split of unknown origin
        pass
    return ValueError(
        f"no {what} windows in {where} (holdout {holdout}): {split.stats.files} file(s), "
        f"{split.stats.windows} window(s), none with a neighbour; a window needs a "
        f"pedestrian present at 16 consecutive annotated frames with another within 4 m")


def _load_weights(net: str, holdout: str, root, flag: str, alt_flag: str | None = None,
                  why: str = ""):
    """``load_pretrained`` whose missing-weights hint names a command that writes the
    weights where they were looked for (``--out-dir root``), not into the shipped ones."""
    try:
        return load_pretrained(net, holdout, root)
    except FileNotFoundError:
        if root is None:
            raise
        hint = f"`zonojax train {net} --holdout {holdout} --out-dir {root}`"
        alt = (f", or point {alt_flag} at a weights root holding {net}/{holdout}"
               if alt_flag else "")
        raise FileNotFoundError(
            f"no {net.upper()} weights for holdout {holdout} under {flag} {root} (looked for "
            f"{weights_path(net, holdout, root)}){why}: train them with {hint}{alt}") from None


def _samples(net, windows, ppn_params):
    if net == "ppn":
        return ppn_arrays(windows)
    return esn_arrays(windows, ppn_params)


def evaluate_holdout(net: str, holdout: str, data_dir=None, params=None, ppn_params=None,
                     weights_root=None, n_samples: int = 20, scale: float | None = None,
                     split=None):
    """Metrics of ``net`` on ``holdout``'s test split. Parameters default to the shipped
    ones (``weights_root`` to use others). ESN's neighbour futures come from PPN (prior
    mean) of the same holdout. Returns ``(metrics, preds, windows_with_neighbors)``."""
    if params is None:  # the weights first: cheap, so missing ones fail before the data
        params = _load_weights(net, holdout, weights_root, "--weights-dir")
    if net == "esn" and ppn_params is None:
        ppn_params = _load_weights("ppn", holdout, weights_root, "--weights-dir",
                                   why="; ESN needs them")
    split = split or load_split(data_dir, holdout, "test")
    w = split.windows.with_neighbors()
    if len(w) == 0:
        raise _no_windows(split, holdout, data_dir, "test")
    data = _samples(net, w, ppn_params)
    if net == "ppn":
        metrics, preds = evaluate_ppn(params, data, n_samples, 1.3 if scale is None else scale)
        preds.update(window=data["window"], slot=data["slot"])
    else:
        metrics, preds = evaluate_esn(params, data, past=w.past, n_samples=n_samples,
                                      scale=1.0 if scale is None else scale)
        preds.update(window=data["window"], goal=data["goal"],
                     neighbor_points=data["neighbor_points"])
    preds.update(scene=w.scene[preds["window"]], frame=w.frame[preds["window"]],
                 ped_id=w.ped_id[preds["window"]], origin=w.origin[preds["window"]])
    metrics["holdout"] = holdout
    metrics["sample_definition"] = (
        "windows with >= 1 neighbour within 4 m" if net == "esn" else
        "(window with >= 1 neighbour, neighbour) pairs; robot = the window's ego")
    metrics["windows_with_neighbors"] = len(w)
    metrics["unique_frames_with_neighbors"] = split.stats.unique_frames_with_neighbors
    return metrics, preds, w


def _subset_metrics(net, params, ppn_params, w):
    sub = w.take(check_subset(len(w)))
    data = _samples(net, sub, ppn_params)
    fn = evaluate_ppn if net == "ppn" else evaluate_esn
    m, _ = fn(params, data, n_samples=1)
    return {"indices": "check_subset(len(test.windows.with_neighbors()), 64)",
            "n_samples": m["n_samples"], "ade": m["ade"], "fde": m["fde"],
            "containment": m["containment"]}


def train_holdout(net: str, holdout: str, data_dir=None, seed: int = 0,
                  config: TrainConfig | None = None, out_root=None, ppn_root=None,
                  log=print, save: bool = True):
    """Train ``net`` with ``holdout`` left out, evaluate on its test split and write the
    weights and card under ``out_root`` (default: the package's ``zonojax/weights``).
    ESN needs the PPN of the same holdout (from ``ppn_root``, default ``out_root``)."""
    config = config or default_config(net, seed=seed)
    if config.net != net:
        raise ValueError(f"config is for {config.net!r}, not {net!r}")
    t_start = time.perf_counter()
    ppn_params = None
    if net == "esn":  # first: a missing PPN fails before the data is read
        why = "; ESN trains on their predictions"
        if ppn_root:
            ppn_params = _load_weights("ppn", holdout, ppn_root, "--ppn-dir", why=why)
        else:
            ppn_params = _load_weights("ppn", holdout, out_root, "--out-dir", "--ppn-dir",
                                       why=why)
    splits = {p: load_split(data_dir, holdout, p) for p in ("train", "val", "test")}
    for p, s in splits.items():  # every part needs samples: fail before any training
        if s.stats.windows_with_neighbors == 0:
            raise _no_windows(s, holdout, data_dir, p)
    tr = _samples(net, splits["train"].windows, ppn_params)
    va = _samples(net, splits["val"].windows, ppn_params)
    if log:
        log(f"{net} holdout {holdout}: {len(tr['future'])} training / {len(va['future'])} "
            f"validation samples ({time.perf_counter() - t_start:.1f}s to prepare)")
    res = train(tr, va, config, log=log)
    metrics, _, w_test = evaluate_holdout(net, holdout, params=res.params,
                                          ppn_params=ppn_params, split=splits["test"])
    card = {
        "net": net,
        "holdout": holdout,
        "seed": config.seed,
        "config": config.as_dict(),
        "command": f"zonojax train {net} --holdout {holdout} --data-dir DATA --seed {config.seed}",
        "best_epoch": res.best_epoch,
        "best_val": res.best_val,
        "train_seconds": round(res.train_seconds, 1),
        "compile_seconds": round(res.compile_seconds, 1),
        "total_seconds": round(time.perf_counter() - t_start, 1),
        "machine": f"{platform.machine()} {jax.devices()[0].platform} "
                   f"({jax.devices()[0].device_kind})",
        "jax_version": jax.__version__,
        "n_train": len(tr["future"]),
        "n_val": len(va["future"]),
        "data_files": {p: s.file_hashes for p, s in splits.items()},
        "test_metrics": metrics,
        "check_subset": _subset_metrics(net, res.params, ppn_params, w_test),
    }
    if net == "esn":
        card["neighbor_futures"] = "PPN (same holdout, prior-mean latent), train and test"
    path = save_weights(net, holdout, res.params, card, out_root) if save else None
    return res, card, path
