"""Offscreen rendering of recorded full-order trials: an animated GIF, tracking camera.

``run_trials(..., record_every=E)`` stores ``qpos`` frames; :func:`render_clip` draws them with
MuJoCo's classic OpenGL renderer into an off-screen buffer and writes a GIF with Pillow.

OpenGL backend.  ``import mujoco`` reads ``MUJOCO_GL`` once and binds
``mujoco.gl_context.GLContext`` to GLFW when it is unset, which needs a display; by the time
this module runs, ``zonojax.fullorder`` has already imported ``mujoco``.  So this module does
not go through ``mujoco.Renderer``: it picks the GL context class itself from ``MUJOCO_GL``
at call time (``egl`` if unset, and it sets ``MUJOCO_GL=egl`` in the environment so child
processes agree), then drives ``MjvScene``/``MjrContext``/``mjr_render`` directly.
``egl`` works headless on a GPU host and, through Mesa's EGL, on a CPU-only machine;
``osmesa`` is the software fallback where Mesa's OSMesa library is installed.
"""

from __future__ import annotations

import copy
import os
import platform
import time
from pathlib import Path

import mujoco
import numpy as np

from zonojax._checks import finite_real

_HINT = (
    "set MUJOCO_GL=egl (GPU driver or Mesa EGL; the default when unset) or MUJOCO_GL=osmesa "
    "(software Mesa), and install the matching library (libEGL / libOSMesa)"
)
_GL = {}  # backend name -> GL context (one per process; EGL contexts are surface-less)


def gl_backend() -> str:
    """The OpenGL backend :func:`render_frames` will use: ``$MUJOCO_GL``, or ``egl`` if unset
    (in which case ``MUJOCO_GL=egl`` is also set in ``os.environ``)."""
    name = os.environ.get("MUJOCO_GL", "").strip().lower()
    if not name:
        name = "egl"
        os.environ["MUJOCO_GL"] = name
    return name


def _gl_context(width: int, height: int):
    name = gl_backend()
    if name in _GL:
        return _GL[name]
    if name in ("disable", "disabled", "off", "false", "0"):
        raise RuntimeError(f"rendering is disabled (MUJOCO_GL={name!r}); {_HINT}")
    if name not in ("egl", "osmesa", "glfw", "glx", "enable", "enabled", "on", "true", "1"):
        raise RuntimeError(f"unknown MUJOCO_GL={name!r}; {_HINT}")
    if (
        name not in ("egl", "osmesa")
        and platform.system() == "Linux"
        and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    ):
        # a GLFW window needs a display; without one MuJoCo's context creation fails in a way
        # that leaves the process unable to render at all, so refuse before trying
        raise RuntimeError(f"MUJOCO_GL={name!r} needs a display (none set); {_HINT}")
    try:
        if name == "egl":
            from mujoco.egl import GLContext
        elif name == "osmesa":
            from mujoco.osmesa import GLContext
            from OpenGL import osmesa

            # without libOSMesa, mujoco's GLContext fails half-built and its __del__ raises
            # later, at a random garbage collection; check first, as PyOpenGL suggests
            if not bool(osmesa.OSMesaCreateContextExt):
                raise OSError("libOSMesa (OSMesaCreateContextExt) not found")
        else:
            from mujoco.glfw import GLContext
        ctx = GLContext(width, height)
        ctx.make_current()
    except Exception as err:  # ImportError, OSError, OpenGL's GLError, RuntimeError, ...
        raise RuntimeError(
            f"could not create an OpenGL context with MUJOCO_GL={name!r} "
            f"({type(err).__name__}: {err}); {_HINT}"
        ) from err
    _GL[name] = ctx
    return ctx


def ensure_gl(width: int = 320, height: int = 240) -> str:
    """Create (once per process) the off-screen OpenGL context; returns the backend name.
    ``RuntimeError`` naming ``MUJOCO_GL=egl`` / ``osmesa`` if none works (call it before a
    long simulation whose clip you want)."""
    _gl_context(width, height)
    return gl_backend()


def _add_geom(scn, kind, size, pos, rgba):
    """Append one decoration geom (z-axis up) to the scene."""
    mujoco.mjv_initGeom(
        scn.geoms[scn.ngeom],
        kind,
        np.asarray(size, np.float64),
        np.asarray(pos, np.float64),
        np.eye(3).ravel(),
        np.asarray(rgba, np.float32),
    )
    scn.ngeom += 1


def _smooth(xy: np.ndarray, window: int) -> np.ndarray:
    """Centred moving average along axis 0 with edge padding (camera follows without sway)."""
    if window <= 1 or xy.shape[0] < 2:
        return xy
    pad = window // 2
    p = np.concatenate([np.repeat(xy[:1], pad, 0), xy, np.repeat(xy[-1:], window - 1 - pad, 0)])
    c = np.cumsum(np.concatenate([np.zeros((1,) + xy.shape[1:]), p]), 0)
    return (c[window:] - c[:-window]) / window


