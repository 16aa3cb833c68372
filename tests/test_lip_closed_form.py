"""zonojax.lip's closed form (step coefficients, foot placements for a speed, the closed-form
rollout) against independent references: the LIP ODE, ``lip.step`` iterated, the defining
equations, brute-force grids and finite differences."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from zonojax import lip

PARAMS = (lip.LIPParams(), lip.LIPParams(step_time=0.3, com_height=0.9,
                                          u_f_bounds=(-0.2, 0.5), v_bounds=(-0.3, 1.4)))


def _ode_step(params, v, u_f):
    """``(dx, v+)`` of ``x'' = w^2 (x - u_f)`` over one step, integrated numerically."""
    w2 = params.gravity / params.com_height
    sol = solve_ivp(lambda t, s: [s[1], w2 * (s[0] - u_f)], (0.0, params.step_time),
                    [0.0, v], rtol=1e-12, atol=1e-12)
    return sol.y[0, -1], sol.y[1, -1]


@pytest.mark.parametrize("params", PARAMS)
def test_step_coefficients_match_the_ode(params):
    co = lip.step_coefficients(params)
    assert all(isinstance(x, float) for x in co)
    # the coefficients are the ODE's response to a unit velocity and a unit foot placement
    dx_v, v_v = _ode_step(params, 1.0, 0.0)
    dx_u, v_u = _ode_step(params, 0.0, 1.0)
    np.testing.assert_allclose([co.a, co.c, co.b, -co.k], [dx_v, v_v, dx_u, v_u], atol=1e-9)
    rng = np.random.default_rng(0)
    for v, u_f in rng.uniform([-0.5, -0.3], [1.5, 0.6], size=(5, 2)):
        dx, v1 = _ode_step(params, v, u_f)
        assert lip.step_displacement(params, v, u_f) == pytest.approx(dx, abs=1e-9)
        assert lip.next_velocity(params, v, u_f) == pytest.approx(v1, abs=1e-9)


def test_step_functions_agree_with_sagittal_step_and_take_any_array():
    params = lip.LIPParams()
    v = np.linspace(-0.2, 1.2, 7)
    u_f = np.linspace(-0.1, 0.4, 7)
    with jax.enable_x64(True):
        dx, v1 = lip.sagittal_step(params, jnp.asarray(v), jnp.asarray(u_f))
        np.testing.assert_allclose(lip.step_displacement(params, v, u_f), dx, rtol=0,
                                   atol=1e-15)
        # the velocity update is the same expression: bit for bit
        np.testing.assert_array_equal(lip.next_velocity(params, jnp.asarray(v),
                                                        jnp.asarray(u_f)), v1)
    # plain floats stay floats; numpy arrays stay numpy arrays
    assert isinstance(lip.next_velocity(params, 0.5, 0.1), float)
    assert isinstance(lip.steady_foot(params, 0.5), float)
    assert isinstance(lip.foot_for_speed(params, v, v), np.ndarray)


@pytest.mark.parametrize("params", PARAMS)
def test_foot_for_speed_solves_the_velocity_update(params):
    rng = np.random.default_rng(1)
    with jax.enable_x64(True):
        for v, target in rng.uniform(-0.5, 1.5, size=(10, 2)):
            u_f = lip.foot_for_speed(params, v, target)
            assert lip.next_velocity(params, v, u_f) == pytest.approx(target, abs=1e-12)
            x1 = lip.step(params, jnp.array([0.0, 0.0, v, 0.3]), jnp.array([u_f, 0.0]))
            assert float(x1[2]) == pytest.approx(target, abs=1e-12)


@pytest.mark.parametrize("params", PARAMS)
def test_steady_foot_keeps_the_speed_under_lip_step(params):
    with jax.enable_x64(True):
        for v in (-0.1, 0.0, 0.3, 0.5, 1.0):
            u_f = lip.steady_foot(params, v)
            assert u_f == pytest.approx(lip.foot_for_speed(params, v, v), abs=1e-15)
            x = jnp.array([1.0, -2.0, v, 0.7])
            for _ in range(5):  # the LIP is unstable: errors would grow ~3.5x a step
                x = lip.step(params, x, jnp.array([u_f, 0.1]))
                assert float(x[2]) == pytest.approx(v, abs=1e-12)


@pytest.mark.parametrize("params", PARAMS)
def test_braking_foot_minimises_the_next_speed(params):
    grid = np.linspace(*params.u_f_bounds, 20001)
    with jax.enable_x64(True):
        for v in (-0.4, -0.1, 0.0, 0.2, 0.6, 1.0, 1.5, 3.0):
            u_f = float(lip.braking_foot(params, v))
            lo, hi = params.u_f_bounds
            assert lo <= u_f <= hi
            best = np.min(np.abs(lip.next_velocity(params, v, grid)))
            assert abs(lip.next_velocity(params, v, u_f)) <= best + 1e-12
            if lo < u_f < hi:  # inside the box it stops the robot
                assert lip.next_velocity(params, v, u_f) == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("params", PARAMS)
@pytest.mark.parametrize("slack", [0.0, 0.02])
def test_foot_interval_is_the_feasible_set_of_a_grid(params, slack):
    grid = np.linspace(*params.u_f_bounds, 50001)
    spacing = grid[1] - grid[0]
    v_lo, v_hi = params.v_bounds
    with jax.enable_x64(True):
        for v0 in np.linspace(-1.0, 2.5, 15):
            lo, hi = (float(x) for x in lip.foot_interval(params, v0, slack))
            v1 = lip.next_velocity(params, v0, grid)
            ok = grid[(v1 >= v_lo - slack) & (v1 <= v_hi + slack)]
            if ok.size:
                assert lo == pytest.approx(ok.min(), abs=spacing)
                assert hi == pytest.approx(ok.max(), abs=spacing)
            else:  # unrecoverable in one step: both ends are the braking foot
                assert lo == hi == float(lip.braking_foot(params, v0))
        # a non-finite speed counts as standing still
        for bad in (math.nan, math.inf):
            np.testing.assert_array_equal(lip.foot_interval(params, bad, slack),
                                          lip.foot_interval(params, 0.0, slack))


@pytest.mark.parametrize("params", PARAMS)
def test_closed_form_rollout_equals_lip_step_iterated(params):
    rng = np.random.default_rng(2)
    with jax.enable_x64(True):
        x0 = jnp.array([0.5, -1.0, 0.4, 0.3])
        us = jnp.asarray(rng.uniform([-0.1, -0.25], [0.4, 0.25], size=(8, 2)))
        xs = lip.closed_form_rollout(params, x0, us)
        assert xs.shape == (9, 4) and xs.dtype == jnp.float64
        x = x0
        np.testing.assert_array_equal(xs[0], x0)
        for q in range(8):
            x = lip.step(params, x, us[q])
            np.testing.assert_allclose(xs[q + 1], x, rtol=0, atol=1e-12)
        np.testing.assert_allclose(xs, lip.rollout(params, x0, us), rtol=0, atol=1e-12)
    # float32 inputs give float32 states
    assert lip.closed_form_rollout(params, x0.astype(jnp.float32),
                                   us.astype(jnp.float32)).dtype == jnp.float32


def test_closed_form_rollout_derivatives_match_finite_differences():
    params = lip.LIPParams()
    rng = np.random.default_rng(3)
    with jax.enable_x64(True):
        x0 = jnp.array([0.0, 1.0, 0.5, -0.2])
        us = jnp.asarray(rng.uniform([-0.1, -0.25], [0.4, 0.25], size=(5, 2)))
        f = jax.jit(lambda u: lip.closed_form_rollout(params, x0, u))
        jac = np.asarray(jax.jacobian(f)(us))  # (6, 4, 5, 2)
        h = 1e-6
        for q in range(5):
            for i in range(2):
                e = jnp.zeros_like(us).at[q, i].set(h)
                fd = (np.asarray(f(us + e)) - np.asarray(f(us - e))) / (2 * h)
                np.testing.assert_allclose(jac[:, :, q, i], fd, atol=1e-7)
