"""The job behind ``zonojax train esn-mpc``: fine-tune a holdout's shipped ESN (and PPN)
through ESN-MPC on the training windows of the other scenes, validate, write weights and a
card."""

from __future__ import annotations

import platform
import time
from pathlib import Path

import jax
import numpy as np

from zonojax import mpc
from zonojax.data import HOLDOUTS, DataError, file_sha256, split_files
from zonojax.learn._loss import LossConfig
from zonojax.learn._samples import SampleSet, load_planner_samples
from zonojax.learn._train import PlannerTrainConfig, PlannerTrainResult, train_planner
from zonojax.models import WEIGHTS_DIR, load_pretrained, save_weights

__all__ = ["DEFAULT_OUT", "PLANNERS", "check_holdout_excluded", "planner_config",
           "train_esn_mpc", "val_subset"]

DEFAULT_OUT = Path("runs") / "esn-mpc"  # relative to the working directory
PLANNERS = ("paper", "safety")


_TRAINED_NAMES = {"esn": "ESN", "ppn": "PPN", "cost": "the cost weights"}


def planner_config(planner: str, safety_distance: float = 0.5) -> mpc.MPCConfig:
    """The ESN-MPC the networks are trained through: ``"paper"`` (the paper's rows: each
    pedestrian's centre outside ``Z_ego (+) Z_ped``, so ESN's zonotopes shape both the
    containment and the avoidance rows) or ``"safety"`` (Definition 1's rows, ``d`` =
    ``safety_distance`` m from PPN's zonotopes; ESN then enters the plan through its
    containment rows alone). Default solver settings otherwise."""
    if planner == "paper":
        return mpc.MPCConfig()
    if planner == "safety":
        return mpc.MPCConfig(safety_distance=safety_distance)
    raise ValueError(f"unknown planner {planner!r}; expected one of {PLANNERS}")


def val_subset(n: int, size: int) -> np.ndarray:
    """``min(size, n)`` evenly spaced indices into ``n`` validation samples, first and last
    included."""
    if n < 1:
        raise ValueError("learn.val_subset: no validation samples")
    if size >= n:
        return np.arange(n)
    return np.linspace(0, n - 1, size).round().astype(np.int64)


def check_holdout_excluded(sets: list[SampleSet], test_files: dict[str, str]) -> None:
    """``ValueError`` if a held-out test file (``{name: sha256}``) was read for ``sets``:
    the same content (hash) or a file stem that starts with a test file's stem (the
    ``<scene>_train.txt`` / ``<scene>_val.txt`` naming of the leave-one-out splits)."""
    bad_hash = set(test_files.values())
    stems = [Path(n).stem for n in test_files]
    for s in sets:
        for name, h in s.file_hashes.items():
            if h in bad_hash or any(Path(name).stem.startswith(st) for st in stems):
                raise ValueError(f"held-out scene in the {s.part} data of holdout {s.holdout}: "
                                 f"{name} (held-out test files: {sorted(test_files)})")


