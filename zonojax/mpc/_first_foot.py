"""The scan of the pedestrian rows over the first foot placement ``u_f0`` (hard rows): a grid,
its refinement and the box each start may move ``u_f0`` in.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from zonojax.mpc._nlp import (
    Geometry,
    collision_rows,
    first_displacement,
    geometry,
    initial_guess,
    keeps_distance,
)
from zonojax.mpc._problem import (
    MPCConfig,
)


class FootScan(NamedTuple):
    """The pedestrian rows scanned over ``u_f0``: ``grid (K,)`` and its largest violation
    ``violation (K,)``; ``v_first (S,)`` the violation at each start's own ``u_f0``;
    ``(u_star, v_star)`` the least-violating ``u_f0`` found (refined if the grid had no
    feasible value; the starts' own values count too) and its violation (m); ``feet (S,)``
    the ``u_f0`` each start begins from and ``box_lo, box_hi (S,)`` its box (the nearest
    infeasible values scanned either side, else the input bounds)."""

    grid: jax.Array
    violation: jax.Array
    v_first: jax.Array
    u_star: jax.Array
    v_star: jax.Array
    feet: jax.Array
    box_lo: jax.Array
    box_hi: jax.Array


def scans_first_foot(config: MPCConfig) -> bool:
    return config.grid_points > 1 and config.ped_penalty is None


def start_feet(ctx, config, warm_start, n_starts: int, lb, ub):
    """Each start's initial ``u_f0``: ``(n_starts,)`` (one with a warm start)."""
    starts = jnp.arange(n_starts, dtype=jnp.int32)
    return jax.vmap(lambda k: initial_guess(ctx, config, warm_start, k, lb, ub)[0][0])(starts)


def grid_values(config, lo, hi, dtype):
    """The ``config.grid_points`` values of ``u_f0`` scanned: across its bounds, clipped to
    ``[lo, hi]`` (``lo, hi`` scalars or ``(B, 1)``)."""
    lip = config.lip
    grid = jnp.linspace(lip.u_f_bounds[0], lip.u_f_bounds[1], config.grid_points, dtype=dtype)
    return jnp.clip(grid, lo, hi)


def _with_starts(u_star, v_star, firsts, v_first):
    """The least-violating value found, the starts' own ``u_f0`` (``firsts (..., S)``)
    counted among the values tried: a start inside a feasible interval narrower than the
    grid spacing (which the grid and its refinement can miss) is then not pinned at the
    grid's infeasible best."""
    j = jnp.argmin(v_first, axis=-1)[..., None]
    u_s = jnp.take_along_axis(firsts, j, -1)[..., 0]
    v_s = jnp.take_along_axis(v_first, j, -1)[..., 0]
    better = v_s < v_star
    return jnp.where(better, u_s, u_star), jnp.where(better, v_s, v_star)


def scan_result(config, lo, hi, grid, gviol, firsts, v_first, u_star, v_star, tried, v_tried,
                 some) -> FootScan:
    """The scan of one problem from its values: the grid, the starts' own ``u_f0``
    (``firsts, v_first (S,)``), the refinement's best ``(u_star, v_star)`` and every value
    of ``u_f0`` it tried (``tried, v_tried (R,)``); ``some``: any pedestrian observed."""
    tol = config.tol_feas
    u_star, v_star = _with_starts(u_star, v_star, firsts, v_first)
    gmin = jnp.min(gviol)
    # the least-violating grid value nearest each start's own (where that one violates more)
    near = jnp.abs(grid[None, :] - firsts[:, None])
    score = jnp.where(gviol[None, :] <= gmin + 1e-6, near, jnp.inf)
    s_best = grid[jnp.argmin(score, axis=1)]
    keep_own = v_first <= jnp.maximum(gmin, tol) + 1e-6
    feet = jnp.where(keep_own | ~some, firsts, s_best)
    feasible = ~some | jnp.where(keep_own, v_first <= tol, gmin <= tol)
    feet = jnp.where(feasible, feet, u_star)
    values = jnp.concatenate([grid, tried, firsts])
    bad = jnp.concatenate([gviol, v_tried, v_first]) > tol
    below = bad[None, :] & (values[None, :] < feet[:, None])
    above = bad[None, :] & (values[None, :] > feet[:, None])
    # a search aid, not part of the problem: no derivative flows through it
    box_lo = jax.lax.stop_gradient(jnp.max(jnp.where(below, values[None, :], lo), axis=1))
    box_hi = jax.lax.stop_gradient(jnp.min(jnp.where(above, values[None, :], hi), axis=1))
    return FootScan(grid, gviol, v_first, u_star, v_star, feet, box_lo, box_hi)


def guarded_scan(ctx, config, lo, hi, firsts, force: bool = False) -> FootScan:
    """The scan for the starts whose ``u_f0`` are ``firsts (S,)`` (or a scalar, one start):
    skipped (a ``lax.cond``) when each of them already satisfies every pedestrian
    constraint, since the grid would then change nothing (every start keeps its ``u_f0``
    and its whole box); under ``vmap`` both branches run. ``force`` (a bool, or traced):
    skipped only when no pedestrian is observed (the second pass, which wants the box)."""
    firsts = jnp.reshape(firsts, (-1,))
    v0 = foot_violation(ctx, config, firsts)

    def keep():
        grid = grid_values(config, lo, hi, ctx.x0.dtype)
        j = jnp.argmin(v0)
        full = jnp.ones_like(firsts)
        return FootScan(grid, jnp.broadcast_to(v0[j], grid.shape), v0, firsts[j], v0[j],
                         firsts, lo * full, hi * full)

    def scan():  # the second pass starts feasible: no refinement needed
        refine = (not force) if isinstance(force, bool) else ~force
        return _scan_first_foot(ctx, config, lo, hi, firsts, v0, refine=refine)

    skip = jnp.all(v0 <= config.tol_feas)
    if force is not False:  # True, or traced
        skip = skip & ((ctx.mask.sum() == 0) | ~jnp.asarray(force))
    return jax.lax.cond(skip, keep, scan)


_BISECTIONS = 16  # halvings of a box end's gap: 33 mm grid spacing -> about 0.5 micrometre


def tightened_scan(ctx, config, scan: FootScan) -> FootScan:
    """``scan`` with each start's box ends moved from the nearest infeasible values scanned
    to the nearest infeasible value of a bisection between them and the start's (feasible)
    ``u_f0``, within 0.5 micrometre of the feasible interval's end; an end that is itself
    feasible (an input bound) stays, as the bisection then never moves it. Inside the box
    the pedestrian rows then hold (but for that sliver and what a 33 mm grid can miss), so
    the iterations cannot step into a pedestrian's set while they fix the other rows; the
    ends stay infeasible, so at the plan a pedestrian row, not the box, is active (the box
    carries no derivative)."""
    ctx = jax.tree_util.tree_map(jax.lax.stop_gradient, ctx)
    tol = config.tol_feas
    ends = jax.lax.stop_gradient(jnp.stack([scan.box_lo, scan.box_hi]))  # (2, S)
    feet = jax.lax.stop_gradient(jnp.broadcast_to(scan.feet, ends.shape))

    def feasible(u):
        return foot_violation(ctx, config, u.reshape(-1)).reshape(u.shape) <= tol

    def halve(_, io):
        inner, outer = io
        mid = 0.5 * (inner + outer)
        ok = feasible(mid)
        return jnp.where(ok, mid, inner), jnp.where(ok, outer, mid)

    _, outer = jax.lax.fori_loop(0, _BISECTIONS, halve, (feet, ends))
    return scan._replace(box_lo=outer[0], box_hi=outer[1])


def _scan_first_foot(ctx, config, lo, hi, firsts, v_first, refine: bool = True) -> FootScan:
    """The grid scan for the starts' ``u_f0`` ``firsts (S,)`` of violation ``v_first``
    (``refine`` false, a bool or traced: never refined, for starts known to be feasible)."""
    grid = grid_values(config, lo, hi, ctx.x0.dtype)
    gviol = foot_violation(ctx, config, grid)
    # refined only when the grid found no feasible value (a lax.cond: skipped when this
    # runs unbatched, as in a single solve or once for all cold starts; under vmap, e.g.
    # solve_batch, both branches run)
    if refine is not False:  # True, or traced
        u_star, v_star, tried, v_tried = jax.lax.cond(
            (jnp.min(gviol) > config.tol_feas) & refine,
            lambda: least_violating_foot(ctx, config, lo, hi, grid, gviol),
            lambda: unrefined_scan(config, grid, gviol))
    else:
        u_star, v_star, tried, v_tried = unrefined_scan(config, grid, gviol)
    return scan_result(config, lo, hi, grid, gviol, firsts, v_first, u_star, v_star, tried,
                        v_tried, ctx.mask.sum() > 0)


def unrefined_scan(config, grid, gviol):
    """``least_violating_foot``'s result when no refinement is needed: the grid's best,
    and the grid itself standing for the values tried (same shapes)."""
    i = jnp.argmin(gviol)
    return grid[i], gviol[i], jnp.tile(grid, _REFINEMENTS), jnp.tile(gviol, _REFINEMENTS)


def foot_violation(ctx, config, feet):
    """Largest pedestrian-constraint violation (m) for each first foot placement ``feet:
    (K,)``; ``-1`` with no pedestrian, ``1e30`` where non-finite."""
    if keeps_distance(config):
        # only the first step's rows are functions of u_f0 alone: p_1 = p_0 + dp(u_f0)
        def rows(s):
            geo = geometry(ctx, config, s)
            p1 = ctx.x0[:2] + first_displacement(config.lip, ctx.x0, s)
            first = Geometry(geo.ego_center[:1], geo.ego_gens[:1], geo.ped_center[:, :1],
                             geo.ped_gens[:, :1])
            return collision_rows(config, first, p1[None, :], ctx.ped_extra)
    else:
        def rows(s):
            return collision_rows(config, geometry(ctx, config, s))
    gc = jax.vmap(rows)(feet)
    v = jnp.max(jnp.where(ctx.mask[None, :, None] > 0, gc, -1.0), axis=(1, 2), initial=-1.0)
    return jnp.where(jnp.isfinite(v), v, 1e30)


_REFINEMENTS = 2  # rounds of refinement of the u_f0 grid


def least_violating_foot(ctx, config, lo, hi, grid, gviol):
    """Refine the grid's least-violating ``u_f0`` by ``_REFINEMENTS`` rounds of
    ``grid_points`` values spanning one grid spacing either side; returns ``(u_f0,
    violation)``, the best of every value tried, then the values tried and their violations
    (``(_REFINEMENTS * K,)`` each)."""
    k = config.grid_points
    width = (config.lip.u_f_bounds[1] - config.lip.u_f_bounds[0]) / (k - 1)
    i = jnp.argmin(gviol)
    best_u, best_v = grid[i], gviol[i]
    offsets = jnp.linspace(-1.0, 1.0, k, dtype=grid.dtype)
    tried, v_tried = [], []
    for _ in range(_REFINEMENTS):
        feet = jnp.clip(best_u + width * offsets, lo, hi)
        v = foot_violation(ctx, config, feet)
        j = jnp.argmin(v)
        better = v[j] < best_v
        best_u, best_v = jnp.where(better, feet[j], best_u), jnp.where(better, v[j], best_v)
        width = 2.0 * width / (k - 1)
        tried.append(feet)
        v_tried.append(v)
    return best_u, best_v, jnp.concatenate(tried), jnp.concatenate(v_tried)
