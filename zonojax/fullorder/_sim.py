"""Batched closed-loop simulation of Digit tracking a ROM (LIP) plan: C MuJoCo or MJX, the
random ROM plans it is tested on (:func:`default_plans`) and the tracking metrics.

Both backends run the same jitted, ``vmap``-ed JAX *tick* (``_robot.world_tick``: plan ->
command -> controller -> fall detection and logging); only the physics step differs (``mujoco.mj_step`` per world, or
``mjx.step`` inside ``lax.scan``).

Timing convention: the controller starts half-way through a left-stance step, so foot contacts
happen at ``t = T/2 + (j - 1) T`` for ``j = 1, 2, ...``.  Plan state ``j`` (``zonojax.lip``
state at a foot contact) is compared with the robot at ``TrialResult.plan_t[j]``: with the
default ``TrialConfig(lead_in=True)`` that is contact ``j + 1``, ``t = T (j + 1/2)`` (plan
state 0 is the first contact, ``t = T/2``); with ``lead_in=False`` it is contact ``j`` and
plan state 0 is the robot at ``t = 0``.  See :func:`run_trials`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from typing import NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from zonojax._checks import finite_real, static_int
from zonojax.fullorder._plans import contact_times
from zonojax.fullorder._robot import Sim, TrialConfig, com_state, init_carry, world_tick
from zonojax.lip import LIPParams, foot_for_speed, rollout

_LIP_PARAMS = LIPParams()


_TOL = 1e-6  # slack of default_plans' bound checks (a float32 argument is ~1e-7 off)


def _concrete_real(owner: str, name: str, x) -> float | None:
    """A scalar argument as a finite float, or ``None`` if it is traced (not checked)."""
    return None if isinstance(x, jax.core.Tracer) else finite_real(owner, name, x)


def default_plans(
    key: jax.Array,
    trials: int,
    steps: int,
    v: float = 0.5,
    max_turn: float = math.radians(15.0),
    params: LIPParams = _LIP_PARAMS,
) -> jax.Array:
    """Random ROM plans through ``zonojax.lip.rollout``: ``(trials, steps + 1, 4)``, from
    the origin at rest, heading 0.

    Velocity ramps 0 -> ``v`` over the first 4 steps then holds (``u_f`` from the LIP's
    velocity update solved for the wanted next velocity, so the plan's velocities are exactly
    that ramp); the first 4 steps are straight, then the plan is cut into 4-step segments
    and each segment turns with probability 0.6, by a per-step heading change drawn
    uniformly in ``[-max_turn, max_turn]`` and held for the segment's 4 steps (else it goes
    straight).

    The plans respect the ``params`` bounds (inputs and velocities), which is what they are
    for: ROM plans like the planner's, for the full-order robot to track.  So ``v`` must lie
    in ``params.v_bounds``, ``max_turn >= 0`` with ``[-max_turn, max_turn]`` in
    ``params.u_dtheta_bounds``, and the ramp's ``u_f`` in ``params.u_f_bounds`` (with the
    default ``LIPParams`` every ``v`` in ``v_bounds`` passes); ``trials`` and ``steps`` ints >= 1 (``ValueError`` /
    ``TypeError`` otherwise).  A traced ``v`` or ``max_turn`` is not checked; the inputs
    are then clipped to the bounds.
    """
    owner = "default_plans"
    trials = static_int(owner, "trials", trials, lo=1)
    steps = static_int(owner, "steps", steps, lo=1)
    if not isinstance(params, LIPParams):
        raise TypeError(f"{owner}: params must be a zonojax.lip.LIPParams, got {params!r}")
    v_c = _concrete_real(owner, "v", v)
    if v_c is not None:
        v_lo, v_hi = params.v_bounds
        if not v_lo - _TOL <= v_c <= v_hi + _TOL:
            raise ValueError(f"{owner}: v must be within params.v_bounds = {params.v_bounds} "
                             f"m/s, got {v_c!r}")
        ramp_np = np.minimum(np.arange(1, steps + 1) / 4.0, 1.0) * v_c
        prev_np = np.concatenate([[0.0], ramp_np[:-1]])
        u_np = foot_for_speed(params, prev_np, ramp_np)
        f_lo, f_hi = params.u_f_bounds
        if u_np.min() < f_lo - _TOL or u_np.max() > f_hi + _TOL:
            raise ValueError(
                f"{owner}: ramping to v = {v_c!r} m/s in 4 steps needs u_f in "
                f"[{u_np.min():.4g}, {u_np.max():.4g}] m, outside params.u_f_bounds = "
                f"{params.u_f_bounds}")
    turn_c = _concrete_real(owner, "max_turn", max_turn)
    if turn_c is not None:
        t_lo, t_hi = params.u_dtheta_bounds
        if not (0.0 <= turn_c and t_lo - _TOL <= -turn_c and turn_c <= t_hi + _TOL):
            raise ValueError(f"{owner}: max_turn must be >= 0 with [-max_turn, max_turn] within "
                             f"params.u_dtheta_bounds = {params.u_dtheta_bounds} rad, got "
                             f"{turn_c!r}")
    ramp = jnp.minimum(jnp.arange(1, steps + 1) / 4.0, 1.0) * v
    v_prev = jnp.concatenate([jnp.zeros(1), ramp[:-1]])
    u_f = foot_for_speed(params, v_prev, ramp)
    k1, k2 = jax.random.split(key)
    seg = steps // 4 + 1
    turns = jax.random.uniform(k1, (trials, seg), minval=-max_turn, maxval=max_turn)
    on = jax.random.bernoulli(k2, 0.6, (trials, seg))
    idx = jnp.arange(steps) // 4
    u_dth = jnp.where(on[:, idx], turns[:, idx], 0.0) * (jnp.arange(steps) >= 4)
    us = jnp.stack([jnp.broadcast_to(u_f, (trials, steps)), u_dth], -1)
    us = jnp.clip(us, params.u_lower, params.u_upper)
    x0 = jnp.zeros(4)
    return jax.vmap(lambda u: rollout(params, x0, u))(us)


def _randomise(sim: Sim, tc: TrialConfig, key, trials, horizon_s):
    ks = jax.random.split(key, 6)
    q = np.repeat(sim.qpos_stand[None], trials, 0).astype(np.float64)
    dxy = np.asarray(
        jax.random.uniform(ks[0], (trials, 2), minval=-tc.pos_noise, maxval=tc.pos_noise)
    )
    yaw = np.asarray(
        jax.random.uniform(ks[1], (trials,), minval=-tc.yaw_noise, maxval=tc.yaw_noise)
    )
    q[:, :2] += dxy
    # rotate the whole robot about z by yaw: base quaternion (w, 0, 0, sin) composition
    qz = np.stack([np.cos(yaw / 2), 0 * yaw, 0 * yaw, np.sin(yaw / 2)], -1)
    q[:, 3:7] = qz  # standing pose has identity base orientation
    vel = np.zeros((trials, sim.model.nv))
    vel[:, :2] = np.asarray(
        jax.random.uniform(ks[2], (trials, 2), minval=-tc.vel_noise, maxval=tc.vel_noise)
    )
    t0 = np.asarray(
        jax.random.uniform(
            ks[3], (trials,), minval=tc.push_window[0], maxval=min(tc.push_window[1], horizon_s)
        )
    )
    ang = np.asarray(jax.random.uniform(ks[4], (trials,), minval=0, maxval=2 * np.pi))
    push = np.stack(
        [
            t0,
            np.full(trials, tc.push_duration),
            tc.push_force * np.cos(ang),
            tc.push_force * np.sin(ang),
        ],
        -1,
    )
    return q, vel, push


class TrialResult(NamedTuple):
    """Per-trial outputs (numpy): ``plans (B, N+1, 4)``, ``actual (B, N+1, 4)`` robot
    (x, y, v, yaw) at contacts, ``fell (B,)``, ``fall_time (B,)``, ``trace (B, S, 6)``
    (t, com x, com y, sagittal v, yaw, pelvis z; trace sample ``s`` is tick
    ``s * TrialConfig.log_every``), ``timing`` dict.

    Only with ``run_trials(..., record_every=E)``: ``qpos_frames (R, F, nq)`` the full ``qpos``
    of the recorded trials ``qpos_trials (R,)`` at ticks ``0, E, 2E, ...`` (frame ``f`` is the
    state at ``qpos_t[f] = f E dt`` seconds, before that tick's physics step; the same state
    the trace sees at that tick), else ``None``.

    ``plan_t (N+1,)``: the time (s) at which plan state ``j`` is compared with the robot
    (its contact ``j``, or ``j + 1`` with ``TrialConfig.lead_in``; ``actual[:, j]`` is the
    robot then)."""

    plans: np.ndarray
    actual: np.ndarray
    fell: np.ndarray
    fall_time: np.ndarray
    trace: np.ndarray
    timing: dict
    qpos_frames: np.ndarray | None = None
    qpos_trials: np.ndarray | None = None
    qpos_t: np.ndarray | None = None
    plan_t: np.ndarray | None = None


def _horizon_ticks(sim, steps):
    dt = sim.model.opt.timestep
    return round((steps - 0.5) * sim.cfg.step_time / dt) + 2


def run_trials(
    sim: Sim,
    plans,
    key=None,
    tc: TrialConfig = TrialConfig(),
    backend: str = "c",
    progress: bool = True,
    randomise: bool = True,
    record_every: int | None = None,
    record_trials: Sequence[int] = (0,),
) -> TrialResult:
    """Simulate ``plans (B, N+1, 4)`` closed loop; ``backend`` ``"c"`` (C MuJoCo physics,
    batched JAX controller) or ``"mjx"`` (everything in one jitted scan).

    ``record_every``: if given, store the full ``qpos`` of the trials ``record_trials`` every
    ``record_every`` physics ticks (33 ticks at 1 kHz is about 30 frames per second) in
    ``TrialResult.qpos_frames`` (for :func:`zonojax.fullorder.render_clip`); ``None`` (default)
    records nothing (the recording code is not traced or run).  Memory: ``len(record_trials) x
    ticks / record_every x nq`` floats (10 s, every tick, one trial: 10 000 x 61).

    Timing: the robot starts standing, half-way through a left-stance step, so its first
    foot contact is at ``t = T/2`` (``T`` = 0.4 s) and contact ``j`` at ``T (j - 1/2)``.  A
    plan starts at a contact; with ``tc.lead_in`` (default) that is the robot's first one: the
    half step before it steps in place (position reference held at the plan's state 0; the
    foot placed at that contact already aims at state 1's velocity) and plan state ``j`` is
    compared with contact ``j + 1`` (``t = T (j + 1/2)``), so every plan step gets the full
    0.4 s.  Without it plan state 1 is due at ``T/2``, half a step after the robot stood
    still (the earlier convention).  ``TrialResult.plan_t`` holds the times either way.

    Checked before anything is compiled or simulated: ``plans`` finite, of shape
    ``(trials >= 1, steps + 1 >= 2, 4)``; ``tc`` a :class:`TrialConfig`; ``backend``;
    ``record_every``/``record_trials`` (``ValueError`` / ``TypeError``)."""
    if not isinstance(tc, TrialConfig):
        raise TypeError(f"run_trials: tc must be a TrialConfig, got {tc!r}")
    if backend not in ("c", "mjx"):
        raise ValueError(f"run_trials: backend must be 'c' or 'mjx', got {backend!r}")
    plans = jnp.asarray(plans, jnp.float32)
    if plans.ndim != 3 or plans.shape[-1] != 4 or plans.shape[0] < 1 or plans.shape[1] < 2:
        raise ValueError(f"run_trials: plans must have shape (trials, steps + 1, 4) with "
                         f"trials >= 1 and steps >= 1, got {plans.shape}")
    if not isinstance(plans, jax.core.Tracer) and not bool(jnp.all(jnp.isfinite(plans))):
        bad = np.argwhere(~np.isfinite(np.asarray(plans)))[0].tolist()
        raise ValueError(f"run_trials: plans must be finite, got {float(plans[tuple(bad)])} at "
                         f"index {bad} (trial, state, component)")
    if tc.lead_in:
        plans = jnp.concatenate([plans[:, :1], plans], 1)  # the start, held for the half step
    key = jax.random.PRNGKey(0) if key is None else key
    B, n1 = plans.shape[0], plans.shape[1]
    rec = None
    if record_every is not None:
        if int(record_every) != record_every or record_every < 1:
            raise ValueError(f"record_every must be a positive integer, got {record_every!r}")
        idx = tuple(int(b) for b in record_trials)
        if not idx or any(not 0 <= b < B for b in idx):
            raise ValueError(f"record_trials must be indices in [0, {B}), got {record_trials!r}")
        rec = (int(record_every), idx)
    m = sim.model
    dt = m.opt.timestep
    ticks = _horizon_ticks(sim, n1 - 1)
    if randomise:
        q0, v0, push = _randomise(sim, tc, key, B, ticks * dt)
    else:
        q0 = np.repeat(sim.qpos_stand[None], B, 0)
        v0 = np.zeros((B, m.nv))
        push = np.zeros((B, 4))
        push[:, 0] = 1e9
    # plans start at the robot's initial (true) CoM and heading
    com0 = []
    d = mujoco.MjData(m)
    for q in q0:
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        com0.append(d.subtree_com[1].copy())
    com0 = jnp.asarray(np.stack(com0), jnp.float32)
    carry0 = jax.vmap(lambda q, pl, c: init_carry(sim, q, pl, c))(
        jnp.asarray(q0, jnp.float32), plans, com0
    )
    start = carry0.log[:, 0]
    c, s = jnp.cos(start[:, 3]), jnp.sin(start[:, 3])
    px = plans[..., 0] * c[:, None] - plans[..., 1] * s[:, None] + start[:, 0:1]
    py = plans[..., 0] * s[:, None] + plans[..., 1] * c[:, None] + start[:, 1:2]
    plans = plans.at[..., 0].set(px).at[..., 1].set(py).at[..., 3].add(start[:, 3:4])
    push = jnp.asarray(push, jnp.float32)
    body_mass = jnp.asarray(m.body_mass, jnp.float32)

    def tick_one(cr, qp, qv, pl, pu, xipos, cvel, scom):
        c, v = com_state(body_mass, xipos, cvel, scom)
        return world_tick(sim, tc, cr, qp, qv, pl, pu, dt, c, v)

    tick_b = jax.vmap(tick_one)
    run = _run_c if backend == "c" else _run_mjx
    res = run(sim, tc, carry0, q0, v0, plans, push, tick_b, ticks, progress, rec)
    t_contact = contact_times(n1, sim.cfg.step_time)
    if tc.lead_in:
        return res._replace(plans=res.plans[:, 1:], actual=res.actual[:, 1:],
                            plan_t=t_contact[1:])
    return res._replace(plan_t=t_contact)


def _finish(plans, carry, traces, timing, rec=None, frames=None, dt=None):
    actual = np.asarray(carry.log)
    logged = np.asarray(carry.logged)
    actual = np.where(logged[..., None], actual, np.nan)
    extra = ()
    if rec is not None:
        every, idx = rec
        frames = np.asarray(frames, np.float64)
        extra = (frames, np.asarray(idx), np.arange(frames.shape[1]) * every * dt)
    return TrialResult(
        np.asarray(plans),
        actual,
        np.asarray(carry.fell),
        np.asarray(carry.fall_time),
        traces,
        timing,
        *extra,
    )


def _n_frames(ticks, every):
    return -(-ticks // every)  # frames at ticks 0, every, 2 every, ... < ticks


def _run_c(sim, tc, carry, q0, v0, plans, push, tick_b, ticks, progress, rec=None):
    m = sim.model
    datas = [mujoco.MjData(m) for _ in range(q0.shape[0])]
    frames = None
    if rec is not None:
        every, idx = rec
        frames = np.empty((len(idx), _n_frames(ticks, every), m.nq))
    for d, q, v in zip(datas, q0, v0):
        d.qpos[:] = q
        d.qvel[:] = v
        mujoco.mj_forward(m, d)
    tick = jax.jit(tick_b)
    traces = []
    t_start = time.perf_counter()

    def obs():
        f = lambda name: np.stack([getattr(d, name) for d in datas]).astype(np.float32)
        return f("qpos"), f("qvel"), f("xipos"), f("cvel"), f("subtree_com")

    carry, ctrl, xfrc, tr = tick(carry, *obs()[:2], plans, push, *obs()[2:])
    jax.block_until_ready(ctrl)
    t_compile = time.perf_counter() - t_start
    t_run = time.perf_counter()
    for i in range(ticks):
        if frames is not None and i % every == 0:  # the state at tick i, before its step
            for r, b in enumerate(idx):
                frames[r, i // every] = datas[b].qpos
        ctrl_np, xfrc_np = np.asarray(ctrl, np.float64), np.asarray(xfrc, np.float64)
        for b, d in enumerate(datas):
            d.ctrl[:] = ctrl_np[b]
            d.xfrc_applied[1] = xfrc_np[b]
            mujoco.mj_step(m, d)
        if i % tc.log_every == 0:
            traces.append(np.asarray(tr))
        o = obs()
        carry, ctrl, xfrc, tr = tick(carry, o[0], o[1], plans, push, *o[2:])
        if progress and i % 1000 == 0:
            print(
                f"  t = {i * m.opt.timestep:5.1f} s  fallen {int(np.sum(np.asarray(carry.fell)))}/{len(datas)}",
                flush=True,
            )
    t_run = time.perf_counter() - t_run
    timing = {
        "backend": "c",
        "compile_s": t_compile,
        "run_s": t_run,
        "env_steps": ticks * len(datas),
    }
    return _finish(plans, carry, np.stack(traces, 1), timing, rec, frames, m.opt.timestep)


def _run_mjx(sim, tc, carry, q0, v0, plans, push, tick_b, ticks, progress, rec=None):
    from mujoco import mjx

    m = sim.model
    mx = mjx.put_model(m)
    B = q0.shape[0]
    d0 = mjx.make_data(mx)
    dtype = d0.qpos.dtype
    data = jax.vmap(lambda q, v: d0.replace(qpos=q, qvel=v))(
        jnp.asarray(q0, dtype), jnp.asarray(v0, dtype)
    )
    data = jax.vmap(lambda d: mjx.forward(mx, d))(data)
    every = tc.log_every
    blocks = ticks // every
    buf = None  # recorded frames (F, R, nq), written in place at ticks 0, E, 2E, ...
    if rec is not None:
        r_every, r_idx = rec
        r_idx_a = jnp.asarray(r_idx)
        n_fr = _n_frames(blocks * every, r_every)
        buf = jnp.zeros((n_fr, len(r_idx), m.nq), dtype)

    def physics(carry_data, blk):
        cr, d, buf = carry_data

        def one(i, cd):
            cr, d, buf = cd
            if buf is not None:  # static: the unrecorded program is unchanged
                g = blk * every + i
                f = jnp.minimum(g // r_every, n_fr - 1)
                q = jnp.where(g % r_every == 0, d.qpos[r_idx_a], buf[f])
                buf = jax.lax.dynamic_update_index_in_dim(buf, q, f, 0)
            cr, ctrl, xfrc, _ = tick_b(
                cr, d.qpos, d.qvel, plans, push, d.xipos, d.cvel, d.subtree_com
            )
            d = d.replace(
                ctrl=ctrl.astype(dtype),
                xfrc_applied=d.xfrc_applied.at[:, 1].set(xfrc.astype(dtype)),
            )
            d = jax.vmap(lambda dd: mjx.step(mx, dd))(d)
            return cr, d, buf

        _, _, _, tr = tick_b(cr, d.qpos, d.qvel, plans, push, d.xipos, d.cvel, d.subtree_com)
        cr, d, buf = jax.lax.fori_loop(0, every, one, (cr, d, buf))
        return (cr, d, buf), tr

    @jax.jit
    def run(cr, d, buf):
        xs = None if buf is None else jnp.arange(blocks)  # block index, only for recording
        (cr, d, buf), trs = jax.lax.scan(physics, (cr, d, buf), xs, length=blocks)
        return cr, d, trs, buf

    t0 = time.perf_counter()
    compiled = run.lower(carry, data, buf).compile()
    t_compile = time.perf_counter() - t0
    if progress:
        print(
            f"  compiled in {t_compile:.1f} s; simulating {B} worlds x {blocks * every} steps",
            flush=True,
        )
    t0 = time.perf_counter()
    cr, _d, trs, buf = compiled(carry, data, buf)
    jax.block_until_ready(trs)
    t_run = time.perf_counter() - t0
    timing = {
        "backend": "mjx",
        "compile_s": t_compile,
        "run_s": t_run,
        "env_steps": blocks * every * B,
    }
    frames = None if buf is None else np.swapaxes(np.asarray(buf), 0, 1)
    return _finish(
        plans, cr, np.swapaxes(np.asarray(trs), 0, 1), timing, rec, frames, m.opt.timestep
    )


def tracking_metrics(res: TrialResult) -> dict:
    """Fall rate and RMSEs over the contacts reached by trials that did not fall."""
    ok = ~res.fell
    out = {
        "trials": int(res.fell.shape[0]),
        "falls": int(res.fell.sum()),
        "fall_rate": float(res.fell.mean()),
    }
    if ok.any():
        a, p = res.actual[ok], res.plans[ok]
        valid = np.isfinite(a).all(-1)
        dpos = np.linalg.norm(a[..., :2] - p[..., :2], axis=-1)[valid]
        dyaw = np.angle(np.exp(1j * (a[..., 3] - p[..., 3])))[valid]
        dv = (a[..., 2] - p[..., 2])[valid]
        out.update(
            position_rmse_m=float(np.sqrt(np.mean(dpos**2))),
            heading_rmse_deg=float(np.degrees(np.sqrt(np.mean(dyaw**2)))),
            velocity_rmse_mps=float(np.sqrt(np.mean(dv**2))),
        )
    else:
        out.update(
            position_rmse_m=float("nan"),
            heading_rmse_deg=float("nan"),
            velocity_rmse_mps=float("nan"),
        )
    return out
