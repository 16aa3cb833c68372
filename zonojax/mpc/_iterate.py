"""The loop every solve runs: a solver is ``init / step / terminate / postprocess``
(:class:`zonojax.mpc._solver.ALSolver`), and this module drives it, one problem at a time
(:func:`iterate`) or as a work queue of lanes over a batch (:func:`masked_step`, used by
``solve_batch(..., lanes=L)``), so that both run the very same step."""

from __future__ import annotations

import jax
import jax.numpy as jnp


def iterate(solver, state):
    """``solver.step`` from ``state`` until ``solver.terminate``; one ``lax.while_loop``
    (under ``vmap`` it runs while any member goes on, a finished member's state held)."""
    return jax.lax.while_loop(lambda s: ~solver.terminate(s), solver.step, state)


def masked_step(solver, state):
    """One ``solver.step`` where the solve goes on, ``state`` unchanged where it has
    terminated (a lane of a work queue that waits for its next problem)."""
    going = ~solver.terminate(state)
    new = solver.step(state)
    return jax.tree_util.tree_map(lambda a, o: jnp.where(going, a, o), new, state)
