"""ALIP foot placement (closed form vs integration), controller jit/vmap, standing and walking."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from zonojax.fullorder import (
    ControllerConfig,
    TrialConfig,
    alip_placement,
    default_plans,
    make_sim,
    run_standing,
    run_trials,
    tracking_metrics,
)
from zonojax.lip import LIPParams

CFG = ControllerConfig()
W = math.sqrt(9.81 / CFG.com_height)


def _integrate(x, l, t, n=4000):
    """RK4 of the ALIP x' = l, l' = w^2 x (independent of the closed form)."""
    h = t / n
    f = lambda s: np.array([s[1], W**2 * s[0]])
    s = np.array([x, l], float)
    for _ in range(n):
        k1 = f(s)
        k2 = f(s + h / 2 * k1)
        k3 = f(s + h / 2 * k2)
        k4 = f(s + h * k3)
        s = s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return s


@pytest.mark.parametrize(
    "x,l,t_left,l_des", [(0.05, 0.3, 0.25, 0.5), (-0.1, 0.2, 0.4, 0.0), (0.02, -0.1, 0.1, 0.3)]
)
def test_alip_placement_matches_integration(x, l, t_left, l_des):
    p, x_T, l_T = alip_placement(
        CFG, jnp.float32(x), jnp.float32(l), jnp.float32(t_left), jnp.float32(l_des)
    )
    ref = _integrate(x, l, t_left)
    np.testing.assert_allclose([x_T, l_T], ref, rtol=1e-4, atol=1e-5)
    # placing the foot at p (relative to the CoM) gives l_des at the end of the next step
    end = _integrate(-float(p), float(l_T), CFG.step_time)
    assert end[1] == pytest.approx(l_des, abs=1e-4)


def test_alip_lateral_is_periodic():
    """Starting a left stance at x = -W/2 with l = l*, the step ends at x = -W/2, l = -l*."""
    ls = CFG.alip_lateral()
    end = _integrate(-CFG.step_width / 2, ls, CFG.step_time)
    np.testing.assert_allclose(end, [-CFG.step_width / 2, -ls], atol=1e-6)
    g = jax.grad(lambda v: alip_placement(CFG, 0.0, v, 0.2, 0.5)[0])(0.3)
    assert np.isfinite(g) and g > 0  # faster now -> foot placed further ahead of the CoM


@pytest.fixture(scope="module")
def sim():
    return make_sim()


@pytest.mark.slow
def test_stands_10_seconds(sim):
    r = run_standing(sim, 10.0)
    assert not r["fell"] and r["seconds"] >= 10.0 - 1e-6
    assert r["min_pelvis_height"] > 0.85 and r["max_tilt_rad"] < 0.1
    assert r["recompiles"] == 1


@pytest.mark.slow
def test_batched_walk_stays_upright_and_tracks(sim):
    """Two randomised worlds, 5 steps under the jitted, vmapped controller (C physics)."""
    plans = default_plans(jax.random.PRNGKey(0), 2, 5, v=0.3, max_turn=0.0, params=LIPParams())
    res = run_trials(
        sim, plans, jax.random.PRNGKey(1), TrialConfig(push_force=0.0), backend="c", progress=False
    )
    assert not res.fell.any()
    assert np.all(np.isfinite(res.trace))
    assert np.nanmin(res.trace[..., 5]) > 0.8  # pelvis height
    # it walked forward, roughly with the plan
    assert np.all(res.actual[:, -1, 0] - res.actual[:, 0, 0] > 0.15)
    m = tracking_metrics(res)
    assert m["fall_rate"] == 0.0 and m["position_rmse_m"] < 0.3 and m["heading_rmse_deg"] < 10
    # lead-in (default): plan state j is due at contact j + 1, t = 0.4 j + 0.2 s, and
    # actual[:, j] is the robot then (checked against the independently logged trace)
    assert res.plans.shape == res.actual.shape == (2, 6, 4)
    np.testing.assert_allclose(res.plan_t, 0.2 + 0.4 * np.arange(6), atol=1e-9)
    for b in range(2):
        for c in (1, 2):  # CoM x, y
            at = np.interp(res.plan_t, res.trace[b, :, 0], res.trace[b, :, c])
            np.testing.assert_allclose(res.actual[b, :, c - 1], at, atol=0.005)
    # the plans handed back are the input ones (no lead-in state), placed on the start CoM
    np.testing.assert_allclose(res.plans[:, 0, :2], res.trace[:, 0, 1:3], atol=1e-4)
    np.testing.assert_allclose(np.linalg.norm(np.diff(res.plans[..., :2], axis=1), axis=-1),
                               np.linalg.norm(np.diff(np.asarray(plans)[..., :2], axis=1),
                                              axis=-1), atol=1e-4)


def test_com_state_matches_mujoco_subtree():
    """Whole-body CoM position/velocity from xipos/cvel equals MuJoCo's subtree_com/linvel."""
    import mujoco

    from zonojax.fullorder import load_model
    from zonojax.fullorder._robot import com_state  # internals: the true CoM of the logs

    m = load_model()
    d = mujoco.MjData(m)
    d.qpos[2] = 1.5
    d.qvel[:] = np.random.default_rng(0).normal(0, 0.5, m.nv)
    mujoco.mj_forward(m, d)
    mujoco.mj_subtreeVel(m, d)
    with jax.default_device(jax.devices("cpu")[0]):
        c, v = com_state(jnp.asarray(m.body_mass), d.xipos, d.cvel, d.subtree_com)
    np.testing.assert_allclose(c, d.subtree_com[1], atol=1e-5)
    np.testing.assert_allclose(v, d.subtree_linvel[1], atol=1e-5)


