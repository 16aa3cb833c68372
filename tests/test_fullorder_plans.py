"""ESN-MPC plans for the full-order robot: frame change and the closed-loop source."""

import warnings

import jax.numpy as jnp
import numpy as np
import pytest

from zonojax import lip
from zonojax.fullorder import to_start_frame


def test_start_frame_equals_rollout_from_origin():
    """The LIP is invariant under rigid motions: a rollout from any pose, moved to its start
    frame, is the same inputs' rollout from the origin at heading 0."""
    params = lip.LIPParams()
    rng = np.random.default_rng(0)
    us = jnp.asarray(rng.uniform(params.u_lower, params.u_upper, (6, 2)), jnp.float32)
    x0 = jnp.array([3.0, -2.0, 0.4, 2.5])
    moved = to_start_frame(np.asarray(lip.rollout(params, x0, us))[None])[0]
    ref = np.asarray(lip.rollout(params, jnp.array([0.0, 0.0, 0.4, 0.0]), us))
    np.testing.assert_allclose(moved, ref, atol=1e-5)


def test_start_frame_rejects_bad_shape():
    with pytest.raises(ValueError, match="trials, steps"):
        to_start_frame(np.zeros((5, 4)))


@pytest.mark.slow
@pytest.mark.xdist_group("fullorder_plans")  # with notebook 06 (test_notebooks.py: GROUPS)
def test_esn_mpc_plans_are_lip_trajectories_within_bounds():
    from zonojax.fullorder import esn_mpc_plans

    # notebook 06's small settings (ZONOJAX_SMALL): one compilation for both through the
    # suite's shared compilation cache
    trials, steps = 1, 10
    plans, res = esn_mpc_plans(trials, steps, pedestrians=15, v_max=0.6, progress=False)
    assert plans.shape == (trials, steps + 1, 4)
    np.testing.assert_allclose(plans[:, 0], 0.0, atol=1e-6)
    params = lip.LIPParams(v_bounds=(-0.1, 0.6))
    for i in range(trials):  # each step is a LIP step of the recorded input
        x = plans[i]
        for t in range(steps):
            want = lip.step(params, jnp.asarray(x[t]), res.trajectory.u[i, t])
            np.testing.assert_allclose(x[t + 1], want, atol=1e-4)
    assert plans[..., 2].max() <= 0.6 + 0.02 + 1e-5 and plans[..., 2].min() >= -0.12 - 1e-5


def test_pedestrians_move_with_the_plan():
    """A 'pedestrian' walking exactly on the navigation robot's states lands on the plan
    states as run_trials places them (start frame, then the robot's start pose), at the
    contact times; absent slots are NaN; positions are linear in between."""
    from zonojax.fullorder import pedestrians_on_trial

    params = lip.LIPParams()
    rng = np.random.default_rng(1)
    us = jnp.asarray(rng.uniform(params.u_lower, params.u_upper, (5, 2)), jnp.float32)
    robot = np.asarray(lip.rollout(params, jnp.array([2.0, -1.0, 0.3, 0.7]), us))
    local = to_start_frame(robot[None])[0]
    start = np.array([0.3, -0.2, 0.0, -0.4])  # the robot's initial CoM and heading
    c, s = np.cos(start[3]), np.sin(start[3])
    moved = np.stack(
        [
            c * local[:, 0] - s * local[:, 1] + start[0],
            s * local[:, 0] + c * local[:, 1] + start[1],
        ],
        -1,
    )
    peds = np.stack([robot[:, :2], robot[:, :2] + 1.0], 1)  # (T + 1, 2, 2)
    valid = np.ones((6, 2), bool)
    valid[3, 1] = False
    tj = np.concatenate([[0.0], 0.4 * (np.arange(1, 6) - 0.5)])
    out = pedestrians_on_trial(robot, peds, valid, start, tj)
    np.testing.assert_allclose(out[:, 0], moved, atol=1e-5)
    assert np.isnan(out[3, 1]).all() and np.isfinite(out[4, 1]).all()
    mid = pedestrians_on_trial(robot, peds, valid, start, [(tj[1] + tj[2]) / 2])
    np.testing.assert_allclose(mid[0, 0], (moved[1] + moved[2]) / 2, atol=1e-5)
    with pytest.raises(ValueError, match="ped_positions"):
        pedestrians_on_trial(robot, peds[:3], valid, start, tj)
    # run_trials' lead-in timing: state j due at 0.4 j + 0.2 s, held before that
    lead = 0.2 + 0.4 * np.arange(6)
    out = pedestrians_on_trial(robot, peds, valid, start, np.r_[0.0, lead], plan_t=lead)
    np.testing.assert_allclose(out[0, 0], moved[0], atol=1e-5)
    np.testing.assert_allclose(out[1:, 0], moved, atol=1e-5)
    with pytest.raises(ValueError, match="plan_t"):
        pedestrians_on_trial(robot, peds, valid, start, tj, plan_t=lead[:5])


def _one_trial(n=4, p=2):
    robot = np.zeros((n, 4))
    robot[:, 0] = np.arange(n) * 0.2
    peds = np.zeros((n, p, 2))
    return robot, peds, np.ones((n, p), bool)


@pytest.mark.parametrize(
    "change,match",
    [
        ({"start": np.zeros(3)}, r"start must have shape \(4,\)"),
        ({"start": np.zeros((1, 4))}, r"start must have shape \(4,\)"),
        ({"robot": np.zeros((4, 3))}, r"robot \(T\+1, 4\)"),
        ({"robot": np.zeros((1, 4)), "ped_positions": np.zeros((1, 2, 2)),
          "ped_valid": np.ones((1, 2), bool)}, r"T >= 1"),
        ({"ped_positions": np.zeros((4, 2))}, "ped_positions"),
        ({"times": np.zeros((2, 3))}, r"times must have shape \(F,\)"),
        ({"plan_t": [0.0, 0.4, 0.4, 1.2]}, "plan_t must be finite and strictly increasing"),
        ({"plan_t": [0.0, 0.8, 0.4, 1.2]}, "plan_t must be finite and strictly increasing"),
        ({"plan_t": [0.0, 0.4, np.nan, 1.2]}, "plan_t must be finite"),
        ({"step_time": 0.0}, "step_time"),
        ({"step_time": -0.4}, "step_time"),
    ],
)
def test_pedestrians_on_trial_rejects_bad_arguments(change, match):
    """A (3,) start used to fail with an IndexError, a non-increasing plan_t gave NaN
    positions with a RuntimeWarning."""
    from zonojax.fullorder import pedestrians_on_trial

    robot, peds, valid = _one_trial()
    args = {"robot": robot, "ped_positions": peds, "ped_valid": valid, "start": np.zeros(4),
            "times": np.linspace(0.0, 1.2, 5)}
    args.update(change)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a warning (division by zero) is not an answer
        with pytest.raises(ValueError, match="pedestrians_on_trial: .*" + match):
            pedestrians_on_trial(**args)


def test_pedestrians_on_trial_accepts_lists():
    from zonojax.fullorder import pedestrians_on_trial

    robot, peds, valid = _one_trial()
    ref = pedestrians_on_trial(robot, peds, valid, np.zeros(4), np.array([0.1, 0.5]))
    out = pedestrians_on_trial(robot.tolist(), peds.tolist(), valid.tolist(), [0, 0, 0, 0],
                               [0.1, 0.5], plan_t=[0.0, 0.2, 0.6, 1.0])
    np.testing.assert_allclose(out, ref)
