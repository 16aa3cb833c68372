"""Environment of the closed loop: reset distributions, wrap, sensing (zonojax.sim.env)."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import stats

from zonojax.sim import env as E


@pytest.fixture(scope="module")
def batch():
    cfg = E.EnvConfig(n_pedestrians=12)
    keys = jax.random.split(jax.random.PRNGKey(3), 3000)
    sc = jax.jit(jax.vmap(lambda k: E.reset(cfg, k)))(keys)
    return cfg, jax.tree.map(np.asarray, sc)


def test_robot_start_distribution(batch):
    _, sc = batch
    assert np.all(sc.robot[:, 0] == 0.0)
    assert np.all(sc.robot[:, 2] == 0.0) and np.all(sc.robot[:, 3] == 0.0)
    y = sc.robot[:, 1]
    assert y.min() >= 0.0 and y.max() <= 13.0
    # uniform on [0, 13]: Kolmogorov-Smirnov against the exact CDF
    assert stats.kstest(y, stats.uniform(0.0, 13.0).cdf).pvalue > 1e-3
    assert np.allclose(sc.goal, [10.0, 10.0])
    # the robot stood still before the start
    assert np.allclose(sc.robot_history, sc.robot[:, None, :2])


def test_pedestrian_initial_distribution(batch):
    cfg, sc = batch
    pos = sc.ped_histories[:, :, -1]  # (B, P, 2)
    assert pos.min() >= 0.0 and pos.max() <= cfg.arena_size
    d = np.linalg.norm(pos - sc.robot[:, None, :2], axis=-1)
    assert d.min() >= cfg.spawn_clearance
    # uniform in the arena away from the start: compare the x marginal of pedestrians far
    # from the robot's row (where the clearance disc cannot matter) with U[0, 14]
    far = np.abs(pos[..., 1] - sc.robot[:, None, 1]) > 2.0
    assert stats.kstest(pos[..., 0][far], stats.uniform(0.0, 14.0).cdf).pvalue > 1e-3
    speed = np.linalg.norm(sc.ped_velocities, axis=-1).ravel()
    lo, hi = cfg.ped_speed
    assert speed.min() >= lo - 1e-5 and speed.max() <= hi + 1e-5
    assert stats.kstest(speed, stats.uniform(lo, hi - lo).cdf).pvalue > 1e-3
    heading = np.arctan2(sc.ped_velocities[..., 1], sc.ped_velocities[..., 0]).ravel() % (2 * np.pi)
    assert stats.kstest(heading, stats.uniform(0, 2 * np.pi).cdf).pvalue > 1e-3
    assert np.all(sc.ped_mask)


def test_pedestrian_history_is_a_noisy_straight_walk(batch):
    cfg, sc = batch
    h = sc.ped_histories
    t = (np.arange(8) - 7) * cfg.dt
    ideal = h[:, :, -1:, :] + t[None, None, :, None] * sc.ped_velocities[:, :, None, :]
    resid = h - ideal
    assert np.all(resid[:, :, -1] == 0.0)
    std = resid[:, :, :-1].std()
    assert abs(std - cfg.history_noise) < 0.1 * cfg.history_noise
    # goals straight ahead at goal_distance
    ahead = sc.ped_goals - h[:, :, -1]
    assert np.allclose(np.linalg.norm(ahead, axis=-1), cfg.goal_distance, rtol=1e-4)


def test_reset_is_deterministic_and_key_dependent():
    cfg = E.EnvConfig(n_pedestrians=4)
    a = E.reset(cfg, jax.random.PRNGKey(0))
    b = E.reset(cfg, jax.random.PRNGKey(0))
    c = E.reset(cfg, jax.random.PRNGKey(1))
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    assert not np.array_equal(a.ped_histories, c.ped_histories)


def test_bad_config_raises():
    with pytest.raises(ValueError):
        E.EnvConfig(n_pedestrians=-1)
    with pytest.raises(ValueError):
        E.EnvConfig(start_y=(3.0, 1.0))
    with pytest.raises(ValueError):
        E.EnvConfig(sensing_radius=0.0)


def test_wrap_offset_against_brute_force():
    cfg = E.EnvConfig()
    rng = np.random.default_rng(0)
    pts = rng.uniform(-40, 55, size=(500, 2))
    off = np.asarray(E.wrap_offset(cfg, jnp.asarray(pts)))
    lo, side = -cfg.wrap_margin, cfg.arena_size + 2 * cfg.wrap_margin
    for p, o in zip(pts, off):
        q = p.copy()
        for i in range(2):  # brute force: add/subtract the side until inside
            while q[i] < lo:
                q[i] += side
            while q[i] >= lo + side:
                q[i] -= side
        assert np.allclose(p + o, q, atol=1e-9)


def test_wrap_crowd_moves_history_and_goal_together():
    from zonojax.sim import crowds

    hist = np.zeros((3, 8, 2))
    hist[0] = np.stack([np.linspace(14.0, 16.5, 8), np.full(8, 5.0)], -1)  # walks out at x
    hist[1] = np.stack([np.full(8, 3.0), np.linspace(0.0, -2.5, 8)], -1)  # walks out at y
    hist[2] = np.stack([np.linspace(5, 6, 8), np.linspace(5, 6, 8)], -1)  # stays inside
    st = crowds.init(jnp.asarray(hist), goal=jnp.asarray([[50.0, 5.0], [3.0, -50.0], [7, 7]]))
    cfg = E.EnvConfig()
    w = E.wrap_crowd(cfg, st)
    side = cfg.arena_size + 2 * cfg.wrap_margin
    assert np.allclose(np.asarray(w.history[0]), hist[0] - [side, 0])
    assert np.allclose(np.asarray(w.history[1]), hist[1] + [0, side])
    assert np.allclose(np.asarray(w.history[2]), hist[2])
    assert np.allclose(np.asarray(w.goal[0]), [50.0 - side, 5.0])
    # velocities (and so every model's view of the walk) are unchanged
    assert np.allclose(np.asarray(w.velocity), np.asarray(st.velocity))


def _observe_reference(cfg, robot, hist, mask, cap):
    d = np.linalg.norm(hist[:, -1] - robot[:2], axis=-1)
    sensed = [i for i in range(len(d)) if mask[i] and d[i] <= cfg.sensing_radius]
    return sorted(sensed, key=lambda i: d[i])[:cap]


@pytest.mark.parametrize("cap", [None, 3, 40])
def test_observe_sensing_radius_and_nearest_first(cap):
    cfg = E.EnvConfig(n_pedestrians=20)
    rng = np.random.default_rng(1)
    f = jax.jit(lambda r, h, m: E.observe(cfg, r, jnp.zeros((8, 2)), jnp.zeros(2), h, m, cap))
    for _ in range(20):
        robot = np.array([rng.uniform(0, 14), rng.uniform(0, 14), 0.3, 0.1])
        hist = rng.uniform(0, 14, size=(20, 8, 2))
        mask = rng.uniform(size=20) < 0.8
        obs = f(jnp.asarray(robot), jnp.asarray(hist), jnp.asarray(mask))
        ref = _observe_reference(cfg, robot, hist, mask, 20 if cap is None else cap)
        got = np.asarray(obs.ped_index)[np.asarray(obs.ped_mask)]
        assert sorted(got.tolist()) == sorted(ref)
        if cap == 3:  # fewer slots than pedestrians: the nearest ones, nearest first
            assert got.tolist() == ref
        sel = np.asarray(obs.ped_mask)
        assert np.allclose(np.asarray(obs.ped_histories)[sel], hist[np.asarray(obs.ped_index)[sel]])
        k = 20 if cap is None else cap
        assert obs.ped_mask.shape == (k,)
    # same shapes, new values: no recompilation
    n0 = f._cache_size()
    f(jnp.asarray(robot) + 1.0, jnp.asarray(hist), jnp.asarray(~mask))
    assert f._cache_size() == n0


def test_robot_step_clips_inputs():
    from zonojax import lip

    cfg = E.EnvConfig()
    x = jnp.array([0.0, 1.0, 0.5, 0.0])
    big = jnp.array([5.0, 3.0])
    assert np.allclose(E.robot_step(cfg, x, big),
                       lip.step(cfg.lip, x, jnp.array([0.4, math.radians(15.0)])), atol=1e-6)


@pytest.mark.parametrize("kw,err,match", [
    ({"wrap_margin": -7.0}, ValueError, "wrap_margin"),
    ({"wrap_margin": -5.0}, ValueError, "wrap_margin"),
    ({"goal": (1.0, 2.0, 3.0)}, TypeError, "goal must be a pair"),
    ({"goal": (float("nan"), 1.0)}, ValueError, r"goal\[0\] must be a finite"),
    ({"start_x": float("nan")}, ValueError, "start_x"),
    ({"start_heading": float("inf")}, ValueError, "start_heading"),
    ({"start_speed": "fast"}, TypeError, "start_speed"),
    ({"start_y": (0.0, float("nan"))}, ValueError, r"start_y\[1\]"),
    ({"ped_speed": (-0.5, 1.0)}, ValueError, "ped_speed"),
    ({"n_pedestrians": 2.5}, TypeError, "n_pedestrians must be an int"),
    ({"n_steps": 2.5}, TypeError, "n_steps must be an int"),
    ({"max_pedestrians": 3.0}, TypeError, "max_pedestrians"),
    ({"max_pedestrians": 2}, ValueError, "max_pedestrians"),
    ({"arena_size": float("inf")}, ValueError, "arena_size"),
    ({"goal_tolerance": 0.0}, ValueError, "goal_tolerance"),
    ({"safety_distance": -0.1}, ValueError, "safety_distance"),
    ({"history_noise": -0.1}, ValueError, "history_noise"),
    ({"spawn_clearance": float("nan")}, ValueError, "spawn_clearance"),
    ({"goal_distance": -1.0}, ValueError, "goal_distance"),
    ({"lip": None}, TypeError, "lip must be a LIPParams"),
])
def test_every_env_config_field_is_checked(kw, err, match):
    with pytest.raises(err, match="EnvConfig: " + match):
        E.EnvConfig(**kw)


def test_env_config_pairs_are_coerced_to_hashable_float_tuples():
    cfg = E.EnvConfig(goal=[10, 10], start_y=np.array([0, 13]), ped_speed=[0.5, 1.3])
    assert cfg.goal == (10.0, 10.0) and cfg.start_y == (0.0, 13.0)
    assert all(type(v) is float for v in cfg.goal + cfg.start_y + cfg.ped_speed)
    assert cfg == E.EnvConfig() and hash(cfg) == hash(E.EnvConfig())
    # a jax array too (float32: values exact in binary)
    assert E.EnvConfig(ped_speed=jnp.array([0.5, 1.25])).ped_speed == (0.5, 1.25)


def test_observe_and_push_history_arguments():
    cfg = E.EnvConfig()
    hist = np.zeros((3, 8, 2))
    with pytest.raises(TypeError, match="env.observe: capacity must be an int"):
        E.observe(cfg, jnp.zeros(4), jnp.zeros((8, 2)), jnp.zeros(2), hist, np.ones(3, bool),
                  capacity=2.7)
    with pytest.raises(ValueError, match="env.observe: capacity must be an int >= 0"):
        E.observe(cfg, jnp.zeros(4), jnp.zeros((8, 2)), jnp.zeros(2), hist, np.ones(3, bool),
                  capacity=-1)
    with pytest.raises(ValueError, match=r"env.observe: ped_mask must have shape \(3,\)"):
        E.observe(cfg, jnp.zeros(4), jnp.zeros((8, 2)), jnp.zeros(2), hist, np.ones(4, bool))
    with pytest.raises(ValueError, match=r"env.observe: robot must have shape \(4,\)"):
        E.observe(cfg, jnp.zeros(3), jnp.zeros((8, 2)), jnp.zeros(2), hist, np.ones(3, bool))
    # plain lists work like arrays
    obs = E.observe(cfg, [1.0, 1.0, 0.0, 0.0], np.zeros((8, 2)).tolist(), [5.0, 5.0],
                    (hist + [[[1.5, 1.0]]]).tolist(), [True, False, True], capacity=4)
    assert obs.ped_mask.tolist() == [True, False, True, False]
    new = E.push_history(np.zeros((8, 2)).tolist(), [1.0, 1.0])
    np.testing.assert_array_equal(new[-1], [1.0, 1.0])
    with pytest.raises(ValueError, match=r"env.push_history: position must have shape \(2,\)"):
        E.push_history(np.zeros((8, 2)), [1.0, 1.0, 1.0])
    np.testing.assert_allclose(E.wrap_offset(cfg, [[20.0, -5.0]]), [[-18.0, 18.0]])
    with pytest.raises(ValueError, match=r"env.wrap_offset: positions must have shape"):
        E.wrap_offset(cfg, [1.0, 2.0, 3.0])
