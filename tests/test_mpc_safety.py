"""ESN-MPC with Definition 1's safety distance (MPCConfig.safety_distance): returned plans
re-checked against the predicted zonotopes with zonojax.zonotope and a brute-force polygon
distance, the recovery plan against braking straight ahead, statuses that mean what they
say, and a closed loop in which the robot walks around a pedestrian standing in its way."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from zonojax import mpc
from zonojax import zonotope as zt
from zonojax.mpc import _nlp as NLP
from zonojax.sim import crowds
from zonojax.sim import env as E
from zonojax.sim import evaluate as V

P = 10  # the MPC tests' slot count (tests/test_mpc_solver.py)
D = 0.5
CFG = mpc.MPCConfig(safety_distance=D)


def _standing(points):
    """Histories ``(n, 8, 2)`` of pedestrians standing at ``points``."""
    pts = np.asarray(points, float).reshape(-1, 2)
    return np.repeat(pts[:, None, :], 8, axis=1)


def _walking(points, vel):
    pts = np.asarray(points, float).reshape(-1, 2)
    v = np.asarray(vel, float).reshape(-1, 2)
    return pts[:, None, :] - v[:, None, :] * np.arange(7, -1, -1)[None, :, None]


def _polygon_distance(z, p):
    """Euclidean distance from ``p (2,)`` to the zonotope ``z`` (0 inside), by brute force
    over its polygon's edges (zonojax.zonotope.vertices)."""
    v = np.asarray(zt.vertices(z), float)
    if float(zt.margin(z, jnp.asarray(p))) <= 0.0:
        return 0.0
    best = np.inf
    for a, b in zip(v, np.roll(v, -1, axis=0)):
        ab = b - a
        t = np.clip(np.dot(p - a, ab) / max(np.dot(ab, ab), 1e-30), 0.0, 1.0)
        best = min(best, float(np.linalg.norm(p - (a + t * ab))))
    return best


def _problems(nets):
    pp, ep = nets
    rng = np.random.default_rng(11)
    out = []
    for _ in range(6):
        n = int(rng.integers(1, 6))
        cur = rng.uniform([1.0, -2.0], [5.0, 2.0], size=(n, 2))
        vel = rng.normal(0.0, 0.15, size=(n, 2))
        out.append(mpc.make_problem([0.0, 0.0, float(rng.uniform(0.0, 0.8)), 0.0], [8.0, 0.5],
                                    _walking(cur, vel), pp, ep, max_pedestrians=P))
    return out


def test_plans_keep_d_from_every_predicted_zonotope(demo_nets):
    """Every plan the solver calls feasible keeps its planned positions at least d from
    every point of each observed pedestrian's zonotope (brute-force polygon distance);
    ``solved`` plans also pass the stationarity test."""
    checked = 0
    statuses = []
    for prob in _problems(demo_nets):
        sol = mpc.solve(prob, CFG)
        status = int(sol.status)
        statuses.append(status)
        assert np.all(np.isfinite(np.asarray(sol.u)))
        if status not in (mpc.SOLVED, mpc.FEASIBLE, mpc.STALLED):
            continue
        if status == mpc.SOLVED:
            assert float(sol.stats.stationarity) <= CFG.tol_opt
        assert float(sol.stats.max_violation) <= CFG.tol_feas
        geo = mpc.plan_geometry(prob, CFG, sol.u[0, 0])
        mask = np.asarray(NLP.make_context(prob, CFG).mask) > 0
        for k in np.flatnonzero(mask):
            for q in range(CFG.horizon):
                z = zt.Zonotope(geo.ped_center[k, q], geo.ped_gens[k, q])
                p = np.asarray(sol.x[q + 1, :2], float)
                assert float(zt.margin(z, jnp.asarray(p))) >= D - 1e-4
                assert _polygon_distance(z, p) >= D - 1e-4
                checked += 1
    assert checked >= 20, (checked, statuses)


