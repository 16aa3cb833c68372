"""zonojax.lip against a numerical integration of the LIP ODE."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from zonojax import lip


def _integrate_step(params, x, u):
    """Integrate x'' = w^2 (x - p_foot) in the sagittal frame, then rotate to the world."""
    w2 = params.gravity / params.com_height
    px, py, v, theta = x
    u_f, dth = u

    def rhs(t, s):
        return [s[1], w2 * (s[0] - u_f)]  # the foot sits u_f ahead of the CoM

    sol = solve_ivp(rhs, (0.0, params.step_time), [0.0, v], rtol=1e-12, atol=1e-12)
    dx, v_next = sol.y[0, -1], sol.y[1, -1]
    return np.array([px + dx * math.cos(theta), py + dx * math.sin(theta), v_next, theta + dth])


def test_step_matches_ode_integration():
    rng = np.random.default_rng(0)
    with jax.enable_x64(True):
        params = lip.LIPParams()
        f = jax.jit(lambda x, u: lip.step(params, x, u))
        for _ in range(50):
            x = np.array([rng.normal(), rng.normal(), rng.uniform(-0.1, 1.0), rng.uniform(-3, 3)])
            u = np.array([rng.uniform(-0.1, 0.4), rng.uniform(-0.26, 0.26)])
            np.testing.assert_allclose(np.asarray(f(jnp.asarray(x), jnp.asarray(u))),
                                       _integrate_step(params, x, u), atol=1e-6, rtol=0)


def test_other_params_match_ode():
    with jax.enable_x64(True):
        params = lip.LIPParams(step_time=0.3, com_height=0.9)
        x, u = np.array([1.0, -2.0, 0.7, 0.4]), np.array([0.2, -0.1])
        np.testing.assert_allclose(np.asarray(lip.step(params, jnp.asarray(x), jnp.asarray(u))),
                                   _integrate_step(params, x, u), atol=1e-6)


def test_rollout_equals_repeated_step_and_no_recompile():
    params = lip.LIPParams()
    rng = np.random.default_rng(1)
    x0 = jnp.array([0.0, 1.0, 0.4, 0.2])
    us = jnp.asarray(rng.uniform([-0.1, -0.2], [0.4, 0.2], size=(6, 2)), jnp.float32)
    traces = []

    def counted(x0, us):
        traces.append(1)
        return lip.rollout(params, x0, us)

    roll = jax.jit(counted)
    xs = roll(x0, us)
    roll(x0 + 1.0, us * 0.5)
    assert len(traces) == 1
    assert xs.shape == (7, 4)
    x = x0
    np.testing.assert_allclose(xs[0], x0)
    for q in range(6):
        x = lip.step(params, x, us[q])
        np.testing.assert_allclose(xs[q + 1], x, rtol=1e-5, atol=1e-5)


def test_vmap_grad_no_nan():
    params = lip.LIPParams()
    x0 = jnp.tile(jnp.array([0.0, 0.0, 0.5, 0.0]), (8, 1))
    us = jnp.zeros((8, 4, 2))
    xs = jax.vmap(lambda a, b: lip.rollout(params, a, b))(x0, us)
    assert xs.shape == (8, 5, 4)
    g = jax.grad(lambda us: jnp.sum(lip.rollout(params, x0[0], us)[-1, :2]))(us[0])
    assert np.all(np.isfinite(np.asarray(g))) and np.any(np.asarray(g) != 0)


def test_bounds_helpers():
    params = lip.LIPParams()
    assert params.u_dtheta_bounds[1] == pytest.approx(math.radians(15))
    u = jnp.array([[0.5, 0.0], [-0.2, 0.3], [0.1, 0.1]])
    c = lip.clip_inputs(params, u)
    np.testing.assert_allclose(c, [[0.4, 0.0], [-0.1, math.radians(15)], [0.1, 0.1]], atol=1e-6)
    np.testing.assert_allclose(lip.input_violation(params, u),
                               [0.1, max(0.1, 0.3 - math.radians(15)), 0.0], atol=1e-6)
    np.testing.assert_allclose(lip.velocity_violation(params, jnp.array([[0, 0, 1.2, 0.0]])), [0.2],
                               atol=1e-6)
    lip.validate_inputs(params, [[0.1, 0.0]])
    with pytest.raises(ValueError, match="outside the bounds"):
        lip.validate_inputs(params, [[0.1, 0.0], [0.5, 0.0]])
    with pytest.raises(ValueError, match="NaN"):
        lip.validate_inputs(params, [[float("nan"), 0.0]])
    with pytest.raises(ValueError):
        lip.LIPParams(step_time=-1.0)
    with pytest.raises(ValueError):
        lip.LIPParams(u_f_bounds=(0.4, -0.1))


@pytest.mark.parametrize("call, match", [
    (lambda P: lip.step(P, jnp.zeros(3), jnp.zeros(2)),
     r"lip.step: x must have shape \(\.\.\., 4\), got \(3,\)"),
    (lambda P: lip.step(P, jnp.zeros(4), jnp.zeros(1)),
     r"lip.step: u must have shape \(\.\.\., 2\)"),
    (lambda P: lip.rollout(P, jnp.zeros(4), jnp.zeros((4, 3))),
     r"lip.rollout: us must have shape \(n, 2\)"),
    (lambda P: lip.rollout(P, jnp.zeros((2, 4)), jnp.zeros((4, 2))),
     r"lip.rollout: x0 must have shape \(4,\)"),
    (lambda P: lip.velocity_violation(P, jnp.zeros(2)), r"velocity_violation: x must have"),
    (lambda P: lip.input_violation(P, jnp.zeros((3, 1))), r"input_violation: u must have"),
    (lambda P: lip.clip_inputs(P, jnp.zeros(3)), r"clip_inputs: u must have"),
])
def test_wrong_trailing_shapes_rejected(call, match):
    with pytest.raises(ValueError, match=match):
        call(lip.LIPParams())


def test_array_likes_accepted():
    params = lip.LIPParams()
    x, u = [0.0, 0, 0.5, 0], [0.1, 0]
    np.testing.assert_allclose(lip.step(params, x, u),
                               lip.step(params, jnp.asarray(x), jnp.asarray(u)))
    xs = lip.rollout(params, [0, 0, 0, 0], [[0.1, 0.0]] * 3)  # ints promoted to float
    assert xs.shape == (4, 4) and jnp.issubdtype(xs.dtype, jnp.floating)
    assert lip.clip_inputs(params, [1.0, 0.0]).tolist() == pytest.approx([0.4, 0.0])


@pytest.mark.parametrize("kwargs, err", [
    ({"com_height": math.inf}, ValueError),
    ({"gravity": math.nan}, ValueError),
    ({"step_time": "0.4"}, TypeError),
    ({"v_bounds": "ab"}, TypeError),
    ({"u_f_bounds": (0.0, 0.1, 0.2)}, TypeError),
    ({"u_dtheta_bounds": (0.0, math.inf)}, ValueError),
])
def test_params_rejected(kwargs, err):
    name = next(iter(kwargs))
    with pytest.raises(err, match=f"LIPParams: {name}"):
        lip.LIPParams(**kwargs)


def test_params_coerced_and_hashable():
    p = lip.LIPParams(v_bounds=[-0.1, 1], gravity=np.float64(9.81))
    assert p.v_bounds == (-0.1, 1.0) and isinstance(p.v_bounds, tuple)
    assert p == lip.LIPParams() and hash(p) == hash(lip.LIPParams())
    assert type(p.gravity) is float and type(p.v_bounds[1]) is float


def test_params_take_numpy_and_jax_scalars_and_pairs():
    p = lip.LIPParams(step_time=jnp.float32(0.5), com_height=np.float64(1.02),
                      v_bounds=np.array([-0.1, 1.0]))
    ref = lip.LIPParams(step_time=0.5)
    assert p == ref and hash(p) == hash(ref) and isinstance(p.step_time, float)
    with pytest.raises(ValueError, match="step_time"):
        lip.LIPParams(step_time=jnp.float32(-0.4))
