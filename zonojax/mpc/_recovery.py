"""The recovery plan (status ``RECOVERY``): when no plan keeps ``MPCConfig.safety_distance``,
the candidate that loses the least predicted clearance over ``recovery_horizon`` steps.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from zonojax import lip as lipmod
from zonojax.mpc._nlp import (
    Context,
    Geometry,
    clearance,
    geometry,
    rollout,
    terminal_cost,
)
from zonojax.mpc._problem import (
    MPCConfig,
)

# recovery candidates: target speeds (m/s; None = the current one, -1 = the slowest allowed,
# backing away), turn rates as fractions of the heading-change bound
_RECOVERY_SPEEDS = (-1.0, 0.0, None, 0.5, 1.0)


_RECOVERY_TURNS = (-1.0, -0.5, 0.0, 0.5, 1.0)


_RECOVERY_MAX_TURN = math.pi / 2  # a candidate stops turning once it has turned this far


_RECOVERY_V_TOL = 1e-3  # m/s


_RECOVERY_TURN_FIRST_SPEEDS = (0.5, 1.0)  # m/s, walked after turning on the spot


# m: a recovery's next step counts as keeping d where it keeps d less this from the
# predictions (a conservative slab distance): a strict d lets a robot that passes a standing
# pedestrian a few mm too close pause forever (each plan "pause, then walk")
_RECOVERY_FIRST_SLACK = 0.05

# m: with MPCConfig.recovery_observed, a recovery's next step should not walk towards anyone
# observed closer than safety_distance plus this
_RECOVERY_NEAR = 0.1


def _speed_plan(lip: lipmod.LIPParams, v0, targets):
    """Foot placements ``(len(targets),)``: at each step the one that brings the velocity
    closest to that step's target speed the box allows."""
    v, out = v0, []
    for v_target in targets:
        uf = jnp.clip(lipmod.foot_for_speed(lip, v, v_target), *lip.u_f_bounds)
        out.append(uf)
        v = lipmod.next_velocity(lip, v, uf)
    return jnp.stack(out)


def _recovery_steps(config: MPCConfig) -> int:
    """Steps the recovery candidates are scored over (``M >= N``)."""
    return max(config.recovery_horizon, config.horizon)


def _held(ctx: Context, config: MPCConfig, u, m: int):
    """``u (N, 2)`` over ``m >= N`` steps: beyond step ``N`` it holds its last speed and
    heading."""
    n, lip = config.horizon, config.lip
    if m == n:
        return u
    v_n = rollout(lip, ctx.x0, u)[-1, 2]
    hold = jnp.stack([jnp.clip(lipmod.steady_foot(lip, v_n), *lip.u_f_bounds), jnp.zeros_like(v_n)])
    return jnp.concatenate([u, jnp.broadcast_to(hold, (m - n, 2))], axis=0)


def recovery_candidates(ctx: Context, config: MPCConfig, u_best, u_prev=None):
    """Plans ``(S, T, M, 2)`` tried when no plan keeps the safety distance, over the
    recovery horizon ``M = max(recovery_horizon, horizon)`` (the first ``N`` steps are the
    plan); each row ``s`` shares its first foot placement, so its pedestrian predictions.

    * Walk on: for each target speed (back away at the lowest speed allowed, stop, keep
      the current speed, 0.5 m/s, 1 m/s, each clipped to the velocity bounds and reached
      as fast as the foot box allows) a turn at each rate in ``_RECOVERY_TURNS`` (``T``)
      until the heading has changed by 90 degrees.
    * Turn first: brake while turning on the spot at the full rate, left or right, until
      the heading has changed by 45 or 90 degrees (or pause one step, straight), then walk
      straight at 0.5 or 1 m/s (the way past a pedestrian the robot stands beside).
    * ``u_best`` (the solver's least-violating plan, repeated ``T`` times; beyond step
      ``N`` it holds its last speed and heading), and ``u_prev`` likewise where given (the
      previous plan shifted: :func:`recovery_plan`'s hysteresis), as the last row.
    """
    lip, m = config.lip, _recovery_steps(config)
    # the plans start from the robot's actual speed, which a least-violating plan may have
    # left up to V_SLACK outside the bounds; "keep the current speed" keeps it clipped to them
    v_now = jnp.where(jnp.isfinite(ctx.x0[2]), ctx.x0[2], 0.0)
    v0 = jnp.clip(v_now, *lip.v_bounds)
    rate = lip.u_dtheta_bounds[1]
    lo_v, hi_v = lip.v_bounds

    def target(f):
        if f is None:
            return v0
        return lo_v if f < 0 else min(max(f, lo_v), hi_v)

    def row(feet_of, turn_of):  # (T, M, 2)
        return jnp.stack([jnp.stack([feet_of(f), jnp.asarray(turn_of(f), v0.dtype)], axis=-1)
                          for f in _RECOVERY_TURNS])

    def walk_turn(f):
        k = m if f == 0 else min(m, max(1, int(_RECOVERY_MAX_TURN / (abs(f) * rate) + 1e-9)))
        return np.where(np.arange(m) < k, f * rate, 0.0)

    def spot_steps(f):  # steps turned on the spot: 90 degrees (f = +-1), 45 (+-0.5), pause
        return 1 if f == 0 else max(1, round(abs(f) * _RECOVERY_MAX_TURN / rate))

    rows = [row(lambda f, sp=sp: _speed_plan(lip, v_now, [target(sp)] * m), walk_turn)
            for sp in _RECOVERY_SPEEDS]
    for sp in _RECOVERY_TURN_FIRST_SPEEDS:
        rows.append(row(
            lambda f, sp=sp: _speed_plan(lip, v_now, [0.0] * min(m, spot_steps(f))
                                         + [target(sp)] * (m - min(m, spot_steps(f)))),
            lambda f: np.where(np.arange(m) < spot_steps(f), np.sign(f) * rate, 0.0)))
    plans = jnp.clip(jnp.stack(rows), lip.u_lower, lip.u_upper)
    extra = [u_best] if u_prev is None else [u_best, u_prev]
    extra = [jnp.broadcast_to(_held(ctx, config, u.astype(plans.dtype), m),
                              (1, len(_RECOVERY_TURNS), m, 2)) for u in extra]
    return jnp.concatenate([plans, *extra], axis=0)