def test_clearance_rows_are_zonotope_margins(demo_nets):
    """plan_margins' pedestrian rows are ``d - margin(Z^k_q, p_{q+1})`` exactly."""
    prob = _problems(demo_nets)[0]
    u = jnp.tile(jnp.asarray([[0.1, 0.05]]), (4, 1))
    m = mpc.plan_margins(prob, CFG, u)
    geo = mpc.plan_geometry(prob, CFG, u[0, 0])
    xs = mpc.rollout(CFG.lip, prob.x0, u)
    want = D - zt.margin(zt.Zonotope(geo.ped_center, geo.ped_gens), xs[None, 1:, :2])
    mask = np.asarray(prob.ped_mask)
    np.testing.assert_allclose(np.asarray(m.collision)[mask], np.asarray(want)[mask],
                               atol=1e-5)


def test_speed_inflation_adds_each_pedestrians_speed(demo_nets):
    """``speed_inflation`` raises pedestrian k's rows by ``speed_inflation * v_k`` (``v_k``
    its last observed displacement over 0.4 s, recomputed here), and a returned feasible
    plan keeps that much more than d from the zonotopes (brute-force polygon distance)."""
    pp, ep = demo_nets
    tau = 0.2
    cfg = mpc.MPCConfig(safety_distance=D, speed_inflation=tau)
    step = np.array([[-0.6, 0.0], [0.0, 0.1], [0.0, 0.0]])  # m per 0.4 s: 1.5, 0.25, 0 m/s
    hist = _walking([[3.5, 1.2], [2.0, -1.5], [2.5, 2.0]], step)
    prob = mpc.make_problem([0.0, 0.0, 0.6, 0.0], [8.0, 0.0], hist, pp, ep, max_pedestrians=P)
    speed = np.linalg.norm(hist[:, -1] - hist[:, -2], axis=-1) / 0.4
    u = jnp.tile(jnp.asarray([[0.1, 0.0]]), (4, 1))
    extra = np.asarray(mpc.plan_margins(prob, cfg, u).collision)[:3] - np.asarray(
        mpc.plan_margins(prob, CFG, u).collision)[:3]
    np.testing.assert_allclose(extra, np.repeat(tau * speed[:, None], 4, axis=1), atol=1e-5)
    sol = mpc.solve(prob, cfg)
    assert int(sol.status) in (mpc.SOLVED, mpc.FEASIBLE, mpc.STALLED), mpc.STATUS_NAMES[
        int(sol.status)]
    geo = mpc.plan_geometry(prob, cfg, sol.u[0, 0])
    for k in range(3):
        for q in range(cfg.horizon):
            z = zt.Zonotope(geo.ped_center[k, q], geo.ped_gens[k, q])
            dist = _polygon_distance(z, np.asarray(sol.x[q + 1, :2], float))
            assert dist >= D + tau * speed[k] - 1e-4, (k, q, dist)


def _braking_clearance(prob):
    """Smallest predicted clearance of braking straight ahead (computed here, not with the
    solver's recovery code)."""
    lip = CFG.lip
    wt = lip.omega * lip.step_time
    v, us = float(prob.x0[2]), []
    for _ in range(CFG.horizon):
        uf = float(np.clip(np.cosh(wt) * v / (lip.omega * np.sinh(wt)), *lip.u_f_bounds))
        us.append([uf, 0.0])
        v = np.cosh(wt) * v - lip.omega * np.sinh(wt) * uf
    u = jnp.asarray(us)
    geo = mpc.plan_geometry(prob, CFG, u[0, 0])
    xs = mpc.rollout(lip, prob.x0, u)
    marg = zt.margin(zt.Zonotope(geo.ped_center, geo.ped_gens), xs[None, 1:, :2])
    return float(jnp.min(jnp.where(prob.ped_mask[:, None], marg, jnp.inf)))


