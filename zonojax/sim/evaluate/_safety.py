"""Safety diagnostics of ESN-MPC closed-loop runs: were the pedestrians where PPN predicted
them, and what the planner knew at each first contact.

Both are computed from a :class:`zonojax.sim.evaluate.Result` recorded with
``record_observations=True``: ESN-MPC's pedestrian zonotopes depend on the plan only through
its first foot placement ``u_f0`` (DESIGN §6), which is the applied input ``traj.u[t, 0]``,
so the predictions the planner used at step ``t`` are recomputed exactly from the recorded
observation and that input, without solving again.

* :func:`prediction_containment`: for every step ``t`` at which the robot was walking and
  every pedestrian it observed, the ``margin`` (m, ``<= 0`` inside) of the pedestrian's
  actual position at ``t + 1`` from PPN's zonotope for that step (the one constraining the
  plan's first step). Pedestrians that wrapped at the arena edge during the step are left
  out (their displacement is the wrap, not a walk).
* :func:`first_contacts`: per trial with a collision, the first contact's state ``t``, the
  pedestrian, whether the robot caused it (:mod:`zonojax.sim.metrics`), the planner's status
  at step ``t - 1`` (the plan that led into the contact), whether the pedestrian was
  observed then, and whether its position at ``t`` lay inside its predicted zonotope; and
  the contact's anatomy: both speeds over the last step, where the pedestrian was relative
  to the robot's heading, and how many steps the planner had been in recovery.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

_WRAP_JUMP = 3.0  # m in one 0.4 s step: only a wrap at the arena edge moves a pedestrian so far


@functools.partial(jax.jit, static_argnames=("config",))
def _predicted(ppn_params, esn_params, config, observations, u_f0):
    from zonojax import mpc
    from zonojax.sim.evaluate._mpc import observation_problem

    def one(obs, uf):
        geo = mpc.plan_geometry(observation_problem(obs, ppn_params, esn_params), config, uf)
        return geo.ped_center[:, 0], geo.ped_gens[:, 0]

    return jax.vmap(jax.vmap(one))(observations, u_f0)


def _check_result(owner, result):
    if result.observations is None:
        raise ValueError(f"{owner}: the result has no recorded observations; run the trials "
                         f"with run_trials(..., record_observations=True)")


def prediction_containment(result, ppn_params, esn_params, config) -> dict:
    """PPN's first-step zonotopes against where the observed pedestrians really went.

    Args:
      result: :class:`zonojax.sim.evaluate.Result` of an ESN-MPC run (coupled planner) with
        recorded observations.
      ppn_params, esn_params, config: the planner's networks and :class:`zonojax.mpc.MPCConfig`.
    Returns a dict of numpy arrays: ``margin (B, T, K)`` (m, NaN where not counted),
    ``counted (B, T, K)`` bool, ``inside (B, T, K)`` bool; and the floats ``miss_rate``
    (fraction of counted pairs outside), ``miss_rate_inflated`` (outside the zonotope grown
    by ``config.prediction_inflation``, which is what the planner kept ``d`` from; the
    margin is a slab distance, so "inside the grown zonotope" is read as ``margin <=
    inflation``), ``n`` (how many were counted) and ``margin_q95`` (95th percentile of the
    margin: the inflation that would contain 95 %).
    """
    from zonojax import zonotope

    _check_result("prediction_containment", result)
    obs, traj = result.observations, result.trajectory
    if np.asarray(traj.ped_positions).shape[2] == 0:  # no pedestrian slots: nothing to count
        shape = np.asarray(obs.ped_mask).shape
        nothing = np.zeros(shape, bool)
        return {"margin": np.full(shape, np.nan), "counted": nothing, "inside": nothing,
                "n": 0, "miss_rate": float("nan"), "miss_rate_inflated": float("nan"),
                "margin_q95": float("nan")}
    centres, gens = _predicted(ppn_params, esn_params, config,
                               jax.tree.map(jnp.asarray, obs), jnp.asarray(traj.u[..., 0]))
    idx = np.asarray(obs.ped_index)  # (B, T, K)
    pos = np.asarray(traj.ped_positions)
    valid = np.asarray(traj.ped_valid)
    b = np.arange(idx.shape[0])[:, None, None]
    t = np.arange(idx.shape[1])[None, :, None]
    now, nxt = pos[b, t, idx], pos[b, t + 1, idx]
    counted = (np.asarray(obs.ped_mask) & np.asarray(traj.active)[:, :, None]
               & valid[b, t + 1, idx] & valid[b, t, idx]
               & (np.linalg.norm(nxt - now, axis=-1) < _WRAP_JUMP))
    marg = np.asarray(zonotope.margin(zonotope.Zonotope(centres, gens), jnp.asarray(nxt)))
    marg = np.where(counted, marg, np.nan)
    inside = counted & (marg <= 0.0)
    grown = counted & (marg <= getattr(config, "prediction_inflation", 0.0))
    n = int(counted.sum())
    return {"margin": marg, "counted": counted, "inside": inside, "n": n,
            "miss_rate": float(1.0 - inside.sum() / n) if n else float("nan"),
            "miss_rate_inflated": float(1.0 - grown.sum() / n) if n else float("nan"),
            "margin_q95": float(np.nanpercentile(marg, 95)) if n else float("nan")}


def first_contacts(result, containment: dict | None = None) -> list[dict]:
    """One dict per trial with a collision (see the module docstring): ``trial``, ``step``
    (the first contact's state), ``pedestrian`` (crowd slot), ``robot_caused``,
    ``status`` (the planner's code at step ``step - 1``, or ``None`` at state 0),
    ``observed`` (bool or ``None``) and ``inside_prediction`` (bool, or ``None`` when the
    pedestrian was not observed then or no ``containment`` of :func:`prediction_containment`
    is given). From state 1 on also ``ped_speed`` and ``robot_speed`` (m/s over the step
    into the contact; ``ped_speed`` ``None`` where the pedestrian wrapped at the arena edge
    in that step), ``bearing_deg`` (where the pedestrian was at ``step - 1`` seen from
    the robot: 0 straight ahead along its heading, positive to its left, +-180 behind) and
    ``recovery_steps`` (how many steps up to ``step - 1`` in a row ended ``recovery``)."""
    from zonojax.data import DT
    from zonojax.mpc import RECOVERY

    traj, m = result.trajectory, result.metrics
    robot, peds = np.asarray(traj.robot), np.asarray(traj.ped_positions)
    status = np.asarray(traj.status)
    out = []
    for i in np.flatnonzero(np.asarray(m.collision)):
        t = int(m.first_contact_step[i])
        j = int(m.first_contact_ped[i])
        row = {"trial": int(i), "step": t, "pedestrian": j,
               "robot_caused": bool(m.robot_caused_collision[i]), "status": None,
               "observed": None, "inside_prediction": None}
        if t >= 1:
            rel = peds[i, t - 1, j] - robot[i, t - 1, :2]
            heading = robot[i, t - 1, 3]
            ahead = np.cos(heading) * rel[0] + np.sin(heading) * rel[1]
            left = np.cos(heading) * rel[1] - np.sin(heading) * rel[0]
            run = 0
            while run < t and status[i, t - 1 - run] == RECOVERY:
                run += 1
            jump = float(np.linalg.norm(peds[i, t, j] - peds[i, t - 1, j]))
            row.update(ped_speed=jump / DT if jump < _WRAP_JUMP else None,
                       robot_speed=float(np.linalg.norm(robot[i, t, :2] - robot[i, t - 1, :2])
                                         / DT),
                       bearing_deg=float(np.degrees(np.arctan2(left, ahead))),
                       recovery_steps=run)
            row["status"] = int(traj.status[i, t - 1])
            row["observed"] = bool(traj.observed[i, t - 1, j])
            if containment is not None and result.observations is not None:
                slots = np.flatnonzero((np.asarray(result.observations.ped_index[i, t - 1]) == j)
                                       & containment["counted"][i, t - 1])
                if slots.size:
                    row["inside_prediction"] = bool(containment["inside"][i, t - 1, slots[0]])
        out.append(row)
    return out


def contact_breakdown(contacts: list[dict], status_names: dict) -> dict:
    """Counts over :func:`first_contacts`' rows: how many first contacts, robot-caused,
    per planner status name, observed, inside the prediction; and over the contacts after
    state 0, the median pedestrian and robot speeds (m/s) and recovery run (steps), and how
    many pedestrians came from ahead (bearing within 60 degrees of the heading), the side or
    behind (beyond 120 degrees)."""
    out = {"contacts": len(contacts),
           "robot_caused": sum(c["robot_caused"] for c in contacts),
           "at_start": sum(c["status"] is None for c in contacts),
           "observed": sum(bool(c["observed"]) for c in contacts),
           "inside_prediction": sum(bool(c["inside_prediction"]) for c in contacts),
           "status": {}}
    for c in contacts:
        if c["status"] is not None:
            name = status_names.get(c["status"], str(c["status"]))
            out["status"][name] = out["status"].get(name, 0) + 1
    later = [c for c in contacts if c["status"] is not None]

    def median(key):
        vals = [c[key] for c in later if c[key] is not None]
        return float(np.median(vals)) if vals else None

    bearing = np.abs([c["bearing_deg"] for c in later])
    out.update(ped_speed_median=median("ped_speed"), robot_speed_median=median("robot_speed"),
               recovery_steps_median=median("recovery_steps"),
               from_ahead=int(np.sum(bearing < 60)),
               from_side=int(np.sum((bearing >= 60) & (bearing <= 120))),
               from_behind=int(np.sum(bearing > 120)))
    return out
