"""Per-trial metrics of a closed-loop trial and their aggregates (paper §V-E, Fig. results).

All per-trial metrics are computed from the recorded :class:`Trajectory` alone (so they can
be recomputed from a saved ``.npz``), in JAX, ``vmap``-able over trials.

Definitions (``T`` steps, states ``0..T``; ``k`` = the step at which the robot first is within
``goal_tolerance`` of the goal, or ``T`` if it never is; the trial ends at ``k``: the robot
stops there and nothing after it is counted):

* ``success``: the robot is within ``goal_tolerance`` of the goal at some state ``1..T``.
* ``steps_to_goal``: ``k`` for a success, ``-1`` otherwise.
* ``mean_velocity``: mean LIP sagittal speed ``v`` of states ``1..k`` (before the goal; the
  paper collects velocity before reaching the goal "to avoid collecting a stop velocity").
* ``min_distance``: smallest robot-to-pedestrian centre distance over states ``0..k`` and all
  pedestrians that exist (observed or not); ``inf`` without pedestrians.
* ``collision_steps``: states ``0..k`` with some pedestrian closer than ``safety_distance``;
  ``collision`` = at least one.
* first contact: the first state ``t`` in ``0..k`` at which some valid pedestrian is closer
  than ``safety_distance`` ``d``; ``first_contact_step`` = ``t`` (``-1`` without a
  collision), ``first_contact_ped`` = the slot index ``j`` of the closest pedestrian at ``t``
  (the lowest index on a tie; ``-1`` without a collision).
* ``robot_caused_collision``: the first contact is at ``t >= 1`` and for SOME pedestrian
  ``j`` closer than ``d`` at ``t`` that was also valid at ``t - 1``, with ``e`` the unit
  vector from the robot's position at ``t - 1`` to ``j``'s at ``t - 1``,
  ``robot_closing = (p_robot(t) - p_robot(t-1)) . e`` and
  ``ped_closing = (p_j(t) - p_j(t-1)) . (-e)`` (how far each moved towards the other over
  the step), ``robot_closing > 0`` and ``robot_closing > ped_closing``. A contact at
  ``t = 0`` (no step yet), or with a pedestrian that was not valid at ``t - 1`` (it
  appeared), is not robot-caused for that pedestrian. (A pedestrian valid at ``t - 1`` was
  at least ``d`` away then, so ``e`` is defined; the norm is guarded all the same, ``e = 0``
  at zero distance, so no placeholder position or gradient gives a NaN.)
  ``robot_closing`` / ``ped_closing``: those two of ``j = first_contact_ped`` (NaN without
  a collision, at ``t = 0``, or where ``j`` was not valid at ``t - 1``).
* ``path_length``: sum of the robot's step lengths over steps ``1..k``.
* ``status_counts``: ``(N_STATUS,)`` how often each planner status code ``0..N_STATUS-1``
  occurred over the steps it planned (``1..k``); ``status_invalid``: how many of those
  steps had a code outside that range (computed inside ``jit``, so counted, not raised;
  no valid code's bucket gets them).
* ``mean_iterations``, ``max_violation``: planner statistics over the same steps.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from zonojax._checks import step_counts

N_STATUS = 8


class Trajectory(NamedTuple):
    """One trial's record (leading axes ``(B,)`` for a batch).

    Attributes:
      robot: ``(T + 1, 4)`` LIP states, the initial one first.
      u: ``(T, 2)`` inputs applied (zero after the goal).
      ped_positions: ``(T + 1, P, 2)`` pedestrian positions at the same instants.
      ped_valid: ``(T + 1, P)`` bool, which slots hold a pedestrian.
      observed: ``(T, P)`` bool, which pedestrians the planner was given at each step.
      active: ``(T,)`` bool, the robot had not reached the goal before this step.
      status: ``(T,)`` int32 planner status code.
      iterations: ``(T,)`` int32 planner iterations.
      violation: ``(T,)`` planner's max constraint violation (its own units).
      cost: ``(T,)`` planner's objective value.
      goal: ``(2,)``.
    """

    robot: jax.Array
    u: jax.Array
    ped_positions: jax.Array
    ped_valid: jax.Array
    observed: jax.Array
    active: jax.Array
    status: jax.Array
    iterations: jax.Array
    violation: jax.Array
    cost: jax.Array
    goal: jax.Array


class TrialMetrics(NamedTuple):
    success: jax.Array
    steps_to_goal: jax.Array
    mean_velocity: jax.Array
    min_distance: jax.Array
    collision: jax.Array
    collision_steps: jax.Array
    path_length: jax.Array
    status_counts: jax.Array
    mean_iterations: jax.Array
    max_violation: jax.Array
    status_invalid: jax.Array
    # collision attribution (appended, so positional users keep working)
    first_contact_step: jax.Array
    first_contact_ped: jax.Array
    robot_caused_collision: jax.Array
    robot_closing: jax.Array
    ped_closing: jax.Array


def trial_metrics(traj: Trajectory, goal_tolerance: float = 1.0,
                  safety_distance: float = 0.5, budget=None) -> TrialMetrics:
    """Metrics of one trial (see the module docstring); ``jax.vmap`` for a batch.

    ``budget``: optional step budget ``<= T`` of this trial (replay trials have their own);
    the trial is judged on states ``0..budget`` only, as if it had ``budget`` steps; an
    integer ``>= 0`` (checked when concrete).
    """
    if budget is not None and not isinstance(budget, jax.core.Tracer):
        want = "None or an integer >= 0"
        if np.ndim(budget) != 0:
            raise ValueError(f"trial_metrics: budget must be {want}, got {budget!r}")
        step_counts("trial_metrics", "budget", budget, want)
    n_t = traj.u.shape[0]
    budget = n_t if budget is None else jnp.minimum(budget, n_t)
    pos = traj.robot[:, :2]
    t = jnp.arange(n_t + 1)
    at_goal = jnp.linalg.norm(pos - traj.goal, axis=-1) <= goal_tolerance  # (T+1,)
    at_goal = at_goal & (t >= 1) & (t <= budget)
    success = jnp.any(at_goal)
    k = jnp.where(success, jnp.argmax(at_goal), budget)
    in_trial = t <= k  # states 0..k
    stepped = (t >= 1) & in_trial  # states 1..k, i.e. steps 1..k
    dist = jnp.linalg.norm(traj.ped_positions - pos[:, None, :], axis=-1)  # (T+1, P)
    dist = jnp.where(traj.ped_valid & in_trial[:, None], dist, jnp.inf)
    min_distance = jnp.min(dist, initial=jnp.inf)
    close = dist < safety_distance  # (T+1, P), valid and in the trial
    coll = jnp.any(close, axis=-1)
    collision_steps = jnp.sum(coll)
    # first contact and who caused it (see the module docstring)
    collided = collision_steps > 0
    t_c = jnp.argmax(coll)  # first contact state (0 without one; masked below)
    t_p = jnp.maximum(t_c - 1, 0)  # the state before it (t_c = 0 is masked below)
    n_p = dist.shape[-1]  # static; without pedestrian slots there is no contact
    j_c = jnp.argmin(dist[t_c]) if n_p else jnp.zeros((), jnp.int32)  # closest at t_c
    stepped_in = collided & (t_c >= 1)
    ped = traj.ped_positions
    to_ped = ped[t_p] - pos[t_p]  # (P, 2) robot -> pedestrian at t - 1
    sq = jnp.sum(to_ped * to_ped, axis=-1)
    nonzero = sq > 0  # False also for NaN placeholders; e = 0 there
    norm = jnp.sqrt(jnp.where(nonzero, sq, 1.0))  # safe norm (no NaN value or gradient)
    e = jnp.where(nonzero[:, None], to_ped / norm[:, None], 0.0)
    robot_closing_j = jnp.sum((pos[t_c] - pos[t_p])[None, :] * e, axis=-1)  # (P,)
    ped_closing_j = jnp.sum((ped[t_c] - ped[t_p]) * -e, axis=-1)  # (P,)
    judged = stepped_in & close[t_c] & traj.ped_valid[t_p]  # (P,)
    caused = judged & (robot_closing_j > 0) & (robot_closing_j > ped_closing_j)
    nan = jnp.asarray(jnp.nan, robot_closing_j.dtype)
    if n_p:  # the breakdown of j_c, where it was valid at t - 1
        has_pair = stepped_in & traj.ped_valid[t_p, j_c]
        robot_closing = jnp.where(has_pair, robot_closing_j[j_c], nan)
        ped_closing = jnp.where(has_pair, ped_closing_j[j_c], nan)
    else:
        robot_closing = ped_closing = nan
    n_stepped = jnp.maximum(jnp.sum(stepped), 1)
    mean_velocity = jnp.sum(jnp.where(stepped, traj.robot[:, 2], 0.0)) / n_stepped
    seg = jnp.linalg.norm(pos[1:] - pos[:-1], axis=-1)
    path_length = jnp.sum(jnp.where(stepped[1:], seg, 0.0))
    planned = stepped[1:]  # step i (0-based) produced state i + 1
    status = traj.status
    status_counts = jnp.sum(  # codes outside [0, N_STATUS) match no bucket
        (status[:, None] == jnp.arange(N_STATUS)[None, :]) & planned[:, None], axis=0)
    status_invalid = jnp.sum(planned & ((status < 0) | (status >= N_STATUS)))
    n_planned = jnp.maximum(jnp.sum(planned), 1)
    mean_iterations = jnp.sum(jnp.where(planned, traj.iterations, 0)) / n_planned
    max_violation = jnp.max(jnp.where(planned, traj.violation, -jnp.inf), initial=-jnp.inf)
    max_violation = jnp.maximum(max_violation, 0.0)
    return TrialMetrics(
        success=success,
        steps_to_goal=jnp.where(success, k, -1).astype(jnp.int32),
        mean_velocity=mean_velocity,
        min_distance=min_distance,
        collision=collision_steps > 0,
        collision_steps=collision_steps.astype(jnp.int32),
        path_length=path_length,
        status_counts=status_counts.astype(jnp.int32),
        mean_iterations=mean_iterations,
        max_violation=max_violation,
        status_invalid=status_invalid.astype(jnp.int32),
        first_contact_step=jnp.where(collided, t_c, -1).astype(jnp.int32),
        first_contact_ped=jnp.where(collided, j_c, -1).astype(jnp.int32),
        robot_caused_collision=jnp.any(caused),
        robot_closing=robot_closing,
        ped_closing=ped_closing,
    )


@functools.partial(jax.jit, static_argnames=("goal_tolerance", "safety_distance"))
def batch_metrics(traj: Trajectory, goal_tolerance: float = 1.0,
                  safety_distance: float = 0.5, budgets=None) -> TrialMetrics:
    """:func:`trial_metrics` over a leading trial axis (``budgets``: optional ``(B,)``),
    jitted."""
    if budgets is None:
        return jax.vmap(lambda tr: trial_metrics(tr, goal_tolerance, safety_distance))(traj)
    return jax.vmap(lambda tr, b: trial_metrics(tr, goal_tolerance, safety_distance, b))(
        traj, budgets)


def _quartiles(x) -> dict:
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return {"median": None, "q25": None, "q75": None, "mean": None, "n": 0}
    q25, med, q75 = np.percentile(x, [25, 50, 75])
    return {"median": float(med), "q25": float(q25), "q75": float(q75),
            "mean": float(x.mean()), "n": int(x.size)}


def summarize(metrics: TrialMetrics, solve_time_s=None) -> dict:
    """Aggregate per-trial metrics (numpy/JAX arrays with a leading trial axis).

    ``solve_time_s``: optional ``(B,)`` per-trial median solve time (s), each positive and
    finite or NaN (a trial without a timed step); the frequency is its reciprocal. Medians
    and quartiles skip non-finite values (``steps_to_goal`` is taken over the successful
    trials only; ``min_distance`` over trials with pedestrians). ``status_counts`` sums the
    trials' histograms, ``status_invalid`` their out-of-range codes.
    ``robot_caused_collision_rate`` is the fraction of all trials (not of the colliding ones)
    whose first contact was robot-caused.
    """
    if not isinstance(metrics, TrialMetrics):
        raise TypeError(f"summarize: metrics must be TrialMetrics, got "
                        f"{type(metrics).__name__}")
    m = {k: np.asarray(v) for k, v in metrics._asdict().items()}
    if m["success"].ndim != 1:
        raise ValueError(
            f"summarize: metrics needs a leading trial axis (success of shape (B,)), got "
            f"success of shape {m['success'].shape}; use batch_metrics, or "
            f"jax.tree.map(lambda x: x[None], m) for one trial")
    n = int(m["success"].shape[0])
    for k, v in m.items():
        want = (n, N_STATUS) if k == "status_counts" else (n,)
        if v.shape != want:
            raise ValueError(f"summarize: metrics.{k} must have shape {want} (B = {n} trials), "
                             f"got {v.shape}")
    if solve_time_s is not None:
        st = np.asarray(solve_time_s, float)
        if st.shape != (n,):
            raise ValueError(f"summarize: solve_time_s must have shape ({n},) (one per trial), "
                             f"got {st.shape}")
        bad = ~np.isnan(st) & ~(np.isfinite(st) & (st > 0))
        if bad.any():
            raise ValueError(f"summarize: solve_time_s must be positive finite seconds (NaN for "
                             f"a trial without a timed step), got {st[bad][:5].tolist()} at "
                             f"trials {np.flatnonzero(bad)[:5].tolist()}")
    steps = np.where(m["success"], m["steps_to_goal"], np.nan).astype(float)
    out = {
        "trials": n,
        "success_rate": float(np.mean(m["success"])) if n else None,
        "collision_rate": float(np.mean(m["collision"])) if n else None,
        "collision_steps_total": int(np.sum(m["collision_steps"])),
        "robot_caused_collision_rate": (float(np.mean(m["robot_caused_collision"]))
                                        if n else None),
        "steps_to_goal": _quartiles(steps),
        "mean_velocity": _quartiles(m["mean_velocity"]),
        "min_distance": _quartiles(m["min_distance"]),
        "path_length": _quartiles(m["path_length"]),
        "mean_iterations": _quartiles(m["mean_iterations"]),
        "max_violation": float(np.max(m["max_violation"])) if n else None,
        "status_counts": [int(c) for c in np.sum(m["status_counts"], axis=0)],
        "status_invalid": int(np.sum(m["status_invalid"])),
    }
    if solve_time_s is not None:
        out["solve_time_s"] = _quartiles(st)
        out["solve_hz"] = _quartiles(1.0 / st)  # NaN stays NaN and is skipped
    return out