def test_recovery_keeps_at_least_the_clearance_of_braking(demo_nets):
    """No plan can keep d (pedestrians standing within d of the robot, or walking into
    it): the status is RECOVERY and the plan's smallest clearance is at least braking's."""
    pp, ep = demo_nets
    cases = [
        mpc.make_problem([0.0, 0.0, 0.8, 0.0], [8.0, 0.0], _standing([[0.3, 0.0]]), pp, ep,
                         max_pedestrians=P),
        mpc.make_problem([0.0, 0.0, 0.5, 0.0], [8.0, 0.0], _standing([[0.2, 0.25], [0.2, -0.25]]),
                         pp, ep, max_pedestrians=P),
        mpc.make_problem([0.0, 0.0, 1.0, 0.0], [8.0, 0.0],
                         _walking([[0.6, 0.1], [0.5, -0.3]], [[-0.45, 0.0], [-0.3, 0.1]]),
                         pp, ep, max_pedestrians=P),
    ]
    for prob in cases:
        sol = mpc.solve(prob, CFG)
        assert int(sol.status) == mpc.RECOVERY, mpc.STATUS_NAMES[int(sol.status)]
        geo = mpc.plan_geometry(prob, CFG, sol.u[0, 0])
        marg = zt.margin(zt.Zonotope(geo.ped_center, geo.ped_gens), sol.x[None, 1:, :2])
        got = float(jnp.min(jnp.where(prob.ped_mask[:, None], marg, jnp.inf)))
        assert got >= _braking_clearance(prob) - 1e-6
        assert got < D  # it is a recovery: d is not kept
        assert np.all(np.isfinite(np.asarray(sol.u)))


def test_batched_and_vmapped_safe_solves_agree_and_have_no_nan(demo_nets, trace_count):
    probs = _problems(demo_nets)[:4]
    batch = mpc.stack_problems(probs)
    sols = mpc.solve_batch(batch, CFG)
    assert np.all(np.isfinite(np.asarray(sols.u)))
    keeps = (mpc.SOLVED, mpc.FEASIBLE, mpc.STALLED)
    for i, prob in enumerate(probs):
        one = mpc.solve(prob, CFG)
        # the batched kernels reassociate sums: a plan can stop as solved in one program and
        # one iteration short of the stationarity test (stalled) in the other
        assert (int(one.status) in keeps) == (int(sols.status[i]) in keeps)
        np.testing.assert_allclose(np.asarray(one.u[:2, 0]), np.asarray(sols.u[i, :2, 0]),
                                   atol=5e-3)
    empty = mpc.make_problem([0.0, 0.0, 0.3, 0.0], [5.0, 0.0], np.zeros((0, 8, 2)), *demo_nets,
                             max_pedestrians=P)
    before = trace_count()
    mpc.solve(empty, CFG)
    assert trace_count() == before  # a different crowd size, same program


def test_statuses_are_named_and_solved_means_stationary(demo_nets):
    assert mpc.STATUS_NAMES[mpc.STALLED] == "stalled"
    assert mpc.STATUS_NAMES[mpc.RECOVERY] == "recovery"
    assert len(set(mpc.STATUS_NAMES.values())) == len(mpc.STATUS_NAMES)
    pp, ep = demo_nets
    prob = mpc.make_problem([0.0, 0.0, 0.3, 0.0], [0.6, 0.1], np.zeros((0, 8, 2)), pp, ep,
                            max_pedestrians=P)
    sol = mpc.solve(prob, CFG)
    assert int(sol.status) == mpc.SOLVED
    assert float(sol.stats.stationarity) <= CFG.tol_opt and bool(sol.stats.converged)


def test_config_checks_safety_distance():
    for bad, exc in ((-0.1, ValueError), (float("nan"), ValueError), ("0.5", TypeError),
                     (True, TypeError)):
        with pytest.raises(exc, match="safety_distance"):
            mpc.MPCConfig(safety_distance=bad)
    assert mpc.MPCConfig().safety_distance is None  # the paper's rows by default