def test_com_estimate_exact_at_standing_pose(sim):
    """The controller's CoM estimate (pelvis + fixed offset) is the whole-body CoM at the
    standing pose the trials start from (the offset used to come from qpos0, 3.8 cm off)."""
    import mujoco

    from zonojax.fullorder import measure

    d = mujoco.MjData(sim.model)
    d.qpos[:] = sim.qpos_stand
    mujoco.mj_forward(sim.model, d)
    com = measure(sim.setup, jnp.asarray(d.qpos), jnp.zeros(sim.model.nv))[2]
    np.testing.assert_allclose(com, d.subtree_com[1], atol=1e-5)


def test_alip_placement_height_argument():
    """``height`` replaces ``cfg.com_height`` in w; the default is the config's."""
    a = alip_placement(CFG, 0.05, 0.3, 0.25, 0.5)
    b = alip_placement(CFG, 0.05, 0.3, 0.25, 0.5, CFG.com_height)
    c = alip_placement(CFG, 0.05, 0.3, 0.25, 0.5, 1.0)
    np.testing.assert_allclose(np.array(a), np.array(b), rtol=1e-6)
    assert not np.allclose(np.array(a), np.array(c))


# --- argument checks (plain Python at construction / before any compilation) ---


@pytest.mark.parametrize(
    "kw,err,match",
    [
        ({"com_height": 0.0}, ValueError, "ControllerConfig: com_height"),
        ({"step_time": 0.0}, ValueError, "ControllerConfig: step_time"),
        ({"step_time": -0.4}, ValueError, "ControllerConfig: step_time"),
        ({"pelvis_height": float("nan")}, ValueError, "ControllerConfig: pelvis_height"),
        ({"max_step": 0.0}, ValueError, "ControllerConfig: max_step"),
        ({"step_width": -0.1}, ValueError, "ControllerConfig: step_width"),
        ({"swing_height": -0.01}, ValueError, "ControllerConfig: swing_height"),
        ({"stand_com_ahead": float("inf")}, ValueError, "ControllerConfig: stand_com_ahead"),
        ({"swing_xy_end": 0.0}, ValueError, "ControllerConfig: swing_xy_end"),
        ({"swing_z_end": 1.5}, ValueError, r"ControllerConfig: swing_z_end must be a phase"),
        ({"kp": (800.0, 400.0)}, ValueError, r"ControllerConfig: kp must hold 6 gains"),
        ({"kd": (1.0,) * 7}, ValueError, r"ControllerConfig: kd must hold 6 gains"),
        ({"kd_torso": (60.0, 60.0)}, ValueError, r"ControllerConfig: kd_torso must hold 3"),
        ({"kp": 800.0}, TypeError, r"ControllerConfig: kp must be a sequence"),
        ({"kp": (800.0,) * 5 + (-1.0,)}, ValueError, r"ControllerConfig: kp\[5\]"),
        ({"kp_stance_ankle": -20.0}, ValueError, "ControllerConfig: kp_stance_ankle"),
        ({"gravity_comp": "1"}, TypeError, "ControllerConfig: gravity_comp"),
        ({"k_vel_int": -0.3}, ValueError, "ControllerConfig: k_vel_int"),
        ({"ik_iterations": 0}, ValueError, "ControllerConfig: ik_iterations"),
        ({"ik_iterations": 2.0}, TypeError, "ControllerConfig: ik_iterations"),
        ({"omega_measured": 1}, TypeError, "ControllerConfig: omega_measured"),
    ],
)
def test_controller_config_fields_are_checked(kw, err, match):
    with pytest.raises(err, match=match):
        ControllerConfig(**kw)


