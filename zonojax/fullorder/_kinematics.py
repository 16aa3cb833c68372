"""Leg kinematics of Digit v3 in pure JAX, built from the compiled model's constants.

Each leg is treated in its *serial coordinates* ``q = (hip_roll, hip_yaw, hip_pitch, knee,
toe_pitch, toe_roll)`` (rad).  The closed chains are respected as follows (both verified on the
MuJoCo model in ``tests/test_fullorder_kinematics.py``):

* the achilles rod closes a parallelogram: ``tarsus = -knee`` (shin and heel springs at rest),
  so the knee motor drives ``knee`` with the tarsus following;
* the toe rods map the two toe motors ``(toe_a, toe_b)`` to ``(toe_pitch, toe_roll)``; the
  controller works with the measured toe angles and maps ankle torques to the motors through
  the transmission Jacobian ``A = d(toe_pitch, toe_roll)/d(toe_a, toe_b)`` (virtual work:
  ``tau_motor = A^T tau_toe``), identified on the model at load time.

Frames: everything is expressed in the pelvis (``torso/base`` body) frame; the foot frame is the
foot collision box (its centre sits ``FOOT_HALF_THICKNESS`` above the sole).
"""

from __future__ import annotations

import numbers
from typing import NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from zonojax._checks import finite_real, shaped, static_int

SIDES = ("left", "right")
SERIAL_BODIES = (
    "hip-roll",
    "hip-yaw",
    "hip-pitch",
    "knee",
    "shin",
    "tarsus",
    "toe-pitch",
    "toe-roll",
)
SERIAL_JOINTS = ("hip-roll", "hip-yaw", "hip-pitch", "knee", "toe-pitch", "toe-roll")
MOTORS = ("hip-roll", "hip-yaw", "hip-pitch", "knee", "toe-a", "toe-b")
FOOT_HALF_THICKNESS = 0.0115  # m


class LegModel(NamedTuple):
    """Constants of one leg (arrays; a pytree so it can be closed over or passed to jit).

    ``body_pos (8, 3)``, ``body_quat (8, 4)`` (w, x, y, z) of the serial bodies relative to
    their parents, ``axis (8, 3)`` joint axes, ``foot_pos (3,)``, ``foot_quat (4,)`` the foot
    box in the ``toe-roll`` frame, ``foot_nominal (3, 3)`` the foot box orientation when flat
    and heading along +x (world frame), ``toe_A (2, 2)`` the toe transmission Jacobian.
    """

    body_pos: jax.Array
    body_quat: jax.Array
    axis: jax.Array
    foot_pos: jax.Array
    foot_quat: jax.Array
    foot_nominal: jax.Array
    toe_A: jax.Array


def quat_to_mat(q: jax.Array) -> jax.Array:
    """Unit quaternion ``(..., 4)`` (w, x, y, z) -> rotation matrix ``(..., 3, 3)``."""
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return jnp.stack(
        [
            jnp.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            jnp.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            jnp.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def axis_angle(axis: jax.Array, angle: jax.Array) -> jax.Array:
    """Rotation matrix about unit ``axis (3,)`` by ``angle`` (Rodrigues)."""
    k = axis
    K = jnp.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]], dtype=angle.dtype)
    s, c = jnp.sin(angle), jnp.cos(angle)
    return jnp.eye(3, dtype=angle.dtype) + s * K + (1 - c) * (K @ K)


def rot_z(yaw: jax.Array) -> jax.Array:
    c, s = jnp.cos(yaw), jnp.sin(yaw)
    z, o = jnp.zeros_like(yaw), jnp.ones_like(yaw)
    return jnp.stack(
        [jnp.stack([c, -s, z], -1), jnp.stack([s, c, z], -1), jnp.stack([z, z, o], -1)], -2
    )


def _float_array(owner: str, name: str, x, shape: tuple[int, ...]) -> jax.Array:
    """``x`` (array-like or tracer) of exactly ``shape`` as a floating jax array (integer
    input is promoted to the default float); ``ValueError`` naming ``owner`` otherwise."""
    x = shaped(owner, name, x, shape, batch=False)
    return x if jnp.issubdtype(x.dtype, jnp.inexact) else x.astype(float)


def serial_angles(q: jax.Array) -> jax.Array:
    """Serial coordinates ``(6,)`` -> the 8 serial joint angles (shin 0, tarsus = -knee)."""
    return jnp.stack([q[0], q[1], q[2], q[3], jnp.zeros_like(q[0]), -q[3], q[4], q[5]])


