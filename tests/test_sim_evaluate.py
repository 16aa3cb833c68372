"""Batched closed loop (zonojax.sim.evaluate) and its metrics (zonojax.sim.metrics)."""

import json
import math
import os
import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from zonojax import lip
from zonojax.sim import crowds
from zonojax.sim import env as E
from zonojax.sim import evaluate as V
from zonojax.sim import metrics as M
from zonojax.sim.evaluate import _loop as L  # internals: the compile cache, sharding


def _social_force_crowd():
    return V.CrowdModel("social_force", crowds.default_params("social_force"),
                        crowds.get_model("social_force").step)


PLANNER = V.social_force_robot()


@pytest.fixture(scope="module")
def short_run():
    cfg = E.EnvConfig(n_pedestrians=6, n_steps=12, goal=(3.0, 6.0), start_y=(4.0, 8.0))
    r = V.run_trials(cfg, _social_force_crowd(), PLANNER, jax.random.PRNGKey(0),
                     5, chunk=4, progress=False, record_observations=True)
    return cfg, r


def _python_metrics(traj, i, tol, d):
    """Plain-Python loops over the recorded trajectory of trial ``i``."""
    robot = np.asarray(traj.robot[i], float)
    peds = np.asarray(traj.ped_positions[i], float)
    valid = np.asarray(traj.ped_valid[i])
    goal = np.asarray(traj.goal[i], float)
    n_t = robot.shape[0] - 1
    k = None
    for t in range(1, n_t + 1):
        if math.hypot(*(robot[t, :2] - goal)) <= tol:
            k = t
            break
    success = k is not None
    end = k if success else n_t
    min_d, coll = math.inf, 0
    for t in range(end + 1):
        hit = False
        for j in range(peds.shape[1]):
            if valid[t, j]:
                dd = math.hypot(*(robot[t, :2] - peds[t, j]))
                min_d = min(min_d, dd)
                hit = hit or dd < d
        coll += hit
    vel = [robot[t, 2] for t in range(1, end + 1)]
    path = sum(math.hypot(*(robot[t, :2] - robot[t - 1, :2])) for t in range(1, end + 1))
    status = np.asarray(traj.status[i])
    counts = [0] * M.N_STATUS
    for t in range(end):
        counts[int(status[t])] += 1
    return {"success": success, "steps_to_goal": k if success else -1,
            "mean_velocity": sum(vel) / len(vel), "min_distance": min_d,
            "collision": coll > 0, "collision_steps": coll, "path_length": path,
            "status_counts": counts}


def test_metrics_agree_with_python_recomputation(short_run):
    cfg, r = short_run
    traj, m = r.trajectory, r.metrics
    assert traj.robot.shape == (5, 13, 4) and traj.ped_positions.shape == (5, 13, 6, 2)
    for i in range(5):
        ref = _python_metrics(traj, i, cfg.goal_tolerance, cfg.safety_distance)
        assert bool(m.success[i]) == ref["success"]
        assert int(m.steps_to_goal[i]) == ref["steps_to_goal"]
        assert np.isclose(m.mean_velocity[i], ref["mean_velocity"], atol=1e-5)
        assert np.isclose(m.min_distance[i], ref["min_distance"], atol=1e-5)
        assert bool(m.collision[i]) == ref["collision"]
        assert int(m.collision_steps[i]) == ref["collision_steps"]
        assert np.isclose(m.path_length[i], ref["path_length"], atol=1e-4)
        assert list(np.asarray(m.status_counts[i])) == ref["status_counts"]
    # some trials reach this near goal, so the "before the goal" cut is exercised
    assert np.any(m.success)


