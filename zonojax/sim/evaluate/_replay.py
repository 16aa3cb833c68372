"""Social acceptability on real crowds (the paper's Definition 2, measured in closed loop).

The robot takes the place of one real pedestrian of a held-out ETH/UCY test scene: it starts
where that person was 8 frames after first appearing (those 8 real positions are its
history; its heading is their last displacement's direction and its speed that
displacement's speed, clipped to the LIP velocity bounds), its goal is the person's real end
point, and everybody else is replayed from the file (``zonojax.sim.crowds`` replay; the
person the robot replaces is removed from the replay). The robot's path is compared with
the person's real path, time-aligned from the start frame to the person's last frame:

* ``ade``: mean over those ``H + 1`` instants of ``||robot_t - person_t||``;
* ``fde``: the same at the person's last frame ``H``;
* ``success``: the robot comes within ``goal_tolerance`` of the goal within its step budget
  ``ceil(budget_factor * H) + budget_extra`` (the robot walks at most 1 m/s, some people
  faster); metrics are cut at each trial's own budget, the batch runs to the largest
  budget (or until every robot has arrived);
* ``min_distance`` / ``collision``: against every replayed person, up to arrival;
* ``ade_floor`` / ``fde_floor`` (:func:`follower_errors`): the same errors for a follower
  that walks exactly the person's path, as fast as the person but never faster than the
  LIP's steady top speed (0.89 m/s at ``v_max`` = 1 m/s): how much of ``ade`` the speed
  bound alone forces wherever people walk faster than the robot can.

**Eligible pedestrians**: tracks with no gap (all tracks of the five test files are
gap-free), at least ``min_frames`` = 16 frames (8 of history + at least 8 to walk), and a
start-to-end distance above ``min_travel`` = 2 m (somebody standing still has nothing to
plan), and a horizon ``H <= max_horizon`` = 125 steps (50 s; the few longer tracks are
people lingering for minutes, which would set the whole batch's scan length). All trials of
a scene run as one batch.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from zonojax.sim._env import OBS_LEN, EnvConfig, Scenario


@dataclasses.dataclass(frozen=True)
class ReplayConfig:
    min_frames: int = 16
    min_travel: float = 2.0
    budget_factor: float = 1.5
    budget_extra: int = 10
    max_horizon: int = 125
    bucket: int = 25  # the batch's scan length is rounded up to a multiple of this


@dataclasses.dataclass
class ReplayTrials:
    """The replay trials of one scene, one batch.

    ``scenarios``: :class:`Scenario` with a leading trial axis; ``crowd_params`` /
    ``crowds``: per-trial :class:`zonojax.sim.crowds.ReplayParams` and initial crowd states;
    ``real_paths``: ``(B, n_steps + 1, 2)`` the replaced person's real positions from the
    start frame on (held at the end point after their last frame); ``horizons``: ``(B,)``
    ``H`` (steps of real motion); ``budgets``: ``(B,)`` each trial's step budget;
    ``ped_ids``: ``(B,)``; ``n_steps``: the batch's scan length (the largest budget).
    """

    scene: str
    scenarios: Scenario
    crowd_params: object
    crowds: object
    real_paths: np.ndarray
    horizons: np.ndarray
    budgets: np.ndarray
    ped_ids: np.ndarray
    n_steps: int


def eligible_pedestrians(scene, config: ReplayConfig = ReplayConfig()) -> np.ndarray:
    """Slot indices (into ``scene.ped_ids``) of the pedestrians a robot can replace."""
    pr = scene.present
    t_total = pr.shape[0]
    first = np.argmax(pr, axis=0)
    last = t_total - 1 - np.argmax(pr[::-1], axis=0)
    length = last - first + 1
    gap_free = pr.sum(axis=0) == length
    start = np.minimum(first + OBS_LEN - 1, last)
    cols = np.arange(pr.shape[1])
    travel = np.linalg.norm(scene.positions[last, cols] - scene.positions[start, cols], axis=-1)
    ok = gap_free & (length >= config.min_frames) & (travel > config.min_travel)
    ok &= (last - start) <= config.max_horizon
    return np.flatnonzero(ok)


def _filled_positions(scene) -> np.ndarray:
    """``(T, P, 2)``: absent entries take the last earlier present position, else the first
    later one (what the crowd replay shows of a pedestrian before/after their track)."""
    pr = scene.present
    t, n = pr.shape
    rows = np.arange(t)[:, None]
    fwd = np.maximum.accumulate(np.where(pr, rows, -1), axis=0)
    bwd = np.minimum.accumulate(np.where(pr, rows, t)[::-1], axis=0)[::-1]
    src = np.where(fwd >= 0, fwd, np.where(bwd < t, bwd, rows))
    pos = np.where(pr[..., None], np.nan_to_num(scene.positions), 0.0)
    return pos[src, np.arange(n)[None, :]]


def replay_trials(scene, env: EnvConfig, config: ReplayConfig = ReplayConfig(),
                  limit: int | None = None) -> ReplayTrials | None:
    """Build the replay trials of ``scene`` (a :class:`zonojax.data.Scene`), one batch (the
    same slots as :func:`zonojax.sim.crowds.init_replay` would give each trial: everybody
    present during the trial's window, in order of first appearance, padded to the batch's
    largest count). ``limit``: only the first ``limit`` eligible pedestrians (file order)."""
    from zonojax.sim import crowds

    elig = eligible_pedestrians(scene, config)
    if limit is not None:
        elig = elig[:limit]
    if elig.size == 0:
        return None
    pr = scene.present
    t_total = pr.shape[0]
    first = np.argmax(pr, axis=0)
    last = t_total - 1 - np.argmax(pr[::-1], axis=0)
    starts = first[elig] + OBS_LEN - 1
    horizons = last[elig] - starts
    budgets = np.ceil(config.budget_factor * horizons).astype(int) + config.budget_extra
    n_steps = int(math.ceil(budgets.max() / config.bucket) * config.bucket)
    filled = _filled_positions(scene)
    win = np.arange(-(OBS_LEN - 1), n_steps + 1)
    rows, slots_list = [], []
    for s in starts:
        idx = s + win
        inside = (idx >= 0) & (idx < t_total)
        cl = np.clip(idx, 0, t_total - 1)
        pres = pr[cl] & inside[:, None]
        w = pres[OBS_LEN - 1:]
        active = np.flatnonzero(w.any(axis=0))
        firsts = np.argmax(w[:, active], axis=0)
        active = active[np.argsort(firsts, kind="stable")]
        rows.append((cl, inside, pres))
        slots_list.append(active)
    n_slots = max(1, max(len(a) for a in slots_list))
    b = len(elig)
    tracks = np.zeros((b, len(win), n_slots, 2), np.float32)
    present = np.zeros((b, len(win), n_slots), bool)
    ids = np.full((b, n_slots), -1, np.int64)
    frames = np.full((b, len(win)), -1, np.int64)
    for i, ((cl, inside, pres), active) in enumerate(zip(rows, slots_list)):
        n = len(active)
        tracks[i, :, :n] = filled[cl][:, active]
        present[i, :, :n] = pres[:, active]
        ids[i, :n] = scene.ped_ids[active]
        frames[i] = np.where(inside, scene.frames[cl], -1)
        present[i, :, ids[i] == scene.ped_ids[elig[i]]] = False  # the robot replaces them
    params = crowds.ReplayParams(jnp.asarray(tracks), jnp.asarray(present), jnp.asarray(ids),
                                 jnp.asarray(frames))
    states = jax.jit(jax.vmap(lambda p: crowds.replay_state(p, 0)))(params)
    dtype = jnp.zeros(()).dtype
    lo, hi = env.lip.v_bounds
    hist = np.stack([scene.positions[s - OBS_LEN + 1:s + 1, k] for s, k in zip(starts, elig)])
    disp = hist[:, -1] - hist[:, -2]
    speed = np.clip(np.linalg.norm(disp, axis=-1) / env.dt, lo, hi)
    heading = np.arctan2(disp[:, 1], disp[:, 0])
    robot = np.stack([hist[:, -1, 0], hist[:, -1, 1], speed, heading], axis=-1)
    goal = scene.positions[last[elig], elig]
    paths = np.zeros((b, n_steps + 1, 2))
    for i, (s, k) in enumerate(zip(starts, elig)):
        real = scene.positions[s:last[k] + 1, k]
        paths[i, :len(real)] = real
        paths[i, len(real):] = real[-1]
    scs = Scenario(jnp.asarray(robot, dtype), jnp.asarray(hist, dtype), jnp.asarray(goal, dtype),
                   states.history, states.velocity, states.goal, states.mask)
    return ReplayTrials(scene.name, scs, params, states, paths, horizons, budgets,
                        scene.ped_ids[elig], n_steps)


def replay_errors(robot_xy: np.ndarray, real_paths: np.ndarray, horizons: np.ndarray):
    """``(ade (B,), fde (B,))`` of robot positions ``(B, T + 1, 2)`` against the real paths,
    over instants ``0..H`` of each trial. A batch that stopped early (every robot arrived)
    has fewer instants than the longest ``H``: the robots stayed where they arrived, so
    their last position is repeated."""
    need = int(np.max(horizons)) + 1
    if robot_xy.shape[1] < need:
        pad = np.repeat(robot_xy[:, -1:], need - robot_xy.shape[1], axis=1)
        robot_xy = np.concatenate([robot_xy, pad], axis=1)
    err = np.linalg.norm(robot_xy - real_paths[:, :robot_xy.shape[1]], axis=-1)
    t = np.arange(err.shape[1])[None, :]
    inside = t <= horizons[:, None]
    ade = np.sum(np.where(inside, err, 0.0), axis=1) / (horizons + 1)
    fde = err[np.arange(err.shape[0]), horizons]
    return ade, fde


def steady_top_speed(lip=None) -> float:
    """The fastest sustained LIP walking speed (m/s): ``v_max`` held at every step
    (``lip.steady_foot``), its step's displacement over the step time."""
    from zonojax.lip import LIPParams, steady_foot, step_displacement

    lip = LIPParams() if lip is None else lip
    v = lip.v_bounds[1]
    return float(step_displacement(lip, v, steady_foot(lip, v))) / lip.step_time


