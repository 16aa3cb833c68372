"""Training the networks through the planner: optax Adam on :func:`planner_loss`.

Every step draws ``batch_size`` training samples (an epoch-wise permutation from
``numpy.random.default_rng(seed)``: deterministic given the seed), evaluates the loss and
its implicit gradient with the jitted :func:`planner_loss_and_grad` (one compiled program
serves the training steps and the validation batches, which have the same shape) and
applies a clipped Adam update. Validation: the mean planner loss and ADE on a fixed set of
samples, before the first step, every ``val_every`` steps and after the last.
"""

from __future__ import annotations

import dataclasses
import time
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from zonojax import mpc
from zonojax._checks import finite_real, static_bool, static_int
from zonojax.learn._loss import (
    LossConfig,
    as_batch,
    cost_params,
    count_statuses,
    planner_loss_and_grad,
)
from zonojax.learn._samples import PlannerSamples

__all__ = ["PlannerTrainConfig", "PlannerTrainResult", "evaluate_planner", "train_planner"]


@dataclasses.dataclass(frozen=True)
class PlannerTrainConfig:
    """Hyper-parameters of :func:`train_planner`.

    steps: optimiser steps (>= 0). batch_size: samples per step (>= 1).
    lr: Adam learning rate (> 0). clip: global gradient-norm clip (> 0).
    seed: batch order. train_ppn: also train PPN (ESN always).
    train_cost: also train the cost weights ``W1``, ``W2``, ``v_terminal`` (``nets["cost"]``,
    :func:`cost_params`, the paper's values where ``nets`` has none; the weights are
    kept ``>= 0`` after every update).
    val_every: validate every this many steps (0: only before and after).
    loss: :class:`LossConfig`.
    """

    steps: int = 100
    batch_size: int = 16
    lr: float = 1e-3
    clip: float = 1.0
    seed: int = 0
    train_ppn: bool = False
    train_cost: bool = False
    val_every: int = 0
    loss: LossConfig = dataclasses.field(default_factory=LossConfig)

    def __post_init__(self):
        own = "PlannerTrainConfig"
        static_int(own, "steps", self.steps, lo=0)
        static_int(own, "batch_size", self.batch_size, lo=1)
        static_int(own, "seed", self.seed)
        static_int(own, "val_every", self.val_every, lo=0)
        for name in ("lr", "clip"):
            v = finite_real(own, name, getattr(self, name), lo=0.0)
            if v <= 0:
                raise ValueError(f"{own}: {name} must be > 0, got {v!r}")
        static_bool(own, "train_ppn", self.train_ppn)
        static_bool(own, "train_cost", self.train_cost)
        if not isinstance(self.loss, LossConfig):
            raise TypeError(f"{own}: loss must be a LossConfig, got {type(self.loss).__name__}")

    @property
    def wrt(self) -> tuple:
        return ("esn",) + (("ppn",) if self.train_ppn else ()) + (
            ("cost",) if self.train_cost else ())

    def as_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["wrt"] = list(self.wrt)
        return d


class PlannerTrainResult(NamedTuple):
    """nets: ``{"ppn", "esn"}`` (and ``"cost"`` with ``train_cost``) after training; losses:
    ``(steps,)`` training batch losses (m); masked: ``(steps,)`` samples per batch left out
    (INFEASIBLE/BRAKE/RECOVERY); grad_norms: ``(steps,)`` global norm of the gradient before
    clipping; validation: list of ``{"step", "loss", "ade", "ade_all", "n_valid", "n",
    "statuses"}``; compile_seconds (the first call of the loss-and-gradient program minus
    one step's mean time), train_seconds (the steps, validation and that first call
    excluded; the first step also compiles the small Adam update), seconds_per_step (their
    mean), step_seconds ``(steps,)`` each step's time."""

    nets: dict
    losses: np.ndarray
    masked: np.ndarray
    grad_norms: np.ndarray
    validation: list
    compile_seconds: float
    train_seconds: float
    seconds_per_step: float
    step_seconds: np.ndarray | None = None


def _chunks(samples: PlannerSamples, size: int):
    """Batches of ``size`` (the last one padded by repeating its first sample; the padding
    is flagged in the returned weights)."""
    n = len(samples)
    for s in range(0, n, size):
        idx = np.arange(s, min(s + size, n))
        keep = np.ones(size, bool)
        if idx.size < size:
            keep[idx.size:] = False
            idx = np.concatenate([idx, np.full(size - idx.size, idx[0])])
        yield samples.take(idx), keep


def evaluate_planner(nets: dict, samples: PlannerSamples, config: mpc.MPCConfig,
                     loss_config: LossConfig | None = None, batch_size: int = 16,
                     wrt: tuple = ("esn",)) -> dict:
    """The planner loss on ``samples`` (batches of ``batch_size``, through the same
    compiled program as training): ``loss`` and ``ade`` (m) are means over the samples
    whose solve ended at a KKT point, ``ade_all`` over all samples (the returned plan of
    every status), ``n_valid``, ``n`` and ``statuses`` counts."""
    loss_config = LossConfig() if loss_config is None else loss_config
    loss, ade, ade_all, n_valid, status = 0.0, 0.0, 0.0, 0, []
    for chunk, keep in _chunks(samples, batch_size):
        (_, aux), _ = planner_loss_and_grad(nets, as_batch(chunk), config, loss_config, wrt)
        valid = np.asarray(aux.valid) & keep
        loss += float(np.sum(np.asarray(aux.loss)[valid]))
        ade += float(np.sum(np.asarray(aux.ade)[valid]))
        ade_all += float(np.sum(np.asarray(aux.ade)[keep]))
        n_valid += int(valid.sum())
        status.append(np.asarray(aux.status)[keep])
    n = len(samples)
    return {"loss": loss / max(n_valid, 1), "ade": ade / max(n_valid, 1),
            "ade_all": ade_all / max(n, 1), "n_valid": n_valid, "n": n,
            "statuses": count_statuses(np.concatenate(status) if status else [])}