def test_metrics_on_hand_made_trajectory():
    # robot walks along x at 1 m per step towards (5, 0); one pedestrian 0.3 m to the side of
    # state 2, another appears later but only after the goal (must not count)
    t = 8
    robot = np.zeros((t + 1, 4))
    robot[:, 0] = np.minimum(np.arange(t + 1), 4.2)
    robot[:, 2] = 0.7
    peds = np.full((t + 1, 2, 2), 50.0)
    peds[2, 0] = [2.0, 0.3]
    peds[7, 1] = [4.2, 0.1]
    valid = np.ones((t + 1, 2), bool)
    traj = M.Trajectory(robot=robot, u=np.zeros((t, 2)), ped_positions=peds, ped_valid=valid,
                        observed=np.zeros((t, 2), bool), active=np.ones(t, bool),
                        status=np.zeros(t, np.int32), iterations=np.ones(t, np.int32),
                        violation=np.zeros(t), cost=np.zeros(t), goal=np.array([5.0, 0.0]))
    m = M.trial_metrics(jax.tree.map(jnp.asarray, traj))
    assert bool(m.success) and int(m.steps_to_goal) == 4  # x = 4 is within 1 m of 5
    assert np.isclose(m.min_distance, 0.3) and int(m.collision_steps) == 1
    assert np.isclose(m.path_length, 4.0) and np.isclose(m.mean_velocity, 0.7)
    s = M.summarize(jax.tree.map(lambda x: x[None], m), solve_time_s=np.array([0.01]))
    assert s["success_rate"] == 1.0 and s["collision_rate"] == 1.0
    assert np.isclose(s["solve_hz"]["median"], 100.0)
    json.dumps(s)


def test_trajectory_is_lip_consistent_and_warm_start_recorded(short_run):
    cfg, r = short_run
    traj = r.trajectory
    for i in range(5):
        for t in range(cfg.n_steps):
            if traj.active[i, t]:
                nxt = lip.step(cfg.lip, jnp.asarray(traj.robot[i, t]), jnp.asarray(traj.u[i, t]))
                assert np.allclose(nxt, traj.robot[i, t + 1], atol=1e-5)
            else:  # after the goal the robot stays put
                assert np.allclose(traj.robot[i, t + 1], traj.robot[i, t])
    # the planner saw the state it acted from
    assert np.allclose(r.observations.robot, traj.robot[:, :-1])
    # observed = inside the sensing radius at the step's start
    d = np.linalg.norm(traj.ped_positions[:, :-1] - traj.robot[:, :-1, None, :2], axis=-1)
    assert np.array_equal(traj.observed, (d <= cfg.sensing_radius) & traj.ped_valid[:, :-1])


def test_no_pedestrians_reaches_goal():
    cfg = E.EnvConfig(n_pedestrians=0, n_steps=60)
    for planner in (V.social_force_robot(), V.goal_tracker()):
        r = V.run_trials(cfg, _social_force_crowd(), planner, jax.random.PRNGKey(1), 3,
                         progress=False)
        assert np.all(r.metrics.success), planner.name
        assert np.all(np.isinf(r.metrics.min_distance))
        assert np.all(r.metrics.steps_to_goal > 0)


def test_second_run_does_not_recompile(short_run):
    cfg, _ = short_run
    crowd, planner = _social_force_crowd(), PLANNER
    n = L.compile_cache_size()
    # same shapes and settings as the fixture's run, new random trials: reuses its executable
    r = V.run_trials(cfg, crowd, planner, jax.random.PRNGKey(6), 5, chunk=4, progress=False,
                     record_observations=True)
    assert L.compile_cache_size() == n and r.compile_s == 0.0


def test_npz_roundtrip(tmp_path, short_run):
    _, r = short_run
    p = tmp_path / "t.npz"
    V.save_npz(p, r)
    tr = V.load_trajectory(p)
    for a, b in zip(tr, r.trajectory):
        assert np.array_equal(np.asarray(a), np.asarray(b))


def test_time_planner_on_recorded_observations(short_run):
    _, r = short_run
    times, _ = V.time_planner(PLANNER, r.observations, r.carries, [(0, 0), (1, 3), (4, 2)])
    assert times.shape == (3,) and np.all(times > 0)
    med, all_t, _ = V.solve_times(PLANNER, r, per_trial=3)
    assert med.shape == (5,) and np.all(med > 0) and all_t.size <= 15


def _batched(planner):
    """``planner`` with a ``plan_batch`` that is ``vmap(plan)``: ``run_trials`` then takes
    its batched path (a scan over steps of a batched step) with the same per-trial plans."""
    def plan_batch(carries, obs, keys, active):
        return jax.vmap(planner.plan)(carries, obs, keys)

    return planner._replace(name=planner.name + "_batched", plan_batch=plan_batch)


