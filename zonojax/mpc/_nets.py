"""PPN and ESN evaluated as functions of the MPC's first sagittal foot placement.

Everything the networks see except the robot's next displacement ``dp`` is fixed during
one MPC solve, and ``dp = (a + b u_f0) (cos theta0, sin theta0)`` depends on the first
input ``u_f0`` only (LIP, DESIGN §2). So the parts of the networks that do not depend on
``dp`` (``E_ped`` of every pedestrian, the latent and ``E_goal`` contributions to the
first decoder layers) are computed once per solve by :func:`prepare`, and
:func:`network_outputs` evaluates only the ``dp``-dependent remainder. The result is
identical (to rounding) to :func:`zonojax.models.ppn_predict` /
:func:`zonojax.models.esn_predict` with the same parameters; ``tests/test_mpc_solver.py``
checks that.

The flax parameter trees are read directly (``{'params': {'E_ped': {'dense_0':
{'kernel', 'bias'}, ...}}}``); :func:`mlp` is the same MLP (ReLU between layers, none
after the last) as :class:`zonojax.models.MLP`.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from zonojax.models import N_GENERATORS, N_ZONOTOPES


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
    """Per-solve constants of the networks (everything that does not depend on ``dp``)."""

    ppn_dlat0: jax.Array  # (P, 32) D_latent layer-0 pre-activation without the E_nxt part
    ppn_fut0: jax.Array  # (P, 32) P_future layer-0 pre-activation, E_ped part + bias
    ped_current: jax.Array  # (P, 2) pedestrians' current positions (global, m)
    esn_goal_feat: jax.Array  # (2,) E_goal(goal - p0)
    mask: jax.Array  # (P,) float, 1 for observed pedestrians


def prepare(ppn_params, esn_params, ped_history, ped_mask, p0, goal, ppn_latent) -> Prepared:
    """Constants for one solve.

    Args:
      ped_history: ``(P, 8, 2)`` global positions, oldest first (m).
      ped_mask: ``(P,)`` bool/float.
      p0: ``(2,)`` robot position; goal: ``(2,)`` global goal (m).
      ppn_latent: ``(P, 16)`` PPN latents.
    """
    pp = ppn_params["params"]
    ep = esn_params["params"]
    cur = ped_history[:, -1, :]
    past = ped_history - cur[:, None, :]
    h_ped = mlp(pp["E_ped"], past.reshape(past.shape[0], -1))  # (P, 16)
    kd, bd = pp["D_latent"]["dense_0"]["kernel"], pp["D_latent"]["dense_0"]["bias"]
    dlat0 = h_ped @ kd[0:16] + ppn_latent @ kd[32:48] + bd
    kf, bf = pp["P_future"]["dense_0"]["kernel"], pp["P_future"]["dense_0"]["bias"]
    fut0 = h_ped @ kf[0:16] + bf
    goal_feat = mlp(ep["E_goal"], goal - p0)
    return Prepared(dlat0, fut0, cur, goal_feat, jnp.asarray(ped_mask, dlat0.dtype))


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

    Args:
      dp: ``(2,)`` the robot's first displacement (global axes, m).
      p0: ``(2,)`` robot position; esn_latent: ``(16,)``.
    """
    pp = ppn_params["params"]
    ep = esn_params["params"]
    # PPN: E_nxt(dp) is shared by every pedestrian
    e_nxt = mlp(pp["E_nxt"], dp)  # (16,)
    kd = pp["D_latent"]["dense_0"]["kernel"]
    end_hat = mlp(pp["D_latent"], prep.ppn_dlat0 + e_nxt @ kd[16:32], skip_first=True)  # (P, 2)
    kf = pp["P_future"]["dense_0"]["kernel"]
    e_end = mlp(pp["E_end"], end_hat)  # (P, 16)
    f0 = prep.ppn_fut0 + e_nxt @ kf[16:32] + e_end @ kf[32:48] + end_hat @ kf[48:50]
    raw = mlp(pp["P_future"], f0, skip_first=True)  # (P, 70)
    c_rel, ped_gens = _split_zonotopes(raw)  # relative to each pedestrian's current position
    ped_center = c_rel + prep.ped_current[:, None, :]
    # ESN neighbour feature: sum over observed pedestrians of [current, 7 centres], ego-relative
    pts = jnp.concatenate([prep.ped_current[:, None, :], ped_center], axis=1) - p0  # (P, 8, 2)
    nb = jnp.sum(pts * prep.mask[:, None, None], axis=0)
    cond = jnp.concatenate(
        [prep.esn_goal_feat, mlp(ep["E_future"], nb.reshape(-1)), mlp(ep["E_nxt"], dp)]
    )
    raw_e = mlp(ep["D_latent"], jnp.concatenate([cond, esn_latent]))
    e_rel, ego_gens = _split_zonotopes(raw_e)
    return NetOut(e_rel + p0, ego_gens, ped_center, ped_gens)
