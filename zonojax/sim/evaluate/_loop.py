"""Batched closed-loop trials: one jitted ``lax.scan`` over steps, ``vmap`` over trials, the
trial batch sharded over every visible device (DESIGN §7). A planner with a ``plan_batch``
(ESN-MPC's work queue) instead runs a ``lax.scan`` over batched steps on each device's
share of the trials (``shard_map``), so that one step's problems are solved together.

A *planner* and a *crowd model* plug in:

* :class:`Planner` ``(name, capacity, init, plan)``: ``init(obs) -> carry`` and
  ``plan(carry, obs, key) -> (u (2,), carry, PlanInfo)``, pure and jit-able, for one trial.
  The carry is the warm start (ESN-MPC keeps its previous solution there, shifted by one
  step inside ``plan``). ``capacity`` is how many pedestrians it takes (nearest sensed
  first; ``None`` = the whole crowd size).
* :class:`CrowdModel` ``(name, params, step, batched_params, wrap)``: ``step(params, crowd,
  robot_history, key) -> crowd`` over :class:`zonojax.sim.crowds.CrowdState`; ``params``
  either shared by all trials or, with ``batched_params``, one per trial (replay tracks).

Both the robot and the crowd move simultaneously each step: the planner sees the state at
``t``, the crowd models see the robot's history up to ``t``, both produce ``t + 1``. Once
the robot is within the goal tolerance the trial is over for it: it stays where it is.

Solve time: a planner runs inside the scan, where no wall clock can be read per step. It is
measured by :func:`time_planner` *outside* the scan: the single-trial ``plan`` function,
jitted and compiled once, is re-run on the very observations (and warm starts) the closed
loop recorded, one call at a time with ``block_until_ready``; each call's wall time is one
step's solve time (a robot solves one problem per step). This is the latency a single robot
would see on this machine, not the batched throughput (which is reported separately as the
closed loop's wall time per trial-step).
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from zonojax._checks import static_int, step_counts
from zonojax.sim._env import (
    EnvConfig,
    Observation,
    Scenario,
    observe,
    push_history,
    reset,
    robot_step,
    wrap_crowd,
)
from zonojax.sim._metrics import Trajectory, batch_metrics, summarize


class PlanInfo(NamedTuple):
    """Per-step planner statistics (scalars).

    ``status``: int32 code (0 = converged / ok; the planner defines the rest),
    ``iterations``: int32, ``violation``: max constraint violation, ``cost``: objective.
    """

    status: jax.Array
    iterations: jax.Array
    violation: jax.Array
    cost: jax.Array


def plan_info(status=0, iterations=0, violation=0.0, cost=0.0) -> PlanInfo:
    return PlanInfo(jnp.asarray(status, jnp.int32), jnp.asarray(iterations, jnp.int32),
                    jnp.asarray(violation, jnp.float32), jnp.asarray(cost, jnp.float32))


class Planner(NamedTuple):
    """A closed-loop planner (see the module docstring). ``draw(carry, obs, key)``, if
    given, returns ``(ego_zonotopes, ped_zonotopes, planned_states)`` for figures.

    ``plan_batch(carries, obs, keys, active)``, if given, plans for every trial at once
    (leading trial axis ``B`` on everything; ``active (B,)`` bool is false for the trials
    that are over, whose plans are not used) and returns what ``vmap(plan)`` would:
    ``(u (B, 2), carries, PlanInfo with (B,) leaves)``. :func:`run_trials` then steps the
    trials together (``scan`` over steps of a batched step) instead of ``vmap`` over
    per-trial scans, so a planner can share work across trials (ESN-MPC's work queue,
    ``esn_mpc(..., lanes=L)``)."""

    name: str
    capacity: int | None
    init: Callable[[Observation], Any]
    plan: Callable[[Any, Observation, jax.Array], tuple[jax.Array, Any, PlanInfo]]
    draw: Callable | None = None
    plan_batch: Callable | None = None


class CrowdModel(NamedTuple):
    name: str
    params: Any
    step: Callable
    batched_params: bool = False
    wrap: bool = True


class LoopState(NamedTuple):
    """Per-trial closed-loop state (the scan carry)."""

    t: jax.Array
    robot: jax.Array
    robot_history: jax.Array
    goal: jax.Array
    crowd: Any
    carry: Any
    done: jax.Array
    key: jax.Array


class StepRecord(NamedTuple):
    robot: jax.Array
    u: jax.Array
    ped_positions: jax.Array
    ped_valid: jax.Array
    observed: jax.Array
    active: jax.Array
    info: PlanInfo
    obs: Any  # Observation before the step (or None)
    carry: Any  # planner carry before the step (or None)


def crowd_from_scenario(sc: Scenario):
    """A :class:`zonojax.sim.crowds.CrowdState` from the environment's initial conditions."""
    from zonojax.sim import crowds

    speed = jnp.linalg.norm(sc.ped_velocities, axis=-1)
    return crowds.init(sc.ped_histories, sc.ped_mask, sc.ped_goals, speed)


