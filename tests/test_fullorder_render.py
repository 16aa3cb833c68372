"""qpos recording in run_trials (C backend) and the offscreen GIF clip (needs
$ZONOJAX_DIGIT_MODEL and an offscreen OpenGL backend: EGL or OSMesa; they fail without one)."""

import json

import jax
import mujoco
import numpy as np
import pytest

from zonojax.fullorder import (
    TrialConfig,
    TrialResult,
    _render,  # internals: the GL context cache, monkeypatched
    default_plans,
    ensure_gl,
    make_sim,
    render_clip,
    render_frames,
    run_trials,
    write_gif,
)
from zonojax.fullorder._sim import _horizon_ticks  # internals: the ticks a plan runs

EVERY = 30  # a multiple of TrialConfig.log_every, so every frame has a trace sample


@pytest.fixture(scope="module")
def sim():
    return make_sim()


@pytest.fixture(scope="module")
def rec(sim):
    """One randomised trial, 3 steps (1 s), C MuJoCo, qpos every 30 ticks."""
    plans = default_plans(jax.random.PRNGKey(0), 2, 3)
    res = run_trials(
        sim,
        plans,
        jax.random.PRNGKey(1),
        backend="c",
        progress=False,
        record_every=EVERY,
        record_trials=(1,),
    )
    return res


def _gl_context():
    """The GL context. Rendering is a feature under test, so a machine without an offscreen
    backend (EGL or OSMesa, e.g. Mesa) fails here with the backend's error, not a skip."""
    try:
        return ensure_gl(96, 72)
    except RuntimeError as err:
        pytest.fail(f"no OpenGL backend for offscreen rendering: {err}")