def render_frames(
    model: mujoco.MjModel,
    qpos_frames,
    width: int = 320,
    height: int = 240,
    camera: str | int = "tracking",
    *,
    distance: float = 3.5,
    azimuth: float = 75.0,
    elevation: float = -10.0,
    lookat_height: float = 0.75,
    smooth_s: float = 0.8,
    fps: float = 20.0,
    markers=None,
    people=None,
    times=None,
    shadow_size: int | None = 1024,
    antialias: bool = True,
) -> np.ndarray:
    """RGB frames ``(F, height, width, 3) uint8`` of ``qpos_frames (F, nq)`` on ``model``.

    ``camera="tracking"``: a free camera looking at the pelvis (``qpos[:2]``, moving average
    over ``smooth_s`` seconds so the view does not sway with the steps) at height
    ``lookat_height``, from ``distance`` m, ``azimuth``/``elevation`` degrees (MuJoCo's
    convention: azimuth 90 looks along +y, so +x runs to the right; the default 75 is a side
    view from slightly behind while the robot walks along +x).  A string or int otherwise names a model camera
    (e.g. Digit's ``"track"``).  ``markers (K, 2 or 3)``: world points drawn as small discs on
    the floor (e.g. the plan's CoM positions at foot contacts).  ``people (F, P, 2)``: per
    frame, pedestrians drawn as 1.7 m capsules of radius 0.22 m (NaN = absent; see
    :func:`zonojax.fullorder.pedestrians_on_trial`).  ``times (F,)``: seconds, printed in the
    top-left corner.  ``shadow_size``: shadow-map resolution (the model's 4096 costs about
    twice the time per frame in software GL for no visible difference at clip sizes; ``None``
    keeps the model's); ``antialias=False`` drops the 4x multisampling (about half the time
    again, visibly jaggier).  ``fps`` (finite, > 0) only sets the smoothing window.  Only a
    copy of ``model`` is changed.
    """
    fps = _check_fps("render_frames", fps)
    q = np.asarray(qpos_frames, np.float64)
    if q.ndim != 2 or q.shape[1] != model.nq:
        raise ValueError(f"qpos_frames must be (frames, nq={model.nq}), got {q.shape}")
    if q.shape[0] < 1:
        raise ValueError("qpos_frames is empty")
    width, height = int(width), int(height)
    if width < 16 or height < 16:
        raise ValueError(f"width and height must be >= 16, got {width}x{height}")
    model = copy.copy(model)  # visual settings below must not touch the caller's model
    model.vis.global_.offwidth = max(width, model.vis.global_.offwidth)
    model.vis.global_.offheight = max(height, model.vis.global_.offheight)
    if shadow_size is not None:
        model.vis.quality.shadowsize = min(int(shadow_size), model.vis.quality.shadowsize)
    if not antialias:
        model.vis.quality.offsamples = 0
    ctx = _gl_context(width, height)
    ctx.make_current()
    try:
        con = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_100)
    except Exception as err:  # mujoco.FatalError when no GL context is current
        raise RuntimeError(f"MuJoCo could not use the OpenGL context ({err}); {_HINT}") from err
    try:
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, con)
        data = mujoco.MjData(model)
        scn = mujoco.MjvScene(model, maxgeom=2000)
        opt = mujoco.MjvOption()
        cam = mujoco.MjvCamera()
        look = None
        if camera == "tracking":
            cam.type = mujoco.mjtCamera.mjCAMERA_FREE
            cam.distance, cam.azimuth, cam.elevation = distance, azimuth, elevation
            look = _smooth(q[:, :2], max(1, round(smooth_s * fps)))
        else:
            cid = camera if isinstance(camera, int) else model.camera(camera).id
            cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
            cam.fixedcamid = cid
        mk = None if markers is None else np.asarray(markers, np.float64)
        ppl = None if people is None else np.asarray(people, np.float64)
        if ppl is not None and (ppl.ndim != 3 or ppl.shape[0] != q.shape[0] or ppl.shape[2] != 2):
            raise ValueError(f"people must be (frames={q.shape[0]}, P, 2), got {ppl.shape}")
        rect = mujoco.MjrRect(0, 0, width, height)
        out = np.empty((q.shape[0], height, width, 3), np.uint8)
        px = np.empty((height, width, 3), np.uint8)
        for f in range(q.shape[0]):
            data.qpos[:] = q[f]
            mujoco.mj_forward(model, data)
            if look is not None:
                cam.lookat[:] = (look[f, 0], look[f, 1], lookat_height)
            mujoco.mjv_updateScene(model, data, opt, None, cam, mujoco.mjtCatBit.mjCAT_ALL, scn)
            if mk is not None:
                for p in mk:
                    if scn.ngeom >= scn.maxgeom:
                        break
                    z = p[2] if p.shape[0] > 2 else 0.003
                    _add_geom(
                        scn,
                        mujoco.mjtGeom.mjGEOM_CYLINDER,
                        (0.035, 0.035, 0.002),
                        (p[0], p[1], z),
                        (0.95, 0.45, 0.1, 1.0),
                    )
            if ppl is not None:
                for p in ppl[f]:
                    if scn.ngeom >= scn.maxgeom or not np.all(np.isfinite(p)):
                        continue
                    _add_geom(
                        scn,
                        mujoco.mjtGeom.mjGEOM_CAPSULE,
                        (0.22, 0.63, 0.0),
                        (p[0], p[1], 0.85),
                        (0.25, 0.45, 0.85, 1.0),
                    )
            mujoco.mjr_render(rect, scn, con)
            if times is not None:
                mujoco.mjr_overlay(
                    mujoco.mjtFont.mjFONT_NORMAL,
                    mujoco.mjtGridPos.mjGRID_TOPLEFT,
                    rect,
                    f"t = {float(times[f]):4.1f} s",
                    None,
                    con,
                )
            mujoco.mjr_readPixels(px, None, rect, con)
            out[f] = px[::-1]  # OpenGL rows run bottom-up
        return out
    finally:
        con.free()