@pytest.fixture(scope="module")
def standing_run():
    """Closed loop, shipped weights: a pedestrian stands on the straight line to the goal."""
    env = E.EnvConfig(n_pedestrians=1, n_steps=40, goal=(8.0, 5.0))
    sc = E.Scenario(
        robot=jnp.asarray([[0.0, 5.0, 0.0, 0.0]]),
        robot_history=jnp.full((1, 8, 2), jnp.asarray([0.0, 5.0])),
        goal=jnp.asarray([[8.0, 5.0]]),
        ped_histories=jnp.asarray(_standing([[4.0, 5.05]]))[None],
        ped_velocities=jnp.zeros((1, 1, 2)),
        ped_goals=jnp.asarray([[[4.0, 5.05]]]),
        ped_mask=jnp.ones((1, 1), bool))
    crowd = V.CrowdModel("constant_velocity", crowds.default_params("constant_velocity"),
                         crowds.get_model("constant_velocity").step, wrap=False)
    planner = V.make_planner("esn_mpc", "univ", capacity=P)
    res = V.run_trials(env, crowd, planner, scenarios=sc, progress=False,
                       record_observations=True)
    return planner, res


def test_robot_walks_around_a_standing_pedestrian(standing_run):
    """The robot reaches the goal without coming closer than d to the standing pedestrian."""
    _, res = standing_run
    m = res.metrics
    assert bool(m.success[0])
    assert not bool(m.collision[0]) and float(m.min_distance[0]) >= D
    ys = np.asarray(res.trajectory.robot[0, :, 1])
    assert np.max(np.abs(ys - 5.0)) > 0.3  # it went around, not through


def _head_on_run():
    """Closed loop, shipped weights: a pedestrian walks at 1 m/s straight at the robot
    (constant velocity, it does not react); the same environment as ``standing_run``."""
    env = E.EnvConfig(n_pedestrians=1, n_steps=40, goal=(8.0, 5.0))
    back = np.arange(-7, 1)[:, None] * 0.4  # s, the 8 past frames
    sc = E.Scenario(
        robot=jnp.asarray([[0.0, 5.0, 1.0, 0.0]]),
        robot_history=jnp.asarray(np.array([0.0, 5.0]) + back * [1.0, 0.0])[None],
        goal=jnp.asarray([[8.0, 5.0]]),
        ped_histories=jnp.asarray(np.array([5.0, 5.0]) + back * [-1.0, 0.0])[None, None],
        ped_velocities=jnp.asarray([[[-1.0, 0.0]]]),
        ped_goals=jnp.asarray([[[-20.0, 5.0]]]),
        ped_mask=jnp.ones((1, 1), bool))
    crowd = V.CrowdModel("constant_velocity", crowds.default_params("constant_velocity"),
                         crowds.get_model("constant_velocity").step, wrap=False)
    planner = V.make_planner("esn_mpc", "univ", capacity=P)
    # recorded like standing_run: the same program, compiled once
    return V.run_trials(env, crowd, planner, scenarios=sc, progress=False,
                        record_observations=True)


def test_robot_steps_aside_from_a_pedestrian_walking_at_it():
    """A pedestrian walks at 1 m/s straight at the robot and does not react: once it is
    close no plan keeps d, and the recovery plan (turn aside, then walk on) takes the robot
    past it at more than d, instead of backing off until it is walked into."""
    m = _head_on_run().metrics
    assert bool(m.success[0]) and not bool(m.collision[0])
    assert float(m.min_distance[0]) >= D
    assert int(np.asarray(m.status_counts)[0, mpc.RECOVERY]) > 0  # it was a recovery


def test_config_checks_recovery_horizon():
    for bad, exc in ((-1, ValueError), (2.0, TypeError), (True, TypeError)):
        with pytest.raises(exc, match="recovery_horizon"):
            mpc.MPCConfig(recovery_horizon=bad)
    assert mpc.MPCConfig().recovery_horizon == 0  # the MPC horizon


