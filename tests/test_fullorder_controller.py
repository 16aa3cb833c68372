"""ALIP foot placement (closed form vs integration), controller jit/vmap, standing and walking."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from zonojax.fullorder import ControllerConfig, alip_placement
from zonojax.fullorder._sim import (
    TrialConfig,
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
    from zonojax.fullorder._sim import com_state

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
