"""PPN and ESN evaluated as functions of the MPC's first displacement.

Everything the networks see except the robot's next displacement ``dp`` is fixed during
one MPC solve, and ``dp = (a v0 + b u_f0) (cos theta0, sin theta0)`` depends on the first
input ``u_f0`` only (LIP, DESIGN §2). :func:`prepare` builds the solve-constant inputs;
:func:`network_outputs` runs the public ``ppn_predict`` / ``esn_predict`` for one ``dp``.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from zonojax.models import N_GENERATORS, N_ZONOTOPES, esn_predict, ppn_predict


def _layers(tree):
    p = tree
    n = len(p)
    return [(p[f"dense_{i}"]["kernel"], p[f"dense_{i}"]["bias"]) for i in range(n)]


def mlp(tree, x, skip_first: bool = False):
    """Apply a flax ``MLP`` parameter subtree to ``x: (..., d_in)``.

    With ``skip_first`` the first layer's pre-activation is taken to be ``x`` itself (the
    caller has already applied the first kernel and bias).
    """
    layers = _layers(tree)
    for i, (k, b) in enumerate(layers):
        if i == 0 and skip_first:
            pass
        else:
            x = x @ k + b
        if i < len(layers) - 1:
            x = jax.nn.relu(x)
    return x


class Prepared(NamedTuple):
    """Per-solve constants of the network inputs (everything that does not depend on ``dp``)."""

    ped_past: jax.Array  # (P, 8, 2) observed positions relative to the current one
    ped_current: jax.Array  # (P, 2) pedestrians' current positions (global, m)
    ppn_latent: jax.Array  # (P, 16)
    goal_rel: jax.Array  # (2,) goal - p0
    mask: jax.Array  # (P,) float, 1 for observed pedestrians


def prepare(ppn_params, esn_params, ped_history, ped_mask, p0, goal, ppn_latent) -> Prepared:
    """Constants for one solve.

    Args:
      ped_history: ``(P, 8, 2)`` global positions, oldest first (m).
      ped_mask: ``(P,)`` bool/float.
      p0: ``(2,)`` robot position; goal: ``(2,)`` global goal (m).
      ppn_latent: ``(P, 16)`` PPN latents.
    """
    del ppn_params, esn_params
    cur = ped_history[:, -1, :]
    return Prepared(ped_history - cur[:, None, :], cur, ppn_latent, goal - p0,
                    jnp.asarray(ped_mask, ped_history.dtype))


class NetOut(NamedTuple):
    """Network outputs in global coordinates for one ``dp``.

    ego_center ``(7, 2)``, ego_gens ``(7, 2, 4)`` (ESN, without the robot body);
    ped_center ``(P, 7, 2)``, ped_gens ``(P, 7, 2, 4)``.
    """

    ego_center: jax.Array
    ego_gens: jax.Array
    ped_center: jax.Array
    ped_gens: jax.Array


def _split_zonotopes(raw):
    raw = raw.reshape(raw.shape[:-1] + (N_ZONOTOPES, 2 + 2 * N_GENERATORS))
    center = raw[..., :2]
    gens = raw[..., 2:].reshape(raw.shape[:-1] + (N_GENERATORS, 2))
    return center, jnp.swapaxes(gens, -1, -2)


def network_outputs(ppn_params, esn_params, prep: Prepared, dp, p0, esn_latent) -> NetOut:
    """PPN for every pedestrian and ESN for the robot, given the robot's next displacement.

    Calls the public :func:`zonojax.models.ppn_predict` / :func:`esn_predict` (so whatever
    output decoding the models define is used as is); the solve-constant inputs come from
    :func:`prepare` (XLA hoists their loop-invariant layers out of the solver loop).

    Args:
      dp: ``(2,)`` the robot's first displacement (global axes, m).
      p0: ``(2,)`` robot position; esn_latent: ``(16,)``.
    """
    p = prep.ped_past.shape[0]
    if p == 0:  # no pedestrian slots at all (static)
        ped_center = jnp.zeros((0, N_ZONOTOPES, 2), dp.dtype)
        ped_gens = jnp.zeros((0, N_ZONOTOPES, 2, N_GENERATORS), dp.dtype)
    else:
        zp, _ = ppn_predict(ppn_params, prep.ped_past, jnp.broadcast_to(dp, (p, 2)),
                            prep.ppn_latent)
        ped_center, ped_gens = zp.center + prep.ped_current[:, None, :], zp.generators
    # ESN neighbour feature: sum over observed pedestrians of [current, 7 centres], ego-relative
    pts = jnp.concatenate([prep.ped_current[:, None, :], ped_center], axis=1) - p0  # (P, 8, 2)
    nb = jnp.sum(pts * prep.mask[:, None, None], axis=0)
    ze = esn_predict(esn_params, prep.goal_rel, nb, dp, esn_latent)
    return NetOut(ze.center + p0, ze.generators, ped_center, ped_gens)
