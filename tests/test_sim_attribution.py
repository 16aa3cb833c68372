"""Collision attribution in the closed-loop metrics (zonojax.sim.metrics): first contact and
whether the robot caused it."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from zonojax.sim import metrics as M

D = 0.5  # safety distance
TOL = 1.0  # goal tolerance

_trial = jax.jit(M.trial_metrics, static_argnames=("goal_tolerance", "safety_distance"))


def _traj(robot_xy, peds, valid=None, goal=(100.0, 0.0)):
    """A Trajectory from robot positions ``(T + 1, 2)`` and pedestrians ``(T + 1, P, 2)``."""
    robot_xy = np.asarray(robot_xy, float)
    peds = np.asarray(peds, float)
    t, p = robot_xy.shape[0] - 1, peds.shape[1]
    robot = np.zeros((t + 1, 4))
    robot[:, :2] = robot_xy
    robot[:, 2] = 0.4
    valid = np.ones((t + 1, p), bool) if valid is None else np.asarray(valid, bool)
    return M.Trajectory(robot=robot, u=np.zeros((t, 2)), ped_positions=peds, ped_valid=valid,
                        observed=np.zeros((t, p), bool), active=np.ones(t, bool),
                        status=np.zeros(t, np.int32), iterations=np.ones(t, np.int32),
                        violation=np.zeros(t), cost=np.zeros(t), goal=np.asarray(goal, float))


def _metrics(traj, budget=None):
    return jax.device_get(_trial(jax.tree.map(jnp.asarray, traj), TOL, D, budget))


def _line(x0, v, t):
    """Positions ``(t + 1, 2)`` along x from ``x0`` at ``v`` m per step."""
    xy = np.zeros((t + 1, 2))
    xy[:, 0] = x0 + v * np.arange(t + 1)
    return xy


def _far(t, p=1):
    return np.full((t + 1, p, 2), 50.0)


def test_robot_walks_into_standing_pedestrian():
    t = 8
    peds = _far(t, 2)  # slot 0 far away, slot 1 stands at x = 2
    peds[:, 1] = [2.0, 0.0]
    m = _metrics(_traj(_line(0.0, 0.4, t), peds))
    # distances 2.0, 1.6, 1.2, 0.8, 0.4: first contact at state 4 with slot 1
    assert bool(m.collision) and bool(m.robot_caused_collision)
    assert int(m.first_contact_step) == 4 and int(m.first_contact_ped) == 1
    assert np.isclose(m.robot_closing, 0.4, atol=1e-6) and np.isclose(m.ped_closing, 0.0)
    assert m.first_contact_step.dtype == np.int32 and m.first_contact_ped.dtype == np.int32
    assert m.robot_caused_collision.dtype == np.bool_


def test_pedestrian_walks_into_standing_robot():
    t = 8
    peds = _line(2.0, -0.4, t)[:, None]
    m = _metrics(_traj(np.zeros((t + 1, 2)), peds))
    assert bool(m.collision) and not bool(m.robot_caused_collision)
    assert int(m.first_contact_step) == 4 and int(m.first_contact_ped) == 0
    assert np.isclose(m.robot_closing, 0.0) and np.isclose(m.ped_closing, 0.4, atol=1e-6)


@pytest.mark.parametrize("v_robot,v_ped,caused", [(0.2, 0.3, False), (0.3, 0.2, True)])
def test_both_moving_the_faster_one_caused_it(v_robot, v_ped, caused):
    t = 10
    peds = _line(3.1, -v_ped, t)[:, None]  # gap 3.1 - 0.5 t: first below 0.5 at t = 6
    m = _metrics(_traj(_line(0.0, v_robot, t), peds))
    assert bool(m.collision) and int(m.first_contact_step) == 6
    assert bool(m.robot_caused_collision) == caused
    assert np.isclose(m.robot_closing, v_robot, atol=1e-6)
    assert np.isclose(m.ped_closing, v_ped, atol=1e-6)


@pytest.mark.parametrize("x_ped,y0,vy,caused", [
    (1.75, 0.0, 0.45, True),  # crosses straight across the robot's path: no approach part
    (2.0, -0.75, 0.75, False),  # comes at the robot from ahead-right, faster along e
])
def test_only_the_approach_components_count(x_ped, y0, vy, caused):
    t = 6
    robot = _line(0.0, 0.4, t)  # at x = 1.2 at state 3, 1.6 at state 4
    peds = np.zeros((t + 1, 1, 2))
    peds[:, 0, 0] = x_ped
    peds[:, 0, 1] = y0 + vy * (np.arange(t + 1) - 3)
    m = _metrics(_traj(robot, peds))
    assert int(m.first_contact_step) == 4 and bool(m.robot_caused_collision) == caused
    e = np.array([x_ped - 1.2, y0]) / math.hypot(x_ped - 1.2, y0)  # robot -> ped at state 3
    assert np.isclose(m.robot_closing, 0.4 * e[0], atol=1e-6)
    assert np.isclose(m.ped_closing, -vy * e[1], atol=1e-6)


def test_contact_at_state_zero_is_not_robot_caused():
    t = 5
    peds = np.zeros((t + 1, 1, 2))
    peds[:, 0] = [0.2, 0.0]
    m = _metrics(_traj(_line(0.0, 0.4, t), peds))  # the robot even walks on through it
    assert bool(m.collision) and int(m.first_contact_step) == 0
    assert int(m.first_contact_ped) == 0 and not bool(m.robot_caused_collision)
    assert np.isnan(m.robot_closing) and np.isnan(m.ped_closing)


def test_appearing_pedestrian_is_not_robot_caused():
    t = 6
    peds = _far(t, 2)
    valid = np.ones((t + 1, 2), bool)
    valid[:3, 0] = False  # slot 0 appears at state 3, 0.1 m ahead of the robot
    peds[3:, 0] = [1.3, 0.0]
    m = _metrics(_traj(_line(0.0, 0.4, t), peds, valid))
    assert bool(m.collision) and int(m.first_contact_step) == 3
    assert int(m.first_contact_ped) == 0 and not bool(m.robot_caused_collision)
    assert np.isnan(m.robot_closing) and np.isnan(m.ped_closing)
    # a second pedestrian the robot walks into at the same state makes it robot-caused
    # ("for some pedestrian"), though the breakdown stays that of the closest, appeared one
    peds[:, 1] = [1.2, 0.4]  # 0.4 m from the robot at state 3, 0.57 m at state 2
    m = _metrics(_traj(_line(0.0, 0.4, t), peds, valid))
    assert int(m.first_contact_step) == 3 and int(m.first_contact_ped) == 0
    assert bool(m.robot_caused_collision)
    assert np.isnan(m.robot_closing) and np.isnan(m.ped_closing)


def test_contact_after_the_goal_is_not_counted():
    t = 12
    robot = np.minimum(_line(0.0, 0.4, t), 3.2)  # reaches x = 3.2 (within 1 m of 4) at 8
    robot[:, 1] = 0.0
    peds = _far(t)
    peds[10:, 0] = [3.3, 0.0]  # appears next to the robot after the goal
    m = _metrics(_traj(robot, peds, goal=(4.0, 0.0)))
    assert bool(m.success) and int(m.steps_to_goal) == 8
    assert not bool(m.collision) and int(m.first_contact_step) == -1
    assert int(m.first_contact_ped) == -1 and not bool(m.robot_caused_collision)
    assert np.isnan(m.robot_closing) and np.isnan(m.ped_closing)
    # likewise past a step budget: the contact of test 1 at state 4 is cut by budget 3
    peds = _far(t)
    peds[:, 0] = [2.0, 0.0]
    traj = _traj(_line(0.0, 0.4, t), peds)
    assert int(_metrics(traj).first_contact_step) == 4
    m = _metrics(traj, budget=3)
    assert not bool(m.collision) and int(m.first_contact_step) == -1
    assert not bool(m.robot_caused_collision)


def test_no_pedestrians_and_summarize():
    t = 4
    m = _metrics(_traj(_line(0.0, 0.4, t), _far(t, 2), np.zeros((t + 1, 2), bool)))
    assert not bool(m.collision) and int(m.first_contact_step) == -1
    assert int(m.first_contact_ped) == -1 and not bool(m.robot_caused_collision)
    m = _metrics(_traj(_line(0.0, 0.4, t), np.zeros((t + 1, 0, 2))))  # no slots at all
    assert not bool(m.collision) and int(m.first_contact_step) == -1
    assert int(m.first_contact_ped) == -1 and not bool(m.robot_caused_collision)
    assert np.isnan(m.robot_closing) and np.isnan(m.ped_closing)
    peds = _far(8)
    peds[:, 0] = [2.0, 0.0]
    hit = _metrics(_traj(_line(0.0, 0.4, 8), peds))
    two = jax.tree.map(lambda a, b: np.stack([a, b]), hit, hit._replace(
        robot_caused_collision=np.bool_(False)))
    assert M.summarize(two)["robot_caused_collision_rate"] == 0.5
    bad = two._replace(robot_closing=np.zeros((2, 3)))
    with pytest.raises(ValueError, match=r"metrics.robot_closing must have shape \(2,\)"):
        M.summarize(bad)


def _recount(traj, i, tol, d, budget=None):
    """Plain-Python loops: (first_contact_step, first_contact_ped, robot_caused,
    robot_closing, ped_closing) of trial ``i``."""
    robot = np.asarray(traj.robot[i], np.float32).astype(float)[:, :2]
    peds = np.asarray(traj.ped_positions[i], np.float32).astype(float)
    valid = np.asarray(traj.ped_valid[i])
    goal = np.asarray(traj.goal[i], np.float32).astype(float)
    n_t = robot.shape[0] - 1 if budget is None else min(budget, robot.shape[0] - 1)
    end = n_t
    for t in range(1, n_t + 1):
        if math.hypot(*(robot[t] - goal)) <= tol:
            end = t
            break
    for t in range(end + 1):
        close = [(math.hypot(*(peds[t, j] - robot[t])), j) for j in range(peds.shape[1])
                 if valid[t, j] and math.hypot(*(peds[t, j] - robot[t])) < d]
        if not close:
            continue
        jc = min(close)[1]  # the closest; the lowest slot on a tie
        caused, rc_c, pc_c = False, math.nan, math.nan
        if t >= 1:
            for _, j in close:
                if not valid[t - 1, j]:
                    continue
                e = peds[t - 1, j] - robot[t - 1]
                n = math.hypot(*e)
                e = e / n if n > 0 else np.zeros(2)
                rc = float(np.dot(robot[t] - robot[t - 1], e))
                pc = float(np.dot(peds[t, j] - peds[t - 1, j], -e))
                caused = caused or (rc > 0 and rc > pc)
                if j == jc:
                    rc_c, pc_c = rc, pc
        return t, jc, caused, rc_c, pc_c
    return -1, -1, False, math.nan, math.nan


def _random_trajectories(rng, b=40, t=30, p=6):
    robot = np.zeros((b, t + 1, 4))
    goal = rng.uniform(-1.0, 1.0, (b, 2)) + np.array([4.0, 0.0])
    heading = goal / np.linalg.norm(goal, axis=-1, keepdims=True)
    speed = rng.uniform(0.0, 0.35, (b, 1, 1))
    steps = speed * heading[:, None, :] + rng.normal(0.0, 0.15, (b, t, 2))
    robot[:, 1:, :2] = np.cumsum(steps, axis=1)
    robot[:, :, 2] = rng.uniform(0.0, 0.5, (b, t + 1))
    start = rng.uniform([-1.0, -2.0], [6.0, 2.0], (b, 1, p, 2))
    walk = np.cumsum(rng.normal(0.0, 0.25, (b, t, p, 2)), axis=1)
    peds = np.concatenate([start, start + walk], axis=1)
    valid = rng.random((b, t + 1, p)) < 0.85
    valid[:, :, -1] = False  # an empty slot
    peds[:, :, -1] = robot[:, :, :2]  # whose placeholder sits on the robot
    return M.Trajectory(robot=robot, u=np.zeros((b, t, 2)), ped_positions=peds,
                        ped_valid=valid, observed=np.zeros((b, t, p), bool),
                        active=np.ones((b, t), bool), status=np.zeros((b, t), np.int32),
                        iterations=np.ones((b, t), np.int32), violation=np.zeros((b, t)),
                        cost=np.zeros((b, t)), goal=goal)


@pytest.mark.parametrize("with_budgets", [False, True])
def test_random_trajectories_agree_with_python_recount(with_budgets):
    rng = np.random.default_rng(7)
    traj = _random_trajectories(rng)
    b, t = traj.u.shape[:2]
    budgets = rng.integers(0, t + 1, b) if with_budgets else None
    m = jax.device_get(M.batch_metrics(
        jax.tree.map(jnp.asarray, traj), TOL, D,
        None if budgets is None else jnp.asarray(budgets, jnp.int32)))
    ref = [_recount(traj, i, TOL, D, None if budgets is None else int(budgets[i]))
           for i in range(b)]
    for i, (tc, jc, caused, rc, pc) in enumerate(ref):
        assert int(m.first_contact_step[i]) == tc, i
        assert int(m.first_contact_ped[i]) == jc, i
        assert bool(m.collision[i]) == (tc >= 0), i
        assert bool(m.robot_caused_collision[i]) == caused, i
        assert np.isclose(m.robot_closing[i], rc, atol=1e-5, equal_nan=True), i
        assert np.isclose(m.ped_closing[i], pc, atol=1e-5, equal_nan=True), i
    caused = np.array([r[2] for r in ref])
    s = M.summarize(m)
    assert np.isclose(s["robot_caused_collision_rate"], caused.mean())
    # the draw exercises every case
    tcs = np.array([r[0] for r in ref])
    assert np.sum(tcs >= 0) >= 10 and 0 < caused.sum() < np.sum(tcs >= 0)
    assert np.any(np.isfinite([r[3] for r in ref])) and np.any(np.asarray(m.success))
    assert np.any((tcs >= 1) & np.isnan([r[3] for r in ref]))  # contact with an appeared one


def test_coincident_positions_give_no_nan():
    t = 6
    robot = _line(0.0, 0.4, t)
    peds = np.zeros((t + 1, 2, 2))
    peds[:, 0] = [2.0, 0.0]  # the robot walks into slot 0 at state 4
    peds[:, 1] = robot  # slot 1: a placeholder on the robot, valid only at state 4
    valid = np.ones((t + 1, 2), bool)
    valid[:, 1] = False
    valid[4, 1] = True
    traj = jax.tree.map(jnp.asarray, _traj(robot, peds, valid))
    m = jax.device_get(_trial(traj, TOL, D))
    assert int(m.first_contact_step) == 4 and int(m.first_contact_ped) == 1  # at 0 m
    assert bool(m.robot_caused_collision)  # by slot 0
    assert np.isnan(m.robot_closing)  # slot 1 appeared
    # at state 0 the robot and a pedestrian coincide: the guarded direction is e = 0
    peds = np.zeros((t + 1, 1, 2))
    m = jax.device_get(_trial(jax.tree.map(jnp.asarray, _traj(np.zeros((t + 1, 2)), peds)),
                              TOL, D))
    assert int(m.first_contact_step) == 0 and not bool(m.robot_caused_collision)
    # no NaN gradient through the zero-distance direction (slot 1 sits on the robot at 3)

    def closing(robot_state):
        return _trial(traj._replace(robot=robot_state, ped_valid=traj.ped_valid.at[4, 1].set(
            False)), TOL, D).robot_closing

    assert np.isclose(closing(traj.robot), 0.4, atol=1e-6)
    g = jax.jit(jax.grad(closing))(traj.robot)
    assert np.all(np.isfinite(np.asarray(g)))
    assert np.isclose(float(jnp.sum(g[4, :2])), 1.0, atol=1e-5)  # d/dp_robot(t) of rc = e
