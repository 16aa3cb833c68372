"""ESN-MPC data: configuration, problem, warm start, solution (DESIGN §6)."""

from __future__ import annotations

import dataclasses
import functools
import math
import numbers
import operator
from collections.abc import Mapping
from types import MappingProxyType

import jax
import jax.numpy as jnp
from flax import struct

from zonojax.lip import LIPParams
from zonojax.models import LATENT_DIM, OBS_LEN
from zonojax.zonotope import Zonotope

# status codes (Solution.status, int32 inside jit)
SOLVED = 0  # stationarity test passed and every constraint holds within tol_feas
FEASIBLE = 1  # the returned plan satisfies the constraints, unconverged: iteration cap, or
#               (safety_distance) a recovery candidate that satisfies every row
INFEASIBLE = 2  # no iterate satisfied the constraints; the least-violating one is returned
BRAKE = 3  # non-finite numbers (bad input or a numerical failure): a braking plan is returned
STALLED = 4  # the constraints hold, but the iterations stopped making progress before the
#              stationarity test passed (trust region collapsed)
RECOVERY = 5  # safety_distance set and no plan keeps it: the plan with the largest smallest
#               predicted clearance over recovery_horizon steps among the least-violating
#               iterate and the recovery candidates (back away / stop / keep speed / walk
#               on, each turning left, right or straight; turn on the spot, then walk)
STATUS_NAMES = {SOLVED: "solved", FEASIBLE: "feasible", INFEASIBLE: "infeasible",
                BRAKE: "brake_fallback", STALLED: "stalled", RECOVERY: "recovery"}