def _extended(geo: Geometry, m: int) -> Geometry:
    """``geo``'s pedestrian zonotopes over ``m >= N`` steps: beyond the last predicted step
    each moves on at its last predicted step's velocity, generators unchanged (a constant
    velocity extrapolation of the prediction)."""
    n = geo.ped_center.shape[1]
    if m == n:
        return geo
    c = geo.ped_center
    vel = c[:, -1] - c[:, -2] if n >= 2 else jnp.zeros_like(c[:, -1])
    ahead = jnp.arange(1, m - n + 1, dtype=c.dtype)
    more = c[:, -1:, :] + ahead[None, :, None] * vel[:, None, :]
    gens = jnp.concatenate([geo.ped_gens, jnp.broadcast_to(
        geo.ped_gens[:, -1:], (c.shape[0], m - n) + geo.ped_gens.shape[2:])], axis=1)
    return geo._replace(ped_center=jnp.concatenate([c, more], axis=1), ped_gens=gens)


def recovery_plan(ctx: Context, config: MPCConfig, u_best, u_prev=None):
    """The recovery plan ``(N, 2)``: the first ``N`` steps of the
    :func:`recovery_candidates` plan (``M`` steps, ``M = max(recovery_horizon, horizon)``)
    that keeps the velocity bounds and loses the least clearance, scored against the
    predicted zonotopes and, beyond step ``N``, their constant-velocity extrapolation.

    Each step ``q`` must keep ``need_q = safety_distance + prediction_inflation +
    clearance_growth * min(q, N - 1) + speed_inflation * v_k`` from pedestrian ``k`` (``v_k``
    its observed speed), or, for a robot already closer than that, the clearance it has
    now (at least ``safety_distance``): a robot beside a standing pedestrian may walk on
    past it. The next step (the one that will be
    taken) must keep ``safety_distance - 0.05`` m: the inflation may be spent there, and the
    slack stops a robot a few mm too close from pausing forever. Keys, lexicographic, each
    clipped at 0 where met (so among candidates that keep every row the cheapest wins,
    i.e. progress): the total excess of the planned speeds over the velocity bounds (every
    candidate starts from the robot's actual speed, so one outside the bounds takes the
    plan that brings it back fastest); with ``MPCConfig.recovery_observed``, how far the
    next step walks towards anyone observed within ``safety_distance + 0.1`` m (each
    clearance then also measured from the pedestrians' constant-velocity extrapolation);
    the next step's smallest spare clearance (a plan outside the velocity bounds has none),
    then the smallest over the later steps, then the
    total shortfall over every step and pedestrian, then the lowest cost of the whole
    ``M``-step rollout.

    With ``MPCConfig.recovery_hysteresis = h > 0`` and ``u_prev`` (the previous plan
    shifted, ``(N, 2)``), that plan is a candidate too, and it is returned instead of the
    best one while the best loses clearance, ``u_prev``'s next step keeps as much as the
    best's and its later steps' smallest spare clearance is within ``h`` of the best's:
    consecutive recoveries then follow one escape instead of alternating (candidates that
    turn left or right from the same first foot placement share the next step)."""
    hyst = u_prev is not None and config.recovery_hysteresis > 0
    plans = recovery_candidates(ctx, config, u_best, u_prev if hyst else None)  # (S, T, M, 2)
    n, m = config.horizon, _recovery_steps(config)
    live = ctx.mask[:, None] > 0
    lip = config.lip
    steps = jnp.minimum(jnp.arange(m), n - 1).astype(plans.dtype)
    need = (config.safety_distance + config.prediction_inflation
            + config.clearance_growth * steps) + ctx.ped_extra  # (P, M)

    observed = config.recovery_observed and ctx.prep.ped_current.shape[0] > 0
    if observed:  # constant-velocity extrapolation of each observed pedestrian, (P, M, 2)
        cur = ctx.prep.ped_current
        ahead = jnp.arange(1, m + 1, dtype=plans.dtype)
        cv = cur[:, None, :] - ahead[None, :, None] * ctx.prep.ped_past[:, None, -2, :]
        # unit vectors to the people observed within reach of d, whom the next step should
        # not walk towards: a robot that never closes on a person that near makes no
        # contact itself
        to = cur - ctx.x0[None, :2]
        dist = jnp.sqrt(jnp.sum(to * to, axis=-1) + 1e-12)
        toward = to / dist[:, None]
        near = live[:, 0] & (dist < config.safety_distance + _RECOVERY_NEAR)

    def seen(positions, cv_q):  # (P, K) distance of positions (K, 2) from cv_q (P, K, 2)
        diff = positions[None, :, :] - cv_q
        return jnp.sqrt(jnp.sum(diff * diff, axis=-1) + 1e-12)

    def score(geo, u):
        xs = rollout(lip, ctx.x0, u)
        # what each step must keep: the next one d itself from the predictions (the
        # inflation may be spent), the later ones what the rows need or, for a robot
        # already inside that, the clearance it has (at least d): walking on at it ties
        # with backing off and the cheaper one, progress, wins (measured against the full
        # need, a robot beside a standing pedestrian never moves again)
        first_step = geo._replace(ped_center=geo.ped_center[:, :1],
                                  ped_gens=geo.ped_gens[:, :1])
        now = clearance(first_step, ctx.x0[None, :2])  # (P, 1)
        ahead_of = clearance(geo, xs[1:, :2])  # (P, M)
        approach = jnp.zeros((), xs.dtype)
        if observed:
            now = jnp.minimum(now, seen(ctx.x0[:2][None, :], cv[:, :1]))
            ahead_of = jnp.minimum(ahead_of, seen(xs[1:, :2], cv))
            closing = jnp.sum((xs[1, :2] - ctx.x0[:2])[None, :] * toward, axis=-1)  # (P,) m
            approach = -jnp.max(jnp.where(near, jnp.maximum(closing, 0.0), 0.0), initial=0.0)
        keep = jnp.minimum(need, jnp.maximum(now, config.safety_distance))
        keep = keep.at[:, 0].set(config.safety_distance - _RECOVERY_FIRST_SLACK)
        spare = jnp.where(live, ahead_of - keep, jnp.inf)  # (P, M)
        shortfall = jnp.sum(jnp.minimum(spare, 0.0))
        # the closed-form rollout's roundoff over M steps reaches ~1e-4 m/s in float32:
        # a speed held at a bound is within it
        v, tol = xs[1:, 2], max(config.tol_feas, _RECOVERY_V_TOL)
        excess = jnp.maximum(v - lip.v_bounds[1] - tol, 0.0) + jnp.maximum(
            lip.v_bounds[0] - tol - v, 0.0)
        v_ok = jnp.all(excess <= 0.0)
        first = jnp.where(v_ok, jnp.min(spare[:, 0], initial=jnp.inf), -jnp.inf)
        worst = jnp.where(v_ok, jnp.min(spare[:, 1:], initial=jnp.inf), -jnp.inf)
        return (-jnp.sum(excess), approach, first, worst, shortfall,
                terminal_cost(ctx, config, xs))

    geos = jax.vmap(lambda u: _extended(geometry(ctx, config, u[0, 0, 0]), m))(plans)
    speed, approach, first, worst, short, cost = (a.reshape(-1) for a in jax.vmap(
        lambda g, us: jax.vmap(lambda u: score(g, u))(us))(geos, plans))
    # candidates that keep a row set (the iterations may have failed on the others, the
    # ESN containment, say) count as equal there: among plans that keep every pedestrian
    # row the cheapest wins, i.e. progress. First of all the velocity bounds: a robot
    # outside them (up to V_SLACK after a least-violating plan, or further after a crowd
    # left it no plan) takes the candidate that brings its speed back the most, since a LIP
    # speed left beyond what one foot placement can recover grows without bound
    speed, approach, first, worst, short = (jnp.where(key >= -config.tol_feas, 0.0, key)
                                            for key in (speed, approach, first, worst, short))
    tie = jnp.ones_like(worst, bool)
    for key in (speed, approach, first, worst, short):
        key = jnp.where(tie, key, -jnp.inf)
        tie = tie & (key >= jnp.max(key) - 1e-6)
    k = jnp.argmin(jnp.where(tie & jnp.isfinite(cost), cost, jnp.inf))
    if hyst:
        p = first.shape[0] - 1  # u_prev's row (every turn of it the same plan)
        h = config.recovery_hysteresis
        losing = (first[k] < 0.0) | (worst[k] < 0.0)
        # the next step (the one taken) as good as the best's; the later ones within h
        close = (first[p] >= first[k] - 1e-6) & (worst[p] >= worst[k] - h)
        k = jnp.where(losing & close & jnp.isfinite(cost[p]), p, k)
    return plans.reshape(-1, m, 2)[k, :n]
