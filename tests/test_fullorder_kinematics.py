"""Leg kinematics/IK of Digit v3 against MuJoCo's own kinematics and closed-chain solution."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from zonojax.fullorder import foot_jacobian, foot_pose, ik, leg_model, load_model
from zonojax.fullorder._kinematics import SERIAL_JOINTS


@pytest.fixture(scope="module")
def model():
    return load_model()


@pytest.fixture(scope="module")
def legs(model):
    left = leg_model(model, "left")
    return {"left": left, "right": leg_model(model, "right", toe_A=np.asarray(left.toe_A))}


def _mujoco_foot(m, side, q):
    d = mujoco.MjData(m)
    jq = lambda n: m.jnt_qposadr[m.joint(f"{side}-leg/{n}").id]
    for n, v in zip(SERIAL_JOINTS, q):
        d.qpos[jq(n)] = v
    d.qpos[jq("tarsus")] = -q[3]
    mujoco.mj_kinematics(m, d)
    g, b = m.geom(f"{side}-foot").id, m.body("torso/base").id
    Rb = d.xmat[b].reshape(3, 3)
    return Rb.T @ (d.geom_xpos[g] - d.xpos[b]), Rb.T @ d.geom_xmat[g].reshape(3, 3)


@pytest.mark.parametrize("side", ["left", "right"])
def test_fk_matches_mujoco(model, legs, side):
    rng = np.random.default_rng(1)
    fk = jax.jit(lambda q: foot_pose(legs[side], q))
    for _ in range(5):
        q = rng.uniform(-0.4, 0.4, 6)
        p_ref, R_ref = _mujoco_foot(model, side, q)
        p, R = fk(jnp.asarray(q, jnp.float32))
        np.testing.assert_allclose(p, p_ref, atol=1e-5)
        np.testing.assert_allclose(R, R_ref, atol=1e-5)
    assert fk._cache_size() == 1


def _settle(m, targets, seconds=0.8):
    """MuJoCo solves the closed chains: base held, no gravity, motors PD to ``targets``."""
    d = mujoco.MjData(m)
    mq = m.jnt_qposadr[m.actuator_trnid[:, 0]]
    mv = m.jnt_dofadr[m.actuator_trnid[:, 0]]
    g = m.opt.gravity.copy()
    m.opt.gravity[:] = 0
    try:
        for _ in range(int(seconds / m.opt.timestep)):
            d.ctrl[:] = (400 * (targets - d.qpos[mq]) - 8 * d.qvel[mv]) / m.actuator_gear[:, 0]
            d.qpos[:7] = [0, 0, 1.5, 1, 0, 0, 0]
            d.qvel[:6] = 0
            mujoco.mj_step(m, d)
    finally:
        m.opt.gravity[:] = g
    mujoco.mj_kinematics(m, d)
    return d


def test_closed_chains_tarsus_and_toe_transmission(model, legs):
    m = model
    t = np.zeros(m.nu)
    act = lambda n: m.actuator(n).id
    t[act("left-leg/hip-pitch")], t[act("left-leg/knee")] = 0.3, 0.45
    t[act("left-leg/toe-a")], t[act("left-leg/toe-b")] = 0.03, -0.02
    d = _settle(m, t)
    jq = lambda n: d.qpos[m.jnt_qposadr[m.joint(n).id]]
    # achilles parallelogram: tarsus = -knee (springs at rest, no load)
    assert jq("left-leg/tarsus") == pytest.approx(-jq("left-leg/knee"), abs=3e-3)
    # toe rods: small motor motions map through the identified Jacobian
    pred = np.asarray(legs["left"].toe_A) @ np.array([jq("left-leg/toe-a"), jq("left-leg/toe-b")])
    np.testing.assert_allclose([jq("left-leg/toe-pitch"), jq("left-leg/toe-roll")], pred, atol=2e-3)


@pytest.mark.parametrize("side", ["left", "right"])
def test_ik_reaches_targets_on_real_kinematics(model, legs, side):
    """IK targets -> motor angles (toe through A^-1) -> MuJoCo closes the chains -> the foot is
    where it was asked to be."""
    m, leg = model, legs[side]
    y = 0.17 if side == "left" else -0.17
    solve = jax.jit(lambda p, R: ik(leg, p, R, jnp.zeros(6), iterations=20))
    for p_des, yaw in [
        ((-0.03, y, -0.92), 0.0),
        ((0.12, y + 0.03, -0.85), 0.15),
        ((-0.15, y, -0.95), -0.1),
    ]:
        p_des = jnp.asarray(p_des, jnp.float32)
        c, s = np.cos(yaw), np.sin(yaw)
        R_des = jnp.asarray(
            np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]]) @ np.asarray(leg.foot_nominal),
            jnp.float32,
        )
        q = np.asarray(solve(p_des, R_des), np.float64)
        p, _R = foot_pose(leg, jnp.asarray(q, jnp.float32))
        np.testing.assert_allclose(p, p_des, atol=1e-4)  # on the serial model
        targets = np.zeros(m.nu)
        names = ["hip-roll", "hip-yaw", "hip-pitch", "knee"]
        for n, v in zip(names, q[:4]):
            targets[m.actuator(f"{side}-leg/{n}").id] = v
        ab = np.linalg.solve(np.asarray(leg.toe_A), q[4:6])
        targets[m.actuator(f"{side}-leg/toe-a").id], targets[m.actuator(f"{side}-leg/toe-b").id] = (
            ab
        )
        d = _settle(m, targets)
        g, b = m.geom(f"{side}-foot").id, m.body("torso/base").id
        Rb = d.xmat[b].reshape(3, 3)
        p_mj = Rb.T @ (d.geom_xpos[g] - d.xpos[b])
        R_mj = Rb.T @ d.geom_xmat[g].reshape(3, 3)
        # 1 cm: the settle is PD-driven, equality constraints are soft, and the toe motors go
        # through the linearised transmission (measured 2-6 mm)
        assert np.abs(p_mj - np.asarray(p_des)).max() < 1e-2
        ang = np.arccos(np.clip((np.trace(R_mj.T @ np.asarray(R_des)) - 1) / 2, -1, 1))
        assert ang < 0.03


def test_foot_jacobian_matches_finite_differences(legs):
    leg = legs["left"]
    q = jnp.asarray([0.3, -0.05, 0.2, 0.25, -0.05, 0.05], jnp.float32)
    J = np.asarray(foot_jacobian(leg, q))
    eps = 1e-3  # float32 central differences: error O(eps^2) + rounding ~1e-4
    for i in range(6):
        e = jnp.zeros(6, jnp.float32).at[i].set(eps)
        p1, R1 = foot_pose(leg, q + e)
        p0, R0 = foot_pose(leg, q - e)
        np.testing.assert_allclose(
            J[:3, i], (np.asarray(p1) - np.asarray(p0)) / (2 * eps), atol=2e-3
        )
        W = (np.asarray(R1) - np.asarray(R0)) / (2 * eps) @ np.asarray(foot_pose(leg, q)[1]).T
        np.testing.assert_allclose(J[3:, i], [W[2, 1], W[0, 2], W[1, 0]], atol=2e-3)


def test_ik_vmap_grad_no_nan(legs):
    leg = legs["left"]
    targets = jnp.asarray([[-0.03, 0.17, -0.92], [0.05, 0.2, -0.9]])
    qs = jax.vmap(lambda p: ik(leg, p, leg.foot_nominal, jnp.zeros(6), iterations=3))(targets)
    assert qs.shape == (2, 6) and bool(jnp.all(jnp.isfinite(qs)))
    g = jax.grad(lambda p: jnp.sum(ik(leg, p, leg.foot_nominal, jnp.zeros(6), iterations=2) ** 2))(
        targets[0]
    )
    assert bool(jnp.all(jnp.isfinite(g)))



Z3, Z5, Z6, I3 = jnp.zeros(3), jnp.zeros(5), jnp.zeros(6), jnp.eye(3)


# input validation: wrong lengths used to be read silently (q[4] reused as toe roll, extras
# ignored); the checks are on static shapes, so they cost nothing and work under jit
@pytest.mark.parametrize(
    "call,match",
    [
        (lambda leg: foot_pose(leg, Z5), r"foot_pose: q must have shape \(6,\), got \(5,\)"),
        (lambda leg: foot_pose(leg, jnp.zeros(8)), r"foot_pose: q must .* got \(8,\)"),
        (lambda leg: foot_pose(leg, jnp.zeros((2, 6))), r"foot_pose: q must have shape \(6,\)"),
        (lambda leg: foot_jacobian(leg, Z5), r"foot_jacobian: q must have shape \(6,\)"),
        (lambda leg: ik(leg, jnp.zeros(2), I3, Z6), r"ik: p_des must have shape \(3,\)"),
        (lambda leg: ik(leg, Z3, I3[:2], Z6), r"ik: R_des must have shape \(3, 3\)"),
        (lambda leg: ik(leg, Z3, I3, Z5), r"ik: q0 must have shape \(6,\)"),
        (lambda leg: ik(leg, Z3, I3, Z6, iterations=-1), "ik: iterations"),
        (lambda leg: ik(leg, Z3, I3, Z6, damping=-1.0), "ik: damping"),
    ],
)
def test_kinematics_reject_bad_shapes(legs, call, match):
    with pytest.raises(ValueError, match=match):
        call(legs["left"])
    with pytest.raises(ValueError, match=match):  # also while tracing
        jax.jit(lambda: call(legs["left"]))()


def test_kinematics_accept_array_likes(legs):
    leg = legs["left"]
    q = [0.1, 0.0, 0.2, 0.3, 0.0, 0.0]
    p_ref, R_ref = foot_pose(leg, jnp.asarray(q, jnp.float32))
    for like in (q, tuple(q), np.asarray(q)):  # lists, tuples, numpy float64
        p, R = foot_pose(leg, like)
        np.testing.assert_allclose(p, p_ref, atol=1e-6)
        np.testing.assert_allclose(R, R_ref, atol=1e-6)
    p0, _ = foot_pose(leg, [0] * 6)  # integers are promoted to floats
    assert jnp.issubdtype(p0.dtype, jnp.floating)
    np.testing.assert_allclose(p0, foot_pose(leg, Z6)[0], atol=1e-6)
    np.testing.assert_allclose(foot_jacobian(leg, q), foot_jacobian(leg, jnp.asarray(q)),
                               atol=1e-6)
    ref = ik(leg, p_ref, R_ref, Z6, iterations=10)
    got = ik(leg, np.asarray(p_ref).tolist(), np.asarray(R_ref).tolist(), [0] * 6, iterations=10)
    np.testing.assert_allclose(got, ref, atol=1e-6)
    np.testing.assert_allclose(got, q, atol=1e-3)  # and it solved the problem
