"""Digit v3 model loading and MJX adaptation (needs $ZONOJAX_DIGIT_MODEL, which CI sets)."""

import os

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from zonojax.fullorder import (
    ENV_VAR,
    KEPT_PAIRS,
    ModelConfig,
    load_model,
    load_raw_model,
    resolve_model_path,
)


def test_missing_model_path_errors(monkeypatch, tmp_path):
    monkeypatch.delenv(ENV_VAR, raising=False)
    with pytest.raises(FileNotFoundError, match=ENV_VAR):
        resolve_model_path(None)
    with pytest.raises(FileNotFoundError, match="not found"):
        load_model(tmp_path / "nope.xml")


def test_bad_model_file_errors(tmp_path):
    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco><worldbody><geom type='sphere' size='1'/></worldbody></mujoco>")
    with pytest.raises(ValueError, match="not the Digit v3 model"):
        load_model(bad)
    junk = tmp_path / "junk.xml"
    junk.write_text("this is not xml")
    with pytest.raises(ValueError, match="could not parse"):
        load_model(junk)


def test_bad_config():
    with pytest.raises(ValueError):
        ModelConfig(timestep=0.0)
    with pytest.raises(ValueError):
        ModelConfig(solver="pgs")


@pytest.mark.parametrize(
    "kw,err,match",
    [
        ({"timestep": float("inf")}, ValueError, "ModelConfig: timestep"),
        ({"timestep": -1e-3}, ValueError, "ModelConfig: timestep"),
        ({"iterations": 2.5}, TypeError, "ModelConfig: iterations must be an int"),
        ({"iterations": 0}, ValueError, "ModelConfig: iterations must be an int >= 1"),
        ({"ls_iterations": 0}, ValueError, "ModelConfig: ls_iterations"),
        ({"ls_iterations": "8"}, TypeError, "ModelConfig: ls_iterations"),
        ({"solver": None}, ValueError, "ModelConfig: solver"),
        ({"keep_toe_rod_contacts": "no"}, TypeError, "ModelConfig: keep_toe_rod_contacts"),
    ],
)
def test_model_config_fields_are_checked(kw, err, match):
    with pytest.raises(err, match=match):
        ModelConfig(**kw)


def test_model_config_normalises_numpy_values():
    c = ModelConfig(timestep=np.float32(0.002), iterations=np.int64(3))
    assert type(c.timestep) is float and type(c.iterations) is int and c.iterations == 3
    assert ModelConfig() == ModelConfig(timestep=0.001, iterations=4, ls_iterations=8)


def test_env_var_is_used(monkeypatch):
    path = os.environ[ENV_VAR]
    monkeypatch.setenv(ENV_VAR, path)
    assert str(resolve_model_path(None)) == path


def test_adaptation_keeps_foot_floor_drops_rest():
    raw = load_raw_model()
    m = load_model()
    assert raw.npair == 21
    pairs = {
        frozenset(
            (
                mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, m.pair_geom1[i]),
                mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, m.pair_geom2[i]),
            )
        )
        for i in range(m.npair)
    }
    assert pairs == {frozenset(p) for p in KEPT_PAIRS}
    # the robot itself is unchanged: dofs, motors, closed chains, mass
    assert (m.nq, m.nv, m.nu, m.neq) == (raw.nq, raw.nv, raw.nu, raw.neq) == (61, 54, 20, 6)
    assert np.isclose(mujoco.mj_getTotalmass(m), mujoco.mj_getTotalmass(raw))
    assert m.opt.timestep == pytest.approx(0.001)
    # MJX rejects the shipped model (cylinder-box pairs) and accepts the adapted one
    with pytest.raises(NotImplementedError):
        mjx.put_model(raw)
    mjx.put_model(m)


@pytest.mark.slow
def test_c_and_mjx_step_agree():
    """Same initial state and controls -> C MuJoCo (float64) and MJX (float32) trajectories agree.

    Tolerance: 1e-3 in every qpos entry over 40 steps (40 ms) with 8 active foot contacts and
    the closed chains; measured ~1e-5."""
    m = load_model()
    d = mujoco.MjData(m)
    # a standing-like pose: drop the robot so its feet touch, with some motor torque
    d.qpos[2] = 0.95
    mujoco.mj_forward(m, d)
    lowest = min(d.geom_xpos[m.geom(f"{s}-foot").id][2] for s in ("left", "right")) - 0.0115
    d.qpos[2] -= lowest - 0.001
    rng = np.random.default_rng(0)
    d.ctrl[:] = rng.uniform(-0.2, 0.2, m.nu) * m.actuator_ctrlrange[:, 1]
    mx = mjx.put_model(m)
    dx = mjx.make_data(mx)
    dx = dx.replace(
        qpos=jnp.asarray(d.qpos, dx.qpos.dtype), ctrl=jnp.asarray(d.ctrl, dx.ctrl.dtype)
    )
    n = 40

    @jax.jit
    def run(dx):
        def body(dd, _):
            dd = mjx.step(mx, dd)
            return dd, dd.qpos

        return jax.lax.scan(body, dx, None, length=n)

    dx, qs = run(dx)
    n_con = []
    ref = []
    for _ in range(n):
        mujoco.mj_step(m, d)
        n_con.append(d.ncon)
        ref.append(d.qpos.copy())
    assert max(n_con) >= 4  # contacts were active
    qs = np.asarray(qs, np.float64)
    assert np.all(np.isfinite(qs))
    err = np.abs(qs - np.stack(ref)).max()
    assert err < 1e-3, err
    # the robot actually moved (so agreement is not trivial)
    assert np.abs(np.stack(ref)[-1] - np.stack(ref)[0]).max() > 1e-3


def test_cli_missing_model_is_a_clear_error(monkeypatch, tmp_path, capsys):
    from zonojax.cli import main

    monkeypatch.delenv(ENV_VAR, raising=False)
    assert main(["full-order", "--trials", "1", "--steps", "2"]) == 2
    assert ENV_VAR in capsys.readouterr().err
    assert main(["full-order", "--digit-model", str(tmp_path / "missing.xml")]) == 2
    assert "not found" in capsys.readouterr().err
