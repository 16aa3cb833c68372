"""``solve_batch``: lockstep ``vmap`` of the solve, or a work queue of ``lanes`` solves that
take the next problem as soon as their own has stopped; the second pass over the problems
that need it.
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp

from zonojax._checks import static_int
from zonojax.mpc._first_foot import (
    FootScan,
    foot_violation,
    grid_values,
    least_violating_foot,
    scan_result,
    scans_first_foot,
    start_feet,
    tightened_scan,
    unrefined_scan,
)
from zonojax.mpc._iterate import masked_step
from zonojax.mpc._nlp import input_bounds, make_context, precise
from zonojax.mpc._passes import (
    best_of,
    keep_better,
    needs_polish,
    polish_start,
    polishes,
    solve_impl,
)
from zonojax.mpc._problem import (
    MPCConfig,
    MPCProblem,
    Solution,
    WarmStart,
    problem_batch_axes,
)
from zonojax.mpc._solver import al_solver, start_state, terminated


def solve_batch(problems: MPCProblem, config: MPCConfig = MPCConfig(),
                warm_start: WarmStart | None = None, lanes: int | None = None,
                active=None) -> Solution:
    """``solve`` over a leading batch axis of everything but the network params.

    Args:
      problems: stacked :class:`MPCProblem` (``stack_problems``), batch ``B``.
      config: :class:`MPCConfig` (static).
      warm_start: stacked :class:`WarmStart` ``(B, ...)`` or ``None``.
      lanes: ``None`` (default): ``jax.vmap`` of ``solve``; the batch iterates in lockstep,
        so every member costs as many iterations as the slowest one (up to
        ``config.max_iter``). An int (static): a work queue of ``lanes`` solves that
        iterate together, each lane taking the next unsolved problem as soon as its own
        has stopped, so the work is the total of the iterations actually needed plus one
        tail. Each problem follows the same iterations either way (the same plans up to
        floating-point reassociation in the batched kernels). With ``cold_starts > 1``
        every start is its own queue entry. Worth it when ``B`` is several times
        ``lanes``; ``lanes >= B * starts`` is the plain vmap.
      active: optional ``(B,)`` bool (traced): only the problems where it is true are
        solved; the others are set up but not iterated, and their entries are their
        starting point, concluded as usual (``status`` and ``stats`` describe that point,
        ``stats.iterations`` is 0). Given, the batch always runs as a work queue (``lanes``
        or, with ``lanes=None``, one lane per problem and start), so the inactive problems
        cost no iterations. The closed loop uses it for the trials that have arrived.
    With ``MPCConfig(polish=True)`` the second pass then runs as a work queue over
    the (active) problems whose first pass ended ``FEASIBLE`` at the cap, an eighth of the
    batch wide (at most ``lanes``).
    Returns:
      :class:`Solution` with a leading axis ``B``.
    """
    if jnp.ndim(problems.x0) != 2:
        raise ValueError("solve_batch expects stacked problems (stack_problems), x0 (B, 4); "
                         + ("got a single problem, use solve" if jnp.ndim(problems.x0) == 1
                            else f"got x0 {jnp.shape(problems.x0)}"))
    if lanes is not None:
        lanes = static_int("solve_batch", "lanes", lanes, lo=1)
    if active is not None:
        b = problems.x0.shape[0]
        active = jnp.asarray(active)
        if active.shape != (b,) or active.dtype != jnp.bool_:
            raise ValueError(f"active must be a ({b},) bool array, got {active.shape} "
                             f"{active.dtype}")
    return _solve_batch_jit(problems, config, warm_start, lanes, active)


@partial(jax.jit, static_argnames=("config", "lanes"))
@precise
def _solve_batch_jit(problems, config, warm_start, lanes=None, active=None):
    sols = _solve_batch_pass(problems, config, warm_start, lanes, active)
    if polishes(config):
        sols = _polish_batch(problems, config, sols, lanes, active)
    return sols


def _polish_batch(problems: MPCProblem, config: MPCConfig, sols: Solution, lanes,
                  active=None) -> Solution:
    """``MPCConfig.polish`` over a batch: the second pass as a work queue over the (active)
    problems that need it only, ``_polish_lanes`` of them at a time."""
    b = problems.x0.shape[0]
    need = needs_polish(sols)
    if active is not None:
        need = need & active
    again = _solve_queue(problems, config, polish_start(sols), _polish_lanes(b, lanes), 1,
                         need, polish=True)
    better = jax.vmap(lambda f, s: keep_better(f, s, config))(sols, again)
    return jax.tree_util.tree_map(
        lambda x, y: jnp.where(need.reshape((-1,) + (1,) * (x.ndim - 1)), x, y), better, sols)


def _polish_lanes(b: int, lanes: int | None) -> int:
    """Lanes of the second pass over a batch of ``b``: an eighth of the batch (at least 1),
    at most ``lanes``. Few problems need the pass (3-6 % of the benchmark's random cold
    problems), and a lane costs a full iteration whether or not it has a problem."""
    return max(1, min(lanes or b, -(-b // 8)))


def _solve_batch_pass(problems, config, warm_start, lanes=None, active=None):
    """The first pass of ``solve_batch`` (every start, the best kept)."""
    axes = problem_batch_axes()
    n_starts = 1 if (warm_start is not None or config.cold_starts == 1) else config.cold_starts
    n_entries = problems.x0.shape[0] * n_starts
    if active is not None:
        return _solve_queue(problems, config, warm_start, min(lanes or n_entries, n_entries),
                            n_starts, active)
    if lanes is not None and lanes < n_entries:
        return _solve_queue(problems, config, warm_start, lanes, n_starts)
    if warm_start is None:
        return jax.vmap(lambda p: solve_impl(p, config, None, polish=False),
                        in_axes=(axes,))(problems)
    return jax.vmap(lambda p, w: solve_impl(p, config, w, polish=False), in_axes=(axes, 0))(
        problems, warm_start)


_PER_PROBLEM = ("x0", "goal", "ped_history", "ped_mask", "ppn_latent", "esn_latent", "w_pos",
                "w_heading", "v_terminal")


def _take_problems(problems: MPCProblem, idx) -> MPCProblem:
    """The problems at ``idx`` (the network parameters are shared, not indexed)."""
    return problems.replace(**{k: getattr(problems, k)[idx] for k in _PER_PROBLEM})


def _take(tree, idx):
    return jax.tree_util.tree_map(lambda a: a[idx], tree)


def _on_subset(problems: MPCProblem, need, width: int, fn, args, out):
    """``out`` with ``fn(problem, *args)`` written into the rows where ``need`` is true,
    computed ``width`` rows at a time (gathered, so the rows not needed cost nothing:
    a vmapped ``lax.cond`` would compute every row). ``args`` and ``out`` are pytrees with a
    leading problem axis; ``fn`` is batched over it."""
    b = need.shape[0]
    order = jnp.argsort(~need, stable=True)  # the needed rows first
    count = jnp.sum(need, dtype=jnp.int32)

    def chunk(carry):
        c, out = carry
        pos = c * width + jnp.arange(width, dtype=jnp.int32)
        idx = order[jnp.minimum(pos, b - 1)]
        res = fn(_take_problems(problems, idx), *_take(args, idx))
        to = jnp.where(pos < count, idx, b)
        return c + 1, jax.tree_util.tree_map(lambda o, r: o.at[to].set(r, mode="drop"), out, res)

    return jax.lax.while_loop(lambda c: c[0] * width < count, chunk, (jnp.int32(0), out))[1]


def _queue_scans(problems: MPCProblem, config: MPCConfig, warm_start, lanes: int,
                 active=None, polish: bool = False) -> FootScan:
    """The first-foot scan of every problem, as ``guarded_scan`` computes it, each stage
    run only for the problems that need it, gathered ``lanes`` at a time: the grid where
    some start's ``u_f0`` violates a pedestrian constraint, its refinement where the grid
    has no feasible value either; then each start's ``u_f0`` and box."""
    axes = problem_batch_axes()
    b = problems.x0.shape[0]
    width = min(lanes, b)
    n_starts = 1 if warm_start is not None else config.cold_starts
    k = config.grid_points

    def firsts_of(p, w):
        ctx = make_context(p, config)
        lb, ub = input_bounds(ctx, config)
        firsts = start_feet(ctx, config, w, n_starts, lb, ub)
        return firsts, foot_violation(ctx, config, firsts), lb[0], ub[0], ctx.mask.sum() > 0

    warm_axis = None if warm_start is None else 0
    firsts, v_first, lo, hi, some = jax.vmap(firsts_of, in_axes=(axes, warm_axis))(
        problems, warm_start)
    # problems whose every start is feasible keep their starts (as guarded_scan's keep),
    # except in the second pass, which wants their boxes
    need_grid = jnp.any(v_first > config.tol_feas, axis=1)
    if polish:
        need_grid = need_grid | some
    if active is not None:
        need_grid = need_grid & active
    grid = grid_values(config, lo[:, None], hi[:, None], problems.x0.dtype)
    gviol = jnp.broadcast_to(jnp.min(v_first, axis=1, keepdims=True), (b, k))

    def grid_of(p, g):
        return jax.vmap(lambda p1, g1: foot_violation(make_context(p1, config), config, g1),
                        in_axes=(axes, 0))(p, g)

    gviol = _on_subset(problems, need_grid, width, grid_of, (grid,), gviol)
    best = jnp.argmin(gviol, axis=1)
    u_star = jnp.take_along_axis(grid, best[:, None], 1)[:, 0]
    v_star = jnp.min(gviol, axis=1)
    need_refine = need_grid & (v_star > config.tol_feas)

    def refine(p, g, v, lo_, hi_):
        def one(p1, g1, v1, l1, h1):
            return least_violating_foot(make_context(p1, config), config, l1, h1, g1, v1)
        return jax.vmap(one, in_axes=(axes, 0, 0, 0, 0))(p, g, v, lo_, hi_)

    tried0, v_tried0 = jax.vmap(lambda g, v: unrefined_scan(config, g, v)[2:])(grid, gviol)
    u_star, v_star, tried, v_tried = _on_subset(
        problems, need_refine, width, refine, (grid, gviol, lo, hi),
        (u_star, v_star, tried0, v_tried0))
    scans = jax.vmap(lambda *a: scan_result(config, *a))(
        lo, hi, grid, gviol, firsts, v_first, u_star, v_star, tried, v_tried, some)
    if not polish:
        return scans

    def tighten(p, sc):
        return jax.vmap(lambda p1, s1: tightened_scan(make_context(p1, config), config, s1),
                        in_axes=(axes, 0))(p, sc)

    return _on_subset(problems, need_grid, width, tighten, (scans,), scans)


