"""Gradient sensitivity of ESN-MPC plans: how the first planned step and the predicted
clearance respond to the pedestrians, the goal, the network parameters and the cost weights.

All derivatives are exact for the solver's own iterations (they follow the active set the
solver ends on):

* **Unrolled (forward mode)** through every solver iteration (``jax.jacfwd``/``jax.jvp`` of
  :func:`zonojax.mpc.solve`): pedestrians, goal, robot state, network parameters and the
  cost weights ``W1``/``W2`` (``MPCProblem.w_pos``/``w_heading``, traced problem data).

Outputs studied: ``u0 = (u_f, u_dtheta)`` of the first step (m, rad) and the *clearance*
``min_{k, q} margin(Z^mink_{k,q}, c^k_q)`` (m): how far the closest predicted pedestrian
centre is outside the robot's Minkowski-summed zonotope over the horizon (``+inf`` with no
pedestrian in range).
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from zonojax import mpc
from zonojax._checks import finite_real, shaped, static_int
from zonojax.data import DT

DEFAULT_CONFIG = mpc.MPCConfig()  # the paper's defaults


class StudyOutputs(NamedTuple):
    """``u0: (2,)`` first input (m, rad); ``clearance: ()`` metres."""

    u0: jax.Array
    clearance: jax.Array


def example_problem(ppn_params, esn_params, max_pedestrians: int = 4) -> mpc.MPCProblem:
    """The study's fixed scenario: robot at (0, 5) m walking +x at 0.5 m/s towards the goal
    (6, 7) m; three pedestrians ahead (current positions (2.6, 5.5), (3.0, 3.6), (3.6, 7.0) m,
    walking at (-0.5, 0), (0, 0.4), (-0.3, -0.3) m/s, straight 8-step histories)."""
    cur = np.array([[2.6, 5.5], [3.0, 3.6], [3.6, 7.0]])
    vel = np.array([[-0.5, 0.0], [0.0, 0.4], [-0.3, -0.3]]) * DT
    hist = cur[:, None] + vel[:, None] * np.arange(-7, 1)[None, :, None]
    return mpc.make_problem([0.0, 5.0, 0.5, 0.0], [6.0, 7.0], hist, ppn_params, esn_params,
                            max_pedestrians=max_pedestrians)


def _clearance(problem: mpc.MPCProblem, config: mpc.MPCConfig, u) -> jax.Array:
    coll = mpc.plan_margins(problem, config, u).collision  # safety - margin, -inf if absent
    return config.safety_margin - jnp.max(coll)


def _solve_outputs(problem: mpc.MPCProblem, config: mpc.MPCConfig):
    """``(StudyOutputs, Solution)`` of one solve."""
    sol = mpc.solve(problem, config)
    return StudyOutputs(sol.u[0], _clearance(problem, config, sol.u)), sol


def outputs(problem: mpc.MPCProblem, config: mpc.MPCConfig = DEFAULT_CONFIG) -> StudyOutputs:
    """Solve and return the studied outputs (differentiable in forward mode)."""
    return _solve_outputs(problem, config)[0]


def _flat(o: StudyOutputs) -> jax.Array:
    return jnp.concatenate([o.u0, o.clearance[None]])


def as_float64(tree):
    """Every floating array of a pytree (e.g. an :class:`MPCProblem`) in float64; call
    inside ``jax.enable_x64(True)``."""
    return jax.tree_util.tree_map(
        lambda a: jnp.asarray(a, jnp.float64) if jnp.issubdtype(a.dtype, jnp.floating) else a,
        tree)


_NETS = ("ppn", "esn")


def _check_layer(owner: str, problem: mpc.MPCProblem, net, module) -> None:
    """``ValueError`` unless ``(net, module)`` is one of :func:`layer_names`."""
    if not isinstance(net, str) or net not in _NETS:
        raise ValueError(f"sensitivity.{owner}: net must be one of {_NETS}, got {net!r}")
    if (net, module) not in layer_names(problem):
        valid = [m for n, m in layer_names(problem) if n == net]
        raise ValueError(f"sensitivity.{owner}: {net} has no module {module!r}; its modules "
                         f"(layer_names(problem)) are {valid}")


def scale_module(problem: mpc.MPCProblem, net: str, module: str, factor) -> mpc.MPCProblem:
    """The problem with one network module's weights and biases multiplied by ``factor``
    (``net`` is ``"ppn"`` or ``"esn"``, ``module`` one of its modules in
    :func:`layer_names`, else ``ValueError``); :func:`layer_sensitivity` is the derivative
    of the plan w.r.t. ``factor`` at 1."""
    _check_layer("scale_module", problem, net, module)
    key = f"{net}_params"
    inner = dict(getattr(problem, key)["params"])
    inner[module] = jax.tree_util.tree_map(lambda a: a * factor, inner[module])
    return problem.replace(**{key: {"params": inner}})


def pedestrian_sensitivity(problem: mpc.MPCProblem, config: mpc.MPCConfig = DEFAULT_CONFIG):
    """Derivative of ``(u_f, u_dtheta, clearance)`` w.r.t. translating each pedestrian (its
    whole 8-step history moved rigidly). Returns ``(3, P, 2)``."""

    def f(shift):
        p = problem.replace(ped_history=problem.ped_history + shift[:, None, :])
        return _flat(outputs(p, config))

    return jax.jacfwd(f)(jnp.zeros(problem.ped_history.shape[:1] + (2,),
                                   problem.ped_history.dtype))


def goal_sensitivity(problem: mpc.MPCProblem, config: mpc.MPCConfig = DEFAULT_CONFIG):
    """Derivative of ``(u_f, u_dtheta, clearance)`` w.r.t. the goal: ``(3, 2)``."""
    return jax.jacfwd(lambda g: _flat(outputs(problem.replace(goal=g), config)))(problem.goal)


def layer_names(problem: mpc.MPCProblem) -> list[tuple[str, str]]:
    """``(network, module)`` pairs, e.g. ``("esn", "D_latent")``."""
    return ([("ppn", k) for k in sorted(problem.ppn_params["params"])]
            + [("esn", k) for k in sorted(problem.esn_params["params"])])


def _layer_tangent(problem: mpc.MPCProblem, net: str, module: str) -> mpc.MPCProblem:
    # (net, module) comes from layer_names, so it exists
    zero = jax.tree_util.tree_map(jnp.zeros_like, problem)

    def scaled(params):
        inner = dict(jax.tree_util.tree_map(jnp.zeros_like, params["params"]))
        inner[module] = params["params"][module]  # d/d eps of params * (1 + eps)
        return {"params": inner}

    if net == "ppn":
        return zero.replace(ppn_params=scaled(problem.ppn_params))
    return zero.replace(esn_params=scaled(problem.esn_params))


def _jvp_outputs(problem, tangent, config):
    mask = problem.ped_mask

    def f(p):
        return _flat(outputs(p.replace(ped_mask=mask), config))

    tangent = tangent.replace(ped_mask=np.zeros(mask.shape, jax.dtypes.float0))
    return jax.jvp(f, (problem,), (tangent,))[1]


_jvp_outputs_jit = jax.jit(_jvp_outputs, static_argnames=("config",))


def layer_sensitivity(problem: mpc.MPCProblem, config: mpc.MPCConfig = DEFAULT_CONFIG):
    """Relative sensitivity of ``(u_f, u_dtheta, clearance)`` to each network module:
    the derivative w.r.t. ``eps`` of scaling that module's weights and biases by
    ``(1 + eps)``. Returns ``{(net, module): (3,)}``; ESN's ``E_traj`` (training only) and
    PPN's ``E_latent`` (the posterior encoder) must come out exactly zero."""
    return {name: _jvp_outputs_jit(problem, _layer_tangent(problem, *name), config)
            for name in layer_names(problem)}


