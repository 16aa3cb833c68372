"""ALIP foot placement + IK/joint-PD walking controller for Digit v3, pure JAX.

What it is (precisely): a task-space controller realised through leg inverse kinematics and
joint PD with feedforward gravity compensation, not a QP-based whole-body controller.

* Stance leg: IK places the measured stance foot relative to a *desired* pelvis pose
  (measured horizontal position, desired height ``pelvis_height``, upright, yaw interpolated to
  the commanded heading), so joint PD on the stance hip/knee regulates height and stabilises the
  torso attitude and yaw (heading changes go through the stance hip yaw).  Gravity compensation
  ``tau = J^T f`` with ``f`` the body weight.  Ankle (toe motors through the closed-chain
  transmission Jacobian) keeps the foot flat with compliant gains.
* Swing leg: IK tracks a swing trajectory (smooth horizontal interpolation from lift-off to the
  ALIP target, sine-shaped height bump) in the measured pelvis frame; foot flat, yaw = new
  heading.
* Foot placement: ALIP (Gong & Grizzle), angular momentum about the contact approximated by
  ``m z v`` so ``l = L/(m z)`` has units of velocity; the placement drives ``l`` at the end of
  the next step to ``l_des``: sagittal ``l_des = v_des`` (the commanded velocity, + an
  integral term on the per-step velocity error), lateral
  ``+-0.5 W w sinh(wT) / (1 + cosh(wT)) + v_lat`` (periodic gait of step width ``W``, plus
  the commanded lateral offset); ``w = sqrt(g / z)`` with ``z`` the current estimated CoM
  height above the stance foot (``omega_measured``).
* CoM estimate: pelvis position + a fixed pelvis-frame offset (exact at the nominal pose given
  to :func:`make_setup`; ``make_sim`` passes the standing pose), pelvis velocity.
* Standing: both legs in stance, pelvis horizontal target chosen to put the CoM over the feet.

Time-based stepping (``step_time``), instantaneous support exchange.

The ``cosh``/``sinh`` here are ALIP's (the CoM state part-way through a step, the measured
``w``, the lateral axis), not the planner's step-to-step LIP, so they are written out here
rather than taken from :mod:`zonojax.lip`'s closed form.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from zonojax._checks import finite_real, static_bool, static_int
from zonojax.data import DT
from zonojax.fullorder._kinematics import (
    MOTORS,
    SERIAL_JOINTS,
    SIDES,
    LegModel,
    foot_jacobian,
    foot_pose,
    ik,
    leg_model,
    quat_to_mat,
    rot_z,
)


def _gains(owner: str, name: str, value, n: int) -> tuple[float, ...]:
    """``value`` as a tuple of ``n`` finite floats >= 0 (a sequence, or a concrete 1-D
    numpy/jax array)."""
    if isinstance(value, jax.Array) and not isinstance(value, jax.core.Tracer):
        value = np.asarray(value)
    if isinstance(value, (str, bytes)) or not isinstance(value, (Sequence, np.ndarray)):
        raise TypeError(f"{owner}: {name} must be a sequence of {n} gains, got {value!r}")
    if np.ndim(value) != 1 or len(value) != n:
        raise ValueError(f"{owner}: {name} must hold {n} gains (shape ({n},)), got {value!r}")
    return tuple(finite_real(owner, f"{name}[{i}]", v, lo=0.0) for i, v in enumerate(value))


ARM_POSE = {"shoulder-roll": -0.15, "shoulder-pitch": 1.1, "shoulder-yaw": 0.0, "elbow": -0.1}


@dataclasses.dataclass(frozen=True)
class ControllerConfig:
    """Walking-controller constants (paper: step time 0.4 s, step width 0.4 m).

    Checked at construction (``ValueError`` / ``TypeError`` naming the field): lengths,
    times, heights and ``max_step`` finite and > 0 (``step_width``, ``swing_height``,
    ``stand_width`` may be 0), ``stand_com_ahead`` finite, gains finite and >= 0, the swing
    phases ``swing_xy_end``/``swing_z_end`` in (0, 1], ``kp``/``kd`` 6 gains (serial
    coordinates hip roll, yaw, pitch, knee, toe pitch, roll), ``kd_torso`` 3 (roll, pitch,
    yaw), ``ik_iterations`` an int >= 1, ``omega_measured`` a bool.  Sequences are stored as
    tuples of floats (the config stays hashable, a static ``jit`` argument).
    """

    step_time: float = DT  # s, one LIP step
    step_width: float = 0.4  # m, lateral distance between feet
    pelvis_height: float = 0.95  # m, pelvis origin above the ground
    com_height: float = 0.90  # m, CoM height used by ALIP (measured ~0.9 on the model)
    swing_height: float = 0.08  # m
    swing_xy_end: float = 0.85  # phase by which the swing foot is over its target
    swing_z_end: float = 0.75  # phase at which the swing height profile is back on the ground
    stand_width: float = 0.30  # m, feet distance while standing
    stand_com_ahead: float = 0.0  # m, initial CoM ahead of the feet centres
    kp: tuple = (800.0, 400.0, 800.0, 800.0, 1000.0, 600.0)  # Nm/rad, serial coords
    kd: tuple = (20.0, 10.0, 20.0, 20.0, 10.0, 6.0)  # Nm s/rad
    kp_stance_ankle: float = 20.0
    kd_stance_ankle: float = 1.0
    gravity_comp: float = 1.0  # fraction of body weight fed forward through the stance leg(s)
    kd_torso: tuple = (60.0, 60.0, 20.0)  # Nm s/rad, torso roll/pitch/yaw rate damping
    k_vel_int: float = 0.3  # per-step integral gain on the sagittal velocity error
    ik_iterations: int = 3
    max_step: float = 0.45  # m, clamp of sagittal/lateral placement relative to the CoM
    omega_measured: bool = True  # ALIP w = sqrt(g / z) with z the estimated CoM height now

    def __post_init__(self):
        owner = "ControllerConfig"
        set_ = lambda name, v: object.__setattr__(self, name, v)  # frozen
        for name in ("step_time", "pelvis_height", "com_height", "max_step"):
            set_(name, finite_real(owner, name, getattr(self, name), lo=0.0, strict=True))
        for name in ("step_width", "swing_height", "stand_width", "kp_stance_ankle",
                     "kd_stance_ankle", "gravity_comp", "k_vel_int"):
            set_(name, finite_real(owner, name, getattr(self, name), lo=0.0))
        set_("stand_com_ahead", finite_real(owner, "stand_com_ahead", self.stand_com_ahead))
        for name in ("swing_xy_end", "swing_z_end"):  # phases in (0, 1]
            v = finite_real(owner, name, getattr(self, name), lo=0.0, strict=True)
            if v > 1.0:
                raise ValueError(f"{owner}: {name} must be a phase in (0, 1], got {v!r}")
            set_(name, v)
        for name, n in (("kp", 6), ("kd", 6), ("kd_torso", 3)):
            set_(name, _gains(owner, name, getattr(self, name), n))
        set_("ik_iterations", static_int(owner, "ik_iterations", self.ik_iterations, lo=1))
        set_("omega_measured", static_bool(owner, "omega_measured", self.omega_measured))

    def alip_lateral(self) -> float:
        """``l*`` of the periodic lateral gait: ``0.5 W w sinh(wT) / (1 + cosh(wT))`` (m/s)."""
        w = math.sqrt(9.81 / self.com_height)
        wt = w * self.step_time
        return 0.5 * self.step_width * w * math.sinh(wt) / (1.0 + math.cosh(wt))


class Setup(NamedTuple):
    """Static description of the model for the controller (index arrays are numpy, static)."""

    legs: tuple  # (LegModel left, LegModel right)
    q_idx: np.ndarray  # (2, 6) qpos indices of serial joints
    v_idx: np.ndarray  # (2, 6) qvel indices of serial joints
    act_idx: np.ndarray  # (2, 6) actuator ids (hip-roll, hip-yaw, hip-pitch, knee, toe-a, toe-b)
    arm_act: np.ndarray  # (8,) arm actuator ids
    arm_q: np.ndarray
    arm_v: np.ndarray
    arm_target: np.ndarray
    gear: np.ndarray  # (nu,)
    ctrl_range: np.ndarray  # (nu, 2)
    mass: float
    com_offset: np.ndarray  # (3,) CoM in the pelvis frame at the nominal pose
    nu: int


def make_setup(m: mujoco.MjModel, qpos_nominal: np.ndarray | None = None) -> Setup:
    """Controller setup from a compiled (adapted) model.

    ``com_offset`` (the pelvis-frame CoM offset of the controller's CoM estimate) is taken at
    ``qpos_nominal`` (:func:`make_sim` passes the standing pose), else at the model's ``qpos0``.
    """

    def jq(name):
        return m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)]

    def jv(name):
        return m.jnt_dofadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)]

    def act(name):
        i = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, name)
        if i < 0:
            raise ValueError(f"model lacks actuator {name!r}")
        return i

    left = leg_model(m, "left")
    right = left._replace(**leg_model(m, "right", toe_A=np.asarray(left.toe_A))._asdict())
    q_idx = np.array([[jq(f"{s}-leg/{j}") for j in SERIAL_JOINTS] for s in SIDES])
    v_idx = np.array([[jv(f"{s}-leg/{j}") for j in SERIAL_JOINTS] for s in SIDES])
    act_idx = np.array([[act(f"{s}-leg/{j}") for j in MOTORS] for s in SIDES])
    arm_names = [f"{s}-arm/{j}" for s in SIDES for j in ARM_POSE]
    arm_act = np.array([act(n) for n in arm_names])
    arm_target = np.array(
        [(1.0 if n.startswith("left") else -1.0) * ARM_POSE[n.split("/")[1]] for n in arm_names]
    )
    d = mujoco.MjData(m)
    if qpos_nominal is not None:
        d.qpos[:] = qpos_nominal
    mujoco.mj_forward(m, d)
    com_offset = d.xmat[1].reshape(3, 3).T @ (d.subtree_com[1] - d.xpos[1])
    return Setup(
        legs=(left, right),
        q_idx=q_idx,
        v_idx=v_idx,
        act_idx=act_idx,
        arm_act=arm_act,
        arm_q=np.array([jq(n) for n in arm_names]),
        arm_v=np.array([jv(n) for n in arm_names]),
        arm_target=arm_target,
        gear=m.actuator_gear[:, 0].copy(),
        ctrl_range=m.actuator_ctrlrange.copy(),
        mass=float(m.body_subtreemass[1]),
        com_offset=np.asarray(com_offset),
        nu=m.nu,
    )


class CtrlState(NamedTuple):
    """Controller memory (all arrays; ``vmap`` over trials).

    ``t`` time in the current step (s); ``stance`` 0 = left, 1 = right; ``k`` step count;
    ``swing_start (3,)`` swing foot at lift-off (world, m); ``stance_pos (3,)`` stance foot
    (world); ``yaw_start``/``yaw_goal`` pelvis yaw at step start / commanded for step end (rad);
    ``q_ik (2, 6)`` IK warm start; ``walking`` 0/1.
    """

    t: jax.Array
    stance: jax.Array
    k: jax.Array
    swing_start: jax.Array
    stance_pos: jax.Array
    yaw_start: jax.Array
    yaw_goal: jax.Array
    q_ik: jax.Array
    walking: jax.Array
    v_int: jax.Array


class Command(NamedTuple):
    """What the planner asks for: sagittal CoM velocity ``v`` (m/s) at the end of the *next*
    step (the contact that the foot placed at the end of this step decides; ALIP's
    ``l_des``), the heading ``yaw`` (rad) to reach by the end of the current step and a
    lateral velocity offset ``v_lat`` (m/s, heading frame) added to the periodic lateral
    ``l_des``."""

    v: jax.Array
    yaw: jax.Array
    v_lat: jax.Array | float = 0.0


def measure(setup: Setup, qpos: jax.Array, qvel: jax.Array):
    """Pelvis position (3,), rotation (3,3), CoM (3,), CoM velocity (3,), leg q (2,6), dq (2,6),
    feet positions (2,3) and rotations (2,3,3) in the world."""
    p = qpos[0:3]
    R = quat_to_mat(qpos[3:7] / jnp.linalg.norm(qpos[3:7]))
    q = qpos[setup.q_idx]
    dq = qvel[setup.v_idx]
    com = p + R @ jnp.asarray(setup.com_offset, qpos.dtype)
    vcom = qvel[0:3]
    feet_p, feet_R = [], []
    for i in range(2):
        fp, fR = foot_pose(setup.legs[i], q[i])
        feet_p.append(p + R @ fp)
        feet_R.append(R @ fR)
    return p, R, com, vcom, q, dq, jnp.stack(feet_p), jnp.stack(feet_R)


def init_ctrl_state(
    setup: Setup, qpos: jax.Array, walking: bool = True, step_time: float = 0.4
) -> CtrlState:
    """Controller state at the start: left stance, half-way through the step."""
    _p, R, _com, _vcom, q, _dq, fp, _fR = measure(setup, qpos, jnp.zeros(54, qpos.dtype))
    yaw = jnp.arctan2(R[1, 0], R[0, 0])
    return CtrlState(
        t=jnp.asarray(
            0.5 * step_time, qpos.dtype
        ),  # start mid-step: CoM between the feet ~ periodic orbit
        stance=jnp.zeros((), jnp.int32),
        k=jnp.zeros((), jnp.int32),
        swing_start=fp[1],
        stance_pos=fp[0],
        yaw_start=yaw,
        yaw_goal=yaw,
        q_ik=q,
        walking=jnp.asarray(1 if walking else 0, jnp.int32),
        v_int=jnp.zeros((), qpos.dtype),
    )


def alip_placement(
    cfg: ControllerConfig,
    x: jax.Array,
    l: jax.Array,
    t_left: jax.Array,
    l_des: jax.Array,
    height=None,
):
    """ALIP foot placement, one axis.

    ``x``: CoM minus stance foot (m), ``l = L/(m H)`` (m/s) now; ``t_left`` time to the end of
    the step (s); ``l_des`` wanted at the end of the *next* step.  Returns
    ``(p, x_T, l_T)``: next foot position relative to the CoM at touchdown, and the predicted
    CoM state at touchdown.  Closed form of ``x' = l, l' = w^2 x``, ``w = sqrt(g / height)``
    (``height`` defaults to ``cfg.com_height``; it must be > 0: ``ValueError`` where it is
    concrete, a traced ``height`` is not checked).
    """
    if height is not None and not isinstance(height, jax.core.Tracer):
        h = np.asarray(height)
        if not (np.issubdtype(h.dtype, np.number) and np.all(np.isfinite(h)) and np.all(h > 0)):
            raise ValueError(f"alip_placement: height must be a finite CoM height > 0 (m), "
                             f"got {height!r}")
    w = jnp.sqrt(9.81 / (cfg.com_height if height is None else height))
    c, s = jnp.cosh(w * t_left), jnp.sinh(w * t_left)
    x_T = c * x + s / w * l
    l_T = w * s * x + c * l
    cT, sT = jnp.cosh(w * cfg.step_time), jnp.sinh(w * cfg.step_time)
    x0_next = (l_des - cT * l_T) / (w * sT)
    return -x0_next, x_T, l_T


def _smooth(s):
    s = jnp.clip(s, 0.0, 1.0)
    return s * s * (3.0 - 2.0 * s)


def control(
    setup: Setup,
    cfg: ControllerConfig,
    cs: CtrlState,
    qpos,
    qvel,
    cmd: Command,
    dt: float,
):
    """One control tick: actuator controls ``(nu,)`` and the next controller state."""
    dtype = qpos.dtype
    p, R, com, vcom, q, dq, fp, fR = measure(setup, qpos, qvel)
    omega = qvel[3:6]  # pelvis angular velocity, pelvis frame
    T = cfg.step_time
    walking = cs.walking > 0

    # --- step switching (time based) ---
    t = cs.t + dt
    switch = walking & (t >= T)
    new_stance = jnp.where(switch, 1 - cs.stance, cs.stance)
    swing_now = 1 - cs.stance
    swing_start = jnp.where(switch, fp[cs.stance], cs.swing_start)
    stance_pos = jnp.where(switch, fp[swing_now], cs.stance_pos)
    yaw_start = jnp.where(switch, jnp.arctan2(R[1, 0], R[0, 0]), cs.yaw_start)
    t = jnp.where(switch, t - T, t)
    k = cs.k + switch.astype(jnp.int32)
    stance = new_stance
    swing = 1 - stance
    yaw_goal = cmd.yaw
    s = t / T

    # --- desired pelvis orientation ---
    yaw_des = yaw_start + (yaw_goal - yaw_start) * _smooth(s / 0.8)
    R_des = rot_z(yaw_des)
    # heading frame for foot placement: the commanded heading
    Rh = rot_z(yaw_goal)[:2, :2]

    # --- ALIP foot placement in the heading frame ---
    x_rel = Rh.T @ (com[:2] - stance_pos[:2])
    v_loc = Rh.T @ vcom[:2]
    # next stance is the swing leg: right stance ends moving left (+y), left ends moving right
    lat_sign = jnp.where(stance == 0, 1.0, -1.0)
    # integral action on the sagittal velocity at foot contact (ALIP's L ~ m z v ignores the
    # centroidal momentum of the swinging legs, which biases the velocity low)
    v_int = cs.v_int + jnp.where(switch, cmd.v - v_loc[0], 0.0)
    v_int = jnp.clip(v_int, -1.0, 1.0)
    l_des = jnp.stack([cmd.v + cfg.k_vel_int * v_int, lat_sign * cfg.alip_lateral() + cmd.v_lat])
    t_left = jnp.maximum(T - t, 0.0)
    height = jnp.clip(com[2] - stance_pos[2], 0.6, 1.1) if cfg.omega_measured else None
    p_next, x_T, _ = alip_placement(cfg, x_rel, v_loc, t_left, l_des, height)
    p_next = jnp.clip(p_next, -cfg.max_step, cfg.max_step)
    # lateral placement must be on the swing side
    p_next = p_next.at[1].set(
        jnp.where(stance == 0, jnp.minimum(p_next[1], -0.05), jnp.maximum(p_next[1], 0.05))
    )
    com_T = stance_pos[:2] + Rh @ x_T
    target_xy = com_T + Rh @ p_next
    ground = stance_pos[2]
    b = _smooth(s / cfg.swing_xy_end)
    sw_xy = swing_start[:2] + (target_xy - swing_start[:2]) * b
    sw_z = (
        ground
        + cfg.swing_height * jnp.sin(jnp.pi * jnp.clip(s / cfg.swing_z_end, 0.0, 1.0))
        + (swing_start[2] - ground) * (1 - b)
    )
    swing_target = jnp.concatenate([sw_xy, sw_z[None]])

    # --- standing targets ---
    mid = 0.5 * (cs.stance_pos + cs.swing_start)
    com_off_w = com - p
    pel_stand = jnp.concatenate(
        [mid[:2] - com_off_w[:2], jnp.array([ground + cfg.pelvis_height], dtype)]
    )
    pel_walk = jnp.concatenate([p[:2], jnp.array([ground + cfg.pelvis_height], dtype)])
    pel_des = jnp.where(walking, pel_walk, pel_stand)

    # desired world foot poses
    flat_goal = rot_z(yaw_goal)
    rot_z(yaw_start)
    stance_target = jnp.where(
        walking, stance_pos, jnp.stack([cs.stance_pos, cs.swing_start])[stance]
    )
    other_target = jnp.where(
        walking, swing_target, jnp.stack([cs.stance_pos, cs.swing_start])[swing]
    )

    taus = []
    q_iks = []
    for side in range(2):
        leg: LegModel = setup.legs[side]
        is_stance = (stance == side) | ~walking
        target = jnp.where(stance == side, stance_target, other_target)
        # stance: relative to the desired pelvis pose; swing: relative to the measured one
        # stance foot: keep its measured heading (it may have slipped in yaw), flat
        Rn = fR[side] @ leg.foot_nominal.T
        foot_yaw = jnp.arctan2(Rn[1, 0], Rn[0, 0])
        Rf_w = jnp.where(is_stance, rot_z(foot_yaw), flat_goal) @ leg.foot_nominal
        p_loc = jnp.where(is_stance, R_des.T @ (target - pel_des), R.T @ (target - p))
        R_loc = jnp.where(is_stance, R_des.T @ Rf_w, R.T @ Rf_w)
        q_des = ik(leg, p_loc, R_loc, cs.q_ik[side], iterations=cfg.ik_iterations)
        q_iks.append(q_des)
        kp = jnp.asarray(cfg.kp, dtype)
        kd = jnp.asarray(cfg.kd, dtype)
        kp = jnp.where(is_stance & walking, kp.at[4:].set(cfg.kp_stance_ankle), kp)
        kd = jnp.where(is_stance & walking, kd.at[4:].set(cfg.kd_stance_ankle), kd)
        tau = kp * (q_des - q[side]) - kd * dq[side]
        # gravity compensation through the stance leg(s)
        J = foot_jacobian(leg, q[side])
        n_st = jnp.where(walking, 1.0, 2.0)
        # LIP ground reaction: along foot -> CoM with vertical part m g; the leg pushes back
        rel = com - fp[side]
        f_w = -setup.mass * 9.81 * rel / jnp.maximum(rel[2], 0.3) * cfg.gravity_comp / n_st
        tau_ff = J[:3].T @ (R.T @ f_w)
        # torso attitude damping through the stance leg(s): a moment M = -kd_torso * omega on
        # the pelvis (pelvis frame).  With the foot fixed, joint torques -Jw^T M do it (sign
        # checked in simulation: the opposite sign destabilises within one step).
        M = -jnp.asarray(cfg.kd_torso, dtype) * omega
        tau_t = -J[3:].T @ M / n_st
        tau = tau + jnp.where(is_stance, tau_ff + tau_t, 0.0)
        taus.append(tau)

    u = jnp.zeros(setup.nu, dtype)
    for side in range(2):
        tau = taus[side]
        toe_m = setup.legs[side].toe_A.T @ tau[4:6]
        motor_tau = jnp.concatenate([tau[:4], toe_m])
        u = u.at[setup.act_idx[side]].set(motor_tau)
    arm_tau = (
        100.0 * (jnp.asarray(setup.arm_target, dtype) - qpos[setup.arm_q]) - 5.0 * qvel[setup.arm_v]
    )
    u = u.at[setup.arm_act].set(arm_tau)
    ctrl = jnp.clip(u / setup.gear, setup.ctrl_range[:, 0], setup.ctrl_range[:, 1])
    new_cs = CtrlState(
        t=jnp.where(walking, t, cs.t + dt),
        stance=stance,
        k=k,
        swing_start=swing_start,
        stance_pos=stance_pos,
        yaw_start=yaw_start,
        yaw_goal=yaw_goal,
        q_ik=jnp.stack(q_iks),
        walking=cs.walking,
        v_int=v_int,
    )
    return ctrl, new_cs


def standing_qpos(
    m: mujoco.MjModel,
    setup: Setup,
    cfg: ControllerConfig,
    settle_s: float = 0.6,
    com_ahead: float | None = None,
) -> np.ndarray:
    """A consistent standing configuration (closed chains satisfied, feet flat on the floor,
    ``cfg.stand_width`` apart, whole-body CoM ``com_ahead`` m ahead of the feet centres), found
    by IK and a short gravity-free settle with the base held (twice: the second pass moves the
    feet under the CoM measured in the first)."""
    d = mujoco.MjData(m)
    mq = m.jnt_qposadr[m.actuator_trnid[:, 0]]
    mv = m.jnt_dofadr[m.actuator_trnid[:, 0]]
    base = np.array([0, 0, cfg.pelvis_height + 0.3, 1, 0, 0, 0.0])
    foot_ids = [m.geom(f"{s}-foot").id for s in SIDES]

    def settle(x_foot):
        targets = np.zeros(m.nu)
        for side in range(2):
            leg = setup.legs[side]
            y = (0.5 if side == 0 else -0.5) * cfg.stand_width
            p_loc = jnp.array([x_foot, y, -cfg.pelvis_height + 0.0115])
            qs = np.asarray(ik(leg, p_loc, leg.foot_nominal, jnp.zeros(6), iterations=20))
            toe_m = np.linalg.solve(np.asarray(leg.toe_A), qs[4:6])
            targets[setup.act_idx[side]] = np.concatenate([qs[:4], toe_m])
        targets[setup.arm_act] = setup.arm_target
        mujoco.mj_resetData(m, d)
        grav = m.opt.gravity.copy()
        m.opt.gravity[:] = 0
        try:
            for _ in range(int(settle_s / m.opt.timestep)):
                d.ctrl[:] = np.clip(
                    (400 * (targets - d.qpos[mq]) - 8 * d.qvel[mv]) / m.actuator_gear[:, 0],
                    -1e3,
                    1e3,
                )
                d.qpos[:7] = base
                d.qvel[:6] = 0
                mujoco.mj_step(m, d)
        finally:
            m.opt.gravity[:] = grav
        mujoco.mj_forward(m, d)

    com_ahead = cfg.stand_com_ahead if com_ahead is None else com_ahead
    x0 = float(setup.com_offset[0])
    settle(x0)
    feet_x = np.mean([d.geom_xpos[g][0] for g in foot_ids])
    settle(x0 + (d.subtree_com[1][0] - feet_x) - com_ahead)
    lowest = min(d.geom_xpos[g][2] for g in foot_ids) - 0.0115
    qpos = d.qpos.copy()
    qpos[2] -= lowest
    return qpos
