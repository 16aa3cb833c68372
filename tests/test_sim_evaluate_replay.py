"""Real-crowd replay trials: the robot replaces a real ETH/UCY pedestrian."""

import numpy as np
import pytest

from zonojax.data import read_scene, resolve_data_dir
from zonojax.sim import env as E
from zonojax.sim import evaluate as V


@pytest.fixture(scope="module")
def scene():
    path = resolve_data_dir(None) / "zara1" / "test" / "crowds_zara01.txt"
    return read_scene(path)


def _raw_tracks(path):
    """Plain read of the file: {ped_id: [(frame, x, y), ...]} sorted by frame."""
    tracks = {}
    with open(path) as f:
        lines = f.readlines()
    for line in lines:
        parts = line.split()
        if len(parts) != 4:
            continue
        f, p, x, y = float(parts[0]), int(float(parts[1])), float(parts[2]), float(parts[3])
        tracks.setdefault(p, []).append((f, x, y))
    return {p: sorted(v) for p, v in tracks.items()}


def test_replay_start_and_goal_come_from_the_file(scene):
    env = E.EnvConfig()
    tr = V.replay_trials(scene, env, limit=12)
    raw = _raw_tracks(scene.path)
    assert len(tr.ped_ids) == 12
    for i, pid in enumerate(tr.ped_ids):
        t = raw[int(pid)]
        start = np.array(t[7][1:])  # 8th annotated position: the 8 before are the history
        goal = np.array(t[-1][1:])  # the person's real end point
        assert np.allclose(np.asarray(tr.scenarios.robot[i, :2]), start, atol=1e-5)
        assert np.allclose(np.asarray(tr.scenarios.goal[i]), goal, atol=1e-5)
        assert np.allclose(np.asarray(tr.scenarios.robot_history[i]),
                           np.array([q[1:] for q in t[:8]]), atol=1e-5)
        assert tr.horizons[i] == len(t) - 8
        real = tr.real_paths[i, :tr.horizons[i] + 1]
        assert np.allclose(real, np.array([q[1:] for q in t[7:]]), atol=1e-5)
        # the replaced person is not in the replayed crowd
        slot = np.asarray(tr.crowd_params.ped_ids[i]) == pid
        assert slot.sum() == 1 and not np.asarray(tr.crowd_params.present[i])[:, slot].any()
        # everybody else present at the start frame is replayed at their file position
        f0 = t[7][0]
        others = {p: v for p, v in raw.items() if p != pid}
        ids = np.asarray(tr.crowd_params.ped_ids[i])
        mask0 = np.asarray(tr.crowds.mask[i])
        pos0 = np.asarray(tr.crowds.history[i, :, -1])
        for p, v in others.items():
            at = [q for q in v if q[0] == f0]
            if at:
                j = int(np.flatnonzero(ids == p)[0])
                assert mask0[j] and np.allclose(pos0[j], at[0][1:], atol=1e-5)


def test_replay_errors_against_loops():
    rng = np.random.default_rng(0)
    robot = rng.normal(size=(3, 11, 2))
    real = rng.normal(size=(3, 11, 2))
    h = np.array([10, 4, 7])
    ade, fde = V.replay_errors(robot, real, h)
    for i in range(3):
        e = [np.hypot(*(robot[i, t] - real[i, t])) for t in range(h[i] + 1)]
        assert np.isclose(ade[i], sum(e) / len(e)) and np.isclose(fde[i], e[-1])


def test_replay_closed_loop_runs(scene):
    env = E.EnvConfig()
    tr = V.replay_trials(scene, env, limit=6)
    res, per = V.run_replay(tr, V.social_force_robot(capacity=20), env, progress=False)
    assert per["ade"].shape == (6,) and np.all(np.isfinite(per["ade"]))
    # the robot starts where the person started: zero error at t = 0
    assert np.allclose(res.trajectory.robot[:, 0, :2], tr.real_paths[:, 0], atol=1e-5)
    s = V.summarize_replay(per)
    assert s["trials"] == 6 and 0.0 <= s["success_rate"] <= 1.0
    floor, _ = V.follower_errors(tr.real_paths, tr.horizons, env.lip)
    assert np.array_equal(per["ade_floor"], floor) and s["ade_floor_mean"] == np.mean(floor)


def test_replay_errors_when_the_batch_stopped_early():
    """Every robot arrived before the longest horizon: they stay at their last position."""
    rng = np.random.default_rng(1)
    robot = rng.normal(size=(2, 6, 2))
    real = rng.normal(size=(2, 10, 2))
    h = np.array([9, 3])
    ade, fde = V.replay_errors(robot, real, h)
    for i in range(2):
        pos = [robot[i, min(t, 5)] for t in range(h[i] + 1)]
        e = [np.hypot(*(p - real[i, t])) for t, p in enumerate(pos)]
        assert np.isclose(ade[i], sum(e) / len(e)) and np.isclose(fde[i], e[-1])


def test_steady_top_speed_holds_v_max_through_lip_step():
    """Independent of the closed form: bisect the foot placement that keeps v = v_max
    through ``lip.step``, then measure the step's displacement."""
    from zonojax.lip import LIPParams, step

    lip = LIPParams()
    vmax = lip.v_bounds[1]
    lo, hi = lip.u_f_bounds
    x = np.array([0.0, 0.0, vmax, 0.0])
    for _ in range(60):  # v+ decreases in u_f
        mid = 0.5 * (lo + hi)
        v1 = float(step(lip, x, np.array([mid, 0.0]))[2])
        lo, hi = (mid, hi) if v1 > vmax else (lo, mid)
    x1 = np.asarray(step(lip, x, np.array([0.5 * (lo + hi), 0.0])), float)
    assert np.isclose(x1[2], vmax, atol=1e-5)
    assert np.isclose(V.steady_top_speed(lip), x1[0] / lip.step_time, rtol=1e-5)


def test_follower_errors_straight_lines_and_catching_up():
    c = V.steady_top_speed() * 0.4  # the follower's largest step (m)
    t = np.arange(11)[:, None]
    slow = np.concatenate([0.8 * c * t, 0 * t], 1)  # slower than the cap: no lag
    fast = np.concatenate([2.0 * c * t, 0 * t], 1)  # twice the cap: lag c per step
    # fast for 3 steps, then standing still: the follower catches up 1 step later... and stays
    stop = np.concatenate([np.minimum(t, 3) * 2.0 * c, 0 * t], 1)
    h = np.array([10, 10, 10, 6])
    paths = np.stack([slow, fast, stop, fast])
    ade, fde = V.follower_errors(paths, h)
    assert np.allclose(ade[0], 0.0) and np.allclose(fde[0], 0.0)
    assert np.isclose(ade[1], c * np.mean(np.arange(11))) and np.isclose(fde[1], 10 * c)
    lag_stop = [0, 1, 2, 3, 2, 1, 0, 0, 0, 0, 0]  # in units of c
    assert np.isclose(ade[2], c * np.mean(lag_stop)) and np.isclose(fde[2], 0.0)
    assert np.isclose(ade[3], c * np.mean(np.arange(7))) and np.isclose(fde[3], 6 * c)
