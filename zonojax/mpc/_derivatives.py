"""Derivatives of an ESN-MPC plan, by either route: through the solver's iterations
(unrolled forward mode) or at the KKT point (implicit, :mod:`zonojax.mpc._implicit`)."""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp

from zonojax._checks import static_bool
from zonojax.mpc._implicit import solve_implicit_impl
from zonojax.mpc._passes import solve_impl
from zonojax.mpc._problem import MPCConfig, MPCProblem, WarmStart

_JACOBIAN_FIELDS = ("goal", "x0", "ped_history", "ppn_latent", "esn_latent", "w_pos",
                    "w_heading", "v_terminal")


def _plan_solver(implicit: bool):
    return solve_implicit_impl if implicit else solve_impl


@partial(jax.jit, static_argnames=("config", "wrt", "implicit"))
def _plan_jacobian_jit(problem, config, wrt, warm_start, implicit):
    solve = _plan_solver(implicit)
    base = getattr(problem, wrt)
    return jax.jacfwd(lambda v: solve(problem.replace(**{wrt: v}), config, warm_start).u)(base)


def plan_jacobian(problem: MPCProblem, config: MPCConfig = MPCConfig(), wrt: str = "goal",
                  warm_start: WarmStart | None = None, *, implicit: bool = False):
    """Sensitivity of the whole plan ``u (N, 2)`` to one array field of the problem.

    ``wrt`` is ``"goal"``, ``"x0"``, ``"ped_history"``, ``"ppn_latent"``,
    ``"esn_latent"`` or one of the cost weights ``"w_pos"``, ``"w_heading"``,
    ``"v_terminal"``; the result has shape ``(N, 2) + field.shape`` (``(N, 2)`` for a
    weight; ``[..., q, j]`` first: ``jac[0]`` is the first input's sensitivity).

    By default forward-mode differentiation of the solver's iterations (every Newton step,
    multiplier update and the final selection), so derivatives follow the active set the
    solver ends on. ``implicit=True`` differentiates the KKT conditions at the returned plan
    instead (:func:`solve_implicit`; zero for ``INFEASIBLE`` and ``BRAKE`` plans). For the
    network parameters use :func:`plan_jvp`, or ``jax.grad`` of :func:`solve_implicit` for
    a gradient w.r.t. every network weight.
    """
    if wrt not in _JACOBIAN_FIELDS:
        raise ValueError(f"plan_jacobian: unknown field {wrt!r}; expected one of "
                         f"{', '.join(_JACOBIAN_FIELDS)}")
    return _plan_jacobian_jit(problem, config, wrt, warm_start,
                              static_bool("plan_jacobian", "implicit", implicit))


@partial(jax.jit, static_argnames=("config", "implicit"))
def _plan_jvp_jit(problem, tangent, config, implicit):
    solve = _plan_solver(implicit)
    mask = problem.ped_mask

    def f(p):
        return solve(p.replace(ped_mask=mask), config, None).u

    tangent = tangent.replace(ped_mask=jnp.zeros(mask.shape, jax.dtypes.float0))
    return jax.jvp(f, (problem,), (tangent,))


def plan_jvp(problem: MPCProblem, tangent: MPCProblem, config: MPCConfig = MPCConfig(), *,
             implicit: bool = False):
    """Directional derivative of the plan ``u`` along ``tangent`` (an :class:`MPCProblem`
    of the same structure, e.g. a perturbation of the network parameters with zeros
    elsewhere; its ``ped_mask`` is ignored); returns ``(u, du)``. Forward mode through the
    solver's iterations, or at the KKT point with ``implicit=True`` (see
    :func:`plan_jacobian`)."""
    return _plan_jvp_jit(problem, tangent, config, static_bool("plan_jvp", "implicit", implicit))
