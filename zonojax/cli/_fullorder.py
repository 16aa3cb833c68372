"""``zonojax full-order``: randomized full-order Digit trials tracking ROM plans."""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

from zonojax.cli._common import add_weights_argument


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "full-order",
        help="full-order Digit v3 (MuJoCo/MJX) tracking LIP plans: fall rate and tracking RMSE",
        description=(
            "Randomized trials (initial-pose noise, small pushes) of the ALIP + IK/joint-PD "
            "walking controller on the full-order Digit v3 model tracking ROM (zonojax.lip) plans."
        ),
    )
    p.add_argument("--trials", type=int, default=64)
    p.add_argument("--steps", type=int, default=25, help="walking steps (0.4 s each) per trial")
    p.add_argument("--speed", type=float, default=0.5, help="plan sagittal speed, m/s")
    p.add_argument(
        "--max-turn-deg", type=float, default=15.0, help="largest heading change per step"
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--backend",
        choices=("auto", "c", "mjx"),
        default="auto",
        help="physics: C MuJoCo (CPU) or MJX; auto = mjx on a GPU, else c",
    )
    p.add_argument(
        "--plan",
        type=Path,
        default=None,
        help="optional .npy of LIP states to track instead of random plans, shape "
             "(trials or 1, steps + 1, 4) (a 2-D (steps + 1, 4) plan is used for every trial); "
             "checked against --trials and --steps",
    )
    p.add_argument(
        "--plan-source",
        choices=("random", "esn-mpc"),
        default="random",
        help="random LIP plans, or the executed plans of ESN-MPC navigating a simulated crowd",
    )
    p.add_argument("--pedestrians", type=int, default=15, help="crowd size for --plan-source esn-mpc")
    p.add_argument("--crowd", default="sgan", choices=("sgan", "social_force", "constant_velocity"),
                   help="crowd model for --plan-source esn-mpc")
    p.add_argument("--v-max", type=float, default=0.6,
                   help="ESN-MPC sagittal velocity cap for --plan-source esn-mpc, m/s")
    add_weights_argument(p, "ESN-MPC's networks for --plan-source esn-mpc (the univ "
                            "holdout's)")
    p.add_argument("--no-push", action="store_true", help="disable the random pushes")
    p.add_argument(
        "--no-lead-in", action="store_true",
        help="time the plan from t = 0 (plan state 1 due at the robot's first contact, 0.2 s "
             "after standing) instead of from the first contact (the default)",
    )
    p.add_argument(
        "--digit-model", type=Path, default=None, help="digit-v3.xml (else $ZONOJAX_DIGIT_MODEL)"
    )
    p.add_argument("--json", type=Path, default=None, help="write metrics here")
    p.add_argument(
        "--out", type=Path, default=None, help="folder for the tracking figure and trial data"
    )
    p.add_argument(
        "--clip",
        type=Path,
        default=None,
        help="render one trial as an animated GIF here (offscreen MuJoCo; MUJOCO_GL=egl or osmesa)",
    )
    p.add_argument("--clip-trial", type=int, default=0, help="which trial --clip renders")
    p.add_argument(
        "--clip-fps",
        type=float,
        default=20.0,
        help="clip frame rate (a frame every round(1 / (fps dt)) physics ticks)",
    )
    p.add_argument("--clip-size", default="320x240", help="clip WIDTHxHEIGHT in pixels")
    p.set_defaults(func=run)


def _clip_size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise ValueError(f"--clip-size must be WIDTHxHEIGHT, e.g. 320x240, got {text!r}") from None
    if w < 16 or h < 16:
        raise ValueError(f"--clip-size must be at least 16x16, got {text!r}")
    return w, h