@dataclasses.dataclass(frozen=True)
class MPCConfig:
    """ESN-MPC settings; hashable (a static ``jit`` argument). Paper defaults (Table II).

    Problem:
      horizon: N LIP steps (4).
      lip: LIP constants and bounds on ``u_f``, ``u_dtheta`` and ``v``.
      (The cost weights ``W1``, ``W2`` and the terminal velocity target are not here: they
      are traced problem data, :class:`MPCProblem`'s ``w_pos``, ``w_heading`` and
      ``v_terminal``, set by :func:`make_problem`, so that changing them recompiles
      nothing and derivatives w.r.t. them are ordinary derivatives w.r.t. the problem.
      Passing them here raises ``TypeError``.)
      body_half_width: the robot body, two axis-aligned generators of this length (m)
        added to every ESN zonotope (0.15).
      sensing_radius: pedestrians whose current position is farther than this from the
        robot are dropped from the problem (4 m); ``None`` keeps every masked one.
      safety_margin: required ``margin`` of a pedestrian's centre outside the Minkowski
        sum (m, 0 = the paper's strict ``> 0`` read as ``>= 0``); the paper's form only.
      safety_distance: ``None`` (default) = the paper's pedestrian rows (the pedestrian's
        centre outside ``<c_ego, [G_ego G_k]>``). A number ``d`` (m) = Definition 1 instead:
        the planned CoM position ``p_{q+1}`` at least ``d`` from every point of pedestrian
        ``k``'s predicted zonotope ``Z^k_q``, for every step and observed pedestrian, as the
        row ``d - max_i(|n_i . (p_{q+1} - c^k_q)| - h_i) <= 0`` over the zonotope's unit
        facet normals (the largest slab distance, a lower bound of the Euclidean distance
        to the zonotope, so the row is conservative). When no plan keeps ``d`` the solver
        returns the plan with the largest smallest clearance it found (status
        ``RECOVERY``; hard rows only: ``ped_penalty`` softens these rows instead).
        ``zonojax navigate`` sets it to the trials' ``d`` (0.5 m).
      prediction_inflation: with ``safety_distance``, every pedestrian zonotope is grown by
        this much (m) before ``d`` is measured from it, i.e. each step needs a clearance of
        ``d + prediction_inflation`` from the network's zonotope: a calibrated margin for
        where the pedestrians really go (``zonojax navigate`` uses the measured 95th
        percentile of how far outside PPN's first zonotope they step, docs/loop.md).
      speed_inflation: with ``safety_distance``, pedestrian ``k``'s rows need a further
        ``speed_inflation * v_k`` (s times m/s), ``v_k`` its last observed speed (its
        last 0.4 s displacement over 0.4 s): the way a pedestrian covers in that time, so a
        fast walker, whose next steps the predictions miss by more, is given more room
        (0 = the same clearance for every pedestrian; docs/loop.md has the measured effect).
      clearance_growth: with ``safety_distance``, step ``q + 1`` needs a further
        ``clearance_growth * q`` (m per step; 0 = the same clearance at every step). Tightening the
        later steps leaves the next solve room: the plan's second position, which becomes
        the next plan's first, keeps more than ``d``, so a small change of the predictions
        between two solves does not leave the first step without a plan that keeps ``d``.
      recovery_horizon: with ``safety_distance``, the steps ``M`` the recovery candidates
        are scored over (0, or anything below ``horizon``: the horizon itself). Beyond step
        ``N`` the pedestrian zonotopes move on at their last predicted velocity; the plan
        returned is the chosen candidate's first ``N`` steps. Looking ahead ranks turning
        aside from a pedestrian walking at the robot above backing away from it (which keeps
        the most clearance for a step or two, then loses it); ``zonojax navigate`` uses 10
        (4 s), docs/loop.md has the measured effect.
      recovery_hysteresis: with a warm start (the previous plan shifted), the recovery
        keeps following it while its next step keeps as much clearance as the best
        candidate's and its later steps' smallest spare clearance is within this much (m)
        of the best's, so that consecutive recoveries do not alternate between turning left
        and right; 0 disables.
        Applies only where the best candidate still loses clearance (else the cheapest plan
        that keeps every row wins, as without it).
      recovery_observed: with ``safety_distance``, the recovery also scores each candidate
        against the pedestrians' observed motion: the clearance of step ``q + 1`` is the
        smaller of its clearance from the predicted zonotope and its distance from the
        pedestrian's constant-velocity extrapolation (last observed position plus ``q + 1``
        times its last observed step). A recovery then never steps towards where a person
        is seen to be going on the strength of a prediction that has them elsewhere;
        docs/loop.md has the measured effect.
      ped_penalty: ``None`` = pedestrian constraints are hard (augmented Lagrangian);
        a number ``w`` = softened: the cost gets ``w * sum max(0, -margin)^2`` instead
        (the authors softened with a penalty of 100). Violations are reported either way.
      zonotope_index: which of the 7 network zonotopes constrains MPC step ``q+1``
        (``q = 0..N-1``): zonotope ``q + zonotope_index``. Zonotope ``i`` was trained to
        cover future waypoints ``i`` and ``i+1`` (waypoint 0 = the next step), so with the
        default 0 zonotope ``q`` holds the robot's position after step ``q+1`` (one of the
        two waypoints it was trained to contain); 1 would pick the other one.
    Solver (augmented Lagrangian, projected Newton inner steps on the input box):
      max_iter: cap on Newton iterations, all outer loops together (50, the authors'
        IPOPT cap; under ``vmap`` a batch runs until its slowest problem stops, so batched
        throughput is higher with a lower cap).
      inner_iter: cap on Newton iterations per multiplier update.
      tol_feas: largest allowed constraint violation (m) for ``SOLVED``/``FEASIBLE``.
      tol_opt: stationarity tolerance: the largest change of an input under a projected
        step along the Lagrangian's gradient divided by ``1 + |grad cost|`` (input units).
      rho0, rho_max, rho_growth: penalty parameter schedule (``rho0 > 0``,
        ``rho_max >= rho0``, ``rho_growth > 1``).
      grid_points: before iterating, the pedestrian constraints (functions of ``u_f0``
        alone) are evaluated at this many ``u_f0`` values and the initial ``u_f0`` moves to
        the least-violating one nearest the initial guess if the guess violates more
        (hard constraints only; 0 or 1 disables).
      infeasible_patience: stop as locally infeasible once the least violation found has
        not fallen by 1 % for this many iterations after at least two multiplier updates
        (status ``INFEASIBLE``, the least-violating iterate returned); 0 disables, i.e.
        infeasible problems run to ``max_iter``.
      cold_starts: without a warm start, solve from this many initial guesses at once
        (vmapped; 1: keep the current speed and turn towards the goal, 2: also all inputs
        zero) and return the best plan (feasible first, then the lowest objective). The
        NLP is nonconvex; a second start often finds the better local minimum.
      polish: a second pass where the first stops at ``max_iter`` with a feasible but
        unconverged plan (status ``FEASIBLE``): solve again from that plan, zero
        multipliers, ``u_f0`` boxed to the pedestrian-feasible interval the plan lies in
        (scanned, its ends bisected to within 0.5 micrometre), up to ``max_iter`` more steps,
        and keep the better plan (feasible first, then the lower objective), so it never
        returns a worse plan than the first pass. Hard pedestrian constraints only.
        ``stats.iterations`` counts both passes. Off by default for its compile time: a
        first ``solve`` takes ~17 % longer (12 vs 10 s at P = 30 on the 2-core CPU; the
        passes share one compiled solver), ``solve_batch`` compiles a second batched
        program (a first call for 64 problems: 33-38 s vs 17 s); the test suite, before it
        shared a compilation cache, took 28 minutes with it on, 19-23 with it off. Its run
        time is not measurable where it does not trigger (3-6 % of random cold problems).
        Turn it on where plan quality at the cap matters more than a first call's compile
        time (in a single solve it costs little).
      verbose: print one line per iteration (``jax.debug.print``).

    Every field is checked on construction (also by ``dataclasses.replace``): integers
    are ints (not bools), numbers finite, ``polish``/``verbose`` bools; a wrong type raises
    ``TypeError``, a value out of range ``ValueError``, both naming the field.
    """

    horizon: int = 4
    lip: LIPParams = LIPParams()
    body_half_width: float = 0.15
    sensing_radius: float | None = 4.0
    safety_margin: float = 0.0
    safety_distance: float | None = None
    prediction_inflation: float = 0.0
    clearance_growth: float = 0.0
    speed_inflation: float = 0.0
    recovery_horizon: int = 0
    recovery_hysteresis: float = 0.0
    recovery_observed: bool = False
    ped_penalty: float | None = None
    zonotope_index: int = 0
    max_iter: int = 50
    inner_iter: int = 8
    tol_feas: float = 1e-5
    tol_opt: float = 1e-4
    rho0: float = 100.0
    rho_max: float = 1e7
    rho_growth: float = 10.0
    grid_points: int = 16
    infeasible_patience: int = 6
    cold_starts: int = 1
    polish: bool = False
    verbose: bool = False

    def __post_init__(self):
        # plain Python checks (the config is a static jit argument: never traced)
        def fail(name, must, exc=ValueError):
            raise exc(f"MPCConfig.{name} must be {must}, got {getattr(self, name)!r}")

        def integer(name, lo):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, numbers.Integral):
                fail(name, f"an int >= {lo}", TypeError)
            if v < lo:
                fail(name, f"an int >= {lo}")

        def real(name, lo=None, strict=False, optional=False):
            v = getattr(self, name)
            what = ("None or " if optional else "") + "a finite number" + (
                "" if lo is None else f" {'>' if strict else '>='} {lo}")
            if v is None and optional:
                return
            if isinstance(v, bool) or not isinstance(v, numbers.Real):
                fail(name, what, TypeError)
            if not math.isfinite(v) or (lo is not None and not (v > lo if strict else v >= lo)):
                fail(name, what)

        if not isinstance(self.lip, LIPParams):
            fail("lip", "a zonojax.lip.LIPParams", TypeError)
        integer("horizon", 1)
        integer("zonotope_index", 0)
        if self.horizon + self.zonotope_index > 7:
            raise ValueError("MPCConfig needs 1 <= horizon and horizon + zonotope_index <= 7 "
                             f"(7 network zonotopes), got {self.horizon}, {self.zonotope_index}")
        real("body_half_width", 0.0)
        real("safety_margin")  # any sign: < 0 tolerates that much overlap
        real("sensing_radius", 0.0, strict=True, optional=True)  # None: no radius
        real("safety_distance", 0.0, optional=True)  # None: the paper's rows
        real("clearance_growth", 0.0)
        real("prediction_inflation", 0.0)
        real("speed_inflation", 0.0)
        real("recovery_hysteresis", 0.0)
        real("ped_penalty", 0.0, strict=True, optional=True)  # None: hard constraints
        for name in ("tol_feas", "tol_opt", "rho0"):
            real(name, 0.0, strict=True)
        real("rho_max", 0.0, strict=True)
        if self.rho_max < self.rho0:
            fail("rho_max", f">= rho0 = {self.rho0!r}")
        real("rho_growth", 1.0, strict=True)
        for name in ("max_iter", "inner_iter"):
            integer(name, 1)
        integer("grid_points", 0)  # 0 or 1: no scan
        integer("recovery_horizon", 0)  # below horizon (0): the horizon
        integer("infeasible_patience", 0)  # 0: disabled
        integer("cold_starts", 1)
        if self.cold_starts > 2:
            fail("cold_starts", "1 or 2")
        for name in ("polish", "verbose", "recovery_observed"):
            if not isinstance(getattr(self, name), bool):
                fail(name, "a bool (True or False)", TypeError)

    @property
    def n_rows_ego(self) -> int:
        """Facet pairs per ego zonotope (4 ESN + 2 body generators)."""
        return 6


