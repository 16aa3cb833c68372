"""Replay of real ETH/UCY scenes (non-reactive, real human motion)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from zonojax.sim.crowds._state import DT, OBS_LEN, CrowdState, check_robot_history, check_state


@struct.dataclass
class ReplayParams:
    """Recorded tracks of one scene, replay index ``i = state.t + 7`` is "now".

    tracks: ``(T, N, 2)`` m world positions; absent frames are filled with the nearest present
      position of the same pedestrian (so histories of a pedestrian who just appeared are
      finite); ``T = 8 + horizon``, row 7 is the start frame.
    present: ``(T, N)`` bool, annotated in the file.
    ped_ids: ``(N,)`` int, the file's pedestrian ids (-1 for empty slots).
    frames: ``(T,)`` int, the file's frame numbers (-1 before the file's first frame).
    """

    tracks: jax.Array
    present: jax.Array
    ped_ids: jax.Array
    frames: jax.Array


def _fill(pos: np.ndarray, present: np.ndarray) -> np.ndarray:
    """Fill absent entries of ``(T, N, 2)``: the last earlier present position, else the first
    later one, else 0."""
    t, n = present.shape
    rows = np.arange(t)[:, None]
    fwd = np.maximum.accumulate(np.where(present, rows, -1), axis=0)
    bwd = np.minimum.accumulate(np.where(present, rows, t)[::-1], axis=0)[::-1]
    src = np.where(fwd >= 0, fwd, np.where(bwd < t, bwd, rows))
    out = np.where(present[..., None], pos, 0.0)
    return out[src, np.arange(n)[None, :]]


def init_replay(scene, start: int, horizon: int, max_agents: int):
    """Replay ``scene`` (a :class:`zonojax.data.Scene`) from time index ``start`` (its current
    frame is ``scene.frames[start]``; the 8-step history reaches back to ``start - 7``, clamped
    to the file's first frame) for ``horizon`` steps.

    Slots go to the pedestrians present at any frame of ``[start, start + horizon]``, in order
    of first appearance, at most ``max_agents`` (later ones are left out). After the file's
    last frame nobody is present. Returns ``(ReplayParams, CrowdState)``.
    """
    t_total = scene.present.shape[0]
    if not 0 <= start < t_total:
        raise ValueError(f"start must be a time index in [0, {t_total}), got {start}")
    if horizon < 0 or max_agents < 1:
        raise ValueError(f"need horizon >= 0 and max_agents >= 1, got {horizon}, {max_agents}")
    idx = np.arange(start - (OBS_LEN - 1), start + horizon + 1)  # T = 8 + horizon
    inside = (idx >= 0) & (idx < t_total)
    cl = np.clip(idx, 0, t_total - 1)
    pres = scene.present[cl] & inside[:, None]
    win = pres[OBS_LEN - 1:]
    active = np.flatnonzero(win.any(axis=0))
    first = np.argmax(win[:, active], axis=0)
    active = active[np.argsort(first, kind="stable")][:max_agents]
    n = len(active)
    pos = np.zeros((len(idx), max_agents, 2))
    present = np.zeros((len(idx), max_agents), bool)
    pos[:, :n] = _fill(np.nan_to_num(scene.positions[cl][:, active]), pres[:, active])
    present[:, :n] = pres[:, active]
    ped_ids = np.full((max_agents,), -1, np.int64)
    ped_ids[:n] = scene.ped_ids[active]
    frames = np.where(inside, scene.frames[cl], -1)
    params = ReplayParams(jnp.asarray(pos, jnp.float32), jnp.asarray(present),
                          jnp.asarray(ped_ids), jnp.asarray(frames))
    return params, replay_state(params, 0)


def replay_state(params: ReplayParams, t) -> CrowdState:
    """The crowd state ``t`` steps after the start (past the horizon: nobody present)."""
    t = jnp.asarray(t, jnp.int32)
    n_t = params.tracks.shape[0]
    i = t + OBS_LEN - 1
    hidx = jnp.clip(i - jnp.arange(OBS_LEN - 1, -1, -1), 0, n_t - 1)
    history = jnp.swapaxes(params.tracks[hidx], 0, 1)  # (N, 8, 2)
    mask = params.present[jnp.clip(i, 0, n_t - 1)] & (i < n_t)
    velocity = jnp.where(mask[:, None], (history[:, -1] - history[:, -2]) / DT, 0.0)
    goal = params.tracks[-1]
    return CrowdState(history, velocity, goal, jnp.linalg.norm(velocity, axis=-1), mask, t)


def replay_step(params: ReplayParams, state: CrowdState, robot_history, key) -> CrowdState:
    """Advance to the next recorded frame (ignores the robot and ``key``)."""
    del key
    check_state("crowds.replay_step", state)
    check_robot_history(robot_history)
    return replay_state(params, state.t + 1)
