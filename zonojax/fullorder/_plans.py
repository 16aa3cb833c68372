"""ESN-MPC plans for the full-order robot: the navigation closed loop's LIP trajectories."""

from __future__ import annotations

import numpy as np

from zonojax._checks import finite_real
from zonojax.data import DT


def contact_times(n: int, step_time: float = DT) -> np.ndarray:
    """``(n,)`` times (s) of the robot's state 0 (start, standing) and its foot contacts
    ``1 .. n - 1``: it starts half-way through a step, so contact ``j`` is at
    ``step_time (j - 1/2)``."""
    return np.concatenate([[0.0], step_time * (np.arange(1, n) - 0.5)])


def to_start_frame(states) -> np.ndarray:
    """``(B, T + 1, 4)`` global LIP states ``(x, y, v, theta)`` -> the same trajectories in
    each one's start frame (first state at the origin, heading 0), which is what
    :func:`zonojax.fullorder.run_trials` expects (it moves them onto the robot)."""
    s = np.asarray(states, np.float64)
    if s.ndim != 3 or s.shape[-1] != 4:
        raise ValueError(f"states must be (trials, steps + 1, 4), got {s.shape}")
    th0 = s[:, :1, 3]
    c, sn = np.cos(th0), np.sin(th0)
    dx, dy = s[..., 0] - s[:, :1, 0], s[..., 1] - s[:, :1, 1]
    x, y = c * dx + sn * dy, -sn * dx + c * dy
    return np.stack([x, y, s[..., 2], s[..., 3] - th0], -1).astype(np.float32)


def esn_mpc_plans(n_trials: int, steps: int, *, pedestrians: int = 15, crowd: str = "sgan",
                  holdout: str = "univ", v_max: float = 0.6, seed: int = 0,
                  progress: bool = True, weights: str = "pretrained"):
    """Run ``n_trials`` closed-loop ESN-MPC navigation trials (``zonojax.sim``: the paper's
    arena, ``pedestrians`` of the ``crowd`` model, ``holdout``'s networks of the weight set
    ``weights``, ``zonojax.models.load_networks``) for ``steps`` steps and return
    ``(plans, result)``: the robot's executed LIP states ``(n_trials, steps + 1, 4)`` in
    their start frames, and the navigation result.

    ``v_max`` (m/s) caps the planner's sagittal velocity (the LIP bound, 1.0 m/s in the
    paper) at what the full-order walking controller is validated for. Keep ``steps`` short
    enough that the robot does not reach the goal (it stops there): 25 steps (10 s) cover
    at most 10 m of the >= 10 m from any start to the goal.
    """
    import dataclasses

    import jax

    from zonojax import lip, mpc
    from zonojax.models import load_networks
    from zonojax.sim import env as E
    from zonojax.sim import evaluate as V

    base = lip.LIPParams()
    params = dataclasses.replace(base, v_bounds=(base.v_bounds[0], float(v_max)))
    cfg = mpc.MPCConfig(lip=params)
    env = E.EnvConfig(n_pedestrians=pedestrians, n_steps=steps, lip=params)
    nets = load_networks(holdout, weights)
    planner = V.esn_mpc(nets["ppn"], nets["esn"], config=cfg,
                        name=V.planner_label("esn_mpc", weights))
    res = V.run_trials(env, V.make_crowd(crowd, holdout), planner, jax.random.PRNGKey(seed),
                       n_trials, progress=progress, label="[esn-mpc plans] ")
    return to_start_frame(np.asarray(res.trajectory.robot)), res


def pedestrians_on_trial(robot, ped_positions, ped_valid, start, times, step_time: float = 0.4,
                         plan_t=None):
    """One navigation trial's pedestrians in a full-order trial's world frame, at ``times``.

    ``robot (T + 1, 4)``, ``ped_positions (T + 1, P, 2)``, ``ped_valid (T + 1, P)``: the
    navigation record (``result.trajectory`` of :func:`esn_mpc_plans`, one trial); ``start
    (4,)``: that trial's plan state 0 as :func:`zonojax.fullorder.run_trials` placed it
    (``TrialResult.plans[k, 0]``: the robot's initial CoM and heading); ``times (F,)`` s, e.g.
    ``TrialResult.qpos_t``.  The crowd gets the same rigid motion as the plan (navigation
    frame -> start frame -> robot), and navigation instant ``j`` is put at full-order time
    ``t_j``, where plan state ``j`` is compared with the robot: ``plan_t`` (``(T + 1,)`` s,
    ``TrialResult.plan_t``) if given, else 0 and then foot contact ``j`` at
    ``step_time (j - 1/2)`` (``run_trials`` without ``lead_in``); positions are linear in
    between and held before ``t_0``.  Returns ``(F, P, 2)``, NaN where a slot holds no
    pedestrian.  ``ValueError`` for other shapes, a ``plan_t`` that is not finite and strictly
    increasing, or ``step_time <= 0``.
    """
    r = np.asarray(robot, np.float64)
    g = np.asarray(ped_positions, np.float64)
    ok = np.asarray(ped_valid, bool)
    if (r.ndim != 2 or r.shape[0] < 2 or r.shape[1] != 4 or g.ndim != 3
            or g.shape[:1] != r.shape[:1] or g.shape[:2] != ok.shape or g.shape[2] != 2):
        raise ValueError(
            f"pedestrians_on_trial: need robot (T+1, 4) with T >= 1, ped_positions "
            f"(T+1, P, 2), ped_valid (T+1, P); got {r.shape}, {g.shape}, {ok.shape}"
        )
    start = np.asarray(start, np.float64)
    if start.shape != (4,):
        raise ValueError(f"pedestrians_on_trial: start must have shape (4,) (x, y, v, heading), "
                         f"got {start.shape}")
    times = np.asarray(times, np.float64)
    if times.ndim != 1:
        raise ValueError(f"pedestrians_on_trial: times must have shape (F,), got {times.shape}")
    th0, ths = r[0, 3], float(start[3])
    c0, s0 = np.cos(th0), np.sin(th0)
    d = g - r[0, :2]
    lx, ly = c0 * d[..., 0] + s0 * d[..., 1], -s0 * d[..., 0] + c0 * d[..., 1]
    cs, ss = np.cos(ths), np.sin(ths)
    w = np.stack([cs * lx - ss * ly + start[0], ss * lx + cs * ly + start[1]], -1)
    w = np.where(ok[..., None], w, np.nan)
    n = r.shape[0]
    if plan_t is None:
        step_time = finite_real("pedestrians_on_trial", "step_time", step_time, lo=0.0,
                                strict=True)
        tj = contact_times(n, step_time)
    else:
        tj = np.asarray(plan_t, np.float64)
        if tj.shape != (n,):
            raise ValueError(f"pedestrians_on_trial: plan_t must be ({n},) like robot's first "
                             f"axis, got {tj.shape}")
        if not (np.all(np.isfinite(tj)) and np.all(np.diff(tj) > 0)):
            raise ValueError(f"pedestrians_on_trial: plan_t must be finite and strictly "
                             f"increasing, got {tj.tolist()}")
    t = np.clip(times, tj[0], tj[-1])
    i = np.clip(np.searchsorted(tj, t, side="right") - 1, 0, n - 2)
    a = ((t - tj[i]) / (tj[i + 1] - tj[i]))[:, None, None]
    return (1 - a) * w[i] + a * w[i + 1]  # NaN if either end is absent