# The terminal cost's weights and target (Table II): the defaults of make_problem.
COST_WEIGHTS = MappingProxyType({"w_pos": 3.0, "w_heading": 1.0, "v_terminal": 0.0})

_config_init = MPCConfig.__init__


@functools.wraps(_config_init)
def _checked_config_init(self, *args, **kwargs):
    moved = [k for k in COST_WEIGHTS if k in kwargs]
    if moved:
        raise TypeError(f"MPCConfig does not take {', '.join(moved)}: the cost weights are "
                        "traced problem data, set with make_problem(..., "
                        + ", ".join(f"{k}=..." for k in moved) + ") or "
                        "problem.replace(...) (MPCProblem fields), so a change recompiles "
                        "nothing")
    _config_init(self, *args, **kwargs)


MPCConfig.__init__ = _checked_config_init


@struct.dataclass
class MPCProblem:
    """One planning problem (a pytree; batch it with ``solve_batch`` or ``jax.vmap``).

    Attributes:
      x0: ``(4,)`` robot state ``(x, y, v, theta)`` (m, m, m/s, rad), global.
      goal: ``(2,)`` goal position, global (m).
      ped_history: ``(P, 8, 2)`` pedestrians' observed positions, global, oldest first;
        the last one is the current position. ``P`` is the fixed maximum crowd size.
      ped_mask: ``(P,)`` bool, which rows are real pedestrians.
      ppn_params, esn_params: network parameter trees (``{'params': ...}``).
      ppn_latent: ``(P, 16)`` PPN latents (zeros = prior mean).
      esn_latent: ``(16,)`` ESN latent.
      w_pos: ``()`` W1, weight of ``||(p_N, v_N) - (goal, v_terminal)||^2`` (the paper's
        3, ``COST_WEIGHTS``).
      w_heading: ``()`` W2, weight of ``(theta_N - theta_goal)^2`` (1); ``theta_goal`` is
        the bearing from the robot's current position to the goal, unwrapped to within pi
        of the current heading.
      v_terminal: ``()`` terminal sagittal velocity target (0 m/s).
    The three cost fields are traced like the others: a new weight reuses the compiled
    solver, ``jax.grad``/``jax.jacfwd`` w.r.t. them are derivatives w.r.t. the weights, and
    a batch (``stack_problems``) holds one per problem, ``(B,)``. Build problems with
    :func:`make_problem` (or ``cost_weights`` for batches built by hand).
    """

    x0: jax.Array
    goal: jax.Array
    ped_history: jax.Array
    ped_mask: jax.Array
    ppn_params: dict
    esn_params: dict
    ppn_latent: jax.Array
    esn_latent: jax.Array
    w_pos: jax.Array
    w_heading: jax.Array
    v_terminal: jax.Array

    @property
    def max_pedestrians(self) -> int:
        return self.ped_history.shape[-3]


