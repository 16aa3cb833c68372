"""Evaluation of PPN and ESN against the ground-truth midpoints (DESIGN §5), and the
baselines that need no training.

Metrics (metres; samples as in ``zonojax.models._samples``):

* ``ade``: mean over samples and the 7 zonotopes of ``||c_i - T_mid,i||``; ``fde``: the
  same for the last one; ``per_horizon``: the 7 per-step means.
* ``containment``: fraction of ground-truth midpoints inside their zonotope;
  ``containment_segments``: fraction of ``(sample, i)`` whose two waypoints ``T_i`` and
  ``T_{i+1}`` are both inside ``Z_i`` -- then the whole walked segment is (convexity).
* ``area``: mean zonotope area (m^2).
* ``best_of_20``: ``min`` over 20 latent draws ``z ~ N(0, scale^2 I)`` of the ADE and,
  separately, of the FDE, averaged over samples.
* Baselines: ``cv_observed`` (constant velocity, the last observed displacement),
  ``cv_next`` (constant velocity, the given next displacement: ESN and PPN's robot know
  only the ego's), and for ESN ``straight_to_goal`` (straight line to the goal at the
  current observed speed, stopping at the goal).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from zonojax.models._networks import LATENT_DIM, esn_predict, ppn_predict
from zonojax.models.losses import midpoints
from zonojax.zonotope import Zonotope, area, contains

__all__ = [
    "baseline_cv",
    "baseline_straight_to_goal",
    "evaluate_esn",
    "evaluate_ppn",
    "trajectory_metrics",
    "zonotope_metrics",
]

_STEPS = np.arange(1, 9, dtype=np.float64)[:, None]  # waypoint k at k steps


def trajectory_metrics(centers: np.ndarray, future: np.ndarray) -> dict:
    """ADE/FDE/per-horizon of ``centers (N, 7, 2)`` against the midpoints of ``future``."""
    err = np.linalg.norm(np.asarray(centers, np.float64)
                         - np.asarray(midpoints(np.asarray(future, np.float64))), axis=-1)
    return {"ade": float(err.mean()), "fde": float(err[:, -1].mean()),
            "per_horizon": err.mean(axis=0).tolist()}


def _waypoints_to_centers(waypoints: np.ndarray) -> np.ndarray:
    return 0.5 * (waypoints[:, 1:] + waypoints[:, :-1])


def baseline_cv(velocity: np.ndarray) -> np.ndarray:
    """Constant velocity ``v (N, 2)`` per 0.4 s step -> the 7 midpoint 'centres'."""
    return _waypoints_to_centers(_STEPS[None] * np.asarray(velocity, np.float64)[:, None])


def baseline_straight_to_goal(goal: np.ndarray, speed: np.ndarray) -> np.ndarray:
    """Straight line to ``goal (N, 2)`` at ``speed (N,)`` m/step, stopping there."""
    goal = np.asarray(goal, np.float64)
    dist = np.linalg.norm(goal, axis=-1)
    unit = goal / np.maximum(dist, 1e-9)[:, None]
    travelled = np.minimum(_STEPS[None, :, 0] * np.asarray(speed)[:, None], dist[:, None])
    return _waypoints_to_centers(travelled[..., None] * unit[:, None])


@jax.jit
def _zono_stats(center, generators, future):
    z = Zonotope(center, generators)
    t_mid = midpoints(future)
    inside = contains(z, t_mid)
    seg = contains(z, future[..., :-1, :]) & contains(z, future[..., 1:, :])
    return inside, seg, area(z)


def zonotope_metrics(z: Zonotope, future: np.ndarray, chunk: int = 65536) -> dict:
    """Trajectory metrics plus containment and area of zonotopes ``(N, 7)``."""
    out = trajectory_metrics(np.asarray(z.center), future)
    ins, seg, ar = [], [], []
    for s in range(0, len(future), chunk):
        a, b, c = _zono_stats(jnp.asarray(z.center[s:s + chunk]),
                              jnp.asarray(z.generators[s:s + chunk]),
                              jnp.asarray(future[s:s + chunk]))
        ins.append(np.asarray(a))
        seg.append(np.asarray(b))
        ar.append(np.asarray(c))
    ins, seg, ar = np.concatenate(ins), np.concatenate(seg), np.concatenate(ar)
    out.update(containment=float(ins.mean()), containment_segments=float(seg.mean()),
               containment_per_horizon=ins.mean(axis=0).tolist(), area=float(ar.mean()))
    return out


def _best_of(centers_k: np.ndarray, future: np.ndarray) -> dict:
    """``centers_k (K, N, 7, 2)`` -> best-of-K ADE and FDE."""
    err = np.linalg.norm(centers_k - np.asarray(midpoints(future))[None], axis=-1)  # K N 7
    return {"ade": float(err.mean(-1).min(0).mean()), "fde": float(err[..., -1].min(0).mean()),
            "k": int(centers_k.shape[0])}


def _chunked(fn, arrays: dict, chunk: int):
    n = len(next(iter(arrays.values())))
    parts = [fn(**{k: jnp.asarray(v[s:s + chunk]) for k, v in arrays.items()})
             for s in range(0, n, chunk)]
    return jax.tree_util.tree_map(lambda *x: np.concatenate([np.asarray(a) for a in x]), *parts)


@jax.jit
def _ppn_mean(params, past, robot_next):
    z = jnp.zeros(past.shape[:-2] + (LATENT_DIM,), past.dtype)
    zon, end = ppn_predict(params, past, robot_next, z)
    return zon.center, zon.generators, end


@jax.jit
def _esn_mean(params, goal, neighbor_points, ego_next):
    z = jnp.zeros(goal.shape[:-1] + (LATENT_DIM,), goal.dtype)
    zon = esn_predict(params, goal, neighbor_points, ego_next, z)
    return zon.center, zon.generators


def _check_inputs(data: dict, n_samples: int) -> None:
    if int(n_samples) < 1:
        raise ValueError(f"n_samples (latent draws for best-of-K) must be >= 1, got {n_samples}")
    if len(data["future"]) == 0:
        raise ValueError("no samples to evaluate (the split has no windows with a neighbour)")


def _sample_centers(fn, params, arrays, n_samples, scale, seed, chunk):
    key = jax.random.PRNGKey(seed)
    n = len(next(iter(arrays.values())))
    out = []
    for k in jax.random.split(key, n_samples):
        z = np.asarray(scale * jax.random.normal(k, (n, LATENT_DIM)))
        out.append(_chunked(lambda **a: fn(params, **a), {**arrays, "z": z}, chunk))
    return np.stack(out)


@jax.jit
def _ppn_centers_z(params, past, robot_next, z):
    return ppn_predict(params, past, robot_next, z)[0].center


@jax.jit
def _esn_centers_z(params, goal, neighbor_points, ego_next, z):
    return esn_predict(params, goal, neighbor_points, ego_next, z).center


def evaluate_ppn(params, data: dict, n_samples: int = 20, scale: float = 1.3, seed: int = 0,
                 chunk: int = 65536) -> tuple[dict, dict]:
    """Metrics of PPN on samples ``data`` (``ppn_arrays``). Returns ``(metrics, preds)``."""
    _check_inputs(data, n_samples)
    arrays = {"past": data["past"], "robot_next": data["robot_next"]}
    c, g, end = _chunked(lambda **a: _ppn_mean(params, **a), arrays, chunk)
    fut = np.asarray(data["future"])
    m = zonotope_metrics(Zonotope(c, g), fut, chunk)
    m["end_error"] = float(np.linalg.norm(end - fut[:, -1], axis=-1).mean())
    m["n_samples"] = len(fut)
    m["best_of_20"] = _best_of(
        _sample_centers(_ppn_centers_z, params, arrays, n_samples, scale, seed, chunk), fut)
    m["best_of_20"]["scale"] = scale
    vel = np.asarray(data["past"][:, -1] - data["past"][:, -2])
    m["baselines"] = {"cv_observed": trajectory_metrics(baseline_cv(vel), fut)}
    return m, {"center": c, "generators": g, "end_hat": end, "future": fut}


def evaluate_esn(params, data: dict, past: np.ndarray | None = None, n_samples: int = 20,
                 scale: float = 1.0, seed: int = 0, chunk: int = 65536) -> tuple[dict, dict]:
    """Metrics of ESN on samples ``data`` (``esn_arrays``); ``past (N, 8, 2)`` (the ego's
    observed positions) enables the observed-velocity baselines. ``(metrics, preds)``."""
    _check_inputs(data, n_samples)
    arrays = {k: data[k] for k in ("goal", "neighbor_points", "ego_next")}
    c, g = _chunked(lambda **a: _esn_mean(params, **a), arrays, chunk)
    fut = np.asarray(data["future"])
    m = zonotope_metrics(Zonotope(c, g), fut, chunk)
    m["n_samples"] = len(fut)
    m["best_of_20"] = _best_of(
        _sample_centers(_esn_centers_z, params, arrays, n_samples, scale, seed, chunk), fut)
    m["best_of_20"]["scale"] = scale
    base = {"cv_next": trajectory_metrics(baseline_cv(data["ego_next"]), fut)}
    if past is not None:
        vel = np.asarray(past[:, -1] - past[:, -2])
        base["cv_observed"] = trajectory_metrics(baseline_cv(vel), fut)
        base["straight_to_goal"] = trajectory_metrics(
            baseline_straight_to_goal(data["goal"], np.linalg.norm(vel, axis=-1)), fut)
    m["baselines"] = base
    return m, {"center": c, "generators": g, "future": fut}
