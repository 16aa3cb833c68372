"""Timing shared by the ``experiments/bench_*.py`` scripts: the first call (trace, compile
and run) apart from the warm calls, medians of warm calls, and interleaved medians for
side-by-side comparisons (alternating the calls so that a drift of the machine's speed
hits every contender alike). Every timed call waits for its results
(``jax.block_until_ready``)."""

from __future__ import annotations

import statistics
import time

import jax


def timed(fn, *args, **kwargs):
    """``(result, seconds)`` of one call of ``fn``, results ready."""
    t0 = time.perf_counter()
    out = jax.block_until_ready(fn(*args, **kwargs))
    return out, time.perf_counter() - t0


def first_and_median(fn, args=(), reps: int = 5, next_args=None):
    """``(result, first_s, median_s, times)``: one first call, then ``reps`` warm calls.
    ``next_args(i, result)`` gives call ``i``'s arguments (default: ``args`` again)."""
    if reps < 1:
        raise ValueError(f"reps must be >= 1, got {reps}")
    out, first = timed(fn, *args)
    times = []
    for i in range(reps):
        out, t = timed(fn, *(args if next_args is None else next_args(i, out)))
        times.append(t)
    return out, first, statistics.median(times), times


def interleaved_medians(fns, args_list, reps: int):
    """Warm median (s) of each of ``fns`` on its arguments, the calls alternating."""
    if reps < 1:
        raise ValueError(f"reps must be >= 1, got {reps}")
    times = [[] for _ in fns]
    for _ in range(reps):
        for i, (fn, a) in enumerate(zip(fns, args_list)):
            times[i].append(timed(fn, *a)[1])
    return [statistics.median(t) for t in times]