def _shape_error(name, expected, got):
    return ValueError(f"make_problem: {name} must have shape {expected}, got {tuple(got)}")


def cost_weights(shape=(), dtype=None, *, w_pos=COST_WEIGHTS["w_pos"],
                 w_heading=COST_WEIGHTS["w_heading"],
                 v_terminal=COST_WEIGHTS["v_terminal"]) -> dict:
    """The cost fields of :class:`MPCProblem` (``w_pos``, ``w_heading``, ``v_terminal``) as
    arrays of ``shape`` and ``dtype`` (default JAX's float), for problems built by hand
    (``MPCProblem(..., **cost_weights(lead))``, a batch's leading axes ``lead``); the
    paper's values by default. Each value is a number or an array that broadcasts to
    ``shape`` (``ValueError`` naming it otherwise, ``TypeError`` for a bool or a
    non-number); Python numbers must be finite and the two weights ``>= 0``."""
    dtype = dtype or jnp.zeros(()).dtype
    shape = tuple(shape)
    out = {}
    for name, value in (("w_pos", w_pos), ("w_heading", w_heading), ("v_terminal", v_terminal)):
        if isinstance(value, (bool, str, bytes)) or value is None:
            raise TypeError(f"{name} must be a number or an array, got {value!r}")
        if isinstance(value, numbers.Real):
            lo = name != "v_terminal"
            if not math.isfinite(value) or (lo and value < 0):
                raise ValueError(f"{name} must be a finite number" + (" >= 0" if lo else "")
                                 + f", got {value!r}")
        arr = jnp.asarray(value, dtype)
        try:
            ok = jnp.broadcast_shapes(arr.shape, shape) == shape
        except ValueError:
            ok = False
        if not ok:
            raise ValueError(f"{name} must be a scalar or broadcast to shape {shape}, got "
                             f"shape {arr.shape}")
        out[name] = jnp.broadcast_to(arr, shape)
    return out


