"""Training/evaluation samples for PPN and ESN, built from ego-centric ``Windows``.

Sample definitions (DESIGN §3; the counts are in docs/nets.md):

* **ESN sample** = one window with at least one neighbour (``Windows.with_neighbors``):
  ego = the window's pedestrian; inputs its goal (destination), its next displacement
  (``future[0]``) and the neighbours' points; target its 8 future waypoints.
* **PPN sample** = one (window with >= 1 neighbour, neighbour) pair: the predicted agent
  is the neighbour, the "robot" is the window's ego, whose next displacement is PPN's
  ``robot_next`` input. Coordinates relative to the neighbour's current position. These
  are exactly the predictions ESN consumes (and the MPC makes: one per sensed
  pedestrian, conditioned on the robot's planned step), so PPN is trained and scored on
  the same population. A pedestrian window appears once per ego that senses it.

What ESN sees for the neighbours' futures (``neighbor_points``): the sum over the
(masked) neighbours of their current position and the 7 zonotope centres predicted by
PPN with the prior-mean latent (``z = 0``) and the ego's true next displacement, all
ego-relative -- in training as in evaluation, as the planner will see them
(:func:`predict_neighbors`). ``neighbor_points_ground_truth`` (current position + the 7
ground-truth midpoints) is offered for ablations.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from zonojax._checks import broadcastable, shaped, static_int
from zonojax.data import Windows
from zonojax.models._networks import FUTURE_LEN, LATENT_DIM, OBS_LEN, ppn_predict
from zonojax.zonotope import Zonotope

__all__ = [
    "esn_arrays",
    "neighbor_points_ground_truth",
    "ppn_arrays",
    "predict_neighbors",
]


def ppn_arrays(w: Windows) -> dict[str, np.ndarray]:
    """PPN samples of ``w`` (see the module docstring): ``past (N, 8, 2)``, ``robot_next
    (N, 2)``, ``future (N, 8, 2)`` relative to the predicted pedestrian's current
    position, plus ``window (N,)`` and ``slot (N,)`` indices back into ``w``."""
    b, k = np.nonzero(w.neighbors_mask)
    cur = w.neighbors_past[b, k, -1]
    return {
        "past": (w.neighbors_past[b, k] - cur[:, None]).astype(np.float32),
        "robot_next": w.next_disp[b].astype(np.float32),
        "future": (w.neighbors_future[b, k] - cur[:, None]).astype(np.float32),
        "window": b.astype(np.int64),
        "slot": k.astype(np.int64),
    }


def predict_neighbors(ppn_params, neighbors_past: jax.Array, neighbors_mask: jax.Array,
                      ego_next: jax.Array, z: jax.Array | None = None):
    """PPN for every neighbour of the ego, and ESN's ``neighbor_points`` input.

    Args:
      ppn_params: PPN parameters.
      neighbors_past: ``(..., K, 8, 2)`` neighbours' observed positions, ego-relative (m).
      neighbors_mask: ``(..., K)`` bool/0-1, which slots are real neighbours.
      ego_next: ``(..., 2)`` the ego's next displacement (m) -- PPN's robot input.
      z: ``(..., K, 16)`` latents, default zeros (prior mean).
    Returns:
      ``(zonotopes, neighbor_points)``: the neighbours' predicted zonotopes, ego-relative,
      batch ``(..., K, 7)`` (masked slots are computed but meaningless), and ``(..., 8, 2)``
      the masked sum over neighbours of ``[current position, 7 centres]`` (zeros when
      ``K = 0``).

    Array-likes are accepted. ``neighbors_mask``'s shape and ``ego_next``'s batch ``...``
    must broadcast to ``neighbors_past``'s ``(..., K)`` and ``(...)``; ``ValueError``
    otherwise, and for trailing shapes other than the above.
    """
    own = "models.predict_neighbors"
    neighbors_past = shaped(own, "neighbors_past", neighbors_past, (None, OBS_LEN, 2))
    neighbors_mask = shaped(own, "neighbors_mask", neighbors_mask, (None,))
    ego_next = shaped(own, "ego_next", ego_next, (2,))
    slots = neighbors_past.shape[:-2]  # (..., K)
    broadcastable(own, "neighbors_mask", neighbors_mask.shape, slots, "the neighbours'",
                  onto=True)
    broadcastable(own, "ego_next's batch", ego_next.shape[:-1], slots[:-1],
                  "the neighbours'", onto=True)
    if z is not None:
        z = shaped(own, "z", z, (LATENT_DIM,))
        if z.shape != slots + (LATENT_DIM,):
            raise ValueError(f"{own}: z must have shape {slots + (LATENT_DIM,)} (the "
                             f"neighbours' batch and K, then {LATENT_DIM}), got {z.shape}")
    cur = neighbors_past[..., -1, :]  # (..., K, 2)
    rel = neighbors_past - cur[..., None, :]
    robot = jnp.broadcast_to(ego_next[..., None, :], cur.shape)
    if z is None:
        z = jnp.zeros(cur.shape[:-1] + (LATENT_DIM,), cur.dtype)
    zon, _ = ppn_predict(ppn_params, rel, robot, z)
    centers = zon.center + cur[..., None, :]
    pts = jnp.concatenate([cur[..., None, :], centers], axis=-2)  # (..., K, 8, 2)
    m = jnp.asarray(neighbors_mask, pts.dtype)[..., None, None]
    return Zonotope(centers, zon.generators), jnp.sum(pts * m, axis=-3)


def neighbor_points_ground_truth(w: Windows) -> np.ndarray:
    """``(B, 8, 2)``: the masked sum of the neighbours' current position and 7 ground-truth
    future midpoints (ego-relative), for ablations."""
    cur = w.neighbors_past[:, :, -1:]
    mid = 0.5 * (w.neighbors_future[:, :, 1:] + w.neighbors_future[:, :, :-1])
    pts = np.concatenate([cur, mid], axis=2) * w.neighbors_mask[:, :, None, None]
    return pts.sum(axis=1).astype(np.float32)


_predict_neighbors_jit = jax.jit(predict_neighbors)


def esn_arrays(w: Windows, ppn_params=None, chunk: int = 4096,
               neighbor_points: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """ESN samples of ``w`` (windows with >= 1 neighbour are kept): ``goal (N, 2)``,
    ``ego_next (N, 2)``, ``future (N, 8, 2)``, ``neighbor_points (N, 8, 2)`` and ``window
    (N,)`` (index into ``w``). ``neighbor_points`` comes from PPN (``ppn_params``, prior
    mean) unless given, as an ``(n, 8, 2)`` array with one row per window with neighbours
    (``n = len(w.with_neighbors())``); ``ValueError`` for another shape."""
    if not isinstance(w, Windows):
        raise TypeError(f"models.esn_arrays: w must be a zonojax.data.Windows, got "
                        f"{type(w).__name__}")
    chunk = static_int("models.esn_arrays", "chunk", chunk, lo=1)
    idx = np.flatnonzero(w.neighbors_mask.any(axis=1))
    w = w.take(idx)
    if neighbor_points is None:
        if ppn_params is None:
            raise ValueError("esn_arrays needs ppn_params (or neighbor_points)")
        k = int(w.neighbors_mask.sum(axis=1).max()) if len(w) else 1
        parts = []
        for s in range(0, len(w), chunk):
            sl = slice(s, s + chunk)
            _, pts = _predict_neighbors_jit(
                ppn_params, jnp.asarray(w.neighbors_past[sl, :k]),
                jnp.asarray(w.neighbors_mask[sl, :k]), jnp.asarray(w.next_disp[sl]))
            parts.append(np.asarray(pts))
        neighbor_points = (np.concatenate(parts) if parts
                           else np.zeros((0, FUTURE_LEN, 2), np.float32))
    else:
        neighbor_points = np.asarray(neighbor_points)
        want = (len(w), FUTURE_LEN, 2)
        if neighbor_points.shape != want:
            raise ValueError(f"models.esn_arrays: neighbor_points must have shape {want} "
                             f"(one row per window with neighbours, then {FUTURE_LEN} points x "
                             f"2), got {neighbor_points.shape}")
    return {
        "goal": w.goal.astype(np.float32),
        "ego_next": w.next_disp.astype(np.float32),
        "future": w.future.astype(np.float32),
        "neighbor_points": np.asarray(neighbor_points, np.float32),
        "window": idx.astype(np.int64),
    }