def initial_state(env: EnvConfig, planner: Planner, sc: Scenario, crowd, key) -> LoopState:
    obs = observe(env, sc.robot, sc.robot_history, sc.goal, crowd.history, crowd.mask,
                  planner.capacity)
    return LoopState(jnp.zeros((), jnp.int32), sc.robot, sc.robot_history, sc.goal, crowd,
                     planner.init(obs), jnp.zeros((), bool), key)


def _sense(env: EnvConfig, planner: Planner, s: LoopState):
    """What one trial's planner sees at this step, and the step's planner and crowd keys."""
    obs = observe(env, s.robot, s.robot_history, s.goal, s.crowd.history, s.crowd.mask,
                  planner.capacity)
    k_plan, k_crowd = jax.random.split(jax.random.fold_in(s.key, s.t))
    return obs, k_plan, k_crowd


def loop_step(env: EnvConfig, crowd_model: CrowdModel, planner: Planner, s: LoopState,
              crowd_params, record_observations: bool = False):
    """One closed-loop step of one trial: ``(state, crowd_params) -> (state, StepRecord)``."""
    obs, k_plan, k_crowd = _sense(env, planner, s)
    u, carry, info = planner.plan(s.carry, obs, k_plan)
    return _advance(env, crowd_model, s, obs, k_crowd, u, carry, info, crowd_params,
                    record_observations)


def _advance(env, crowd_model, s, obs, k_crowd, u, carry, info, crowd_params,
             record_observations):
    """One trial's step once its planner has chosen ``u``: robot and crowd move."""
    u = jnp.where(s.done, 0.0, u)
    robot = jnp.where(s.done, s.robot, robot_step(env, s.robot, u))
    crowd = crowd_model.step(crowd_params, s.crowd, s.robot_history, k_crowd)
    if crowd_model.wrap:
        crowd = wrap_crowd(env, crowd)
    history = push_history(s.robot_history, robot[:2])
    done = s.done | (jnp.linalg.norm(robot[:2] - s.goal) <= env.goal_tolerance)
    p = s.crowd.mask.shape[0]
    observed = jnp.zeros((p,), jnp.int32).at[obs.ped_index].add(obs.ped_mask.astype(jnp.int32))
    rec = StepRecord(robot, u, crowd.positions, crowd.mask, observed > 0, ~s.done, info,
                     obs if record_observations else None,
                     s.carry if record_observations else None)
    new = LoopState(s.t + 1, robot, history, s.goal, crowd, carry, done, s.key)
    return new, rec


def _scan_chunk(env, crowd_model, planner, n, record_observations, s, crowd_params):
    def body(st, _):
        return loop_step(env, crowd_model, planner, st, crowd_params, record_observations)

    return jax.lax.scan(body, s, None, length=n)


def batch_step(env: EnvConfig, crowd_model: CrowdModel, planner: Planner, s: LoopState,
               crowd_params, record_observations: bool = False, params_axis=None):
    """One closed-loop step of a batch of trials through ``planner.plan_batch``:
    ``(states (B, ...), crowd_params) -> (states, StepRecord (B, ...))``; the same step as
    ``vmap(loop_step)`` (``params_axis``: 0 for per-trial crowd params, else ``None``)."""
    obs, k_plan, k_crowd = jax.vmap(lambda st: _sense(env, planner, st))(s)
    u, carry, info = planner.plan_batch(s.carry, obs, k_plan, ~s.done)
    return jax.vmap(
        lambda st, o, k, u1, c, i, cp: _advance(env, crowd_model, st, o, k, u1, c, i, cp,
                                                record_observations),
        in_axes=(0, 0, 0, 0, 0, 0, params_axis))(s, obs, k_crowd, u, carry, info, crowd_params)