def test_batched_step_path_equals_vmapped_trials(short_run):
    cfg, r = short_run
    b = V.run_trials(cfg, _social_force_crowd(), _batched(PLANNER), jax.random.PRNGKey(0), 5,
                     chunk=4, progress=False, record_observations=True)
    for x, y in zip(r.trajectory, b.trajectory):
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=1e-6, atol=1e-6)
    for x, y in zip(r.metrics, b.metrics):
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=1e-6, atol=1e-6)
    for x, y in zip(jax.tree.leaves((r.observations, r.carries)),
                    jax.tree.leaves((b.observations, b.carries))):
        assert x.shape == y.shape and x.shape[:2] == (5, cfg.n_steps)
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=1e-6, atol=1e-6)


@pytest.mark.slow
def test_esn_mpc_work_queue_step_matches_per_trial_solves():
    """One closed-loop step of 8 trials with ``esn_mpc(lanes=3)`` (each step's problems as
    one work queue): the same plans as each trial's own solve (float32: the batched kernels
    reassociate sums, so 1e-4), and the trials that are over cost no iterations and stay."""
    from zonojax import mpc
    from zonojax.models import load_pretrained

    ppn, esn = load_pretrained("ppn", "univ"), load_pretrained("esn", "univ")
    env = E.EnvConfig(n_pedestrians=40, n_steps=1)
    crowd = _social_force_crowd()
    cfg = mpc.MPCConfig(horizon=2)  # short compilations; the queue does not depend on N
    lock = V.esn_mpc(ppn, esn, cfg, capacity=3)
    queue = V.esn_mpc(ppn, esn, cfg, capacity=3, lanes=3)
    assert lock.plan_batch is None and queue.plan_batch is not None
    keys = V.trial_keys(jax.random.PRNGKey(3), 8)
    sc = V.reset_batch(env, keys)
    # warm starts as a closed loop carries them: a short step straight on, zero multipliers
    n = cfg.horizon
    u0 = jnp.broadcast_to(jnp.array([0.05, 0.0]), (8, n, 2))
    mult = mpc.Multipliers(jnp.zeros((8, n, 2)), jnp.zeros((8, n, cfg.n_rows_ego)),
                           jnp.zeros((8, 3, n)))
    crowd0 = jax.vmap(V.crowd_from_scenario)(sc)
    s = V.LoopState(jnp.zeros((8,), jnp.int32), sc.robot, sc.robot_history, sc.goal, crowd0,
                    mpc.WarmStart(u0, mult), jnp.zeros((8,), bool), keys)
    per_trial = jax.jit(jax.vmap(lambda st: V.loop_step(env, crowd, lock, st, crowd.params)))
    done = np.isin(np.arange(8), [1, 4])
    s = s._replace(done=jnp.asarray(done))
    a, ra = per_trial(s)
    b, rb = jax.jit(lambda st: V.batch_step(env, crowd, queue, st, crowd.params))(s)
    assert np.asarray(ra.observed).sum() > 0  # some trials do see pedestrians
    np.testing.assert_allclose(rb.u[~done], ra.u[~done], atol=1e-4)
    np.testing.assert_allclose(b.robot, a.robot, atol=1e-4)
    np.testing.assert_allclose(b.crowd.positions, a.crowd.positions, atol=1e-4)
    np.testing.assert_allclose(rb.info.cost[~done], ra.info.cost[~done], rtol=1e-4)
    assert np.all(np.asarray(rb.info.iterations)[done] == 0)
    assert np.all(np.asarray(ra.info.iterations)[done] > 0)  # per trial, they are solved
    np.testing.assert_array_equal(b.robot[done], s.robot[done])
    with pytest.raises(ValueError, match="lanes"):
        V.esn_mpc(ppn, esn, coupled=False, lanes=4)
    with pytest.raises(TypeError, match="esn_mpc: lanes must be an int"):
        V.esn_mpc(ppn, esn, lanes=2.7)  # not 2