def _check_fps(owner: str, fps) -> float:
    return finite_real(owner, "fps", fps, lo=0.0, strict=True)


def _gif_frames(frames) -> np.ndarray:
    """``frames`` as a uint8 ``(F >= 1, H, W, 3)`` array (integer arrays with values in
    0..255 are converted); ``ValueError`` / ``TypeError`` otherwise."""
    f = np.asarray(frames)
    if f.ndim != 4 or f.shape[-1] != 3 or min(f.shape[:3], default=0) < 1:
        raise ValueError(f"write_gif: frames must be RGB images of shape (F, H, W, 3) with "
                         f"F, H, W >= 1, got {f.shape}")
    if f.dtype == np.uint8:
        return f
    if not np.issubdtype(f.dtype, np.integer) or f.dtype == np.bool_:
        raise TypeError(f"write_gif: frames must be uint8 RGB (values 0..255; as render_frames "
                        f"returns), got dtype {f.dtype}")
    if f.min() < 0 or f.max() > 255:
        raise ValueError(f"write_gif: integer frames must lie in 0..255, got "
                         f"[{f.min()}, {f.max()}]")
    return f.astype(np.uint8)


def write_gif(frames, path, fps: float = 20.0) -> Path:
    """Write ``frames (F, H, W, 3) uint8`` as a looping GIF (Pillow). GIF frame durations
    are whole hundredths of a second, so 20, 25 or 50 fps play back exactly.

    ``F, H, W >= 1``; other integer dtypes are accepted with values in 0..255, float frames
    are refused (``TypeError``: scale and convert them yourself); ``fps`` finite and > 0
    (``ValueError``)."""
    from PIL import Image

    fps = _check_fps("write_gif", fps)
    frames = _gif_frames(frames)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    ims = [Image.fromarray(np.ascontiguousarray(f)) for f in frames]
    ims[0].save(
        path,
        save_all=True,
        append_images=ims[1:],
        duration=max(1, round(1000.0 / fps)),
        loop=0,
        optimize=True,
    )
    return path


def render_clip(
    model: mujoco.MjModel,
    qpos_frames,
    path,
    width: int = 320,
    height: int = 240,
    fps: float = 20.0,
    camera: str | int = "tracking",
    **kwargs,
) -> dict:
    """Render ``qpos_frames (F, nq)`` (one trial of ``TrialResult.qpos_frames``, recorded
    every ``1 / (fps dt)`` ticks for real-time playback) on ``model`` (use ``sim.model``, the
    adapted model the trials ran on) and write an animated GIF to ``path``.

    ``kwargs`` go to :func:`render_frames` (``markers``, ``times``, camera placement).
    Raises ``RuntimeError`` naming ``MUJOCO_GL=egl`` / ``osmesa`` if no OpenGL backend works,
    ``ValueError`` (before rendering) unless ``fps`` is finite and > 0.
    Returns ``{"path", "frames", "width", "height", "fps", "render_s", "write_s", "bytes"}``.
    """
    fps = _check_fps("render_clip", fps)  # before the (slow) rendering
    t0 = time.perf_counter()
    frames = render_frames(model, qpos_frames, width, height, camera, fps=fps, **kwargs)
    t1 = time.perf_counter()
    path = write_gif(frames, path, fps)
    t2 = time.perf_counter()
    return {
        "path": str(path),
        "frames": int(frames.shape[0]),
        "width": int(width),
        "height": int(height),
        "fps": float(fps),
        "render_s": t1 - t0,
        "write_s": t2 - t1,
        "bytes": path.stat().st_size,
    }