def test_controller_config_stores_hashable_tuples():
    c = ControllerConfig(kp=[800, 400, 800, 800, 1000, 600], kd=np.full(6, 10.0))
    assert c.kp == CFG.kp and c.kd == (10.0,) * 6
    assert ControllerConfig(kd=jnp.full(6, 10.0)).kd == (10.0,) * 6  # a jax array too
    hash(c)  # a static jit argument: a list field would make it unhashable
    assert ControllerConfig() == CFG


@pytest.mark.parametrize("height", [0.0, -0.9, float("nan"), jnp.float32(0.0)])
def test_alip_placement_rejects_bad_concrete_height(height):
    with pytest.raises(ValueError, match="alip_placement: height"):
        alip_placement(CFG, 0.0, 0.3, 0.2, 0.5, height=height)


def test_alip_placement_traced_height_is_not_checked():
    f = jax.jit(lambda h: alip_placement(CFG, 0.05, 0.3, 0.25, 0.5, h)[0])
    np.testing.assert_allclose(f(1.0), alip_placement(CFG, 0.05, 0.3, 0.25, 0.5, 1.0)[0],
                               rtol=1e-6)


@pytest.mark.parametrize(
    "kw,err,match",
    [
        ({"log_every": 0}, ValueError, "TrialConfig: log_every must be an int >= 1"),
        ({"log_every": 2.5}, TypeError, "TrialConfig: log_every"),
        ({"push_window": (4.0, 1.0)}, ValueError, "TrialConfig: push_window"),
        ({"push_window": (-1.0, 2.0)}, ValueError, "TrialConfig: push_window"),
        ({"push_window": 3.0}, TypeError, "TrialConfig: push_window"),
        ({"v_lead": -5}, ValueError, "TrialConfig: v_lead"),
        ({"v_lead": 1.5}, TypeError, "TrialConfig: v_lead"),
        ({"pos_noise": -0.01}, ValueError, "TrialConfig: pos_noise"),
        ({"yaw_noise": float("nan")}, ValueError, "TrialConfig: yaw_noise"),
        ({"vel_noise": -1.0}, ValueError, "TrialConfig: vel_noise"),
        ({"push_force": float("inf")}, ValueError, "TrialConfig: push_force"),
        ({"push_duration": -0.1}, ValueError, "TrialConfig: push_duration"),
        ({"k_pos": -1.0}, ValueError, "TrialConfig: k_pos"),
        ({"k_cross": float("nan")}, ValueError, "TrialConfig: k_cross"),
        ({"v_corr_max": -0.2}, ValueError, "TrialConfig: v_corr_max"),
        ({"k_lat": -0.5}, ValueError, "TrialConfig: k_lat"),
        ({"v_lat_max": -0.1}, ValueError, "TrialConfig: v_lat_max"),
        ({"lead_in": "yes"}, TypeError, "TrialConfig: lead_in"),
        ({"fall_height": -0.6}, ValueError, "TrialConfig: fall_height"),
        ({"fall_tilt": 0.0}, ValueError, "TrialConfig: fall_tilt"),
    ],
)
def test_trial_config_fields_are_checked(kw, err, match):
    with pytest.raises(err, match=match):
        TrialConfig(**kw)


def test_trial_config_accepts_what_the_cli_builds():
    tc = TrialConfig(push_force=0.0, lead_in=False, push_window=[1, 4])
    assert tc.push_window == (1.0, 4.0) and tc.lead_in is False
    hash(tc)
    assert TrialConfig() == TrialConfig(push_window=(1.0, 4.0))