SHARD_SCRIPT = textwrap.dedent("""
    import jax, numpy as np
    from zonojax.sim import crowds, env as E, evaluate as V
    from zonojax.sim.evaluate import _loop as L  # internals: the compile cache, sharding
    assert len(jax.devices()) == 2, jax.devices()
    cfg = E.EnvConfig(n_pedestrians=5, n_steps=8)
    crowd = V.CrowdModel("social_force", crowds.default_params("social_force"),
                         crowds.get_model("social_force").step)
    pl = V.social_force_robot()
    a = V.run_trials(cfg, crowd, pl, jax.random.PRNGKey(2), 5, chunk=4, progress=False)
    n_sharded = L.last_sharding_devices()
    b = V.run_trials(cfg, crowd, pl, jax.random.PRNGKey(2), 5, chunk=4, progress=False,
                     devices=jax.devices()[:1])
    def plan_batch(carries, obs, keys, active):  # the batched path, through shard_map
        return jax.vmap(pl.plan)(carries, obs, keys)
    c = V.run_trials(cfg, crowd, pl._replace(name="batched", plan_batch=plan_batch),
                     jax.random.PRNGKey(2), 5, chunk=4, progress=False)
    assert a.n_devices == 2 and b.n_devices == 1 and c.n_devices == 2
    for other in (a, c):
        for x, y in zip(other.trajectory, b.trajectory):
            np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=1e-5, atol=1e-5)
        for x, y in zip(other.metrics, b.metrics):
            np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=1e-5, atol=1e-5)
    print("SHARDED_OK", n_sharded)
""")


def test_sharded_equals_unsharded():
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2",
               JAX_PLATFORMS="cpu")
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env["PYTHONPATH"] = root + os.pathsep + env.get("PYTHONPATH", "")
    out = subprocess.run([sys.executable, "-c", SHARD_SCRIPT], env=env, capture_output=True,
                         text=True, timeout=300, check=False)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "SHARDED_OK 2" in out.stdout


def test_navigate_cli_json_and_figures(tmp_path):
    from zonojax.cli import main

    js, out = tmp_path / "r.json", tmp_path / "figs"
    rc = main(["navigate", "--planners", "social_force_robot", "--crowd", "constant_velocity",
               "--pedestrians", "0", "3", "--trials", "2", "--steps", "10", "--chunk", "5",
               "--timing-steps", "2", "--json", str(js), "--out", str(out), "--no-gif",
               "--quiet"])
    assert rc == 0
    res = json.loads(js.read_text())["results"]
    assert [(e["pedestrians"], e["crowd"]) for e in res] == [(0, "constant_velocity"),
                                                            (3, "constant_velocity")]
    for e in res:
        for k in ("trials", "success_rate", "collision_rate", "robot_caused_collision_rate",
                  "min_distance_median", "steps_to_goal_median", "solve_hz_median"):
            assert k in e
        assert e["solve_hz_median"] > 0
    assert (out / "results.png").stat().st_size > 0 and (out / "frames.png").stat().st_size > 0
    config = json.loads(js.read_text())["config"]
    # the default: hard rows that keep d; --paper-constraints: the authors' softened rows
    assert config["ped_penalty"] is None and config["plan_distance"] == 0.5
    assert not config["paper_constraints"]


def test_navigate_cli_bad_input():
    from zonojax.cli import main

    assert main(["navigate", "--trials", "0"]) == 2
    assert main(["navigate", "--ped-penalty", "0"]) == 2
    assert main(["navigate", "--ped-penalty", "10", "--hard-constraints"]) == 2
    assert main(["navigate", "--safety-distance", "-1"]) == 2
    assert main(["navigate", "--speed-inflation", "-0.1"]) == 2
    assert main(["navigate", "--speed-inflation", "nan"]) == 2


@pytest.mark.slow
def test_esn_mpc_closed_loop_without_pedestrians_reaches_goal():
    """The paper's planner with the shipped UNIV weights, warm-started step to step; also the
    decoupled baseline's network surgery pins PPN's outputs to those at the fixed dp."""
    from zonojax.models import load_pretrained, ppn_predict
    from zonojax.sim.evaluate import _mpc as VM

    ppn, esn = load_pretrained("ppn", "univ"), load_pretrained("esn", "univ")
    dp = jnp.array([0.3, 0.1])
    frozen = VM._freeze_enxt(ppn, dp)
    past = jnp.stack([jnp.linspace(-2.0, 0.0, 8), jnp.linspace(1.0, 0.0, 8)], -1)
    ref, _ = ppn_predict(ppn, past, dp, jnp.zeros(16))
    moved, _ = ppn_predict(ppn, past, jnp.array([-0.2, 0.4]), jnp.zeros(16))
    assert not np.allclose(moved.center, ref.center, atol=1e-4)  # PPN does react to dp
    for other in (jnp.zeros(2), jnp.array([-0.2, 0.4])):
        got, _ = ppn_predict(frozen, past, other, jnp.zeros(16))
        assert np.allclose(got.center, ref.center, atol=1e-5)
        assert np.allclose(got.generators, ref.generators, atol=1e-5)
    cfg = E.EnvConfig(n_pedestrians=0, n_steps=30, goal=(2.0, 5.0), start_y=(4.5, 5.5),
                      start_speed=0.3)
    planner = V.esn_mpc(ppn, esn, capacity=1)
    r = V.run_trials(cfg, _social_force_crowd(), planner, jax.random.PRNGKey(0), 1, chunk=30,
                     progress=False)
    assert np.all(r.metrics.success), r.trajectory.robot[:, -1]
    assert np.all(np.isfinite(r.trajectory.robot))