def make_problem(x0, goal, ped_history, ppn_params, esn_params, *, ped_mask=None,
                 max_pedestrians: int | None = None, ppn_latent=None, esn_latent=None,
                 w_pos=COST_WEIGHTS["w_pos"], w_heading=COST_WEIGHTS["w_heading"],
                 v_terminal=COST_WEIGHTS["v_terminal"], dtype=None) -> MPCProblem:
    """Build an :class:`MPCProblem`, padding the crowd to ``max_pedestrians`` rows.

    Args:
      x0: ``(4,)``; goal: ``(2,)``; ped_history: ``(n, 8, 2)`` (``n`` may be 0; an empty
        ``[]`` is read as ``(0, 8, 2)``).
      ppn_params, esn_params: network parameter trees ``{'params': ...}``.
      ped_mask: ``(n,)`` bool, default all true.
      max_pedestrians: padded size ``P >= n`` (default ``n``); keep it fixed to avoid
        recompiling when the crowd changes.
      ppn_latent: ``(n, 16)`` or ``(P, 16)`` (padded with zeros), default zeros;
        esn_latent: ``(16,)``, default zeros.
      w_pos, w_heading, v_terminal: the terminal cost's weights W1, W2 and velocity target
        (m/s), scalars (numbers or 0-d arrays, traced under ``jit``); the paper's 3, 1 and
        0 by default (``COST_WEIGHTS``).
    Only static shapes are checked (``ValueError`` naming the argument), so this also
    works on traced arrays inside ``jit`` / ``vmap``; weights given as Python numbers must
    be finite (``w_pos``, ``w_heading`` ``>= 0``).
    """
    dtype = dtype or jnp.zeros(()).dtype
    x0 = jnp.asarray(x0, dtype)
    goal = jnp.asarray(goal, dtype)
    if x0.shape != (4,):
        raise _shape_error("x0", "(4,) = (x, y, v, theta)", x0.shape)
    if goal.shape != (2,):
        raise _shape_error("goal", "(2,)", goal.shape)
    hist = jnp.asarray(ped_history, dtype)
    if hist.shape == (0,):  # an empty list: no pedestrians
        hist = hist.reshape(0, OBS_LEN, 2)
    if hist.ndim != 3 or hist.shape[1:] != (OBS_LEN, 2):
        raise _shape_error("ped_history", f"(n, {OBS_LEN}, 2) (n pedestrians, {OBS_LEN} "
                           "observed positions, oldest first)", hist.shape)
    n = hist.shape[0]
    if max_pedestrians is None:
        p = n
    else:
        try:
            if isinstance(max_pedestrians, bool):
                raise TypeError
            p = operator.index(max_pedestrians)
        except TypeError:
            raise TypeError(f"make_problem: max_pedestrians must be an int, got "
                            f"{max_pedestrians!r}") from None
    if p < n:
        raise ValueError(f"make_problem: {n} pedestrians do not fit max_pedestrians={p}")
    for name, params in (("ppn_params", ppn_params), ("esn_params", esn_params)):
        if not isinstance(params, Mapping) or "params" not in params:
            kind = type(params).__name__
            raise TypeError(f"make_problem: {name} must be a network parameter tree "
                            f"{{'params': ...}} (load_pretrained / demo_params), got {kind}")
    mask = jnp.ones((n,), bool) if ped_mask is None else jnp.asarray(ped_mask, bool)
    if mask.shape != (n,):
        raise _shape_error("ped_mask", f"({n},) (one per pedestrian of ped_history)", mask.shape)
    hist = jnp.concatenate([hist, jnp.zeros((p - n, OBS_LEN, 2), dtype)])
    mask = jnp.concatenate([mask, jnp.zeros((p - n,), bool)])
    if ppn_latent is None:
        ppn_latent = jnp.zeros((p, LATENT_DIM), dtype)
    else:
        ppn_latent = jnp.asarray(ppn_latent, dtype)
        if ppn_latent.ndim != 2 or ppn_latent.shape[0] not in (n, p) or \
                ppn_latent.shape[1] != LATENT_DIM:
            want = f"({n}, {LATENT_DIM})" + ("" if n == p else f" or ({p}, {LATENT_DIM})")
            raise _shape_error("ppn_latent", want + " (n pedestrians or max_pedestrians rows)",
                               ppn_latent.shape)
        ppn_latent = jnp.concatenate(
            [ppn_latent, jnp.zeros((p - ppn_latent.shape[0], LATENT_DIM), dtype)])
    esn_latent = (jnp.zeros((LATENT_DIM,), dtype) if esn_latent is None
                  else jnp.asarray(esn_latent, dtype))
    if esn_latent.shape != (LATENT_DIM,):
        raise _shape_error("esn_latent", f"({LATENT_DIM},)", esn_latent.shape)
    try:
        weights = cost_weights((), dtype, w_pos=w_pos, w_heading=w_heading,
                               v_terminal=v_terminal)
    except (TypeError, ValueError) as err:
        raise type(err)(f"make_problem: {err}") from None
    return MPCProblem(x0, goal, hist, mask, ppn_params, esn_params, ppn_latent, esn_latent,
                      **weights)


