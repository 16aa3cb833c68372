"""``zonojax navigate``: closed-loop social navigation trials, the paper's results table and
figures, baselines, and real-crowd replay.

With no arguments it runs the paper's set-up on the built-in environment (14 x 14 m, goal
(10, 10), 5 / 15 / 30 pedestrians, Social-GAN crowd, ESN-MPC with the shipped UNIV weights
and hard pedestrian constraints that keep the safety distance d between the planned
positions and the predicted pedestrian zonotopes, Definition 1), 4 trials per crowd size,
and prints the results table; ``--trials 10`` is the paper's protocol, ``--paper-constraints``
the paper's set-against-set rows softened by the authors' penalty of 100.

``--weights pretrained finetuned`` runs every planner with networks (``esn_mpc``,
``esn_mpc_decoupled``) once per weight set on the same trials (the same seeds; in replay,
the same scenes, each with its own holdout's networks); the results are labelled
``zonojax.sim.evaluate.planner_label``: ``esn_mpc`` (pretrained, as before) and
``esn_mpc+finetuned``, and each records its ``weights``. LIP-MPC-CV and the social-force
robot have no networks and run once (``weights`` null).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time

from zonojax.cli._common import HOLDOUTS as _DATA_HOLDOUTS
from zonojax.cli._common import add_weights_argument, nonnegative_int, positive_int
from zonojax.sim.evaluate import (
    BASELINES,
    CROWDS,
    NETWORK_PLANNERS,
    PLANNERS,
    make_crowd,
    make_planner,
    planner_label,
)
from zonojax.utils import machine_info

HOLDOUTS = ("univ",) + tuple(h for h in _DATA_HOLDOUTS if h != "univ")  # univ first: the default


def register(sub) -> None:
    p = sub.add_parser(
        "navigate",
        help="closed-loop navigation trials (the paper's protocol by default)",
        description="Closed-loop social navigation: random trials in the paper's 14 x 14 m "
                    "arena (default: 4 trials at 5/15/30 pedestrians, SGAN crowd, ESN-MPC "
                    "with shipped weights), or --replay on real ETH/UCY test scenes.")
    p.add_argument("--pedestrians", type=int, nargs="+", default=[5, 15, 30])
    p.add_argument("--trials", type=int, default=4,
                   help="trials per crowd size (the paper used 10)")
    p.add_argument("--crowd", nargs="+", default=["sgan"], choices=CROWDS)
    p.add_argument("--planners", nargs="+", default=["esn_mpc"], choices=PLANNERS)
    p.add_argument("--baselines", action="store_true",
                   help="also run " + ", ".join(BASELINES))
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--steps", type=positive_int, default=100,
                   help="steps per trial (0.4 s each; >= 1)")
    p.add_argument("--holdout", default="univ", choices=HOLDOUTS,
                   help="which holdout's networks (trained without this scene), in each "
                        "--weights set; replay uses each scene's own")
    add_weights_argument(p, "the ESN-MPC planners' networks (one or both: with both, "
                            "esn_mpc and esn_mpc_decoupled run once per set on the same "
                            "trials, as esn_mpc and esn_mpc+finetuned; planners without "
                            "networks run once)", several=True)
    p.add_argument("--capacity", type=positive_int, default=30,
                   help="pedestrians the planner takes (nearest sensed first; >= 1)")
    p.add_argument("--paper-constraints", action="store_true",
                   help="ESN-MPC: the paper's pedestrian rows (the pedestrian outside the "
                        "Minkowski sum of the ego and pedestrian zonotopes, no d), softened "
                        "by --ped-penalty (default 100, the authors') unless "
                        "--hard-constraints")
    p.add_argument("--ped-penalty", type=float, default=None,
                   help="ESN-MPC: soften the pedestrian rows by this quadratic penalty "
                        "(default: hard; 100 with --paper-constraints)")
    p.add_argument("--hard-constraints", action="store_true",
                   help="ESN-MPC: hard pedestrian rows (augmented Lagrangian; the default "
                        "unless --paper-constraints)")
    p.add_argument("--safety-margin", type=float, default=0.0,
                   help="ESN-MPC with --paper-constraints: required margin (m) of a "
                        "pedestrian centre outside the Minkowski sum")
    p.add_argument("--speed-inflation", type=float, default=None,
                   help="ESN-MPC keeping d: each pedestrian needs a further this many seconds "
                        "of its observed walk (MPCConfig.speed_inflation; default "
                        "zonojax.sim.evaluate.SPEED_INFLATION, docs/loop.md)")
    p.add_argument("--recovery-hysteresis", type=float, default=None,
                   help="ESN-MPC keeping d: a recovery keeps following the previous plan "
                        "while it is within this many metres of the best candidate "
                        "(MPCConfig.recovery_hysteresis; default "
                        "zonojax.sim.evaluate.RECOVERY_HYSTERESIS, docs/loop.md)")
    p.add_argument("--recovery-observed", action=argparse.BooleanOptionalAction, default=None,
                   help="ESN-MPC keeping d: score recovery plans against the pedestrians' "
                        "constant-velocity extrapolation as well as the predicted zonotopes "
                        "(MPCConfig.recovery_observed; default "
                        "zonojax.sim.evaluate.RECOVERY_OBSERVED, docs/loop.md)")
    p.add_argument("--safety-distance", type=float, default=0.5,
                   help="d (m): a collision is a centre distance below it, and ESN-MPC keeps "
                        "it from the predicted zonotopes (unless --paper-constraints)")
    p.add_argument("--chunk", type=positive_int, default=10,
                   help="steps per compiled scan chunk")
    p.add_argument("--lanes", type=int, default=None,
                   help="ESN-MPC: solve each step's trials as one work queue of this many "
                        "lanes (the arrived trials cost nothing); 0 = vmap the trials in "
                        f"lockstep (default: {CPU_LANES} on a CPU, where a lockstep step waits "
                        "for its slowest solve; lockstep on accelerators)")
    p.add_argument("--timing-steps", type=nonnegative_int, default=3,
                   help="solve-time samples per trial (0: skip timing)")
    p.add_argument("--replay", nargs="*", default=None, metavar="HOLDOUT",
                   help="real-crowd replay on these held-out test scenes instead "
                        "('all' = the five; no value = univ)")
    p.add_argument("--replay-limit", type=positive_int, default=None,
                   help="at most this many robot-replaced pedestrians per scene")
    p.add_argument("--data-dir", default=None, help="ETH/UCY root (default: $ZONOJAX_DATA)")
    p.add_argument("--json", default=None, help="write the results here")
    p.add_argument("--npz", default=None, help="save trajectories and per-step stats here "
                                               "(one file; keys prefixed per run: "
                                               "crowd_planner_peds_, in replay "
                                               "scene_file_planner_)")
    p.add_argument("--out", default=None, help="write figures (results, frames, GIF) here")
    p.add_argument("--no-gif", action="store_true", help="skip the GIF")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.set_defaults(func=run)


def _fmt(x, spec):
    return "-" if x is None else format(x, spec)


def _row(e: dict, width: int = 19) -> str:
    return (f"{e['crowd']:17s} {e['planner']:{width}s} {e['pedestrians']:4d} {e['trials']:6d} "
            f"{_fmt(100 * e['success_rate'], '7.0f')} {_fmt(100 * e['collision_rate'], '6.0f')} "
            f"{_fmt(100 * e['robot_caused_collision_rate'], '6.0f')} "
            f"{_fmt(e['steps_to_goal_median'], '6.0f')} {_fmt(e['velocity_median'], '6.2f')} "
            f"{_fmt(e['min_distance_median'], '7.2f')} {_fmt(e['solve_hz_median'], '8.0f')} "
            f"{_fmt(e['wall_s'], '7.1f')}  {_statuses(e)}")


def _statuses(e: dict) -> str:
    """The planner's status counts over the planned steps, e.g. ``solved 812 recovery 9``
    (ESN-MPC's names; the other planners report 0 = ok, 2 = constraint violated)."""
    from zonojax.mpc import STATUS_NAMES

    counts = e["summary"]["status_counts"]
    names = STATUS_NAMES if e["planner"].startswith("esn_mpc") else {0: "ok", 2: "violated"}
    return " ".join(f"{names.get(i, str(i))} {c}" for i, c in enumerate(counts) if c)


CPU_LANES = 16  # work-queue lanes by default on a CPU (bench_navigate.py --lanes measures it)


def _lanes(args):
    """The ESN-MPC work-queue lanes for this run (``None`` = lockstep)."""
    import jax

    if args.lanes is None:
        return CPU_LANES if jax.default_backend() == "cpu" else None
    return args.lanes or None


def _header(width: int = 19) -> str:
    return (f"{'crowd':17s} {'planner':{width}s} {'peds':>4s} {'trials':>6s} {'success%':>7s} "
            f"{'coll%':>6s} {'robot%':>6s} {'steps':>6s} {'v m/s':>6s} {'min d m':>7s} "
            f"{'solve Hz':>8s} {'wall s':>7s}  planner statuses (steps)")


HEADER = _header()


def _width(runs) -> int:
    """The planner column: 19 characters, more for a longer label
    (``esn_mpc_decoupled+finetuned``)."""
    return max([19] + [len(r[0]) for r in runs])


def run(args) -> int:
    if args.trials < 1:
        raise ValueError("--trials must be >= 1")
    if any(n < 0 for n in args.pedestrians):
        raise ValueError("--pedestrians must be >= 0")
    if args.lanes is not None and args.lanes < 0:
        raise ValueError("--lanes must be >= 0 (0 = lockstep)")
    if args.hard_constraints:
        if args.ped_penalty is not None:
            raise ValueError("--hard-constraints and --ped-penalty contradict each other")
    elif args.ped_penalty is None and args.paper_constraints:
        args.ped_penalty = 100.0  # the authors' softening
    if args.ped_penalty is not None and not args.ped_penalty > 0:
        raise ValueError("--ped-penalty must be > 0 (or use --hard-constraints)")
    if not args.safety_distance >= 0:
        raise ValueError("--safety-distance must be >= 0")
    if args.speed_inflation is None:
        from zonojax.sim.evaluate import SPEED_INFLATION

        args.speed_inflation = SPEED_INFLATION
    if not (math.isfinite(args.speed_inflation) and args.speed_inflation >= 0):
        raise ValueError("--speed-inflation must be a finite number >= 0 (seconds)")
    if args.recovery_hysteresis is None:
        from zonojax.sim.evaluate import RECOVERY_HYSTERESIS

        args.recovery_hysteresis = RECOVERY_HYSTERESIS
    if not (math.isfinite(args.recovery_hysteresis) and args.recovery_hysteresis >= 0):
        raise ValueError("--recovery-hysteresis must be a finite number >= 0 (m)")
    if args.recovery_observed is None:
        from zonojax.sim.evaluate import RECOVERY_OBSERVED

        args.recovery_observed = RECOVERY_OBSERVED
    # the distance the ESN-MPC planner keeps (None: the paper's rows)
    args.plan_distance = None if args.paper_constraints else args.safety_distance
    if args.replay is not None:
        return run_replay(args)
    import jax
    import numpy as np

    from zonojax.sim import env as E
    from zonojax.sim import evaluate as V

    planners = list(dict.fromkeys(args.planners + (list(BASELINES) if args.baselines else [])))
    runs = _runs(planners, args.weights)
    n_max = max(args.pedestrians)
    log = (lambda *a: None) if args.quiet else (lambda *a: print(*a, file=sys.stderr,
                                                                 flush=True))
    lanes = _lanes(args)
    t_start = time.perf_counter()
    log(f"zonojax navigate: {args.trials} trials x {args.steps} steps, pedestrians "
        f"{args.pedestrians}, crowd {args.crowd}, planners {[r[0] for r in runs]}, "
        f"{len(jax.devices())} {jax.devices()[0].platform} device(s), ESN-MPC "
        + (f"work queue of {lanes} lanes" if lanes else "lockstep"))
    entries, groups, npz = [], [], {}
    fig_runs = {}
    # every planner (and so every weight set's networks) before any trial: a missing
    # fine-tuned ESN is an error at once, not after the pretrained runs
    built = {label: _planner(args, pl, args.holdout, w, lanes) for label, pl, w in runs}
    for crowd_name in args.crowd:
        crowd = make_crowd(crowd_name, args.holdout)
        for pl_name, base, weights in runs:
            planner = built[pl_name]
            for n in args.pedestrians:
                env = E.EnvConfig(n_pedestrians=n, max_pedestrians=n_max, n_steps=args.steps,
                                  safety_distance=args.safety_distance)
                label = f"[{crowd_name} {pl_name} {n:2d} peds] "
                res = V.run_trials(env, crowd, planner, jax.random.PRNGKey(args.seed),
                                   args.trials, chunk=args.chunk, progress=not args.quiet,
                                   record_observations=True, label=label,
                                   stop_when_done=True)
                if args.timing_steps > 0:
                    med, _, _ = V.solve_times(planner, res, per_trial=args.timing_steps)
                else:
                    med = None
                s = res.summary(med)
                e = {
                    "pedestrians": n, "crowd": crowd_name, "planner": pl_name,
                    "weights": weights, "networks": _sources(base, args.holdout, weights),
                    "trials": args.trials, "success_rate": s["success_rate"],
                    "collision_rate": s["collision_rate"],
                    "robot_caused_collision_rate": s["robot_caused_collision_rate"],
                    "min_distance_median": s["min_distance"]["median"],
                    "steps_to_goal_median": s["steps_to_goal"]["median"],
                    "velocity_median": s["mean_velocity"]["median"],
                    "solve_hz_median": s.get("solve_hz", {}).get("median"),
                    "wall_s": res.run_s, "compile_s": res.compile_s, "summary": s,
                }
                if base == "esn_mpc":
                    e.update(_safety(args, res, args.holdout, weights))
                entries.append(e)
                m = res.metrics
                groups.append({
                    "pedestrians": n, "crowd": crowd_name, "planner": pl_name,
                    "mean_velocity": np.asarray(m.mean_velocity),
                    "steps_to_goal": np.where(m.success, m.steps_to_goal, np.nan),
                    "success": np.asarray(m.success),
                    "solve_hz": (1.0 / med) if med is not None else np.full(args.trials, np.nan),
                    "min_distance": np.asarray(m.min_distance),
                })
                if args.npz:
                    _add_npz(npz, f"{crowd_name}_{pl_name}_{n}_", res, solve_time_s=med)
                fig_runs[(crowd_name, pl_name, n)] = (env, planner, res)
    width = _width(runs)
    print(_header(width))
    for e in entries:
        print(_row(e, width))
    total = time.perf_counter() - t_start
    print(f"total {total:.1f} s (compile included); solve Hz = 1 / median single-solve wall "
          f"time on recorded observations; d = {args.safety_distance} m")
    out = {"results": [{k: v for k, v in e.items()} for e in entries],
           "config": {k: getattr(args, k) for k in ("pedestrians", "trials", "crowd", "seed",
                                                     "steps", "holdout", "capacity",
                                                     "safety_distance", "ped_penalty",
                                                     "safety_margin", "paper_constraints",
                                                     "plan_distance", "speed_inflation",
                                                     "recovery_hysteresis",
                                                     "recovery_observed")},
           "planners": [r[0] for r in runs], "machine": machine_info(), "total_s": total}
    out["config"]["weights"] = list(args.weights)
    out["config"]["lanes"] = lanes  # the ESN-MPC work queue's (None: lockstep)
    if args.json:
        _write_json(args.json, out)
        print(f"wrote {args.json}")
    if args.npz:
        np.savez_compressed(args.npz, **npz)
        print(f"wrote {args.npz}")
    if args.out:
        _figures(args, groups, fig_runs, [r[0] for r in runs])
    return 0


def _runs(planners, weight_sets) -> list[tuple[str, str, str | None]]:
    """``(label, planner, weights)`` for each run: a planner with networks once per weight
    set (``planner_label``), the others once (``weights`` ``None``)."""
    weight_sets = list(dict.fromkeys(weight_sets))
    out = []
    for pl in planners:
        for w in (weight_sets if pl in NETWORK_PLANNERS else [None]):
            out.append((planner_label(pl, w), pl, w))
    return out


def _trained_for_note(args, holdout, weights) -> str | None:
    """A line for stderr when a fine-tuned ESN runs in another ESN-MPC than the one it was
    trained through (its card's ``planner``), else ``None``."""
    if weights != "finetuned":
        return None
    from zonojax.models import load_card

    try:
        trained = load_card("esn", holdout, weights="finetuned").get("planner")
    except FileNotFoundError:
        return None
    running = "paper" if args.plan_distance is None else "safety"
    if trained in (None, running):
        return None
    rows = {"paper": "the paper's pedestrian rows (--paper-constraints --hard-constraints)",
            "safety": "Definition 1's rows (navigate's default)"}
    return (f"note: the fine-tuned ESN of {holdout} was trained through ESN-MPC with "
            f"{rows.get(trained, trained)}; this run's ESN-MPC uses {rows[running]} "
            "(docs/learning.md has the measured effect)")


def _planner(args, name, holdout, weights, lanes):
    note = _trained_for_note(args, holdout, weights)
    if note and name in NETWORK_PLANNERS:
        print(note, file=sys.stderr)
    return make_planner(name, holdout, args.capacity, args.ped_penalty, args.safety_margin,
                        lanes, args.plan_distance, speed_inflation=args.speed_inflation,
                        recovery_hysteresis=args.recovery_hysteresis,
                        weights=weights or "pretrained",
                        recovery_observed=args.recovery_observed)


def _sources(name, holdout, weights):
    """The weight set each network of the run came from (``None`` without networks): a
    fine-tuned set without its own PPN runs the pretrained PPN."""
    from zonojax.models import weights_source

    if weights is None:
        return None
    return {net: weights_source(net, holdout, weights) for net in ("ppn", "esn")}


def _safety(args, res, holdout, weights="pretrained") -> dict:
    """ESN-MPC's prediction containment and first-contact breakdown for the JSON, with the
    networks (``holdout``, weight set ``weights``) of the planner that made ``res``."""
    from zonojax.models import load_networks
    from zonojax.mpc import STATUS_NAMES
    from zonojax.sim import evaluate as V

    cfg = V.esn_mpc_config(args.ped_penalty, args.safety_margin, args.plan_distance,
                           speed_inflation=args.speed_inflation,
                           recovery_hysteresis=args.recovery_hysteresis,
                           recovery_observed=args.recovery_observed)
    nets = load_networks(holdout, weights)
    cont = V.prediction_containment(res, nets["ppn"], nets["esn"], cfg)
    contacts = V.first_contacts(res, cont)
    return {"prediction_miss_rate": cont["miss_rate"],
            "prediction_miss_rate_inflated": cont["miss_rate_inflated"],
            "prediction_pairs": cont["n"],
            "prediction_margin_q95": cont["margin_q95"],
            "first_contacts": V.contact_breakdown(contacts, STATUS_NAMES)}


def _figures(args, groups, fig_runs, planners) -> None:
    import numpy as np

    from zonojax.sim import evaluate as V

    os.makedirs(args.out, exist_ok=True)
    path = os.path.join(args.out, "results.png")
    V.results_figure(groups, path, safety_distance=args.safety_distance)
    print(f"wrote {path}")
    # storyboard + GIF: the first planner, densest crowd, first crowd model; the successful
    # trial with the most steps (the most eventful one)
    key = (args.crowd[0], planners[0], max(args.pedestrians))
    env, planner, res = fig_runs[key]
    m = res.metrics
    steps = np.where(m.success, m.steps_to_goal, -1)
    trial = int(np.argmax(steps)) if np.any(m.success) else 0
    path = os.path.join(args.out, "frames.png")
    V.frames_figure(env, planner, res, trial, path)
    print(f"wrote {path}")
    if not args.no_gif:
        path = os.path.join(args.out, "trial.gif")
        V.trial_gif(env, planner, res, trial, path)
        print(f"wrote {path}")


def _add_npz(npz: dict, tag: str, res, solve_time_s=None, replay=None) -> None:
    """One run's arrays for ``--npz`` under ``tag``: ``traj_*`` (the recorded trajectory),
    ``metric_*`` (per-trial metrics), ``solve_time_s`` (per-trial median, when timed) and,
    in replay, ``replay_*`` (per-trial ADE/FDE against the replaced person, their floors)."""
    import numpy as np

    for k, v in res.trajectory._asdict().items():
        npz[tag + "traj_" + k] = np.asarray(v)
    for k, v in res.metrics._asdict().items():
        npz[tag + "metric_" + k] = np.asarray(v)
    if solve_time_s is not None:
        npz[tag + "solve_time_s"] = solve_time_s
    for k, v in (replay or {}).items():
        npz[tag + "replay_" + k] = np.asarray(v)


def _clean(x):
    import math

    import numpy as np

    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if isinstance(x, np.ndarray):
        return _clean(x.tolist())
    if isinstance(x, (np.floating, float)):
        return float(x) if math.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    return x


def _write_json(path, obj) -> None:
    d = os.path.dirname(os.path.abspath(path))
    os.makedirs(d, exist_ok=True)
    with open(path, "w") as f:
        json.dump(_clean(obj), f, indent=1)


def run_replay(args) -> int:
    from zonojax.data import read_scene, split_files
    from zonojax.sim import env as E
    from zonojax.sim import evaluate as V

    scenes = args.replay or ["univ"]
    if "all" in scenes:
        scenes = list(HOLDOUTS)
    for h in scenes:
        if h not in HOLDOUTS:
            raise ValueError(f"unknown scene {h!r}; expected some of {HOLDOUTS} or 'all'")
    planners = list(dict.fromkeys(args.planners + (list(BASELINES) if args.baselines else [])))
    runs = _runs(planners, args.weights)
    env = E.EnvConfig(safety_distance=args.safety_distance)
    # read every scene first: a held-out test split with no pedestrian the robot can replace
    # is a clear error before any planner is built (not an empty table)
    scene_sets = {}
    for h in scenes:
        files = split_files(args.data_dir, h, "test")
        read = [read_scene(f) for f in files]
        if not any(V.eligible_pedestrians(sc).size for sc in read):
            rc = V.ReplayConfig()
            raise ValueError(
                f"no replay trials in {str(files[0].parent)!r} (holdout {h}): no pedestrian "
                f"there has a gap-free track of >= {rc.min_frames} frames travelling more "
                f"than {rc.min_travel} m")
        scene_sets[h] = read
    rows, npz = [], {}
    w = _width(runs)
    hdr = (f"{'scene':8s} {'file':16s} {'planner':{w}s} {'trials':>6s} {'ADE m':>6s} "
           f"{'FDE m':>6s} {'floor m':>7s} {'success%':>8s} {'coll%':>6s} {'robot%':>6s} {'min d m':>7s} "
           f"{'wall s':>7s}")
    t_start = time.perf_counter()
    for h in scenes:
        for pl_name, base, weights in runs:
            tag = {"planner": pl_name, "weights": weights}
            try:
                # the networks trained without h (of the weight set)
                planner = _planner(args, base, h, weights, _lanes(args))
            except FileNotFoundError as err:
                print(f"skipping {h} / {pl_name}: {err}", file=sys.stderr)
                rows.append({"scene": h, "file": "-", **tag, "trials": 0,
                             "skipped": str(err)})
                continue
            tag["networks"] = _sources(base, h, weights)
            per_all = []
            wall = 0.0
            for scene in scene_sets[h]:
                trials = V.replay_trials(scene, env, limit=args.replay_limit)
                if trials is None:
                    continue
                res, per = V.run_replay(trials, planner, env, progress=not args.quiet,
                                        label=f"[{h} {scene.name} {pl_name}] ")
                wall += res.run_s + res.compile_s
                per_all.append(per)
                if args.npz:
                    _add_npz(npz, f"{h}_{scene.name}_{pl_name}_", res, replay=per)
                s = V.summarize_replay(per)
                rows.append({"scene": h, "file": scene.name, **tag, **s,
                             "wall_s": res.run_s, "compile_s": res.compile_s})
            if len(per_all) > 1:
                import numpy as np

                merged = {k: np.concatenate([p[k] for p in per_all]) for k in per_all[0]}
                rows.append({"scene": h, "file": "all", **tag,
                             **V.summarize_replay(merged), "wall_s": wall, "compile_s": 0.0})
    print(hdr)
    for r in rows:
        if r.get("skipped"):
            print(f"{r['scene']:8s} {'-':16s} {r['planner']:{w}s} skipped: no weights "
                  f"({r['weights'] or 'pretrained'})")
            continue
        print(f"{r['scene']:8s} {r['file']:16s} {r['planner']:{w}s} {r['trials']:6d} "
              f"{r['ade_mean']:6.2f} {r['fde_mean']:6.2f} {r['ade_floor_mean']:7.2f} "
              f"{100 * r['success_rate']:8.0f} "
              f"{100 * r['collision_rate']:6.0f} {100 * r['robot_caused_collision_rate']:6.0f} "
              f"{_fmt(r['min_distance_median'], '7.2f')} "
              f"{r['wall_s']:7.1f}")
    total = time.perf_counter() - t_start
    print(f"total {total:.1f} s; ADE/FDE: robot path vs the replaced person's real path "
          f"(mean over trials); floor: the ADE of a follower walking that path at most at "
          f"the LIP's steady top speed ({V.steady_top_speed(env.lip):.2f} m/s); "
          f"d = {args.safety_distance} m")
    if args.json:
        _write_json(args.json, {"replay": rows, "planners": [r[0] for r in runs],
                                "weights": list(args.weights), "machine": machine_info(),
                                "total_s": total})
        print(f"wrote {args.json}")
    if args.npz:
        import numpy as np

        np.savez_compressed(args.npz, **npz)
        print(f"wrote {args.npz}")
    return 0