def weight_sensitivity(problem: mpc.MPCProblem, config: mpc.MPCConfig = DEFAULT_CONFIG):
    """Derivative of the whole plan ``u (N, 2)`` and of the studied outputs w.r.t. the cost
    weights ``W1`` (``problem.w_pos``) and ``W2`` (``problem.w_heading``), per unit weight,
    at the problem's weights.

    The weights are traced problem data; the derivative is forward mode through the
    solver's iterations like every other derivative here.

    Returns ``{"W1": {"u": (N, 2), "outputs": (3,)}, "W2": {...}}`` (numpy); ``outputs`` is
    ``(u_f, u_dtheta, clearance)`` of the first step.
    """
    du, dout = _weight_jacobian(problem, config)
    return {name: {"u": np.asarray(du[..., j]), "outputs": np.asarray(dout[..., j])}
            for j, name in enumerate(("W1", "W2"))}


@partial(jax.jit, static_argnames=("config",))
def _weight_jacobian(problem: mpc.MPCProblem, config: mpc.MPCConfig):
    def f(w):
        o, sol = _solve_outputs(problem.replace(w_pos=w[0], w_heading=w[1]), config)
        return sol.u, _flat(o)

    return jax.jacfwd(f)(jnp.stack([problem.w_pos, problem.w_heading]))