def test_prediction_containment_matches_the_planners_own_zonotopes(standing_run):
    """The closed-loop containment check recomputes PPN's first zonotope from the recorded
    observation and applied u_f0; it equals the zonotope of a fresh solve (planner.draw) on
    the same observation and warm start, and its margins are zonojax.zonotope's."""
    from zonojax.models import load_pretrained
    from zonojax.sim.evaluate import esn_mpc_config

    planner, res = standing_run
    cfg = esn_mpc_config()
    ppn, esn = load_pretrained("ppn", "univ"), load_pretrained("esn", "univ")
    cont = V.prediction_containment(res, ppn, esn, cfg)
    tr = res.trajectory
    assert cont["n"] == int(np.sum(np.asarray(res.observations.ped_mask)
                                   & np.asarray(tr.active)[:, :, None]))
    for t in (1, 5, 10):  # (at t = 0 the pedestrian is just beyond the 4 m sensing radius)
        carry, obs = (jax.tree.map(lambda a, t=t: jnp.asarray(a[0, t]), tree)
                      for tree in (res.carries, res.observations))
        _, peds, _ = jax.jit(planner.draw)(carry, obs, jax.random.PRNGKey(0))
        z = zt.Zonotope(peds.center[0, 0], peds.generators[0, 0])
        want = float(zt.margin(z, jnp.asarray(tr.ped_positions[0, t + 1, 0])))
        assert abs(float(cont["margin"][0, t, 0]) - want) < 1e-4
    assert 0.0 <= cont["miss_rate"] <= 1.0 and cont["miss_rate_inflated"] <= cont["miss_rate"]
    # no collision here, so no first contact; the breakdown counts nothing
    rows = V.first_contacts(res, cont)
    assert rows == [] and V.contact_breakdown(rows, mpc.STATUS_NAMES)["contacts"] == 0


def test_prediction_containment_without_pedestrian_slots():
    """A crowd of zero slots (``navigate --pedestrians 0``) counts nothing, without
    evaluating any network."""
    from types import SimpleNamespace


    t, k = 5, 3
    traj = SimpleNamespace(ped_positions=np.zeros((1, t + 1, 0, 2)),
                           ped_valid=np.zeros((1, t + 1, 0), bool), u=np.zeros((1, t, 2)),
                           active=np.ones((1, t), bool))
    obs = SimpleNamespace(ped_mask=np.zeros((1, t, k), bool),
                          ped_index=np.zeros((1, t, k), np.int32))
    res = SimpleNamespace(observations=obs, trajectory=traj)
    cont = V.prediction_containment(res, None, None, CFG)
    assert cont["n"] == 0 and cont["counted"].shape == (1, t, k)
    assert not cont["counted"].any() and np.isnan(cont["miss_rate"])


