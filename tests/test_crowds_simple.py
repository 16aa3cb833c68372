"""Constant velocity, social force and replay crowd models, and the shared interface."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from zonojax.data import read_annotations, read_scene, split_files
from zonojax.sim import crowds

DATA = "/work/shared/data/eth_ucy"


def _line(start, vel, n=8):
    start, vel = np.asarray(start, float), np.asarray(vel, float)
    return start + np.arange(n)[:, None] * crowds.DT * vel


def _robot(pos, vel=(0.0, 0.0)):
    """A robot history ending at ``pos``."""
    return jnp.asarray(_line(np.asarray(pos) - 7 * crowds.DT * np.asarray(vel), vel), jnp.float32)


FAR_ROBOT = _robot((1000.0, 1000.0))


def test_registry_and_bad_input():
    assert set(crowds.model_names()) >= {"constant_velocity", "social_force", "replay"}
    with pytest.raises(ValueError, match="unknown crowd model"):
        crowds.get_model("boids")
    with pytest.raises(ValueError, match="history must be"):
        crowds.init(jnp.zeros((3, 7, 2)))
    st = crowds.init_random(jax.random.key(0), 3, 4)
    with pytest.raises(ValueError, match="robot_history"):
        crowds.step(crowds.default_params("constant_velocity"), st, jnp.zeros((7, 2)),
                    jax.random.key(0))
    with pytest.raises(TypeError):
        crowds.step(object(), st, FAR_ROBOT, jax.random.key(0))


def test_init_random_shapes_and_separation():
    st = crowds.init_random(jax.random.key(3), 30, 32, min_separation=0.5)
    assert st.history.shape == (32, 8, 2) and st.mask.sum() == 30
    p = np.asarray(st.positions[:30])
    d = np.linalg.norm(p[:, None] - p[None], axis=-1) + np.eye(30) * 99
    assert d.min() >= 0.5 - 1e-5
    assert np.all((p >= 0) & (p <= 14))
    # straight-line history at the drawn speed towards the goal
    v = np.diff(np.asarray(st.history[:30]), axis=1) / crowds.DT
    np.testing.assert_allclose(np.linalg.norm(v, axis=-1), np.broadcast_to(np.asarray(st.speed[:30])[:, None], (30, 7)),
                               rtol=1e-4)


def test_constant_velocity_closed_form_jit_vmap():
    hist = np.stack([_line((0, 0), (1.0, 0.5)), _line((3, 1), (-0.2, 0.0))])
    st = crowds.init(hist)
    p = crowds.default_params("constant_velocity")
    f = jax.jit(crowds.step)
    s = f(p, st, FAR_ROBOT, jax.random.key(0))
    n_compiled = f._cache_size()
    for k in range(4):
        s = f(p, s, FAR_ROBOT, jax.random.key(k))
    expect = hist[:, -1] + 5 * (hist[:, -1] - hist[:, -2])
    np.testing.assert_allclose(s.positions, expect, atol=1e-5)
    assert f._cache_size() == n_compiled
    batch = jax.tree.map(lambda x: jnp.stack([x, x]), st)
    out = jax.vmap(crowds.step, (None, 0, None, None))(p, batch, FAR_ROBOT, jax.random.key(0))
    assert out.history.shape == (2, 2, 8, 2)


def _sf_potential_np(r, step_b, sigma):
    rn, rs, sn = np.linalg.norm(r), np.linalg.norm(r - step_b), np.linalg.norm(step_b)
    b = 0.5 * np.sqrt((rn + rs) ** 2 - sn**2)
    return np.exp(-b / sigma)


def test_social_force_pair_force_matches_finite_differences():
    from zonojax.sim.crowds._simple import _pair_forces

    p = crowds.SocialForceParams()
    rng = np.random.default_rng(0)
    xa = rng.normal(size=(3, 2)) * 2
    xb = rng.normal(size=(4, 2)) * 2
    vb = rng.normal(size=(4, 2))
    ea = np.array([[1.0, 0.0]] * 3)
    with jax.enable_x64(True):
        f = np.asarray(_pair_forces(jnp.asarray(xa), jnp.asarray(ea), jnp.asarray(xb),
                                    jnp.asarray(vb), jnp.full((4,), p.v0),
                                    jnp.ones((3, 4), bool), p))
    h = 1e-6
    cosphi = np.cos(np.deg2rad(p.fov_deg / 2))
    for a in range(3):
        tot = np.zeros(2)
        for b in range(4):
            r, s = xa[a] - xb[b], vb[b] * p.dt_ellipse
            g = np.array([(_sf_potential_np(r + h * e, s, p.sigma)
                           - _sf_potential_np(r - h * e, s, p.sigma)) / (2 * h)
                          for e in np.eye(2)])
            fab = -p.v0 * g
            w = 1.0 if ea[a] @ -fab >= np.linalg.norm(fab) * cosphi else p.c_out
            tot += w * fab
        np.testing.assert_allclose(f[a], tot, rtol=1e-5, atol=1e-9)


def test_social_force_single_agent_relaxation_closed_form():
    """Alone (robot far away), far from its goal: v_k = v_des + (1 - dt/tau)^k (v_0 - v_des)."""
    p = crowds.SocialForceParams(substeps=4)
    hist = _line((0, 0), (0.0, 0.3))[None]
    st = crowds.init(hist, goal=jnp.array([[100.0, 0.0]]), speed=jnp.array([1.2]))
    s = jax.jit(crowds.step)(p, st, FAR_ROBOT, jax.random.key(0))
    dt = crowds.DT / 4
    v_des = np.array([1.2, 0.0]) * 1.0  # direction (100, 0) from (0, 2.1) is almost +x
    d = np.array([100.0, 0.0]) - hist[0, -1]
    v_des = 1.2 * d / np.linalg.norm(d)
    x, v = hist[0, -1].copy(), np.array([0.0, 0.3])
    for _ in range(4):
        dd = np.array([100.0, 0.0]) - x
        vd = 1.2 * dd / np.linalg.norm(dd)
        v = v + dt * (vd - v) / p.tau
        x = x + dt * v
    np.testing.assert_allclose(s.positions[0], x, atol=1e-5)
    # the recurrence in closed form, for the velocity relaxation with a fixed direction
    k = 4
    v_cf = v_des + (1 - dt / p.tau) ** k * (np.array([0.0, 0.3]) - v_des)
    np.testing.assert_allclose(v, v_cf, atol=2e-3)


def test_social_force_pushes_approaching_agents_apart():
    hist = np.stack([_line((-6.8, 0), (1.0, 0.0)), _line((6.8, 0.1), (-1.0, 0.0))])
    goal = jnp.array([[20.0, 0.0], [-20.0, 0.1]])

    def min_distance(params):
        s = crowds.init(hist, goal=goal, speed=jnp.array([1.0, 1.0]))
        dmin = np.inf
        f = jax.jit(crowds.step)
        for k in range(15):
            s = f(params, s, FAR_ROBOT, jax.random.key(k))
            dmin = min(dmin, float(jnp.linalg.norm(s.positions[0] - s.positions[1])))
        return dmin

    free = min_distance(crowds.SocialForceParams(v0=0.0, robot_v0=0.0))
    social = min_distance(crowds.SocialForceParams())
    assert free < 0.3  # without interaction they nearly collide (0.1 m lateral offset)
    assert social > free + 0.3


def test_social_force_reacts_to_robot_in_its_way():
    hist = _line((0, 0), (1.2, 0.0))[None]
    st = crowds.init(hist, goal=jnp.array([[30.0, 0.0]]))
    p = crowds.default_params("social_force")
    x_now = np.asarray(st.positions[0])
    free = crowds.step(p, st, FAR_ROBOT, jax.random.key(0))
    blocked = crowds.step(p, st, _robot(x_now + np.array([1.0, 0.05]), (-0.3, 0.0)),
                          jax.random.key(0))
    d_free = np.asarray(free.positions[0]) - x_now
    d_blocked = np.asarray(blocked.positions[0]) - x_now
    assert d_blocked[0] < d_free[0] - 0.05  # slows down
    assert abs(d_blocked[1]) > abs(d_free[1]) + 0.005  # and steps aside


@pytest.mark.parametrize("name", ["constant_velocity", "social_force"])
def test_masked_agents_never_move_nor_influence(name):
    p = crowds.default_params(name)
    base = crowds.init_random(jax.random.key(1), 4, 4)
    hist = jnp.concatenate([base.history, base.history[:1] + 0.3], 0)  # a ghost near agent 0
    mask = jnp.array([True] * 4 + [False])
    st = crowds.init(hist, mask, jnp.concatenate([base.goal, base.goal[:1]]),
                     jnp.concatenate([base.speed, base.speed[:1]]))
    a = crowds.step(p, base, FAR_ROBOT, jax.random.key(0))
    b = crowds.step(p, st, FAR_ROBOT, jax.random.key(0))
    np.testing.assert_allclose(b.positions[:4], a.positions, atol=1e-6)
    np.testing.assert_array_equal(b.positions[4], st.positions[4])


@pytest.mark.parametrize("name", ["constant_velocity", "social_force"])
def test_scan_vmap_no_nan_30_agents(name):
    p = crowds.default_params(name)
    keys = jax.random.split(jax.random.key(0), 3)
    st = jax.vmap(lambda k: crowds.init_random(k, 30, 32))(keys)
    rh = jnp.stack([_robot((0.0, 5.0 + i), (0.8, 0.0)) for i in range(3)])

    def roll(state, robot):
        def body(s, k):
            return crowds.step(p, s, robot, k), s.positions
        return jax.lax.scan(body, state, jax.random.split(jax.random.key(1), 10))

    out, traj = jax.jit(jax.vmap(roll))(st, rh)
    assert traj.shape == (3, 10, 32, 2)
    assert not np.isnan(np.asarray(traj)).any()
    np.testing.assert_array_equal(out.positions[:, 30:], st.positions[:, 30:])


def test_social_force_grad_finite():
    p = crowds.default_params("social_force")
    st = crowds.init_random(jax.random.key(2), 3, 3)

    def loss(robot):
        return jnp.sum(crowds.step(p, st, robot, jax.random.key(0)).positions)

    g = jax.jit(jax.grad(loss))(_robot((7.0, 7.0), (0.5, 0.0)))
    assert np.all(np.isfinite(np.asarray(g)))


def test_replay_reproduces_file_exactly():
    path = split_files(DATA, "zara1", "test")[0]
    scene = read_scene(path)
    rows = read_annotations(path)
    start, horizon = 40, 30
    params, st = crowds.init_replay(scene, start, horizon, max_agents=40)
    f = jax.jit(crowds.step)
    lookup = {(int(r[0]), int(r[1])): r[2:] for r in rows}
    checked = 0
    st = f(params, st, FAR_ROBOT, jax.random.key(0))
    st = crowds.replay_state(params, 0)
    n_compiled = f._cache_size()
    for k in range(horizon + 2):
        frame = int(scene.frames[start + k]) if start + k < len(scene.frames) else -1
        ids = np.asarray(params.ped_ids)
        for slot in range(40):
            key = (frame, int(ids[slot]))
            if ids[slot] >= 0 and key in lookup and k <= horizon:
                assert st.mask[slot]
                np.testing.assert_allclose(st.positions[slot], lookup[key], atol=1e-5)
                checked += 1
            else:
                assert not st.mask[slot] or k > horizon
        # everyone annotated at this frame is in a slot (up to max_agents)
        present = {pid for (fr, pid) in lookup if fr == frame}
        assert present <= set(ids.tolist()) or k > horizon
        st = f(params, st, FAR_ROBOT, jax.random.key(k))
    assert checked > 100
    assert not np.asarray(st.mask).any()  # past the horizon nobody is present
    assert f._cache_size() == n_compiled  # no recompilation


# ---------------------------------------------------------------- argument checks
def _nan_history():
    h = np.stack([_line((0, 5), (1.0, 0.0)), _line((3, 1), (0.0, 1.0))])
    h[0, -2] = np.nan
    return h


def test_init_rejects_non_finite_unmasked_history_but_not_masked():
    with pytest.raises(ValueError, match=r"crowds.init: history has non-finite .* slots \[0\]"):
        crowds.init(_nan_history())
    st = crowds.init(_nan_history(), mask=[False, True])  # masked slot: replaced by 0
    assert np.all(np.isfinite(np.asarray(st.history)))
    np.testing.assert_allclose(st.history[0], 0.0)
    # traced inputs are not value-checked (jit keeps working; masked or not)
    out = jax.jit(crowds.init)(jnp.asarray(_nan_history()))
    assert out.history.shape == (2, 8, 2)


@pytest.mark.parametrize("kw,err,match", [
    ({"goal": np.zeros((3, 2))}, ValueError, r"crowds.init: goal must have shape \(N, 2\)"),
    ({"speed": np.zeros(3)}, ValueError, r"crowds.init: speed must have shape \(N,\)"),
    ({"speed": -1.0}, ValueError, r"crowds.init: speed must be finite and >= 0"),
    ({"speed": [1.0, np.nan]}, ValueError, r"crowds.init: speed must be finite"),
    ({"goal": [[0.0, np.inf], [1.0, 1.0]]}, ValueError, r"crowds.init: goal has non-finite"),
    ({"mask": [True]}, ValueError, r"crowds.init: mask must be \(2,\)"),
])
def test_init_argument_shapes_and_values(kw, err, match):
    h = np.stack([_line((0, 5), (1.0, 0.0)), _line((3, 1), (0.0, 1.0))])
    with pytest.raises(err, match=match):
        crowds.init(h, **kw)


def test_init_accepts_shared_goal_and_scalar_speed_and_lists():
    h = np.stack([_line((0, 5), (1.0, 0.0)), _line((3, 1), (0.0, 1.0))])
    st = crowds.init(h.tolist(), goal=[1.0, 2.0], speed=1.0)
    np.testing.assert_allclose(st.goal, [[1.0, 2.0], [1.0, 2.0]])
    np.testing.assert_allclose(st.speed, [1.0, 1.0])


@pytest.mark.parametrize("kw,err", [
    ({"size": float("nan")}, ValueError), ({"size": 0.0}, ValueError),
    ({"size": -3.0}, ValueError), ({"speed_std": -0.1}, ValueError),
    ({"min_separation": float("inf")}, ValueError), ({"n_agents": 2.5}, TypeError),
    ({"max_agents": 2}, ValueError),
])
def test_init_random_rejects_bad_arguments(kw, err):
    args = {"n_agents": 3}
    args.update(kw)
    with pytest.raises(err, match="crowds.init_random"):
        crowds.init_random(jax.random.key(0), **args)


@pytest.mark.parametrize("kw,err", [
    ({"substeps": 2.5}, TypeError), ({"substeps": 0}, ValueError),
    ({"substeps": -1}, ValueError), ({"tau": 0.0}, ValueError),
    ({"sigma": 0.0}, ValueError), ({"tau": float("nan")}, ValueError),
    ({"v0": -1.0}, ValueError), ({"robot_v0": -0.5}, ValueError),
    ({"dt_ellipse": -1.0}, ValueError), ({"fov_deg": 400.0}, ValueError),
    ({"c_out": 1.5}, ValueError), ({"max_speed_factor": 0.0}, ValueError),
    ({"tau": "0.5"}, TypeError),
])
def test_social_force_params_are_validated(kw, err):
    # substeps (static) at construction; the other fields when a step reads them
    match = "SocialForceParams: " + next(iter(kw))
    if "substeps" in kw:
        with pytest.raises(err, match=match):
            crowds.SocialForceParams(**kw)
    else:
        p = crowds.SocialForceParams(**kw)
        with pytest.raises(err, match=match):
            crowds.step(p, crowds.init_random(jax.random.key(0), 3), FAR_ROBOT,
                        jax.random.key(1))
    with pytest.raises(err, match="SocialForceParams"):
        crowds.default_params("social_force", **kw)


def test_social_force_params_rebuild_with_any_leaves():
    p = crowds.SocialForceParams()
    axes = jax.tree.map(lambda _: 0, p)  # an in_axes-style spec, or a difference p - p
    assert axes.tau == 0 and jax.tree.map(lambda a, b: a - b, p, p).sigma == 0.0
    sts = jax.tree.map(lambda x: jnp.stack([x, x]), crowds.init_random(jax.random.key(0), 3))
    batched = jax.tree.map(lambda x: jnp.stack([x, x]), jax.tree.map(jnp.asarray, p))
    out = jax.vmap(crowds.social_force_step, (axes, 0, None, None))(batched, sts, FAR_ROBOT,
                                                                     None)
    assert out.positions.shape == (2, 3, 2) and np.all(np.isfinite(out.positions))


def test_social_force_params_still_work_as_pytree():
    p = crowds.SocialForceParams(v0=0.0, robot_v0=0.0)  # no interaction is allowed
    q = jax.tree.map(jnp.asarray, p)  # array leaves (not checked) rebuild fine
    grads = jax.grad(lambda pp: pp.tau * pp.sigma)(q)
    assert np.isclose(float(grads.tau), 0.3) and q.substeps == 4


def test_advance_and_step_argument_checks():
    st = crowds.init_random(jax.random.key(0), 3)
    with pytest.raises(ValueError, match=r"crowds.advance: new_pos must have shape \(N, 2\) = "
                                         r"\(3, 2\), got \(2,\)"):
        crowds.advance(st, jnp.ones(2))
    with pytest.raises(ValueError, match=r"new_pos must have shape .* got \(4, 2\)"):
        crowds.advance(st, jnp.zeros((4, 2)))
    moved = crowds.advance(st, np.ones((3, 2)).tolist())  # array-likes are accepted
    np.testing.assert_allclose(moved.positions, 1.0)
    batch = jax.tree.map(lambda x: jnp.stack([x, x]), st)
    for name in ("constant_velocity", "social_force"):
        with pytest.raises(ValueError, match="one scene.*jax.vmap"):
            crowds.step(crowds.default_params(name), batch, FAR_ROBOT, jax.random.key(0))


@pytest.mark.parametrize("bad", ["foo", ("foo", int, None, False),
                                 crowds.CrowdModelType("foo", int, None, False),
                                 crowds.CrowdModelType("", int, len, False)])
def test_register_model_rejects_non_models(bad):
    with pytest.raises(TypeError, match="crowds.register_model"):
        crowds.register_model(bad)
    assert "foo" not in crowds.model_names()