def follower_errors(real_paths: np.ndarray, horizons: np.ndarray, lip=None):
    """``(ade (B,), fde (B,))`` (m) of the speed-capped follower against the real paths
    ``(B, T + 1, 2)`` over instants ``0..H`` (as :func:`replay_errors`).

    The follower starts at the person's start position and advances along the person's
    polyline by ``min(their step, cap T)`` per step, ``cap`` = :func:`steady_top_speed`:
    it never leaves the person's path and never overtakes them, so its error is the lag
    the speed bound forces. A rough floor for a planner's ``ade`` under that bound (a
    planner may cut a corner to gain a little), not a guarantee."""
    from zonojax.lip import LIPParams

    lip = LIPParams() if lip is None else lip
    cap = steady_top_speed(lip) * lip.step_time
    ade, fde = np.zeros(len(horizons)), np.zeros(len(horizons))
    for i, (path, h) in enumerate(zip(np.asarray(real_paths, float), np.asarray(horizons))):
        pts = path[:int(h) + 1]
        s_real = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
        s = np.zeros_like(s_real)
        for k in range(1, len(s)):
            s[k] = min(s_real[k], s[k - 1] + cap)
        pos = np.stack([np.interp(s, s_real, pts[:, 0]), np.interp(s, s_real, pts[:, 1])], -1)
        err = np.linalg.norm(pos - pts, axis=1)
        ade[i], fde[i] = err.mean(), err[-1]
    return ade, fde