def _scan_chunk_batched(env, crowd_model, planner, n, record_observations, params_axis, s,
                        crowd_params):
    """``n`` batched steps; the records come back trial-major ``(B, n, ...)`` like
    ``vmap(_scan_chunk)``'s."""
    def body(st, _):
        return batch_step(env, crowd_model, planner, st, crowd_params, record_observations,
                          params_axis)

    s, rec = jax.lax.scan(body, s, None, length=n)
    return s, jax.tree.map(lambda a: jnp.swapaxes(a, 0, 1), rec)


def trial_keys(key: jax.Array, n_trials: int) -> jax.Array:
    """Per-trial keys ``fold_in(key, i)``: trial ``i`` is the same whatever the batch size."""
    return jax.vmap(lambda i: jax.random.fold_in(key, i))(jnp.arange(n_trials))


def reset_batch(env: EnvConfig, keys: jax.Array) -> Scenario:
    """:func:`reset` for each key: the trials' initial conditions."""
    return jax.jit(jax.vmap(lambda k: reset(env, jax.random.fold_in(k, 0))))(keys)


@dataclasses.dataclass
class Result:
    """Outcome of :func:`run_trials` (numpy arrays, leading trial axis)."""

    trajectory: Trajectory
    metrics: Any  # TrialMetrics
    observations: Any  # Observation with (B, T, ...) leaves, or None
    carries: Any  # planner carries (B, T, ...), or None
    compile_s: float
    run_s: float
    n_devices: int

    def summary(self, solve_time_s=None) -> dict:
        out = summarize(self.metrics, solve_time_s)
        out["wall_s"] = self.run_s
        out["compile_s"] = self.compile_s
        return out


_COMPILED: dict = {}
_LAST_DEVICES = 0


def compile_cache_size() -> int:
    """How many closed-loop chunk executables :func:`run_trials` has compiled so far (it
    reuses one for every call with the same environment dynamics, crowd model, planner,
    shapes and devices)."""
    return len(_COMPILED)


def last_sharding_devices() -> int:
    """Number of devices the last :func:`run_trials` batch was actually spread over."""
    return _LAST_DEVICES


def _divisor_chunk(n_steps: int, chunk: int) -> int:
    chunk = max(1, min(chunk, n_steps))
    for c in range(chunk, 0, -1):
        if n_steps % c == 0:
            return c
    return 1


