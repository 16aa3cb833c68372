"""A solve's starts and passes around the augmented-Lagrangian iteration (``_solver.py``):
cold starts solved together and the best plan kept, and ``MPCConfig.polish``'s second pass
from a first pass that stopped at the cap with a feasible plan; ``solve``, the public entry.
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp

from zonojax.mpc._first_foot import guarded_scan, scans_first_foot, start_feet
from zonojax.mpc._nlp import cold_start, input_bounds, make_context, precise
from zonojax.mpc._problem import (
    BRAKE,
    FEASIBLE,
    MPCConfig,
    MPCProblem,
    Solution,
    WarmStart,
    zero_multipliers,
)
from zonojax.mpc._solver import solve_from


@precise
def solve_impl(problem: MPCProblem, config: MPCConfig, warm_start: WarmStart | None,
                polish: bool = True):
    """One solve, traced (``solve`` is its ``jit``): every cold start (or the warm start),
    then, with ``MPCConfig.polish`` and ``polish``, the second pass where it is needed."""
    if polish and polishes(config):
        if warm_start is not None or config.cold_starts == 1:
            return _two_pass_solve(problem, config, warm_start)
        return _polished(problem, config, _solve_starts(problem, config, warm_start))
    return _solve_starts(problem, config, warm_start)


def _solve_starts(problem: MPCProblem, config: MPCConfig, warm_start: WarmStart | None):
    """The first pass: every start, the best plan kept."""
    if warm_start is not None or config.cold_starts == 1:
        return solve_from(problem, config, warm_start, jnp.int32(0))
    # cold: solve from every start together (vmapped) and keep the best plan; the grid
    # scan of u_f0 depends on the problem alone, so it is done once for all starts
    starts = jnp.arange(config.cold_starts, dtype=jnp.int32)
    scan = None
    if scans_first_foot(config):
        ctx = make_context(problem, config)
        lb, ub = input_bounds(ctx, config)
        firsts = start_feet(ctx, config, None, config.cold_starts, lb, ub)
        scan = guarded_scan(ctx, config, lb[0], ub[0], firsts)
    sols = jax.vmap(lambda k: solve_from(problem, config, None, k, scan))(starts)
    return best_of(sols, config)


def best_of(sols: Solution, config: MPCConfig) -> Solution:
    """The best of a leading axis of solutions: feasible first, then the lowest objective
    (cost plus any pedestrian penalty), then the least violation."""
    st = sols.stats
    ok = sols.status != BRAKE
    feas = ok & (st.max_violation <= config.tol_feas)
    score = jnp.where(feas, st.objective, jnp.inf)
    viol = jnp.where(ok, st.max_violation, jnp.inf)
    k = jnp.where(jnp.any(feas), jnp.argmin(score), jnp.argmin(viol))
    return jax.tree_util.tree_map(lambda a: a[k], sols)


def polishes(config: MPCConfig) -> bool:
    return config.polish and scans_first_foot(config)


def needs_polish(sol: Solution):
    """A first pass that stopped at the cap with a feasible plan (status ``FEASIBLE``)."""
    return sol.status == FEASIBLE


def polish_start(sol: Solution) -> WarmStart:
    """The second pass starts from the first pass's plan with zero multipliers."""
    return WarmStart(sol.u, jax.tree_util.tree_map(jnp.zeros_like, sol.multipliers))


def keep_better(first: Solution, second: Solution, config: MPCConfig) -> Solution:
    """The better of the two passes (feasible first, then the lower objective; the first
    on a tie); ``stats.iterations`` counts both passes' Newton steps."""
    best = best_of(jax.tree_util.tree_map(lambda a, b: jnp.stack([a, b]), first, second),
                    config)
    total = first.stats.iterations + second.stats.iterations
    return best.replace(stats=best.stats.replace(iterations=total))