def problem_batch_axes() -> MPCProblem:
    """``in_axes`` for ``jax.vmap`` over problems that share the network parameters (the
    cost weights are per problem, like the crowd)."""
    return MPCProblem(0, 0, 0, 0, None, None, 0, 0, 0, 0, 0)


@struct.dataclass
class Multipliers:
    """Lagrange multipliers (>= 0) of the inequality constraints.

    velocity: ``(N, 2)`` for ``v_{q+1} <= v_max`` and ``v_{q+1} >= v_min``;
    containment: ``(N, 6)`` one per facet pair of the ego zonotope at step ``q+1``;
    collision: ``(P, N)`` pedestrian ``k`` outside the Minkowski sum at step ``q+1`` (with
    ``safety_distance``: ``p_{q+1}`` at least ``d`` from ``Z^k_q``; zero when
    ``ped_penalty`` softens these).
    """

    velocity: jax.Array
    containment: jax.Array
    collision: jax.Array


@struct.dataclass
class WarmStart:
    """Initial guess: inputs ``u (N, 2)`` and multipliers."""

    u: jax.Array
    multipliers: Multipliers


@struct.dataclass
class Stats:
    """iterations (Newton steps), outer_iterations (multiplier updates), max_violation
    (exact max over all constraints of the returned plan, m or m/s; 0 if feasible),
    cost (the returned plan's cost, without any penalty), objective (cost plus the soft
    pedestrian penalty, if any), stationarity (relative projected gradient of the
    Lagrangian), converged (the iterations met their stopping test; for an unavoidable
    collision that is on the plan without the then constant pedestrian rows, and ``status``
    says ``INFEASIBLE``), feasible (bools), rho (final penalty parameter)."""

    iterations: jax.Array
    outer_iterations: jax.Array
    max_violation: jax.Array
    cost: jax.Array
    objective: jax.Array
    stationarity: jax.Array
    converged: jax.Array
    feasible: jax.Array
    rho: jax.Array