# ---------------------------------------------------------------- argument checks (cheap)
def test_esn_mpc_cost_weights_are_checked_and_reach_its_problems():
    """``esn_mpc``'s cost weights: checked up front, and every problem it builds (one
    trial's, or a step's batch) carries them, one per problem (traced problem data)."""
    import types

    from zonojax import mpc
    from zonojax.sim.evaluate import _mpc as VM

    ppn, esn = mpc.demo_params()
    for bad, exc in (({"w_pos": -1.0}, ValueError), ({"w_heading": math.nan}, ValueError),
                     ({"v_terminal": "0"}, TypeError)):
        with pytest.raises(exc, match=f"esn_mpc: {next(iter(bad))} must be a finite number"):
            V.esn_mpc(ppn, esn, **bad)
    V.esn_mpc(ppn, esn, w_pos=6.0, w_heading=0.0, v_terminal=-0.1)
    obs = types.SimpleNamespace(robot=jnp.zeros((5, 4)), goal=jnp.ones((5, 2)),
                                ped_histories=jnp.zeros((5, 3, 8, 2)),
                                ped_mask=jnp.ones((5, 3), bool))
    default = VM.observation_problem(obs, ppn, esn)
    moved = VM.observation_problem(obs, ppn, esn, w_pos=6.0, v_terminal=-0.1)
    for name, value in mpc.COST_WEIGHTS.items():
        np.testing.assert_array_equal(getattr(default, name), np.full(5, value, np.float32))
    np.testing.assert_array_equal(moved.w_pos, np.full(5, 6.0, np.float32))
    np.testing.assert_array_equal(moved.w_heading, np.ones(5, np.float32))
    np.testing.assert_allclose(moved.v_terminal, np.full(5, -0.1), rtol=1e-6)


def _tiny_traj(status):
    t = len(status)
    return M.Trajectory(robot=jnp.zeros((t + 1, 4)), u=jnp.zeros((t, 2)),
                        ped_positions=jnp.full((t + 1, 1, 2), 3.0),
                        ped_valid=jnp.ones((t + 1, 1), bool), observed=jnp.zeros((t, 1), bool),
                        active=jnp.ones(t, bool), status=jnp.asarray(status, jnp.int32),
                        iterations=jnp.ones(t, jnp.int32), violation=jnp.zeros(t),
                        cost=jnp.zeros(t), goal=jnp.array([10.0, 0.0]))


def test_out_of_range_status_codes_are_counted_apart():
    m = M.trial_metrics(_tiny_traj([-1, 0, 9, 1, 7]))
    assert np.asarray(m.status_counts).tolist() == [1, 1, 0, 0, 0, 0, 0, 1]  # -1, 9 in none
    assert int(m.status_invalid) == 2
    b = M.batch_metrics(jax.tree.map(lambda x: jnp.stack([x, x]), _tiny_traj([-1, 0, 9, 1, 7])))
    s = M.summarize(jax.device_get(b))
    assert s["status_counts"][0] == 2 and s["status_invalid"] == 4