def test_first_contact_anatomy_on_hand_made_trajectories():
    """Speeds, bearing and recovery run of first contacts against hand-computed values: a
    standing robot facing +x met head-on by a pedestrian (bearing 0), and one facing +y
    reached by a pedestrian from behind on its left (+135 degrees)."""
    from types import SimpleNamespace


    robot = np.zeros((2, 4, 4))
    robot[1, :, 3] = np.pi / 2
    robot[1, :, 1] = [0.0, 0.0, 0.0, 0.1]  # the second robot creeps 0.1 m in its last step
    peds = np.zeros((2, 4, 1, 2))
    peds[0, :, 0, 0] = [2.4, 1.6, 0.8, 0.2]
    peds[1, :, 0] = [[-2.0, -2.0], [-1.5, -1.5], [-1.0, -1.0], [-0.3, -0.3]]
    status = np.array([[mpc.SOLVED, mpc.RECOVERY, mpc.RECOVERY],
                       [mpc.RECOVERY, mpc.SOLVED, mpc.RECOVERY]])
    traj = SimpleNamespace(robot=robot, ped_positions=peds, status=status,
                           observed=np.ones((2, 3, 1), bool))
    metrics = SimpleNamespace(collision=np.array([True, True]),
                              first_contact_step=np.array([3, 3]),
                              first_contact_ped=np.array([0, 0]),
                              robot_caused_collision=np.array([False, False]))
    rows = V.first_contacts(SimpleNamespace(trajectory=traj, metrics=metrics,
                                             observations=None))
    a, b = rows
    assert a["ped_speed"] == pytest.approx(0.6 / 0.4) and a["robot_speed"] == 0.0
    assert a["bearing_deg"] == pytest.approx(0.0, abs=1e-9) and a["recovery_steps"] == 2
    assert b["ped_speed"] == pytest.approx(np.hypot(0.7, 0.7) / 0.4)
    assert b["robot_speed"] == pytest.approx(0.1 / 0.4)
    assert b["bearing_deg"] == pytest.approx(135.0) and b["recovery_steps"] == 1
    out = V.contact_breakdown(rows, mpc.STATUS_NAMES)
    assert (out["from_ahead"], out["from_side"], out["from_behind"]) == (1, 0, 1)
    assert out["ped_speed_median"] == pytest.approx((0.6 + np.hypot(0.7, 0.7)) / 2 / 0.4)
    # a pedestrian that wrapped at the arena edge onto the robot has no walking speed
    peds[0, 3, 0] = [0.2, 0.0]
    peds[0, 2, 0] = [13.0, 0.0]
    wrapped = V.first_contacts(SimpleNamespace(trajectory=traj, metrics=metrics,
                                               observations=None))
    assert wrapped[0]["ped_speed"] is None
    assert V.contact_breakdown(wrapped, mpc.STATUS_NAMES)["ped_speed_median"] == \
        pytest.approx(np.hypot(0.7, 0.7) / 0.4)
    assert out["recovery_steps_median"] == 1.5 and out["status"] == {"recovery": 2}


def test_recovery_hysteresis_follows_the_previous_plan_within_its_margin(demo_nets):
    """With a warm start and no plan that keeps d (a pedestrian standing 0.3 m ahead),
    ``recovery_hysteresis = h`` returns the warm start's plan instead of the best candidate
    while its next step is the best's and its later steps lose at most h more clearance: a
    warm start that takes the recovery's own first step and then walks on into the
    pedestrian is returned with a huge h, and with a tiny h the plan chosen without
    hysteresis is."""
    pp, ep = demo_nets
    v0 = 0.8
    prob = mpc.make_problem([0.0, 0.0, v0, 0.0], [8.0, 0.0], _standing([[0.3, 0.0]]), pp, ep,
                            max_pedestrians=P)
    best = np.asarray(mpc.solve(prob, CFG).u)
    lip = CFG.lip
    wt = lip.omega * lip.step_time
    c, k = np.cosh(wt), lip.omega * np.sinh(wt)
    v, feet = c * v0 - k * float(best[0, 0]), []
    for _ in range(CFG.horizon - 1):  # then walk on towards 0.5 m/s, straight ahead
        feet.append(float(np.clip((c * v - 0.5) / k, *lip.u_f_bounds)))
        v = c * v - k * feet[-1]
    prev = jnp.asarray(np.concatenate([best[:1], [[f, 0.0] for f in feet]]), jnp.float32)
    warm = mpc.WarmStart(prev, mpc.zero_multipliers(prob, CFG))
    plain = mpc.solve(prob, CFG, warm_start=warm)
    assert int(plain.status) == mpc.RECOVERY
    np.testing.assert_array_equal(np.asarray(plain.u[0]), best[0])  # the same first step
    assert not np.allclose(np.asarray(plain.u), np.asarray(prev), atol=1e-3)
    huge = mpc.solve(prob, dataclasses.replace(CFG, recovery_hysteresis=100.0), warm_start=warm)
    assert int(huge.status) == mpc.RECOVERY
    np.testing.assert_array_equal(np.asarray(huge.u), np.asarray(prev))
    tiny = mpc.solve(prob, dataclasses.replace(CFG, recovery_hysteresis=1e-6), warm_start=warm)
    np.testing.assert_array_equal(np.asarray(tiny.u), np.asarray(plain.u))