def replay_crowd_model():
    """The crowd model of replay trials (per-trial tracks, no wrap)."""
    from zonojax.sim import crowds
    from zonojax.sim.evaluate._loop import CrowdModel

    return CrowdModel("replay", None, crowds.get_model("replay").step, batched_params=True,
                      wrap=False)


def run_replay(trials: ReplayTrials, planner, env: EnvConfig | None = None, *, chunk: int = 25,
               progress: bool = True, label: str = ""):
    """Run one scene's replay trials; returns ``(Result, per-trial dict of arrays)`` with
    ``ade``, ``fde``, ``success``, ``min_distance``, ``collision``, ``robot_caused_collision``,
    ``horizon``, ``ped_id``."""
    from zonojax.sim.evaluate._loop import run_trials

    env = EnvConfig() if env is None else env
    env = dataclasses.replace(env, n_steps=trials.n_steps)
    r = run_trials(env, replay_crowd_model(), planner, scenarios=trials.scenarios,
                   crowds=trials.crowds, crowd_params=trials.crowd_params, chunk=chunk,
                   progress=progress, label=label, budgets=trials.budgets, stop_when_done=True)
    xy = np.asarray(r.trajectory.robot[..., :2])
    ade, fde = replay_errors(xy, trials.real_paths, trials.horizons)
    ade_floor, fde_floor = follower_errors(trials.real_paths, trials.horizons, env.lip)
    m = r.metrics
    per = {"ade": ade, "fde": fde, "ade_floor": ade_floor, "fde_floor": fde_floor,
           "success": np.asarray(m.success),
           "min_distance": np.asarray(m.min_distance), "collision": np.asarray(m.collision),
           "robot_caused_collision": np.asarray(m.robot_caused_collision),
           "steps_to_goal": np.asarray(m.steps_to_goal), "horizon": trials.horizons,
           "ped_id": trials.ped_ids}
    return r, per


def summarize_replay(per: dict) -> dict:
    """Aggregates of :func:`run_replay`'s per-trial arrays (medians and means)."""
    md = per["min_distance"][np.isfinite(per["min_distance"])]
    return {
        "trials": len(per["ade"]),
        "ade_mean": float(np.mean(per["ade"])), "ade_median": float(np.median(per["ade"])),
        "fde_mean": float(np.mean(per["fde"])), "fde_median": float(np.median(per["fde"])),
        "ade_floor_mean": float(np.mean(per["ade_floor"])),
        "fde_floor_mean": float(np.mean(per["fde_floor"])),
        "success_rate": float(np.mean(per["success"])),
        "collision_rate": float(np.mean(per["collision"])),
        "robot_caused_collision_rate": float(np.mean(per["robot_caused_collision"])),
        "min_distance_median": float(np.median(md)) if md.size else None,
    }
