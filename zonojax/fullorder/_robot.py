"""The simulated Digit and one control tick of it: the adapted model with its controller
setup (:func:`make_sim`), a trial's tracking feedback (:class:`TrialConfig`), the jitted
per-world tick (plan -> command -> controller -> fall detection and logging) that both
backends of :func:`zonojax.fullorder.run_trials` run, and standing balance
(:func:`run_standing`).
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

from zonojax._checks import finite_real, real_pair, static_bool, static_int
from zonojax.fullorder._controller import (
    Command,
    ControllerConfig,
    CtrlState,
    control,
    init_ctrl_state,
    make_setup,
    measure,
    standing_qpos,
)
from zonojax.fullorder._model import ModelConfig, load_model

_MODEL_CONFIG = ModelConfig()
_CONTROLLER_CONFIG = ControllerConfig()


@dataclasses.dataclass(frozen=True)
class TrialConfig:
    """Randomisation and tracking-feedback settings of :func:`run_trials`.

    Checked at construction (``ValueError`` / ``TypeError`` naming the field): noises, push
    force and duration, gains, correction limits and ``fall_height`` finite and >= 0,
    ``fall_tilt`` finite and > 0, ``push_window`` a pair ``(start, end)`` with
    ``0 <= start <= end`` (stored as a tuple of floats), ``v_lead`` an int >= 0,
    ``log_every`` an int >= 1, ``lead_in`` a bool.
    """

    pos_noise: float = 0.01  # m, initial pelvis horizontal offset (uniform +-)
    yaw_noise: float = math.radians(2.0)  # rad, initial yaw (uniform +-)
    vel_noise: float = 0.05  # m/s, initial pelvis velocity (uniform +-)
    push_force: float = 40.0  # N, horizontal push on the torso, random direction
    push_duration: float = 0.1  # s
    push_window: tuple = (1.0, 4.0)  # s, push start drawn uniformly in this window
    k_pos: float = 1.0  # 1/s, along-track position error -> velocity command
    k_cross: float = 0.1  # rad/m, cross-track position error -> heading command
    v_corr_max: float = 0.2  # m/s, largest position-feedback velocity correction
    v_lead: int = 1  # velocity command = plan velocity at contact k + 1 + v_lead (see world_tick)
    k_lat: float = 0.5  # 1/s, cross-track position error -> lateral velocity command
    v_lat_max: float = 0.1  # m/s, largest lateral velocity correction
    lead_in: bool = True  # plan state 0 = the robot's first contact (see run_trials)
    fall_height: float = 0.6  # m, pelvis below this = fall
    fall_tilt: float = 0.8  # rad, torso tilt beyond this = fall
    log_every: int = 10  # ticks between trace samples

    def __post_init__(self):
        owner = "TrialConfig"
        set_ = lambda name, v: object.__setattr__(self, name, v)  # frozen
        for name in ("pos_noise", "yaw_noise", "vel_noise", "push_force", "push_duration",
                     "k_pos", "k_cross", "v_corr_max", "k_lat", "v_lat_max", "fall_height"):
            set_(name, finite_real(owner, name, getattr(self, name), lo=0.0))
        set_("fall_tilt", finite_real(owner, "fall_tilt", self.fall_tilt, lo=0.0, strict=True))
        lo, hi = real_pair(owner, "push_window", self.push_window)
        if lo < 0:
            raise ValueError(f"{owner}: push_window must be (start, end) times >= 0 s, got "
                             f"{self.push_window!r}")
        set_("push_window", (lo, hi))
        set_("v_lead", static_int(owner, "v_lead", self.v_lead, lo=0))
        set_("lead_in", static_bool(owner, "lead_in", self.lead_in))
        set_("log_every", static_int(owner, "log_every", self.log_every, lo=1))


class Sim(NamedTuple):
    """Everything a rollout needs (C model, MJX model lazily, controller setup, nominal pose)."""

    model: mujoco.MjModel
    setup: object
    cfg: ControllerConfig
    qpos_stand: np.ndarray


def make_sim(
    path=None, model_config: ModelConfig = _MODEL_CONFIG, cfg: ControllerConfig = _CONTROLLER_CONFIG
) -> Sim:
    """Load and adapt the model, build the controller setup and the standing pose."""
    m = load_model(path, model_config)
    setup = make_setup(m)
    q_stand = standing_qpos(m, setup, cfg)
    # the controller's CoM estimate (pelvis + fixed offset) is exact at the standing pose
    return Sim(m, make_setup(m, q_stand), cfg, q_stand)


class TickCarry(NamedTuple):
    cs: CtrlState
    t: jax.Array  # s
    fell: jax.Array  # bool
    fall_time: jax.Array
    log: jax.Array  # (N + 1, 4) robot (x, y, v, yaw) at contacts
    logged: jax.Array  # (N + 1,) bool


def _yaw(R):
    return jnp.arctan2(R[1, 0], R[0, 0])


def com_state(body_mass: jax.Array, xipos, cvel, subtree_com):
    """True whole-body CoM position and velocity ``(3,), (3,)`` from the simulator's
    ``xipos (nbody, 3)``, ``cvel (nbody, 6)`` (rotation first, about the tree's CoM) and
    ``subtree_com``: ``v_i = v_lin + w x (xipos_i - c)``, mass-weighted."""
    c = subtree_com[1]
    v = cvel[:, 3:] + jnp.cross(cvel[:, :3], xipos - c)
    m = body_mass[:, None]
    return jnp.sum(m * xipos, 0) / jnp.sum(m), jnp.sum(m * v, 0) / jnp.sum(m)


def world_tick(
    sim: Sim,
    tc: TrialConfig,
    carry: TickCarry,
    qpos,
    qvel,
    plan,
    push,
    dt,
    com_true=None,
    vcom_true=None,
):
    """One control tick for one world: ``(carry', ctrl (nu,), xfrc (6,), trace (6,))``.

    ``plan (N + 1, 4)`` LIP states; ``push (4,)``: start time, duration, force x, force y.
    ``com_true``/``vcom_true``: the simulator's whole-body CoM state, used for logging and
    metrics (the controller itself uses its own pelvis-based estimate).
    """
    setup, cfg = sim.setup, sim.cfg
    n = plan.shape[0] - 1
    p, R, com, vcom, *_ = measure(setup, qpos, qvel)
    com_log = com if com_true is None else com_true
    vcom_log = vcom if vcom_true is None else vcom_true
    yaw = _yaw(R)
    cs = carry.cs
    k = jnp.clip(cs.k, 0, n - 1)
    nxt = plan[k + 1]
    # reference position along the current step (linear between contacts)
    s = jnp.clip(cs.t / cfg.step_time, 0.0, 1.0)
    ref = plan[k, :2] + (nxt[:2] - plan[k, :2]) * s
    th = nxt[3]
    err = ref - com_log[:2]  # tracking feedback on the whole-body CoM
    along = jnp.cos(th) * err[0] + jnp.sin(th) * err[1]
    cross = -jnp.sin(th) * err[0] + jnp.cos(th) * err[1]
    # the foot placed at the end of this step decides the velocity at the contact after next:
    # ALIP's l_des is the plan's velocity there (v_lead = 1), not at the coming contact
    v_ff = plan[jnp.clip(cs.k + 1 + tc.v_lead, 0, n), 2]
    v_cmd = v_ff + jnp.clip(tc.k_pos * along, -tc.v_corr_max, tc.v_corr_max)
    yaw_cmd = th + jnp.clip(tc.k_cross * cross, -0.1, 0.1)
    v_lat = jnp.clip(tc.k_lat * cross, -tc.v_lat_max, tc.v_lat_max)
    ctrl, cs_new = control(
        setup, cfg, cs, qpos, qvel, Command(v=v_cmd, yaw=yaw_cmd, v_lat=v_lat), dt
    )
    # log the robot at contacts (cs.k increments at a contact)
    switched = cs_new.k > cs.k
    j = jnp.clip(cs_new.k, 0, n)
    v_sag = jnp.cos(yaw) * vcom_log[0] + jnp.sin(yaw) * vcom_log[1]
    row = jnp.stack([com_log[0], com_log[1], v_sag, yaw])
    log = jnp.where(switched & ~carry.logged[j], carry.log.at[j].set(row), carry.log)
    logged = carry.logged.at[j].set(carry.logged[j] | switched)
    tilt = jnp.arccos(jnp.clip(R[2, 2], -1.0, 1.0))
    fell_now = (p[2] < tc.fall_height) | (tilt > tc.fall_tilt) | ~jnp.all(jnp.isfinite(qpos))
    fell = carry.fell | fell_now
    fall_time = jnp.where(fell_now & ~carry.fell, carry.t, carry.fall_time)
    on = (carry.t >= push[0]) & (carry.t < push[0] + push[1])
    xfrc = (
        jnp.zeros(6, qpos.dtype)
        .at[0]
        .set(jnp.where(on, push[2], 0.0))
        .at[1]
        .set(jnp.where(on, push[3], 0.0))
    )
    trace = jnp.stack([carry.t, com_log[0], com_log[1], v_sag, yaw, p[2]])
    new = TickCarry(cs_new, carry.t + dt, fell, fall_time, log, logged)
    return new, ctrl, xfrc, trace


def init_carry(sim: Sim, qpos, plan, com_true=None):
    cs = init_ctrl_state(sim.setup, qpos, walking=True, step_time=sim.cfg.step_time)
    _p, R, com, _vcom, *_ = measure(sim.setup, qpos, jnp.zeros(sim.model.nv, qpos.dtype))
    com = com if com_true is None else com_true
    n1 = plan.shape[0]
    log = jnp.zeros((n1, 4), qpos.dtype).at[0].set(jnp.stack([com[0], com[1], 0.0, _yaw(R)]))
    logged = jnp.zeros(n1, bool).at[0].set(True)
    return TickCarry(
        cs,
        jnp.zeros((), qpos.dtype),
        jnp.zeros((), bool),
        jnp.full((), jnp.inf, qpos.dtype),
        log,
        logged,
    )


def run_standing(sim: Sim, seconds: float = 10.0, push: tuple = (0.0, 0.0, 0.0, 0.0)) -> dict:
    """Standing balance in C MuJoCo with the jitted JAX controller (both feet in stance).

    ``push``: (start s, duration s, force x N, force y N) on the torso.  ``seconds`` must be
    finite and at least one physics step, the push four finite numbers with a duration
    >= 0 (``ValueError``).  Returns the pelvis height/tilt extremes, the CoM drift and
    whether it fell."""
    m = sim.model
    seconds = finite_real("run_standing", "seconds", seconds, lo=0.0, strict=True)
    n_ticks = round(seconds / m.opt.timestep)
    if n_ticks < 1:
        raise ValueError(f"run_standing: seconds must be at least one physics step "
                         f"({m.opt.timestep} s), got {seconds!r}")
    want = "(start s, duration s, force x N, force y N)"
    if isinstance(push, (str, bytes)) or not isinstance(push, (Sequence, np.ndarray)):
        raise TypeError(f"run_standing: push must be a sequence {want}, got {push!r}")
    if np.ndim(push) != 1 or len(push) != 4:
        raise ValueError(f"run_standing: push must be 4 numbers {want}, got {push!r}")
    push = tuple(finite_real("run_standing", f"push[{i}]", p) for i, p in enumerate(push))
    if push[1] < 0:
        raise ValueError(f"run_standing: push duration (push[1]) must be >= 0, got {push[1]}")
    d = mujoco.MjData(m)
    d.qpos[:] = sim.qpos_stand
    mujoco.mj_forward(m, d)
    cs = init_ctrl_state(sim.setup, jnp.asarray(d.qpos, jnp.float32), walking=False)
    cmd = Command(jnp.float32(0.0), jnp.float32(0.0))
    f = jax.jit(lambda c, qp, qv: control(sim.setup, sim.cfg, c, qp, qv, cmd, m.opt.timestep))
    com0 = d.subtree_com[1].copy()
    zmin, tilt_max, fell = np.inf, 0.0, False
    for _ in range(n_ticks):
        u, cs = f(cs, np.asarray(d.qpos, np.float32), np.asarray(d.qvel, np.float32))
        d.ctrl[:] = np.asarray(u)
        on = push[0] <= d.time < push[0] + push[1]
        d.xfrc_applied[1, :2] = push[2:4] if on else 0.0
        mujoco.mj_step(m, d)
        zmin = min(zmin, d.qpos[2])
        tilt_max = max(tilt_max, float(np.arccos(np.clip(d.xmat[1][8], -1, 1))))
        if d.qpos[2] < 0.6 or not np.all(np.isfinite(d.qpos)):
            fell = True
            break
    return {
        "seconds": float(d.time),
        "fell": fell,
        "min_pelvis_height": float(zmin),
        "max_tilt_rad": tilt_max,
        "com_drift_m": float(np.linalg.norm(d.subtree_com[1][:2] - com0[:2])),
        "recompiles": f._cache_size(),
    }