def test_recovery_brings_a_speed_outside_the_bounds_back(demo_nets):
    """A least-violating plan may leave the robot up to 0.02 m/s outside the velocity
    bounds (the first step's slack), and a LIP speed beyond what one foot placement can
    recover grows without bound. From such speeds, with no plan that keeps d (a pedestrian
    standing 0.3 m ahead), the recovery plan's speeds are back within the bounds after one
    step where one step can reach them; from -0.479 m/s, which it cannot, the first step
    takes the most recovering foot placement (closed form computed here) and the speeds
    rise back into the bounds."""
    pp, ep = demo_nets
    lip = CFG.lip
    wt = lip.omega * lip.step_time
    c, k = np.cosh(wt), lip.omega * np.sinh(wt)
    cfg = dataclasses.replace(CFG, recovery_horizon=10)
    lo, hi = lip.v_bounds
    for v0 in (1.02, 1.05, -0.12, -0.479):
        prob = mpc.make_problem([0.0, 0.0, v0, 0.0], [8.0, 0.0], _standing([[0.3, 0.0]]), pp,
                                ep, max_pedestrians=P)
        sol = mpc.solve(prob, cfg)
        assert int(sol.status) == mpc.RECOVERY
        v = np.asarray(sol.x[1:, 2], float)
        slowest, fastest = c * v0 - k * lip.u_f_bounds[1], c * v0 - k * lip.u_f_bounds[0]
        if slowest <= hi and fastest >= lo:  # one step can reach the bounds
            assert np.all((v >= lo - 1e-3) & (v <= hi + 1e-3)), (v0, v)
        else:
            assert fastest < lo and v[0] == pytest.approx(fastest, abs=1e-4)
            assert np.all(np.diff(v) >= -1e-6) and v[-1] >= lo - 1e-3, (v0, v)


def test_recovery_observed_never_steps_towards_a_person_within_reach(demo_nets):
    """A standing robot (it can stay where it is) among one to three people 0.4-0.6 m
    away, walking at random: with ``recovery_observed`` every recovery's next step keeps or
    opens the distance to each observed person closer than d + 0.1 m (the robot's
    displacement projected onto the direction to that person, computed here, is <= 0);
    without it some recoveries step towards one of them. Every plan is finite."""
    with pytest.raises(TypeError, match="recovery_observed"):
        mpc.MPCConfig(recovery_observed=1)
    pp, ep = demo_nets
    rng = np.random.default_rng(5)
    cases = []
    for _ in range(16):
        n = int(rng.integers(1, 4))
        r, a = rng.uniform(0.4, 0.6, n), rng.uniform(-np.pi, np.pi, n)
        cur = np.stack([r * np.cos(a), r * np.sin(a)], -1)
        hist = _walking(cur, rng.normal(0.0, 0.25, (n, 2)))
        cases.append((cur, mpc.make_problem([0.0, 0.0, 0.0, 0.0], rng.uniform(-6, 6, 2), hist,
                                            pp, ep, max_pedestrians=P)))
    closing = {}
    for observed in (False, True):
        cfg = dataclasses.replace(CFG, recovery_horizon=10, recovery_observed=observed)
        worst = []
        for cur, prob in cases:
            sol = mpc.solve(prob, cfg)
            assert np.all(np.isfinite(np.asarray(sol.u)))
            if int(sol.status) != mpc.RECOVERY:
                continue
            step = np.asarray(sol.x[1, :2], float)
            dist = np.linalg.norm(cur, axis=1)
            worst.append(np.max(np.where(dist < D + 0.1, cur @ step / dist, -np.inf)))
        closing[observed] = np.asarray(worst)
    assert closing[True].size >= 8
    assert np.all(closing[True] <= 1e-6), closing[True]
    assert np.any(closing[False] > 1e-3), closing[False]