@struct.dataclass
class Solution:
    """Result of :func:`zonojax.mpc.solve`.

    u: ``(N, 2)`` inputs; x: ``(N+1, 4)`` LIP states (``x[0] = x0``);
    ego_zonotopes: ``Zonotope`` centres ``(N, 2)``, generators ``(N, 2, 6)`` (ESN + body),
    global, the one constraining ``x[q+1]``;
    ped_zonotopes: centres ``(P, N, 2)``, generators ``(P, N, 2, 4)``, global;
    multipliers: :class:`Multipliers`; status: int32 code (``STATUS_NAMES``); stats.
    """

    u: jax.Array
    x: jax.Array
    ego_zonotopes: Zonotope
    ped_zonotopes: Zonotope
    multipliers: Multipliers
    status: jax.Array
    stats: Stats


def zero_multipliers(problem: MPCProblem, config: MPCConfig) -> Multipliers:
    n = config.horizon
    dt = problem.x0.dtype
    return Multipliers(jnp.zeros((n, 2), dt), jnp.zeros((n, config.n_rows_ego), dt),
                       jnp.zeros((problem.max_pedestrians, n), dt))


def shift_warm_start(solution: Solution) -> WarmStart:
    """The previous plan shifted by one step (last input repeated), for the next solve.

    Works on batched solutions too (leading batch dimensions).
    """
    def sh(a, axis):
        a = jnp.moveaxis(a, axis, 0)
        a = jnp.concatenate([a[1:], a[-1:]], axis=0)
        return jnp.moveaxis(a, 0, axis)

    m = solution.multipliers
    return WarmStart(sh(solution.u, -2), Multipliers(sh(m.velocity, -2), sh(m.containment, -2),
                                                    sh(m.collision, -1)))