def run_trials(env: EnvConfig, crowd_model: CrowdModel, planner: Planner, key=None,
               n_trials: int | None = None, *, scenarios: Scenario | None = None,
               crowds=None, crowd_params=None, chunk: int = 10, devices=None,
               progress: bool | str = True, record_observations: bool = False,
               label: str = "", budgets=None, stop_when_done: bool = False) -> Result:
    """Run a batch of closed-loop trials.

    Either ``key`` and ``n_trials`` (random resets from :func:`zonojax.sim.env.reset`, trial
    ``i`` from ``fold_in(key, i)``), or explicit ``scenarios`` (a :class:`Scenario` with a
    leading trial axis) and optionally ``crowds`` (initial crowd states, e.g. replay) and
    per-trial ``crowd_params``.

    The trial axis is padded to a multiple of the device count and sharded over ``devices``
    (default: all visible) with a :class:`jax.sharding.NamedSharding`; each device runs its
    share of the trials, nothing is communicated between them. The ``env.n_steps`` steps run
    as chunks of ``chunk`` steps (one compiled ``lax.scan`` each; a progress line after every
    chunk).

    ``budgets``: optional ``(B,)`` per-trial step budgets for the metrics (replay);
    ``stop_when_done``: stop after the first chunk at whose end every robot has arrived (the
    recorded trajectories are then shorter than ``env.n_steps``).

    Returns a :class:`Result` with the trajectories, per-trial metrics, compile time and the
    run time (wall clock, compile excluded).

    Checked up front: ``n_trials`` an int ``>= 1`` (or the scenarios' trial count),
    ``chunk`` an int ``>= 1``, ``devices`` non-empty, ``budgets`` ``(B,)`` integers ``>= 0``.
    """
    o = "run_trials"
    if not isinstance(env, EnvConfig):
        raise TypeError(f"{o}: env must be an EnvConfig, got {type(env).__name__}")
    if not isinstance(crowd_model, CrowdModel):
        got = f"{type(crowd_model).__module__}.{type(crowd_model).__qualname__}"
        raise TypeError(f"{o}: crowd_model must be a zonojax.sim.evaluate.CrowdModel (e.g. "
                        f"make_crowd('social_force')), got {got}")
    if not isinstance(planner, Planner):
        raise TypeError(f"{o}: planner must be a Planner, got {type(planner).__name__}")
    chunk = static_int(o, "chunk", chunk, lo=1)
    devices = None if devices is None else list(devices)
    if devices is not None and not devices:
        raise ValueError(f"{o}: devices must be None (all visible) or a non-empty list of "
                         f"devices, got {devices!r}")
    if scenarios is None:
        if key is None or n_trials is None:
            raise ValueError(f"{o}: give either key and n_trials, or scenarios")
        n_trials = static_int(o, "n_trials", n_trials, lo=1)
    else:
        n_sc = int(scenarios.robot.shape[0])
        if n_trials is not None and static_int(o, "n_trials", n_trials) != n_sc:
            raise ValueError(f"{o}: n_trials = {n_trials} but scenarios hold {n_sc} trials "
                             f"(leave n_trials out with scenarios)")
        n_trials = n_sc
        if n_trials < 1:
            raise ValueError(f"{o}: scenarios must hold at least one trial, got {n_trials}")
    if budgets is not None:
        b = np.asarray(budgets)
        if b.shape != (n_trials,):
            raise ValueError(f"{o}: budgets must have shape (n_trials,) = ({n_trials},), got "
                             f"{b.shape}")
        budgets = step_counts(o, "budgets", b, "integer step counts >= 0")
    if scenarios is None:
        keys = trial_keys(key, n_trials)
        scenarios = reset_batch(env, keys)
    else:
        keys = trial_keys(jax.random.PRNGKey(0) if key is None else key, n_trials)
    if crowds is None:
        crowds = jax.jit(jax.vmap(crowd_from_scenario))(scenarios)
    if crowd_params is None:
        crowd_params = crowd_model.params
    devices = list(jax.devices() if devices is None else devices)
    n_dev = len(devices)
    n_pad = -n_trials % n_dev

    def pad(x):
        x = jnp.asarray(x)
        if n_pad == 0:
            return x
        return jnp.concatenate([x, jnp.repeat(x[:1], n_pad, axis=0)], axis=0)

    init = jax.jit(jax.vmap(lambda sc, cr, k: initial_state(env, planner, sc, cr, k)))
    state = init(scenarios, crowds, keys)
    state = jax.tree.map(pad, state)
    mesh = Mesh(np.array(devices), ("trials",))
    shard = NamedSharding(mesh, PartitionSpec("trials"))
    repl = NamedSharding(mesh, PartitionSpec())
    state = jax.device_put(state, shard)
    if crowd_model.batched_params:
        crowd_params = jax.device_put(jax.tree.map(pad, crowd_params), shard)
        p_axis = 0
    else:
        crowd_params = jax.device_put(crowd_params, repl)
        p_axis = None
    c = _divisor_chunk(env.n_steps, chunk)
    loop_env = dataclasses.replace(env, n_pedestrians=0, max_pedestrians=None, n_steps=1)
    spec = jax.tree.map(lambda x: (x.shape, str(x.dtype)), (state, crowd_params))
    cache_key = (loop_env, crowd_model.name, crowd_model.step, crowd_model.batched_params,
                 crowd_model.wrap, planner, c, bool(record_observations),
                 tuple(str(d) for d in devices), jax.tree.structure((state, crowd_params)),
                 str(spec))
    compiled = _COMPILED.get(cache_key)
    compile_s = 0.0
    if compiled is None:
        if planner.plan_batch is None:
            fn = jax.vmap(
                lambda s, cp: _scan_chunk(loop_env, crowd_model, planner, c,
                                          record_observations, s, cp),
                in_axes=(0, p_axis))
        else:
            # each device steps its own share of the trials (the planner's batch work,
            # e.g. a work queue, stays on the device)
            fn = jax.shard_map(
                lambda s, cp: _scan_chunk_batched(loop_env, crowd_model, planner, c,
                                                  record_observations, p_axis, s, cp),
                mesh=mesh,
                in_specs=(PartitionSpec("trials"),
                          PartitionSpec("trials") if p_axis == 0 else PartitionSpec()),
                out_specs=PartitionSpec("trials"), check_vma=False)
        t0 = time.perf_counter()
        compiled = jax.jit(fn, out_shardings=shard).lower(state, crowd_params).compile()
        compile_s = time.perf_counter() - t0
        _COMPILED[cache_key] = compiled
    recs = []
    t0 = time.perf_counter()
    n_chunks = env.n_steps // c
    for i in range(n_chunks):
        state, rec = compiled(state, crowd_params)
        rec = jax.device_get(rec)
        recs.append(rec)
        if progress:
            el = time.perf_counter() - t0
            msg = (f"{label}step {(i + 1) * c:4d}/{env.n_steps}  trials {n_trials}  "
                   f"devices {n_dev}  {el:6.1f} s")
            if sys.stderr.isatty():
                print("\r" + msg, end="" if i + 1 < n_chunks else "\n", file=sys.stderr,
                      flush=True)
            elif (i + 1) % max(1, n_chunks // 4) == 0 or i + 1 == n_chunks:
                print(msg, file=sys.stderr, flush=True)
        if stop_when_done and i + 1 < n_chunks and bool(np.all(jax.device_get(state.done))):
            if progress:
                print(f"  (all arrived after {(i + 1) * c} steps)", file=sys.stderr)
            break
    run_s = time.perf_counter() - t0
    global _LAST_DEVICES
    _LAST_DEVICES = len(state.robot.sharding.device_set)
    rec = jax.tree.map(lambda *xs: np.concatenate(xs, axis=1)[:n_trials], *recs)
    s0 = jax.device_get(init(scenarios, crowds, keys))
    traj = Trajectory(
        robot=np.concatenate([np.asarray(s0.robot)[:, None], rec.robot], axis=1),
        u=rec.u,
        ped_positions=np.concatenate([np.asarray(s0.crowd.positions)[:, None],
                                      rec.ped_positions], axis=1),
        ped_valid=np.concatenate([np.asarray(s0.crowd.mask)[:, None], rec.ped_valid], axis=1),
        observed=rec.observed,
        active=rec.active,
        status=rec.info.status,
        iterations=rec.info.iterations,
        violation=rec.info.violation,
        cost=rec.info.cost,
        goal=np.asarray(s0.goal),
    )
    metrics = jax.device_get(batch_metrics(
        jax.tree.map(jnp.asarray, traj), env.goal_tolerance, env.safety_distance,
        None if budgets is None else jnp.asarray(budgets)))
    return Result(traj, metrics, rec.obs, rec.carry, compile_s, run_s, n_dev)


_TIMED: dict = {}


def time_planner(planner: Planner, observations, carries, pairs, key=None,
                 repeats: int = 1) -> tuple[np.ndarray, float]:
    """Wall time of single solves on recorded observations (see the module docstring).

    ``observations``/``carries``: ``(B, T, ...)`` records of :func:`run_trials` with
    ``record_observations=True``; ``pairs``: ``(M, 2)`` (trial, step) indices to time.
    Returns ``(times (M,) s, compile_s)``; each time is the minimum over ``repeats`` calls
    (an int ``>= 1``).
    The single-trial ``plan`` is compiled once per planner (``compile_s`` is 0 after that).
    """
    o = "time_planner"
    if observations is None or carries is None:
        raise ValueError(f"{o}: no recorded observations/carries; run the trials with "
                         f"run_trials(..., record_observations=True)")
    repeats = static_int(o, "repeats", repeats, lo=1)
    key = jax.random.PRNGKey(0) if key is None else key
    pairs = np.asarray(pairs)
    if pairs.size and not np.issubdtype(pairs.dtype, np.integer):
        raise TypeError(f"{o}: pairs must be integer (trial, step) indices, got dtype "
                        f"{pairs.dtype}")
    if pairs.size % 2:
        raise ValueError(f"{o}: pairs must have shape (M, 2), got {pairs.shape}")
    pairs = pairs.astype(int).reshape(-1, 2)
    n_b, n_t = jax.tree.leaves(observations)[0].shape[:2]
    bad = ~(((pairs[:, 0] >= 0) & (pairs[:, 0] < n_b))
            & ((pairs[:, 1] >= 0) & (pairs[:, 1] < n_t)))
    if bad.any():
        raise ValueError(f"{o}: pairs must index trials in [0, {n_b}) and steps in [0, {n_t}), "
                         f"got {pairs[bad].tolist()[:5]}")

    def pick(tree, i, j):
        return jax.tree.map(lambda x: jnp.asarray(x[i, j]), tree)

    compile_s = 0.0
    if planner not in _TIMED:
        one = jax.jit(lambda c, o, k: planner.plan(c, o, k)[0])
        t0 = time.perf_counter()
        jax.block_until_ready(one(pick(carries, 0, 0), pick(observations, 0, 0), key))
        compile_s = time.perf_counter() - t0
        _TIMED[planner] = one
    one = _TIMED[planner]
    out = np.zeros(len(pairs))
    for a, (i, j) in enumerate(pairs):
        c, o = pick(carries, i, j), pick(observations, i, j)
        jax.block_until_ready((c, o))
        best = math.inf
        for _ in range(repeats):
            t1 = time.perf_counter()
            jax.block_until_ready(one(c, o, key))
            best = min(best, time.perf_counter() - t1)
        out[a] = best
    return out, compile_s


def solve_times(planner: Planner, result: Result, per_trial: int = 10, repeats: int = 1,
                key=None) -> tuple[np.ndarray, np.ndarray, float]:
    """Per-trial median solve time from up to ``per_trial`` evenly spaced steps at which the
    robot was still walking (:func:`time_planner`; ``per_trial`` an int ``>= 1``). Needs a
    ``result`` of ``run_trials(..., record_observations=True)``. Returns ``(median (B,),
    all times, compile_s)`` (the median is NaN for a trial with no walking step)."""
    o = "solve_times"
    per_trial = static_int(o, "per_trial", per_trial, lo=1)
    if result.observations is None or result.carries is None:
        raise ValueError(f"{o}: the result has no recorded observations; run the trials with "
                         f"run_trials(..., record_observations=True)")
    active = np.asarray(result.trajectory.active)
    pairs, owner = [], []
    for i in range(active.shape[0]):
        steps = np.flatnonzero(active[i])
        if steps.size == 0:
            continue
        sel = np.unique(np.linspace(0, steps.size - 1, min(per_trial, steps.size)).round())
        for j in steps[sel.astype(int)]:
            pairs.append((i, j))
            owner.append(i)
    times, compile_s = time_planner(planner, result.observations, result.carries, pairs,
                                    key=key, repeats=repeats)
    owner = np.asarray(owner)
    med = np.array([np.median(times[owner == i]) if np.any(owner == i) else np.nan
                    for i in range(active.shape[0])])
    return med, times, compile_s


def save_npz(path, result: Result, **extra) -> None:
    """Trajectories, per-step planner stats and per-trial metrics to a ``.npz``."""
    arrays = {f"traj_{k}": np.asarray(v) for k, v in result.trajectory._asdict().items()}
    arrays.update({f"metric_{k}": np.asarray(v) for k, v in result.metrics._asdict().items()})
    arrays.update({k: np.asarray(v) for k, v in extra.items()})
    np.savez_compressed(path, **arrays)


def load_trajectory(path) -> Trajectory:
    """The :class:`Trajectory` saved by :func:`save_npz`."""
    with np.load(path) as z:
        return Trajectory(**{k: z[f"traj_{k}"] for k in Trajectory._fields})