def _polished(problem: MPCProblem, config: MPCConfig, sol: Solution) -> Solution:
    """The second pass (``MPCConfig.polish``) of one problem: where the first stopped at the
    cap with a feasible plan, solve again from that plan with ``u_f0`` boxed to the
    pedestrian-feasible interval it lies in, and keep the better. A ``lax.cond`` (under
    ``vmap`` both branches run, the second pass iterating only where it is needed); used
    after two vmapped cold starts, one start takes :func:`_two_pass_solve`."""
    need = needs_polish(sol)

    def run():
        again = solve_from(problem, config, polish_start(sol), jnp.int32(0), polish=True,
                            active=need)
        return keep_better(sol, again, config)

    return jax.lax.cond(need, run, lambda: sol)


@partial(jax.jit, static_argnames=("config",))
def _one_pass(problem: MPCProblem, config: MPCConfig, second, warm_start: WarmStart, active):
    """One pass of :func:`_two_pass_solve` (``second``, traced: the second pass). A ``jit``
    of its own so that the shape query and the loop body share one trace."""
    return solve_from(problem, config, warm_start, jnp.int32(0), polish=second, active=active)


def _two_pass_solve(problem: MPCProblem, config: MPCConfig,
                    warm_start: WarmStart | None) -> Solution:
    """``MPCConfig.polish`` for one start: the first pass, then (where it stopped at the cap
    with a feasible plan) the second, as the two iterations of one loop, so that the solver
    is compiled once, not twice (the same passes as :func:`_polished`; a second copy of the
    solver would add about a quarter to the first call's compile time). Under ``vmap`` the
    loop runs while any problem needs its next pass; the others wait at their result."""
    if warm_start is None:  # cold start 0 is this warm start's first iterate
        warm_start = WarmStart(cold_start(make_context(problem, config), config),
                               zero_multipliers(problem, config))
    warm_start = jax.tree_util.tree_map(lambda a: jnp.asarray(a, problem.x0.dtype), warm_start)
    out = jax.eval_shape(_one_pass, problem, config, jnp.bool_(False), warm_start,
                         jnp.bool_(True))
    sols = jax.tree_util.tree_map(lambda a: jnp.zeros((2,) + a.shape, a.dtype), out)

    def first_of(sols):
        return jax.tree_util.tree_map(lambda a: a[0], sols)

    def go_on(carry):  # the first pass, then the second where the first needs it
        k, sols = carry
        return (k == 0) | ((k == 1) & needs_polish(first_of(sols)))

    def next_pass(carry):
        k, sols = carry
        ws = jax.tree_util.tree_map(lambda a, b: jnp.where(k == 0, a, b), warm_start,
                                    polish_start(first_of(sols)))
        sol = _one_pass(problem, config, k == 1, ws, go_on(carry))
        return k + 1, jax.tree_util.tree_map(lambda all_, one: all_.at[k].set(one), sols, sol)

    k, sols = jax.lax.while_loop(go_on, next_pass, (jnp.int32(0), sols))
    both = keep_better(first_of(sols), jax.tree_util.tree_map(lambda a: a[1], sols), config)
    return jax.tree_util.tree_map(lambda a, b: jnp.where(k == 2, a, b), both, first_of(sols))


@partial(jax.jit, static_argnames=("config",))
def _solve_jit(problem, config, warm_start):
    return solve_impl(problem, config, warm_start)


def solve(problem: MPCProblem, config: MPCConfig = MPCConfig(),
          warm_start: WarmStart | None = None) -> Solution:
    """Solve one ESN-MPC problem; one ``jit`` (compiled once per config and crowd size P).

    Args:
      problem: :class:`MPCProblem` (fixed maximum crowd ``P`` plus mask).
      config: :class:`MPCConfig` (static).
      warm_start: :class:`WarmStart` (e.g. ``shift_warm_start(previous)``) or ``None``
        (cold start: keep the speed, turn towards the goal).
    Returns:
      :class:`Solution`; ``status`` is one of ``STATUS_NAMES`` (solved, feasible, infeasible,
      brake_fallback, stalled, recovery).
    """
    return _solve_jit(problem, config, warm_start)