@pytest.mark.slow  # the recorded trial (module fixture) takes 20-40 s
def test_recorded_qpos_is_the_simulated_state(sim, rec):
    tc = TrialConfig()
    ticks = _horizon_ticks(sim, 3 + (1 if tc.lead_in else 0))  # lead-in: one more step
    n = -(-ticks // EVERY)
    assert rec.qpos_frames.shape == (1, n, sim.model.nq)
    assert rec.qpos_trials.tolist() == [1]
    q = rec.qpos_frames[0]
    s = np.arange(n) * EVERY // tc.log_every  # trace sample at the same tick
    tr = rec.trace[1, s]
    np.testing.assert_allclose(rec.qpos_t, np.arange(n) * EVERY * sim.model.opt.timestep)
    np.testing.assert_allclose(tr[:, 0], rec.qpos_t, atol=1e-4)  # the trace's float32 clock
    np.testing.assert_allclose(q[:, 2], tr[:, 5], atol=1e-5)  # pelvis height (float32 trace)
    w, x, y, z = q[:, 3:7].T
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    np.testing.assert_allclose(yaw, tr[:, 4], atol=1e-5)
    # whole-body CoM recomputed from the recorded qpos (C MuJoCo, independent of the JAX tick);
    # the trace's CoM comes from xipos, which mj_step computes *before* integrating, i.e. one
    # 1 ms tick old: at < 1 m/s that is < 1 mm
    m, d = sim.model, mujoco.MjData(sim.model)
    com = []
    for qq in q:
        d.qpos[:] = qq
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        com.append(d.subtree_com[1, :2].copy())
    np.testing.assert_allclose(np.array(com), tr[:, 1:3], atol=1.5e-3)
    # the legs really moved (a walking gait, not a frozen pose)
    assert np.abs(q[:, 7:] - q[0, 7:]).max() > 0.1
    assert not rec.fell[1]


def test_recording_off_by_default_and_validated(sim):
    plans = np.zeros((2, 3, 4), np.float32)
    assert TrialResult(*([None] * 6)).qpos_frames is None
    with pytest.raises(ValueError, match="record_every"):
        run_trials(sim, plans, record_every=0)
    with pytest.raises(ValueError, match="record_trials"):
        run_trials(sim, plans, record_every=10, record_trials=(2,))


def test_gl_backend_errors_name_mujoco_gl(monkeypatch, capsys):
    monkeypatch.setattr(_render, "_GL", {})
    for bad in ("disable", "bogus"):
        monkeypatch.setenv("MUJOCO_GL", bad)
        with pytest.raises(RuntimeError, match="MUJOCO_GL=egl"):
            ensure_gl()
    from zonojax.cli import main  # the CLI refuses before simulating

    assert main(["full-order", "--trials", "1", "--steps", "2", "--clip", "x.gif"]) == 2
    assert "MUJOCO_GL=egl" in capsys.readouterr().err
    monkeypatch.setenv("MUJOCO_GL", "glfw")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    if _render.platform.system() == "Linux":
        with pytest.raises(RuntimeError, match="needs a display"):
            ensure_gl()


@pytest.mark.slow  # the recorded trial (module fixture) takes 20-40 s
def test_render_clip_writes_a_moving_gif(sim, rec, tmp_path):
    _gl_context()
    from PIL import Image

    q = rec.qpos_frames[0][::6]  # 6 frames, 0.18 s apart
    out = tmp_path / "clip.gif"
    info = render_clip(
        sim.model, q, out, 96, 72, fps=5, markers=rec.plans[1][:, :2], times=rec.qpos_t[::6]
    )
    assert out.is_file() and info["bytes"] == out.stat().st_size > 0
    assert info["frames"] == q.shape[0]
    with Image.open(out) as im:
        assert im.n_frames == q.shape[0] and im.size == (96, 72)
        gif = []
        for k in range(im.n_frames):
            im.seek(k)
            gif.append(np.asarray(im.convert("RGB"), np.float64))
    for f in gif:
        assert f.std() > 5.0  # not blank or constant
    assert np.abs(gif[-1] - gif[0]).mean() > 1.0  # the robot moved between first and last
    # the GIF holds the rendered pixels (up to its 256-colour palette)
    raw = render_frames(
        sim.model, q, 96, 72, fps=5, markers=rec.plans[1][:, :2], times=rec.qpos_t[::6]
    )
    assert raw.shape == (q.shape[0], 72, 96, 3) and raw.dtype == np.uint8
    assert max(np.abs(g - r).mean() for g, r in zip(gif, raw)) < 6.0


@pytest.mark.slow  # the recorded trial (module fixture) takes 20-40 s
def test_tracking_camera_follows_the_pelvis(sim, rec):
    """Moving the whole robot 2 m along x changes nothing in the image but the floor."""
    _gl_context()
    q = rec.qpos_frames[0][:1].copy()
    q2 = q.copy()
    q2[:, 0] += 2.0  # a whole checker period (texrepeat 1 m tiles), so even the floor matches
    a = render_frames(sim.model, q, 96, 72, smooth_s=0.0)[0].astype(float)
    b = render_frames(sim.model, q2, 96, 72, smooth_s=0.0)[0].astype(float)
    assert np.abs(a - b).mean() < 2.0
    # a pedestrian capsule next to the robot shows up; an absent (NaN) one does not
    near = np.array([[[q[0, 0] + 0.8, q[0, 1] - 0.6], [np.nan, np.nan]]])
    p = render_frames(sim.model, q, 96, 72, smooth_s=0.0, people=near)[0].astype(float)
    assert np.abs(p - a).mean() > 1.0
    gone = render_frames(sim.model, q, 96, 72, smooth_s=0.0, people=near[:, 1:])[0]
    np.testing.assert_array_equal(gone, a.astype(np.uint8))
    # a model camera by name (Digit's "track" camera, which moves with the pelvis)
    c = render_frames(sim.model, q2, 96, 72, camera="track")[0].astype(float)
    assert c.std() > 5.0


@pytest.mark.slow
def test_cli_clip(tmp_path, capsys):
    _gl_context()
    from PIL import Image

    from zonojax.cli import main

    out, js = tmp_path / "c.gif", tmp_path / "m.json"
    argv = ["full-order", "--trials", "1", "--steps", "2", "--backend", "c", "--no-push"]
    argv += ["--clip", str(out), "--clip-size", "64x48", "--clip-fps", "10", "--json", str(js)]
    assert main(argv) == 0
    metrics = json.loads(js.read_text())
    ticks = round((2 + 1 - 0.5) * 0.4 / 0.001) + 2  # 2 plan steps after the lead-in step
    with Image.open(out) as im:
        assert im.n_frames == -(-ticks // 100) == metrics["clip"]["frames"]
    assert main(["full-order", "--trials", "1", "--steps", "2", "--clip", "x.mp4"]) == 2
    assert ".gif" in capsys.readouterr().err


_FRAMES = np.zeros((2, 8, 8, 3), np.uint8)


@pytest.mark.parametrize(
    "frames,fps,err,match",
    [
        (_FRAMES, 0, ValueError, "write_gif: fps must be a finite number > 0"),
        (_FRAMES, -5.0, ValueError, "write_gif: fps"),
        (_FRAMES, float("nan"), ValueError, "write_gif: fps"),
        (_FRAMES[:0], 20.0, ValueError, r"write_gif: frames must be .*\(F, H, W, 3\).*got \(0,"),
        (_FRAMES[..., :2], 20.0, ValueError, r"write_gif: frames must be .*\(F, H, W, 3\)"),
        (_FRAMES[0], 20.0, ValueError, r"write_gif: frames must be .*\(F, H, W, 3\)"),
        (_FRAMES.astype(np.float32) / 255, 20.0, TypeError, "write_gif: frames must be uint8"),
        (_FRAMES.astype(np.int64) + 300, 20.0, ValueError, "write_gif: integer frames"),
    ],
)
def test_write_gif_rejects_bad_arguments(tmp_path, frames, fps, err, match):
    out = tmp_path / "x.gif"
    with pytest.raises(err, match=match):
        write_gif(frames, out, fps=fps)
    assert not out.exists()


def test_write_gif_accepts_integer_frames(tmp_path):
    from PIL import Image

    f = np.zeros((3, 8, 10, 3), np.int64)
    f[1] = 255
    out = write_gif(f.tolist(), tmp_path / "x.gif", fps=25)
    with Image.open(out) as im:
        assert im.n_frames == 3 and im.size == (10, 8)
        assert im.info["duration"] == 40


@pytest.mark.parametrize("fps", [0, -5.0, float("inf")])
def test_render_clip_checks_fps_before_rendering(sim, monkeypatch, tmp_path, fps):
    def no_render(*a, **k):
        raise AssertionError("rendered before the fps check")

    monkeypatch.setattr(_render, "render_frames", no_render)
    with pytest.raises(ValueError, match="render_clip: fps"):
        render_clip(sim.model, np.zeros((2, sim.model.nq)), tmp_path / "c.gif", fps=fps)