def _solve_queue(problems: MPCProblem, config: MPCConfig, warm_start, lanes: int,
                 n_starts: int, active=None, polish: bool = False) -> Solution:
    """``solve_batch`` as a work queue (see its ``lanes`` and ``active``).

    Every (problem, start) pair is set up first (the grid scan once per problem, its
    refinement only where the grid found no feasible value), then ``lanes`` of them
    iterate together; after each Newton iteration a lane whose solve has
    stopped stores its state and loads the next pair. Only the active pairs enter the
    queue (lanes walk a permutation that puts them first). One ``lax.while_loop`` with
    fixed shapes, so it compiles once and runs inside ``jit``/``scan``."""
    axes = problem_batch_axes()
    b = problems.x0.shape[0]

    warm_axis = None if warm_start is None else 0
    scans = _queue_scans(problems, config, warm_start, lanes, active, polish) \
        if scans_first_foot(config) else None

    def set_up(p, w, scan):
        if n_starts == 1:
            return _take(start_state(p, config, w, jnp.int32(0), scan), None)  # starts axis of 1
        starts = jnp.arange(n_starts, dtype=jnp.int32)
        return jax.vmap(lambda k: start_state(p, config, None, k, scan))(starts)

    setups, st0 = jax.vmap(set_up, in_axes=(axes, warm_axis, 0))(problems, warm_start, scans)
    n_entries = b * n_starts
    flat = lambda a: a.reshape((n_entries,) + a.shape[2:])
    setups, st0 = jax.tree_util.tree_map(flat, (setups, st0))
    if active is None:
        order, n_todo = jnp.arange(n_entries, dtype=jnp.int32), n_entries
    else:
        todo = jnp.repeat(active, n_starts)
        order = jnp.argsort(~todo, stable=True).astype(jnp.int32)  # the active entries first
        n_todo = jnp.sum(todo, dtype=jnp.int32)

    def entry(pos):  # queue position -> entry (positions past the end: idle lanes)
        return order[jnp.minimum(pos, n_entries - 1)]

    def step(p, setup, st):
        return masked_step(al_solver(p, config, setup), st)

    def still_going(st):
        return ~terminated(config, st)

    def round_(carry):
        # owner: each lane's queue position; positions >= n_todo are idle lanes, which
        # recompute some entry and store nothing
        owner, lane_st, nxt, final = carry
        idx = entry(owner)
        lane_st = jax.vmap(step, in_axes=(axes, 0, 0))(
            _take_problems(problems, idx // n_starts), _take(setups, idx), lane_st)
        stopped = (owner < n_todo) & ~still_going(lane_st)
        final = jax.tree_util.tree_map(
            lambda f, s: f.at[jnp.where(stopped, idx, n_entries)].set(s, mode="drop"),
            final, lane_st)
        rank = jnp.cumsum(stopped, dtype=jnp.int32) - 1
        owner = jnp.where(stopped, jnp.minimum(nxt + rank, n_entries), owner)
        fresh = _take(st0, entry(owner))
        lane_st = jax.tree_util.tree_map(lambda a, o: jnp.where(
            stopped.reshape((-1,) + (1,) * (a.ndim - 1)), a, o), fresh, lane_st)
        return owner, lane_st, nxt + jnp.sum(stopped, dtype=jnp.int32), final

    owner0 = jnp.arange(lanes, dtype=jnp.int32)
    carry = (owner0, _take(st0, entry(owner0)), jnp.int32(lanes), st0)
    _, _, _, final = jax.lax.while_loop(lambda c: jnp.any(c[0] < n_todo), round_, carry)
    entry_problems = _take_problems(problems, jnp.arange(n_entries, dtype=jnp.int32) // n_starts)
    sols = jax.vmap(lambda p, su, s: al_solver(p, config, su).postprocess(s),
                    in_axes=(axes, 0, 0))(
        entry_problems, setups, final)
    if n_starts == 1:
        return sols
    sols = jax.tree_util.tree_map(lambda a: a.reshape((b, n_starts) + a.shape[1:]), sols)
    return jax.vmap(lambda s: best_of(s, config))(sols)