def _load_plan(path: Path, trials: int, steps: int):
    """The ``--plan`` file as ``(trials, steps + 1, 4)`` float LIP states, with errors that
    name the file and the expected shape (docs/fullorder.md: ``(1 or trials, steps+1, 4)``)."""
    import numpy as np

    try:
        plans = np.load(path, allow_pickle=False)
    except (FileNotFoundError, IsADirectoryError, PermissionError):
        raise
    except (ValueError, OSError, EOFError) as err:
        with open(path, "rb") as fh:
            npy = fh.read(6) == b"\x93NUMPY"
        why = f"a damaged .npy file: {err}" if npy else "no .npy header (a text file?)"
        raise ValueError(
            f"--plan {str(path)!r} is not a valid .npy array file ({why}); save the LIP "
            f"states with numpy.save") from None
    if not isinstance(plans, np.ndarray):  # an .npz archive
        plans.close()
        raise ValueError(  # noqa: TRY004 (bad input: the CLI's clean error)
            f"--plan {str(path)!r} is an .npz archive; give one .npy array of LIP states "
            f"(numpy.save)")
    if not (np.issubdtype(plans.dtype, np.floating) or np.issubdtype(plans.dtype, np.integer)):
        raise ValueError(f"--plan {str(path)!r} holds {plans.dtype} data, not numbers")
    if plans.ndim == 2:
        plans = plans[None]
    want = f"(1 or --trials = {trials}, --steps + 1 = {steps + 1}, 4)"
    if plans.ndim != 3 or plans.shape[0] not in (1, trials) or plans.shape[1:] != (steps + 1, 4):
        raise ValueError(f"--plan {str(path)!r} must hold LIP states of shape {want} (or "
                         f"({steps + 1}, 4) for every trial), got {plans.shape}")
    if not np.all(np.isfinite(plans)):
        raise ValueError(f"--plan {str(path)!r} holds non-finite values")
    if plans.shape[0] == 1:
        plans = np.repeat(plans, trials, 0)
    return plans if np.issubdtype(plans.dtype, np.floating) else plans.astype(np.float64)