def _batch_order(n: int, batch_size: int, steps: int, seed: int) -> np.ndarray:
    """``(steps, batch_size)`` sample indices: consecutive slices of epoch permutations."""
    rng = np.random.default_rng(seed)
    per_epoch = max(n // batch_size, 1)
    out = []
    while len(out) < steps:
        perm = rng.permutation(n)
        if n < batch_size:  # fewer samples than a batch: sample with repetition
            perm = rng.choice(n, batch_size * per_epoch)
        for b in range(per_epoch):
            out.append(perm[b * batch_size:(b + 1) * batch_size])
    return np.asarray(out[:steps], np.int64).reshape(steps, batch_size)


def train_planner(train: PlannerSamples, nets: dict, mpc_config: mpc.MPCConfig,
                  config: PlannerTrainConfig | None = None,
                  val: PlannerSamples | None = None, log=print) -> PlannerTrainResult:
    """Fine-tune ESN (and PPN if ``config.train_ppn``) through ESN-MPC.

    Args:
      train: training samples (:func:`planner_samples`); val: validation samples or
        ``None``.
      nets: ``{"ppn": params, "esn": params}`` (optionally ``"cost"``:
        :func:`cost_params`), the starting point (not modified).
      mpc_config: the planner (its ``horizon`` = the samples' ``N``).
      config: :class:`PlannerTrainConfig` (default ``PlannerTrainConfig()``).
      log: a ``print``-like callable for progress lines, or ``None``.
    Returns a :class:`PlannerTrainResult`.
    """
    if not isinstance(train, PlannerSamples) or len(train) == 0:
        raise ValueError("learn.train_planner: train must be non-empty PlannerSamples")
    config = PlannerTrainConfig() if config is None else config
    if not isinstance(config, PlannerTrainConfig):
        raise TypeError(f"learn.train_planner: config must be a PlannerTrainConfig, got "
                        f"{type(config).__name__}")
    log = log or (lambda *a, **k: None)
    wrt = config.wrt
    lc = config.loss
    opt = optax.chain(optax.clip_by_global_norm(config.clip), optax.adam(config.lr))
    nets = dict(nets)
    if config.train_cost and "cost" not in nets:
        nets["cost"] = cost_params()
    trained = {k: nets[k] for k in wrt}
    opt_state = opt.init(trained)

    @jax.jit
    def update(trained, opt_state, grads):
        upd, opt_state = opt.update(grads, opt_state, trained)
        new = optax.apply_updates(trained, upd)
        if "cost" in new:  # a negative weight would reward distance from the goal
            c = new["cost"]
            new["cost"] = {**c, "w_pos": jnp.maximum(c["w_pos"], 0.0),
                           "w_heading": jnp.maximum(c["w_heading"], 0.0)}
        return new, opt_state, optax.tree.norm(grads)

    def validate(step):
        if val is None or len(val) == 0:
            return
        m = evaluate_planner(nets, val, mpc_config, lc, config.batch_size, wrt)
        m["step"] = step
        validation.append(m)
        log(f"  validation at step {step}: loss {m['loss']:.4f} m, ADE {m['ade']:.4f} m "
            f"({m['n_valid']}/{m['n']} at a KKT point), ADE of all plans {m['ade_all']:.4f} m")

    order = _batch_order(len(train), config.batch_size, config.steps, config.seed)
    losses = np.zeros(config.steps)
    masked = np.zeros(config.steps, np.int64)
    gnorms = np.zeros(config.steps)
    step_seconds = np.zeros(config.steps)
    validation: list = []
    train_seconds = 0.0
    # the first call compiles the loss-and-gradient program (its run time is taken off
    # below); training and validation then share it
    t0 = time.perf_counter()
    first = as_batch(train.take(order[0] if config.steps else np.zeros(config.batch_size, int)))
    jax.block_until_ready(planner_loss_and_grad(nets, first, mpc_config, lc, wrt))
    first_call = time.perf_counter() - t0
    log(f"compiled the loss and its implicit gradient for batches of {config.batch_size} "
        f"({first_call:.1f} s, one evaluation included)")
    validate(0)
    for step in range(config.steps):
        batch = as_batch(train.take(order[step]))
        t0 = time.perf_counter()
        (loss, aux), grads = planner_loss_and_grad(nets, batch, mpc_config, lc, wrt)
        trained, opt_state, gn = update(trained, opt_state, grads)
        jax.block_until_ready(trained)
        dt = time.perf_counter() - t0
        train_seconds += dt
        step_seconds[step] = dt
        nets.update(trained)
        losses[step], masked[step], gnorms[step] = float(loss), int(aux.n_masked), float(gn)
        log(f"step {step + 1}/{config.steps}: loss {losses[step]:.4f} m, "
            f"{masked[step]}/{config.batch_size} masked, |grad| {gnorms[step]:.3g}, "
            f"{dt:.2f} s")
        if config.val_every and (step + 1) % config.val_every == 0 and step + 1 < config.steps:
            validate(step + 1)
    if config.steps:
        validate(config.steps)
    per_step = train_seconds / config.steps if config.steps else 0.0
    compile_seconds = max(first_call - per_step, 0.0)
    return PlannerTrainResult(jax.tree_util.tree_map(jnp.asarray, nets), losses, masked, gnorms,
                              validation, compile_seconds, train_seconds, per_step,
                              step_seconds)