def heatmap(problem: mpc.MPCProblem, config: mpc.MPCConfig, index: int, xs, ys,
            velocity=(0.0, 0.0)):
    """Place pedestrian ``index`` at every grid point (walking at ``velocity`` m/s) and
    record ``u0``, the clearance and ``|d u0 / d p|`` (Frobenius norm of the 2x2 Jacobian).

    Returns a dict of ``(len(ys), len(xs))`` numpy arrays ``u_f``, ``u_dtheta``,
    ``clearance``, ``grad_norm``, ``status``.

    ``index`` must be an int in ``[-P, P)`` for the problem's ``P`` pedestrian slots
    (negative counts from the end); ``xs``/``ys`` non-empty 1-D, ``velocity`` ``(2,)``;
    ``ValueError`` otherwise.
    """
    own = "sensitivity.heatmap"
    n_slots = problem.ped_history.shape[0]
    index = static_int(own, "index", index)
    if not -n_slots <= index < n_slots:
        raise ValueError(f"{own}: index must be in [-P, P) = [{-n_slots}, {n_slots}) for the "
                         f"problem's P = {n_slots} pedestrian slots, got {index}")
    index %= n_slots
    for name, grid in (("xs", xs), ("ys", ys)):
        if np.ndim(grid) != 1 or np.size(grid) == 0:
            raise ValueError(f"{own}: {name} must be a non-empty 1-D sequence of coordinates, "
                             f"got shape {np.shape(grid)}")
    velocity = shaped(own, "velocity", velocity, (2,), batch=False)
    vel = velocity.astype(problem.ped_history.dtype) * DT
    offsets = vel * jnp.arange(-7, 1, dtype=vel.dtype)[:, None]  # (8, 2)
    gx, gy = np.meshgrid(np.asarray(xs), np.asarray(ys))
    pts = jnp.asarray(np.stack([gx.ravel(), gy.ravel()], -1), problem.ped_history.dtype)
    val, gnorm, status = _heatmap_points(problem, pts, offsets, config, index)
    shape = gx.shape
    val = np.asarray(val)
    return {"u_f": val[:, 0].reshape(shape), "u_dtheta": val[:, 1].reshape(shape),
            "clearance": val[:, 2].reshape(shape), "grad_norm": np.asarray(gnorm).reshape(shape),
            "status": np.asarray(status).reshape(shape)}


@partial(jax.jit, static_argnames=("config", "index"))
def _heatmap_points(problem, pts, offsets, config, index):
    def f(pos):
        hist = problem.ped_history.at[index].set(pos + offsets)
        q = problem.replace(ped_history=hist, ped_mask=problem.ped_mask.at[index].set(True))
        o, sol = _solve_outputs(q, config)
        return _flat(o), sol.status

    def at(pos):
        # one solve for the values and the Jacobian (the primal rides along as aux)
        def value(p):
            out = f(p)
            return out[0], out

        jac, (val, status) = jax.jacfwd(value, has_aux=True)(pos)
        return val, jnp.sqrt(jnp.sum(jac[:2] ** 2)), status

    return jax.vmap(at)(pts)


def finite_difference(f, x, h: float = 1e-3):
    """Central differences of ``f: R^n -> R^m`` at ``x`` (numpy), ``(m,) + x.shape``.

    ``h`` must be a finite number > 0 and ``x`` non-empty (``ValueError``).
    """
    h = finite_real("sensitivity.finite_difference", "h", h, lo=0.0, strict=True)
    x = np.asarray(x, dtype=np.float64)
    if x.size == 0:
        raise ValueError(f"sensitivity.finite_difference: x must be non-empty, got shape "
                         f"{x.shape}")
    cols = []
    for idx in np.ndindex(x.shape):
        xp, xm = x.copy(), x.copy()
        xp[idx] += h
        xm[idx] -= h
        cols.append((np.asarray(f(xp), np.float64) - np.asarray(f(xm), np.float64)) / (2 * h))
    return np.stack(cols, -1).reshape(np.shape(cols[0]) + x.shape)