def test_summarize_argument_checks():
    one = M.trial_metrics(_tiny_traj([0, 0, 0]))
    with pytest.raises(ValueError, match="summarize: metrics needs a leading trial axis"):
        M.summarize(one)
    two = jax.tree.map(lambda x: jnp.stack([x, x]), one)
    with pytest.raises(ValueError, match=r"summarize: solve_time_s must have shape \(2,\)"):
        M.summarize(two, solve_time_s=[0.01, 0.02, 0.03])
    with pytest.raises(ValueError, match="solve_time_s must be positive finite"):
        M.summarize(two, solve_time_s=[-0.01, 0.02])
    with pytest.raises(ValueError, match="solve_time_s must be positive finite"):
        M.summarize(two, solve_time_s=[0.0, 0.02])
    s = M.summarize(two, solve_time_s=[np.nan, 0.02])  # NaN: a trial without a timed step
    assert s["solve_time_s"]["n"] == 1 and np.isclose(s["solve_hz"]["median"], 50.0)
    with pytest.raises(ValueError, match="trial_metrics: budget must be None or an integer"):
        M.trial_metrics(_tiny_traj([0, 0, 0]), budget=-1)


@pytest.mark.parametrize("kw,err,match", [
    ({"penalties": ()}, ValueError, "penalties must be a non-empty"),
    ({"penalties": (10.0, -1.0)}, ValueError, r"penalties\[1\]"),
    ({"penalties": 10.0}, TypeError, "penalties must be a non-empty sequence"),
    ({"newton_steps": 0}, ValueError, "newton_steps must be an int >= 1"),
    ({"horizon": 0}, ValueError, "horizon must be an int >= 1"),
    ({"horizon": -2}, ValueError, "horizon must be an int >= 1"),
    ({"horizon": 4.0}, TypeError, "horizon must be an int"),
    ({"radius": -0.1}, ValueError, "radius"),
    ({"w_pos": float("nan")}, ValueError, "w_pos"),
    ({"damping": -1.0}, ValueError, "damping"),
    ({"tol_feas": -1.0}, ValueError, "tol_feas"),
    ({"v_terminal": float("inf")}, ValueError, "v_terminal"),
    ({"lip": "digit"}, TypeError, "lip must be None or a LIPParams"),
])
def test_cv_mpc_config_is_validated(kw, err, match):
    with pytest.raises(err, match="CVMPCConfig: " + match):
        V.CVMPCConfig(**kw)
    assert V.CVMPCConfig(penalties=[1, 10]).penalties == (1.0, 10.0)


@pytest.mark.parametrize("make", [lambda c: V.social_force_robot(capacity=c),
                                  lambda c: V.lip_mpc_cv(capacity=c)])
def test_planner_capacity_is_checked(make):
    with pytest.raises(ValueError, match="capacity must be an int >= 0, got -1"):
        make(-1)
    with pytest.raises(TypeError, match="capacity must be an int"):
        make(2.7)
    assert make(None).capacity is None and make(3).capacity == 3


@pytest.mark.parametrize("kw,err,match", [
    ({"devices": []}, ValueError, "devices must be None"),
    ({"n_trials": 2.0}, TypeError, "n_trials must be an int"),
    ({"n_trials": 0}, ValueError, "n_trials must be an int >= 1"),
    ({"chunk": 0}, ValueError, "chunk must be an int >= 1"),
    ({"budgets": [3, 3, 3]}, ValueError, r"budgets must have shape \(n_trials,\) = \(2,\)"),
    ({"budgets": [-1, 3]}, ValueError, "budgets must be integer step counts >= 0"),
    ({"budgets": [1.5, 3]}, ValueError, "budgets must be integer step counts >= 0"),
])
def test_run_trials_argument_checks(kw, err, match):
    args = {"n_trials": 2, "progress": False}
    args.update(kw)
    env = E.EnvConfig(n_pedestrians=3, n_steps=4)
    crowd = V.CrowdModel("constant_velocity", crowds.default_params("constant_velocity"),
                         crowds.get_model("constant_velocity").step)
    with pytest.raises(err, match="run_trials: " + match):
        V.run_trials(env, crowd, V.goal_tracker(), jax.random.PRNGKey(0), **args)


def test_solve_times_needs_recorded_observations():
    traj = jax.tree.map(lambda x: np.asarray(x)[None], _tiny_traj([0, 0, 0]))
    res = V.Result(traj, None, None, None, 0.0, 0.0, 1)  # run_trials without recording
    with pytest.raises(ValueError, match=r"record_observations=True"):
        V.solve_times(PLANNER, res)
    with pytest.raises(ValueError, match="solve_times: per_trial must be an int >= 1"):
        V.solve_times(PLANNER, res, per_trial=0)
    with pytest.raises(ValueError, match=r"time_planner: .*record_observations=True"):
        V.time_planner(PLANNER, None, None, [(0, 0)])
