"""MPC planners for the closed loop: ESN-MPC and its two baselines, as
:class:`zonojax.sim.evaluate.Planner` objects.

* ``esn_mpc``: the paper's planner, :func:`zonojax.mpc.solve` warm-started from its own
  previous solution shifted by one step (:func:`zonojax.mpc.shift_warm_start`).
* ``esn_mpc_decoupled``: the same problem and solver *without the PPN<->ego coupling*: PPN
  (the pedestrians' predictions) gets a fixed robot next displacement instead of the MPC's
  own first step, namely the displacement of the warm start's first input (the step the
  robot would take by following its previous plan), so the pedestrians' zonotopes no longer
  respond to the decision variables. It is built by folding that fixed displacement into
  the first layer of PPN's ``E_nxt`` encoder (kernel set to zero, bias ``b + dp K``), which
  makes PPN's outputs exactly its outputs at that ``dp`` (PPN uses the robot step nowhere
  else). ESN is unchanged (its own first step is the robot's, not a coupling to the crowd).
* ``lip_mpc_cv``: LIP-MPC with constant-velocity disc predictions and no ESN: the same
  horizon, LIP model, input/velocity bounds and terminal cost; each observed pedestrian is
  predicted to keep its last velocity, and the robot's position after step ``q+1`` must stay
  ``radius`` (0.65 m = d + the robot body's 0.15 m half width) from that prediction; no
  social (ESN) zonotope. Solved by our own small penalty method (below) - the zonotope
  solver has no disc constraints.

Why ``lip_mpc_cv`` has its own solver, not ``zonojax.mpc``'s machinery (issue 31):

* What it solves: ``min_u W1 (||p_N - goal||^2 + (v_N - v_terminal)^2) + W2 (theta_N -
  theta_goal)^2`` over the input box, with the ``2 N`` velocity rows and ``K N`` disc rows
  ``radius - ||p_{q+1} - (c_k + (q + 1) v_k)|| <= 0`` (``c_k``, ``v_k``: pedestrian ``k``'s
  last position and per-step displacement), the states from :func:`zonojax.lip.rollout`.
  No network is evaluated and nothing depends on the first foot placement but the
  positions: the constraints are smooth functions of the inputs through the LIP alone.
* How: a quadratic penalty ``rho sum max(0, g)^2`` for each ``rho`` of
  ``CVMPCConfig.penalties`` in turn, ``newton_steps`` projected Newton steps per penalty
  (the full Hessian of the merit by ``jax.hessian``, Levenberg damping, the best of eight
  clipped candidates and the current plan), a fixed ``len(penalties) * newton_steps``
  iterations inside ``lax.fori_loop``; status ``SOLVED`` (0) when the final violation is
  within ``tol_feas``, else ``INFEASIBLE`` (2); no multipliers, no stopping test.
* Why not :class:`zonojax.mpc._solver.ALSolver` (the augmented Lagrangian that
  ``zonojax.mpc._iterate`` runs): it is not a generic solver for any constraint rows but
  the ESN-MPC NLP's own. Its state and evaluations are built on ``_nlp.Context`` and
  ``Geometry`` (PPN/ESN zonotopes evaluated at ``u_f0``, their ``u_f0`` tangent), its rows
  are the velocity, containment and zonotope pedestrian rows in the fixed shapes of
  :class:`zonojax.mpc.Multipliers`, and its start, steps and exits assume them (the
  ``u_f0`` grid scan, ``zonojax.lip.foot_interval``'s first-foot box, the recovery plans
  and the braking fallback). The disc rows of a constant-velocity prediction have no place
  in that problem class. The loop of ``_iterate`` is generic (``init / step / terminate``),
  but recasting the penalty method as an ``ALSolver``-like stepper, or solving the disc
  problem with the augmented Lagrangian, changes the iterates and so the baseline's
  closed-loop results, which issue 31 keeps as they are.
* What it shares: the LIP model, its bounds and its closed form from :mod:`zonojax.lip`
  (:func:`zonojax.lip.rollout` for the states, :func:`zonojax.lip.steady_foot` for the
  first plan, the foot placement ESN-MPC's cold start also keeps the speed with), ESN-MPC's
  default cost weights (``zonojax.mpc.COST_WEIGHTS``) and horizon, the status codes of
  ``zonojax.mpc`` and the closed loop's ``Planner`` / ``plan_info`` interface.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from zonojax._checks import finite_real, static_int
from zonojax.models import LATENT_DIM
from zonojax.sim.evaluate._loop import Planner, plan_info
from zonojax.sim.evaluate._planners import check_capacity


def _freeze_enxt(params, dp):
    """Network parameters whose ``E_nxt`` ignores its input and returns ``E_nxt(dp)``."""
    p = dict(params["params"])
    enc = dict(p["E_nxt"])
    d0 = enc["dense_0"]
    enc["dense_0"] = {"kernel": jnp.zeros_like(d0["kernel"]),
                      "bias": d0["bias"] + dp @ d0["kernel"]}
    p["E_nxt"] = enc
    return {"params": p}


def observation_problem(obs, ppn_params, esn_params, **cost):
    """The :class:`zonojax.mpc.MPCProblem` ESN-MPC solves for an observation (one trial's,
    or a batch's with leading axes on ``obs``): prior-mean latents; ``cost``: the cost
    weights (``w_pos``, ``w_heading``, ``v_terminal``; default the paper's,
    :func:`zonojax.mpc.cost_weights`)."""
    from zonojax import mpc

    dt = obs.robot.dtype
    lead = obs.robot.shape[:-1]
    return mpc.MPCProblem(obs.robot, obs.goal, obs.ped_histories, obs.ped_mask, ppn_params,
                          esn_params, jnp.zeros(obs.ped_histories.shape[:-2] + (LATENT_DIM,), dt),
                          jnp.zeros(lead + (LATENT_DIM,), dt), **mpc.cost_weights(lead, dt, **cost))


def esn_mpc(ppn_params, esn_params, config=None, capacity: int = 30, coupled: bool = True,
            name: str | None = None, lanes: int | None = None, *, w_pos: float | None = None,
            w_heading: float | None = None, v_terminal: float | None = None) -> Planner:
    """ESN-MPC (``coupled``) or its decoupled baseline as a closed-loop planner.

    ``config``: the solver's :class:`zonojax.mpc.MPCConfig` (default ``MPCConfig()``);
    ``w_pos``, ``w_heading``, ``v_terminal``: the cost weights W1, W2 and the terminal
    velocity target of every problem it solves (finite numbers, the weights ``>= 0``;
    ``None``: the paper's, ``zonojax.mpc.COST_WEIGHTS``); the planner puts them in its
    problems (:class:`zonojax.mpc.MPCProblem` fields), held fixed like its networks.

    ``capacity``: the MPC's fixed maximum of pedestrians (the nearest sensed ones).
    The planner's ``draw`` gives the solution's zonotopes (ego with body, pedestrians).
    ``lanes``: ``None`` (default) solves each trial's problem on its own (``run_trials``
    vmaps the trials, so every step of the batch costs as many iterations as its slowest
    trial); an int gives the planner a ``plan_batch`` that solves all the trials' problems
    of a step as one work queue of ``lanes`` solves (:func:`zonojax.mpc.solve_batch` with
    ``lanes`` and ``active``: the trials that have arrived cost no iterations). The same
    problems and warm starts either way; the plans agree up to floating-point
    reassociation. Only for the coupled planner (the decoupled one's networks differ per
    trial).
    """
    from zonojax import mpc

    config = mpc.MPCConfig() if config is None else config
    capacity = check_capacity("esn_mpc", capacity)
    if lanes is not None:
        if not coupled:
            raise ValueError("lanes: only the coupled esn_mpc planner solves its trials as "
                             "one work queue")
        lanes = static_int("esn_mpc", "lanes", lanes, lo=1)
    cost = {}
    for key, value in (("w_pos", w_pos), ("w_heading", w_heading), ("v_terminal", v_terminal)):
        if value is not None:
            cost[key] = finite_real("esn_mpc", key, value,
                                    lo=None if key == "v_terminal" else 0.0)

    def problem(obs, ppn, esn):
        return observation_problem(obs, ppn, esn, **cost)

    def nets(carry, obs):
        if coupled:
            return ppn_params, esn_params
        dp = mpc.first_displacement(config.lip, obs.robot, carry.u[0, 0])
        return _freeze_enxt(ppn_params, dp), esn_params

    def init(obs):
        sol = mpc.solve(problem(obs, ppn_params, esn_params), config)
        return mpc.WarmStart(sol.u, sol.multipliers)

    def solve(carry, obs):
        ppn, esn = nets(carry, obs)
        return mpc.solve(problem(obs, ppn, esn), config, warm_start=carry)

    def plan(carry, obs, key):
        sol = solve(carry, obs)
        info = plan_info(sol.status, sol.stats.iterations, sol.stats.max_violation,
                         sol.stats.cost)
        return sol.u[0], mpc.shift_warm_start(sol), info

    def draw(carry, obs, key):
        sol = solve(carry, obs)
        return sol.ego_zonotopes, sol.ped_zonotopes, sol.x

    def plan_batch(carries, obs, keys, active):
        sol = mpc.solve_batch(problem(obs, ppn_params, esn_params), config,
                              warm_start=carries, lanes=lanes, active=active)
        info = jax.vmap(plan_info)(sol.status, sol.stats.iterations, sol.stats.max_violation,
                                   sol.stats.cost)
        return sol.u[:, 0], mpc.shift_warm_start(sol), info

    default = "esn_mpc" if coupled else "esn_mpc_decoupled"
    return Planner(name or default, capacity, init, plan, draw,
                   plan_batch if lanes is not None else None)


@dataclasses.dataclass(frozen=True)
class CVMPCConfig:
    """LIP-MPC with constant-velocity disc predictions (the no-ESN baseline).

    Cost and bounds as ESN-MPC's defaults (W1 = 3, W2 = 1, ``zonojax.mpc.COST_WEIGHTS``;
    N = 4, :class:`zonojax.mpc.MPCConfig`); here the weights are static. Solver: a
    quadratic penalty ``rho * sum max(0, g)^2`` on the velocity bounds and the disc
    constraints with ``rho`` in ``penalties``, ``newton_steps`` projected Newton steps per
    penalty on the input box (Hessian by autodiff, Levenberg damping, the best of a few step
    lengths and of a few normalised projected-gradient steps); fixed iteration count, warm start from the shifted previous plan.

    Checked at construction: ``horizon`` and ``newton_steps`` ints ``>= 1``; ``penalties`` a
    non-empty sequence of finite numbers ``> 0`` (stored as a tuple of floats); ``w_pos``,
    ``w_heading``, ``radius``, ``damping``, ``tol_feas`` finite and ``>= 0``;
    ``v_terminal`` finite; ``lip`` ``None`` or a :class:`zonojax.lip.LIPParams`.
    """

    horizon: int = 4
    w_pos: float = 3.0
    w_heading: float = 1.0
    v_terminal: float = 0.0
    radius: float = 0.65
    penalties: tuple[float, ...] = (10.0, 100.0, 1e3, 1e4)
    newton_steps: int = 8
    damping: float = 1e-3
    tol_feas: float = 1e-3
    lip: object = None

    def __post_init__(self):
        from zonojax.lip import LIPParams

        o = "CVMPCConfig"
        for name in ("horizon", "newton_steps"):
            object.__setattr__(self, name, static_int(o, name, getattr(self, name), lo=1))
        for name in ("w_pos", "w_heading", "radius", "damping", "tol_feas"):
            object.__setattr__(self, name, finite_real(o, name, getattr(self, name), lo=0.0))
        object.__setattr__(self, "v_terminal", finite_real(o, "v_terminal", self.v_terminal))
        pens = self.penalties
        if isinstance(pens, (str, bytes)) or not hasattr(pens, "__iter__"):
            raise TypeError(f"{o}: penalties must be a non-empty sequence of numbers > 0, got "
                            f"{pens!r}")
        pens = tuple(finite_real(o, f"penalties[{i}]", p, lo=0.0, strict=True)
                     for i, p in enumerate(pens))
        if not pens:
            raise ValueError(f"{o}: penalties must be a non-empty sequence of numbers > 0 (no "
                             f"penalty means no solver iterations), got ()")
        object.__setattr__(self, "penalties", pens)
        if self.lip is not None and not isinstance(self.lip, LIPParams):
            raise TypeError(f"{o}: lip must be None or a LIPParams, got "
                            f"{type(self.lip).__name__}")

    def lip_params(self):
        from zonojax.lip import LIPParams

        return LIPParams() if self.lip is None else self.lip


def lip_mpc_cv(config: CVMPCConfig = CVMPCConfig(), capacity: int = 30) -> Planner:
    """LIP-MPC with constant-velocity disc predictions (:class:`CVMPCConfig`) as a planner;
    ``capacity``: ``None`` (the whole crowd) or an int ``>= 0``."""
    from zonojax import lip as lipmod

    if not isinstance(config, CVMPCConfig):
        raise TypeError(f"lip_mpc_cv: config must be a CVMPCConfig, got "
                        f"{type(config).__name__}")
    capacity = check_capacity("lip_mpc_cv", capacity)

    lp = config.lip_params()
    n = config.horizon
    lo, hi = lp.u_lower, lp.u_upper

    def terms(u, obs):
        x0 = obs.robot
        xs = lipmod.rollout(lp, x0, u)
        d = obs.goal - x0[:2]
        bearing = jnp.arctan2(d[1], d[0])
        th_goal = x0[3] + jnp.arctan2(jnp.sin(bearing - x0[3]), jnp.cos(bearing - x0[3]))
        xn = xs[-1]
        cost = (config.w_pos * (jnp.sum((xn[:2] - obs.goal) ** 2)
                                + (xn[2] - config.v_terminal) ** 2)
                + config.w_heading * (xn[3] - th_goal) ** 2)
        v = xs[1:, 2]
        g_v = jnp.concatenate([v - lp.v_bounds[1], lp.v_bounds[0] - v])
        cur = obs.ped_histories[:, -1]
        vel = cur - obs.ped_histories[:, -2]  # per step
        steps = jnp.arange(1, n + 1, dtype=cur.dtype)
        pred = cur[:, None, :] + steps[None, :, None] * vel[:, None, :]  # (K, N, 2)
        diff = xs[None, 1:, :2] - pred
        dist = jnp.sqrt(jnp.sum(diff ** 2, axis=-1) + 1e-12)
        g_p = jnp.where(obs.ped_mask[:, None], config.radius - dist, -1.0).ravel()
        return cost, jnp.concatenate([g_v, g_p])

    def merit(u, obs, rho):
        cost, g = terms(u, obs)
        return cost + rho * jnp.sum(jnp.maximum(g, 0.0) ** 2)

    def solve(u0, obs):
        def newton(u, rho):
            f = lambda w: merit(w.reshape(n, 2), obs, rho)
            w = u.ravel()
            gr = jax.grad(f)(w)
            h = jax.hessian(f)(w)
            h = h + (config.damping * (1.0 + jnp.abs(jnp.diag(h)).max())) * jnp.eye(2 * n)
            step = -jnp.linalg.solve(h, gr)
            step = jnp.where(jnp.all(jnp.isfinite(step)), step, -gr)
            e = -gr / (jnp.linalg.norm(gr) + 1e-12)
            cands = jnp.stack([jnp.clip((w + a * step).reshape(n, 2), lo, hi)
                               for a in (1.0, 0.5, 0.25, 0.1)]
                              + [jnp.clip((w + a * e).reshape(n, 2), lo, hi)
                                 for a in (0.2, 0.05, 0.01, 0.002)] + [u])
            vals = jax.vmap(lambda c: merit(c, obs, rho))(cands)
            vals = jnp.where(jnp.isfinite(vals), vals, jnp.inf)
            return cands[jnp.argmin(vals)]

        u = jnp.clip(u0, lo, hi)
        iters = 0
        for rho in config.penalties:
            u = jax.lax.fori_loop(0, config.newton_steps, lambda i, w, rho=rho: newton(w, rho), u)
            iters += config.newton_steps
        cost, g = terms(u, obs)
        viol = jnp.maximum(jnp.max(g, initial=-jnp.inf), 0.0)
        status = jnp.where(viol <= config.tol_feas, 0, 2)
        return u, plan_info(status, iters, viol, cost)

    def init(obs):
        uf = lipmod.steady_foot(lp, obs.robot[2])
        return jnp.broadcast_to(jnp.stack([uf, jnp.zeros_like(uf)]), (n, 2))

    def plan(carry, obs, key):
        # full-precision float32 products on GPUs too (as zonojax.mpc's solver)
        with jax.default_matmul_precision("highest"):
            u, info = solve(carry, obs)
        return u[0], jnp.concatenate([u[1:], u[-1:]], axis=0), info

    return Planner("lip_mpc_cv", capacity, init, plan, None)