def train_esn_mpc(holdout: str, data_dir=None, *, seed: int = 0, steps: int = 100,
                  batch_size: int = 16, lr: float = 1e-3, val_size: int = 64,
                  val_every: int = 0, planner: str = "paper", train_ppn: bool = False,
                  train_cost: bool = False,
                  clearance_weight: float = 1.0, safety_distance: float = 0.5,
                  max_pedestrians: int = 10, out=DEFAULT_OUT, weights_root=None,
                  command: str | None = None, log=print, save: bool = True):
    """Fine-tune ``holdout``'s shipped ESN (and PPN with ``train_ppn``) through ESN-MPC.

    Trains on the planner samples (``zonojax.learn.planner_samples``) of
    ``<data>/<holdout>/train/`` (the other scenes: checked against the hashes and names of
    ``<data>/<holdout>/test/``), validates on ``val_size`` evenly spaced samples of
    ``<data>/<holdout>/val/``, and writes ``<out>/esn/<holdout>.msgpack`` + ``.json`` (the
    card; ``<out>/ppn/...`` too with ``train_ppn``; with ``train_cost`` the cost weights are
    trained too and recorded in the card's ``cost_weights``), loadable with
    ``zonojax.models.load_pretrained(..., root=out)``. ``weights_root``: start from weights
    there instead of the shipped ones. Returns ``(result, card, paths)``.
    """
    if holdout not in HOLDOUTS:
        raise ValueError(f"unknown holdout {holdout!r}; expected one of {HOLDOUTS}")
    mpc_config = planner_config(planner, safety_distance)
    config = PlannerTrainConfig(steps=steps, batch_size=batch_size, lr=lr, seed=seed,
                                train_ppn=train_ppn, train_cost=train_cost,
                                val_every=val_every,
                                loss=LossConfig(safety_distance, clearance_weight))
    t_start = time.perf_counter()
    nets = {"ppn": load_pretrained("ppn", holdout, weights_root),
            "esn": load_pretrained("esn", holdout, weights_root)}
    test_files = {f.name: file_sha256(f) for f in split_files(data_dir, holdout, "test")}
    tr = load_planner_samples(data_dir, holdout, "train", max_pedestrians, mpc_config.horizon,
                              mpc_config.lip)
    va = load_planner_samples(data_dir, holdout, "val", max_pedestrians, mpc_config.horizon,
                              mpc_config.lip)
    check_holdout_excluded([tr, va], test_files)
    for s in (tr, va):
        if len(s.samples) == 0:
            raise DataError(f"no planner samples in <data>/{holdout}/{s.part} ({s.windows} "
                            "windows, none with a neighbour within 4 m)")
    val_idx = val_subset(len(va.samples), val_size)
    val = va.samples.take(val_idx)
    if log:
        log(f"esn-mpc holdout {holdout}: {len(tr.samples)} training samples from "
            f"{', '.join(tr.scene_names)}; validation on {len(val)} of {len(va.samples)}; "
            f"planner {planner}, training {' + '.join(_TRAINED_NAMES[w] for w in config.wrt)} "
            f"({time.perf_counter() - t_start:.1f} s to prepare)")
    res: PlannerTrainResult = train_planner(tr.samples, nets, mpc_config, config, val, log=log)
    v0, v1 = (res.validation[0], res.validation[-1]) if res.validation else (None, None)
    card = {
        "net": "esn-mpc",
        "holdout": holdout,
        "seed": seed,
        "command": command or (f"zonojax train esn-mpc --holdout {holdout} --seed {seed} "
                               f"--steps {steps} --batch {batch_size}"),
        "config": config.as_dict(),
        "planner": planner,
        "mpc_config": {"safety_distance": mpc_config.safety_distance,
                       "horizon": mpc_config.horizon, "max_iter": mpc_config.max_iter},
        "max_pedestrians": max_pedestrians,
        "start_weights": "shipped" if weights_root is None else str(weights_root),
        "data_files": {"train": tr.file_hashes, "val": va.file_hashes},
        "heldout_test_files": test_files,
        "train_scenes": list(tr.scene_names),
        "n_train": len(tr.samples),
        "n_val": len(val),
        "val_indices": f"val_subset({len(va.samples)}, {val_size})",
        "neighbors_dropped": {"train": tr.neighbors_dropped, "val": va.neighbors_dropped},
        "loss_curve": [round(float(x), 6) for x in res.losses],
        "masked_per_step": [int(x) for x in res.masked],
        "grad_norms": [float(f"{x:.4g}") for x in res.grad_norms],
        "validation": res.validation,
        "cost_weights": ({k: float(v) for k, v in res.nets["cost"].items()}
                         if "cost" in res.nets else None),
        "val_loss_start": None if v0 is None else v0["loss"],
        "val_loss": None if v1 is None else v1["loss"],
        "val_ade_start": None if v0 is None else v0["ade"],
        "val_ade": None if v1 is None else v1["ade"],
        "compile_seconds": round(res.compile_seconds, 1),
        "train_seconds": round(res.train_seconds, 1),
        "seconds_per_step": round(res.seconds_per_step, 3),
        "median_step_seconds": (None if res.step_seconds is None or not len(res.step_seconds)
                                else round(float(np.median(res.step_seconds)), 3)),
        "total_seconds": round(time.perf_counter() - t_start, 1),
        "machine": f"{platform.machine()} {jax.devices()[0].platform} "
                   f"({jax.devices()[0].device_kind})",
        "jax_version": jax.__version__,
    }
    paths = []
    if save:
        root = Path(out)
        if root.resolve() == WEIGHTS_DIR.resolve() and log:
            log(f"writing into the package's weights ({WEIGHTS_DIR}): the shipped "
                f"{'ESN and PPN' if train_ppn else 'ESN'} of {holdout} are replaced")
        for net in ("esn", "ppn"):
            if net in config.wrt:
                paths.append(save_weights(net, holdout, res.nets[net], card, root))
    return res, card, paths