def run(args) -> int:
    import jax
    import numpy as np

    from zonojax.fullorder import (
        TrialConfig,
        default_plans,
        make_sim,
        resolve_model_path,
        run_trials,
        tracking_metrics,
    )

    if args.trials < 1 or args.steps < 2:
        raise ValueError("--trials must be >= 1 and --steps >= 2")
    if args.plan is not None and args.plan_source != "random":
        raise ValueError("--plan and --plan-source esn-mpc are exclusive")
    if args.weights != "pretrained" and args.plan_source != "esn-mpc":
        raise ValueError(f"--weights {args.weights} chooses ESN-MPC's networks: it needs "
                         "--plan-source esn-mpc")
    plans = None
    if args.plan is not None:  # before the model is loaded: a bad file fails at once
        plans = _load_plan(args.plan, args.trials, args.steps)
    if args.plan_source == "esn-mpc":  # a missing fine-tuned ESN fails before the model loads
        from zonojax.models import load_networks

        load_networks("univ", args.weights)
    path = resolve_model_path(args.digit_model)
    record_every = None
    if args.clip is not None:
        from zonojax.fullorder import ensure_gl

        if args.clip.suffix.lower() != ".gif":
            raise ValueError(f"--clip writes a GIF: give a .gif path, got {str(args.clip)!r}")
        if not 0 <= args.clip_trial < args.trials:
            raise ValueError(f"--clip-trial must be in [0, {args.trials}), got {args.clip_trial}")
        if not args.clip_fps > 0:
            raise ValueError(f"--clip-fps must be positive, got {args.clip_fps}")
        clip_w, clip_h = _clip_size(args.clip_size)
        try:  # fail before the (long) simulation if rendering cannot work
            ensure_gl(clip_w, clip_h)
        except RuntimeError as err:
            print(f"zonojax full-order: error: --clip: {err}", file=sys.stderr)
            return 2
    backend = args.backend
    if backend == "auto":
        backend = "mjx" if jax.default_backend() == "gpu" else "c"
    key = jax.random.PRNGKey(args.seed)
    if plans is None and args.plan_source == "random":  # before the model: bad values fail at once
        try:
            plans = default_plans(jax.random.fold_in(key, 1), args.trials, args.steps,
                                  v=args.speed, max_turn=math.radians(args.max_turn_deg))
        except ValueError as err:
            raise ValueError(f"--speed {args.speed:g} / --max-turn-deg {args.max_turn_deg:g}: "
                             f"{err}") from None
    t0 = time.perf_counter()
    sim = make_sim(path)
    if args.plan_source == "esn-mpc":
        from zonojax.fullorder import esn_mpc_plans

        plans, nav = esn_mpc_plans(args.trials, args.steps, pedestrians=args.pedestrians,
                                   crowd=args.crowd, v_max=args.v_max, seed=args.seed,
                                   weights=args.weights)
    tc = TrialConfig(push_force=0.0 if args.no_push else TrialConfig().push_force,
                     lead_in=not args.no_lead_in)
    if args.clip is not None:
        record_every = max(1, round(1.0 / (args.clip_fps * sim.model.opt.timestep)))
    print(
        f"full-order: {args.trials} trials x {plans.shape[1] - 1} steps, backend {backend}",
        flush=True,
    )
    res = run_trials(
        sim,
        plans,
        jax.random.fold_in(key, 2),
        tc,
        backend=backend,
        record_every=record_every,
        record_trials=(args.clip_trial,),
    )
    metrics = tracking_metrics(res)
    metrics.update(
        steps=int(plans.shape[1] - 1),
        plan_source=args.plan_source if args.plan is None else str(args.plan),
        backend=backend,
        device=str(jax.devices()[0]),
        seed=args.seed,
        lead_in=tc.lead_in,
        compile_s=res.timing["compile_s"],
        sim_s=res.timing["run_s"],
        env_steps_per_s=res.timing["env_steps"] / max(res.timing["run_s"], 1e-9),
        wall_s=time.perf_counter() - t0,
        push_force_n=tc.push_force,
    )
    if args.plan is None and args.plan_source == "random":
        metrics.update(speed_mps=args.speed, max_turn_deg=args.max_turn_deg)
    elif args.plan_source == "esn-mpc":
        metrics.update(pedestrians=args.pedestrians, crowd=args.crowd, v_max_mps=args.v_max,
                       weights=args.weights)
    if args.clip is not None:
        from zonojax.fullorder import render_clip

        k = args.clip_trial
        people = None
        if args.plan_source == "esn-mpc":  # the crowd the plan was made in, moved like it
            from zonojax.fullorder import pedestrians_on_trial

            tj = nav.trajectory
            people = pedestrians_on_trial(
                np.asarray(tj.robot[k]),
                np.asarray(tj.ped_positions[k]),
                np.asarray(tj.ped_valid[k]),
                res.plans[k, 0],
                res.qpos_t,
                plan_t=res.plan_t,
            )
        n_frames = res.qpos_frames.shape[1]
        print(f"rendering trial {k}: {n_frames} frames {clip_w}x{clip_h}", flush=True)
        clip = render_clip(
            sim.model,
            res.qpos_frames[0],
            args.clip,
            clip_w,
            clip_h,
            fps=1.0 / (record_every * sim.model.opt.timestep),
            markers=res.plans[k][:, :2],
            people=people,
            times=res.qpos_t,
        )
        clip.update(trial=k, fell=bool(res.fell[k]))
        metrics["clip"] = clip
        print(f"wrote {args.clip} ({clip['bytes'] / 1e6:.2f} MB, render {clip['render_s']:.1f} s)")
    print(json.dumps(metrics, indent=2))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(metrics, indent=2))
    if args.out:
        args.out.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(
            args.out / "full_order_trials.npz",
            plans=res.plans,
            actual=res.actual,
            fell=res.fell,
            fall_time=res.fall_time,
            trace=res.trace,
            plan_t=res.plan_t,
            **({} if res.qpos_frames is None else {"qpos_frames": res.qpos_frames,
                                                    "qpos_trials": res.qpos_trials,
                                                    "qpos_t": res.qpos_t}),
        )
        try:
            from zonojax.fullorder import plot_tracking

            plot_tracking(res, args.out / "fig_full_body.png")
            print(f"wrote {args.out / 'fig_full_body.png'}")
        except ImportError as err:  # matplotlib missing (e.g. a bare GPU image): data is saved
            print(f"figure skipped ({err}); redraw with experiments/fig_full_body.py --from")
    return 0