def foot_pose(leg: LegModel, q: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Forward kinematics of the serial coordinates ``q (6,)`` (any array-like; ``ValueError``
    for another shape; ``vmap`` for batches): foot box centre ``(3,)`` and rotation ``(3, 3)``
    in the pelvis frame."""
    q = _float_array("foot_pose", "q", q, (6,))
    angles = serial_angles(q)
    R = jnp.eye(3, dtype=q.dtype)
    p = jnp.zeros(3, dtype=q.dtype)
    for i in range(len(SERIAL_BODIES)):
        p = p + R @ leg.body_pos[i]
        R = R @ quat_to_mat(leg.body_quat[i]) @ axis_angle(leg.axis[i], angles[i])
    p = p + R @ leg.foot_pos
    R = R @ quat_to_mat(leg.foot_quat)
    return p, R


def rotation_error(R: jax.Array, R_des: jax.Array) -> jax.Array:
    """Small-angle rotation vector taking ``R`` to ``R_des`` (both ``(3, 3)``), ``(3,)``."""
    return 0.5 * jnp.sum(jnp.cross(R.T, R_des.T), axis=0)


def ik(
    leg: LegModel,
    p_des: jax.Array,
    R_des: jax.Array,
    q0: jax.Array,
    iterations: int = 8,
    damping: float = 1e-4,
) -> jax.Array:
    """Damped Gauss-Newton leg IK: serial coordinates ``(6,)`` placing the foot at
    ``p_des (3,)`` (m) with orientation ``R_des (3, 3)``, both in the pelvis frame, from
    ``q0 (6,)`` (array-likes; ``ValueError`` for other shapes; ``vmap`` for batches).

    Orientation residuals are weighted by 0.2 m (a foot half-length) so both terms are in m.
    Fixed iteration count ``iterations >= 0`` (jit/vmap friendly); ``damping >= 0``.
    """
    p_des = _float_array("ik", "p_des", p_des, (3,))
    R_des = _float_array("ik", "R_des", R_des, (3, 3))
    q0 = _float_array("ik", "q0", q0, (6,))
    iterations = static_int("ik", "iterations", iterations, lo=0)
    if isinstance(damping, numbers.Real):  # a traced damping is left alone
        finite_real("ik", "damping", damping, lo=0.0)
    w_rot = 0.2

    def residual(q):
        p, R = foot_pose(leg, q)
        return jnp.concatenate([p_des - p, w_rot * rotation_error(R, R_des)])

    def body(q, _):
        r = residual(q)
        J = -jax.jacfwd(residual)(q)
        dq = jnp.linalg.solve(J.T @ J + damping * jnp.eye(6, dtype=q.dtype), J.T @ r)
        return q + dq, None

    q, _ = jax.lax.scan(body, q0, None, length=iterations)
    return q


def foot_jacobian(leg: LegModel, q: jax.Array) -> jax.Array:
    """``(6, 6)`` Jacobian of (foot position, foot angular velocity) in the pelvis frame
    w.r.t. serial coordinates ``q (6,)`` (array-like)."""
    q = _float_array("foot_jacobian", "q", q, (6,))
    Jp = jax.jacfwd(lambda qq: foot_pose(leg, qq)[0])(q)
    _, R0 = foot_pose(leg, q)
    JR = jax.jacfwd(lambda qq: foot_pose(leg, qq)[1])(q)  # (3,3,6)
    # omega_hat = dR R^T  -> omega = vee(dR_k R^T) per column k
    W = jnp.einsum("ijk,lj->ilk", JR, R0)
    Jw = jnp.stack([W[2, 1], W[0, 2], W[1, 0]])
    return jnp.concatenate([Jp, Jw], axis=0)


def _body_id(m, side, name):
    return mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"{side}-leg/{name}")


def identify_toe_jacobian(m: mujoco.MjModel, side: str, delta: float = 0.05) -> np.ndarray:
    """Toe transmission Jacobian ``d(toe_pitch, toe_roll)/d(toe_a, toe_b)`` at the motor zero,
    by central differences of the closed chain solved by MuJoCo (base fixed, no gravity)."""
    d = mujoco.MjData(m)
    mq = np.array([m.jnt_qposadr[m.actuator_trnid[i, 0]] for i in range(m.nu)])
    mv = np.array([m.jnt_dofadr[m.actuator_trnid[i, 0]] for i in range(m.nu)])
    gear = m.actuator_gear[:, 0]
    grav = m.opt.gravity.copy()
    m.opt.gravity[:] = 0.0
    ia = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, f"{side}-leg/toe-a")
    ib = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, f"{side}-leg/toe-b")
    jp = m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"{side}-leg/toe-pitch")]
    jr = m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"{side}-leg/toe-roll")]
    base = d.qpos[:7].copy()

    def settle(target):
        mujoco.mj_resetData(m, d)
        for _ in range(int(0.6 / m.opt.timestep)):
            d.ctrl[:] = (400.0 * (target - d.qpos[mq]) - 8.0 * d.qvel[mv]) / gear
            d.qpos[:7] = base
            d.qvel[:6] = 0.0
            mujoco.mj_step(m, d)
        return np.array([d.qpos[jp], d.qpos[jr]])

    try:
        A = np.zeros((2, 2))
        for col, act in enumerate((ia, ib)):
            t = np.zeros(m.nu)
            t[act] = delta
            plus = settle(t)
            t[act] = -delta
            minus = settle(t)
            A[:, col] = (plus - minus) / (2 * delta)
    finally:
        m.opt.gravity[:] = grav
    return A


def leg_model(m: mujoco.MjModel, side: str, toe_A: np.ndarray | None = None) -> LegModel:
    """Extract one leg's constants from a compiled model (``side`` in ``SIDES``)."""
    if side not in SIDES:
        raise ValueError(f"side must be one of {SIDES}, got {side!r}")
    ids = [_body_id(m, side, b) for b in SERIAL_BODIES]
    if min(ids) < 0:
        raise ValueError("model lacks Digit leg bodies")
    jids = [m.body_jntadr[b] for b in ids]
    geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"{side}-foot")
    sgn = 1.0 if side == "left" else -1.0
    nominal = np.array([[0.0, -sgn, 0.0], [sgn, 0.0, 0.0], [0.0, 0.0, 1.0]])
    if toe_A is None:
        toe_A = identify_toe_jacobian(m, side)
    return LegModel(
        body_pos=jnp.asarray(m.body_pos[ids]),
        body_quat=jnp.asarray(m.body_quat[ids]),
        axis=jnp.asarray(m.jnt_axis[jids]),
        foot_pos=jnp.asarray(m.geom_pos[geom]),
        foot_quat=jnp.asarray(m.geom_quat[geom]),
        foot_nominal=jnp.asarray(nominal),
        toe_A=jnp.asarray(toe_A),
    )
