"""The planner-level loss, differentiated through ESN-MPC by implicit differentiation.

For one sample (``zonojax.learn.PlannerSamples``) ESN-MPC plans from the person's state to
their destination among the real neighbours (PPN predicting them, ESN bounding the robot's
steps); with ``p_1..p_N`` the plan's CoM positions (``Solution.x[1:, :2]``), ``y_1..y_N``
the person's next ``N`` real positions and ``n_{k,q}`` neighbour ``k``'s real position at
step ``q``::

    ade   = (1/N) sum_q ||p_q - y_q||                        (Definition 2, m)
    hinge = (1/N) sum_q sum_k mask_k max(0, d - ||p_q - n_{k,q}||)        (m)
    loss  = ade + clearance_weight * hinge

The plan is ``zonojax.mpc.solve_implicit``'s, so ``jax.grad`` of the loss reaches every
float leaf of the network parameters held in the problem (ESN's, and PPN's when asked) and
the cost weights (``nets["cost"]``, :func:`cost_params`: ``W1``, ``W2``, ``v_terminal``,
traced problem data) through the implicit function theorem at the plan's KKT point.
Samples whose solve ends ``INFEASIBLE``, ``BRAKE`` or ``RECOVERY`` have no solution map to
differentiate: they are left out of the batch mean (weight 0) and counted; their gradient
is exactly zero, never NaN. The batch loss is the mean over the remaining samples (0 if
none remain).
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from zonojax import mpc
from zonojax.learn._samples import PlannerSamples
from zonojax.models import LATENT_DIM

__all__ = ["TRAINABLE", "LossAux", "LossConfig", "PlannerBatch", "as_batch", "cost_params",
           "count_statuses", "planner_loss", "planner_loss_and_grad", "sample_problems"]

_KKT_STATUSES = (mpc.SOLVED, mpc.FEASIBLE, mpc.STALLED)
# the default planner of the loss functions: ESN-MPC with the paper's pedestrian rows
DEFAULT_MPC = mpc.MPCConfig()
_NORM_EPS = 1e-12  # m^2 under the square root: a finite gradient at zero distance
# what planner_loss_and_grad can differentiate: the two networks and the cost weights
TRAINABLE = ("esn", "ppn", "cost")


@dataclasses.dataclass(frozen=True)
class LossConfig:
    """Weights of the planner loss (hashable: a static ``jit`` argument).

    safety_distance: ``d`` (m) of the clearance hinge (0.5, DESIGN §6 / Definition 1).
    clearance_weight: weight of the hinge (dimensionless; 1.0).
    """

    safety_distance: float = 0.5
    clearance_weight: float = 1.0

    def __post_init__(self):
        for name in ("safety_distance", "clearance_weight"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, numbers.Real):
                raise TypeError(f"LossConfig.{name} must be a finite number >= 0, got {v!r}")
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"LossConfig.{name} must be a finite number >= 0, got {v!r}")


class PlannerBatch(NamedTuple):
    """The array part of :class:`PlannerSamples` as JAX arrays (shapes there; a leading
    batch axis ``B``, or none for one sample)."""

    x0: jax.Array
    goal: jax.Array
    ped_history: jax.Array
    ped_mask: jax.Array
    target: jax.Array
    ped_future: jax.Array


class LossAux(NamedTuple):
    """Per-sample terms of :func:`planner_loss` (``(B,)`` each): ``loss``, ``ade``,
    ``hinge`` (as in the module docstring; computed for every sample), ``valid`` (bool,
    the sample counts in the mean), ``status`` (int32, ``zonojax.mpc`` codes); ``n_valid``
    and ``n_masked`` (int32 scalars)."""

    loss: jax.Array
    ade: jax.Array
    hinge: jax.Array
    valid: jax.Array
    status: jax.Array
    n_valid: jax.Array
    n_masked: jax.Array


def as_batch(samples: PlannerSamples, dtype=None) -> PlannerBatch:
    """The arrays the loss needs, as JAX arrays of ``dtype`` (default: JAX's float)."""
    if not isinstance(samples, PlannerSamples):
        raise TypeError(f"learn.as_batch: samples must be PlannerSamples, got "
                        f"{type(samples).__name__}")
    dtype = dtype or jnp.zeros(()).dtype
    f = partial(jnp.asarray, dtype=dtype)
    return PlannerBatch(f(samples.x0), f(samples.goal), f(samples.ped_history),
                        jnp.asarray(samples.ped_mask, bool), f(samples.target),
                        f(samples.ped_future))


def cost_params(dtype=None, **values) -> dict:
    """The cost weights as a trainable tree for ``nets["cost"]``: ``{"w_pos", "w_heading",
    "v_terminal"}``, scalar arrays of ``dtype`` (default JAX's float) holding ``W1``
    (1/m^2), ``W2`` (1/rad^2) and the terminal speed target (m/s); the paper's values
    (``zonojax.mpc.COST_WEIGHTS``) unless given by keyword."""
    bad = sorted(set(values) - set(mpc.COST_WEIGHTS))
    if bad:
        raise TypeError(f"learn.cost_params: unknown cost weight(s) {bad}; expected "
                        f"{sorted(mpc.COST_WEIGHTS)}")
    return mpc.cost_weights((), dtype, **values)


def sample_problems(nets: dict, batch: PlannerBatch) -> mpc.MPCProblem:
    """The ESN-MPC problems of a batch (or of one sample): ``nets = {"ppn": ..., "esn":
    ...}`` parameter trees, prior-mean latents (zeros), and the cost weights of
    ``nets["cost"]`` (:func:`cost_params`) where present, else the paper's
    (``zonojax.mpc.COST_WEIGHTS``)."""
    hist = batch.ped_history
    lead = hist.shape[:-3]
    dt = hist.dtype
    weights = mpc.cost_weights(lead, dt, **nets.get("cost", {}))
    return mpc.MPCProblem(batch.x0, batch.goal, hist, batch.ped_mask, nets["ppn"], nets["esn"],
                          jnp.zeros(lead + hist.shape[-3:-2] + (LATENT_DIM,), dt),
                          jnp.zeros(lead + (LATENT_DIM,), dt), **weights)


def _safe_norm(v):
    return jnp.sqrt(jnp.sum(v * v, axis=-1) + _NORM_EPS)


def sample_loss(nets, sample: PlannerBatch, config: mpc.MPCConfig, loss_config: LossConfig):
    """One sample's ``(ade, hinge, valid, status)``: the plan's mean distance (m) to the
    person's next positions, the clearance hinge (m), whether the plan is a KKT point whose
    derivative counts (``SOLVED``, ``FEASIBLE``, ``STALLED``), and the solver status."""
    sol = mpc.solve_implicit(sample_problems(nets, sample), config)
    pos = sol.x[1:, :2]  # (N, 2)
    ade = jnp.mean(_safe_norm(pos - sample.target))
    dist = _safe_norm(pos[None] - sample.ped_future)  # (P, N)
    short = jnp.maximum(loss_config.safety_distance - dist, 0.0)
    hinge = jnp.sum(jnp.where(sample.ped_mask[:, None], short, 0.0)) / pos.shape[0]
    status = sol.status
    valid = jnp.zeros((), bool)
    for s in _KKT_STATUSES:
        valid = valid | (status == s)
    return ade, hinge, valid, status


def planner_loss(nets: dict, batch: PlannerBatch, config: mpc.MPCConfig = DEFAULT_MPC,
                 loss_config: LossConfig | None = None):
    """Mean planner loss of a batch (module docstring) and its :class:`LossAux`.

    Args:
      nets: ``{"ppn": params, "esn": params}``; differentiate w.r.t. either or both.
      batch: :class:`PlannerBatch` with a leading axis ``B`` (``jax.vmap`` over it).
      config: the ESN-MPC configuration (static); its ``horizon`` must equal the targets'
        ``N``.
      loss_config: :class:`LossConfig` (default ``LossConfig()``).
    Returns ``(loss, aux)``: the mean of ``ade + clearance_weight * hinge`` (m) over the
    samples whose solve ended at a KKT point (``SOLVED``/``FEASIBLE``/``STALLED``).
    """
    if batch.target.ndim != 3:
        raise ValueError(f"learn.planner_loss: batch.target must be (B, N, 2), got "
                         f"{batch.target.shape}")
    if batch.target.shape[1] != config.horizon:
        raise ValueError(f"learn.planner_loss: the targets have {batch.target.shape[1]} steps, "
                         f"the planner's horizon is {config.horizon}")
    loss_config = LossConfig() if loss_config is None else loss_config
    ade, hinge, valid, status = jax.vmap(
        lambda s: sample_loss(nets, s, config, loss_config))(batch)
    per = ade + loss_config.clearance_weight * hinge
    n_valid = jnp.sum(valid.astype(jnp.int32))
    # where, not a product: a masked sample's value never enters the mean or its gradient
    total = jnp.sum(jnp.where(valid, per, 0.0)) / jnp.maximum(n_valid, 1).astype(per.dtype)
    aux = LossAux(per, ade, hinge, valid, status, n_valid, valid.shape[0] - n_valid)
    return total, aux


@partial(jax.jit, static_argnames=("config", "loss_config", "wrt"))
def planner_loss_and_grad(nets: dict, batch: PlannerBatch,
                          config: mpc.MPCConfig = DEFAULT_MPC,
                          loss_config: LossConfig | None = None, wrt: tuple = ("esn",)):
    """``((loss, aux), grads)``: :func:`planner_loss` and its gradient w.r.t. the entries
    of ``nets`` named in ``wrt`` (a tuple of ``"esn"``, ``"ppn"``, ``"cost"``; ``grads`` a
    dict with those keys, shaped like ``nets[key]``; ``"cost"`` needs ``nets["cost"]``,
    :func:`cost_params`), jitted."""
    bad = [w for w in wrt if w not in TRAINABLE]
    if bad or not wrt:
        raise ValueError(f"learn.planner_loss_and_grad: wrt must name some of {TRAINABLE}, "
                         f"got {wrt!r}")
    if "cost" in wrt and "cost" not in nets:
        raise ValueError("learn.planner_loss_and_grad: wrt names 'cost' but nets has no "
                         "'cost' entry; add nets['cost'] = learn.cost_params()")
    trained = {w: nets[w] for w in wrt}
    frozen = {k: v for k, v in nets.items() if k not in wrt}

    def f(tp):
        return planner_loss({**frozen, **tp}, batch, config, loss_config)

    return jax.value_and_grad(f, has_aux=True)(trained)


def count_statuses(status) -> dict[str, int]:
    """``{status name: count}`` of an array of ``zonojax.mpc`` status codes."""
    s = np.asarray(status).ravel()
    return {name: int(np.sum(s == code)) for code, name in mpc.STATUS_NAMES.items()
            if np.any(s == code)}