@pytest.mark.parametrize(
    "kw,err,match",
    [
        ({"v": 2.0}, ValueError, r"default_plans: v must be within params.v_bounds"),
        ({"v": -0.5}, ValueError, r"default_plans: v must be within"),
        ({"v": float("nan")}, ValueError, r"default_plans: v must be a finite"),
        ({"max_turn": math.radians(20.0)}, ValueError, "default_plans: max_turn"),
        ({"max_turn": -0.1}, ValueError, "default_plans: max_turn"),
        ({"trials": -1}, ValueError, "default_plans: trials must be an int >= 1"),
        ({"trials": 0}, ValueError, "default_plans: trials"),
        ({"steps": -1}, ValueError, "default_plans: steps must be an int >= 1"),
        ({"steps": 0}, ValueError, "default_plans: steps"),
        ({"steps": 2.0}, TypeError, "default_plans: steps"),
        # a LIP whose foot may not go behind the CoM far enough for the 4-step ramp
        ({"params": LIPParams(u_f_bounds=(-0.01, 0.4))}, ValueError, r"u_f_bounds"),
        ({"params": None}, TypeError, "default_plans: params"),
    ],
)
def test_default_plans_rejects_out_of_range_arguments(kw, err, match):
    args = {"trials": 1, "steps": 8}
    args.update(kw)
    with pytest.raises(err, match=match):
        default_plans(jax.random.PRNGKey(0), **args)


@pytest.mark.parametrize("v", [1.0, 0.5, -0.1])
def test_default_plans_respect_the_lip_bounds(v):
    """The docstring's promise: states and inputs within ``LIPParams``' bounds, up to the
    bounds themselves (``v`` at ``v_bounds``' ends, turns of 15 degrees)."""
    params = LIPParams()
    plans = np.asarray(default_plans(jax.random.PRNGKey(3), 6, 16, v=v, params=params))
    assert plans.shape == (6, 17, 4)
    lo, hi = params.v_bounds
    assert plans[..., 2].min() >= lo - 1e-5 and plans[..., 2].max() <= hi + 1e-5
    np.testing.assert_allclose(plans[:, 4:, 2], v, atol=1e-5)  # the ramp, then v
    dth = np.diff(plans[..., 3], axis=1)
    assert np.abs(dth).max() <= math.radians(15.0) + 1e-6
    np.testing.assert_allclose(dth[:, :4], 0.0, atol=1e-7)  # 4 straight steps first


def test_run_trials_rejects_bad_plans_before_compiling(sim, monkeypatch):
    from zonojax.fullorder import _sim

    def no_sim(*a, **k):
        raise AssertionError("simulated")

    monkeypatch.setattr(_sim, "_run_c", no_sim)  # the checks must come before any of it
    monkeypatch.setattr(_sim, "_run_mjx", no_sim)
    bad = np.zeros((1, 3, 4), np.float32)
    bad[0, 1, 0] = np.nan
    with pytest.raises(ValueError, match=r"run_trials: plans must be finite.*\[0, 1, 0\]"):
        run_trials(sim, bad, progress=False)
    bad[0, 1, 0] = np.inf
    with pytest.raises(ValueError, match="run_trials: plans must be finite"):
        run_trials(sim, bad, backend="mjx", progress=False)
    with pytest.raises(ValueError, match=r"trials >= 1.*got \(0, 3, 4\)"):
        run_trials(sim, np.zeros((0, 3, 4)), progress=False)
    with pytest.raises(ValueError, match="run_trials: plans must have shape"):
        run_trials(sim, np.zeros((1, 1, 4)), progress=False)
    with pytest.raises(TypeError, match="run_trials: tc must be a TrialConfig"):
        run_trials(sim, np.zeros((1, 3, 4)), tc={"log_every": 0}, progress=False)


@pytest.mark.parametrize(
    "args,err,match",
    [
        ((-1.0,), ValueError, "run_standing: seconds must be a finite number > 0"),
        ((0.0,), ValueError, "run_standing: seconds"),
        ((float("inf"),), ValueError, "run_standing: seconds"),
        ((1e-4,), ValueError, "run_standing: seconds must be at least one physics step"),
        ((1.0, (0.0, 0.1, 40.0)), ValueError, "run_standing: push must be 4 numbers"),
        ((1.0, 40.0), TypeError, "run_standing: push must be a sequence"),
        ((1.0, (0.0, -0.1, 40.0, 0.0)), ValueError, r"run_standing: push duration"),
        ((1.0, (0.0, 0.1, float("nan"), 0.0)), ValueError, r"run_standing: push\[2\]"),
    ],
)
def test_run_standing_rejects_bad_arguments(sim, args, err, match):
    with pytest.raises(err, match=match):
        run_standing(sim, *args)
