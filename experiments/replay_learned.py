"""Real-crowd replay (Definition 2 in closed loop) with the shipped ESN and with an ESN
fine-tuned by ``zonojax train esn-mpc``, side by side on a holdout's test scenes.

    python experiments/replay_learned.py --weights runs/esn-mpc [--holdout univ]
        [--limit 12] [--planner paper|safety] [--json out.json]

``--weights``: the ``--out`` root of ``zonojax train esn-mpc`` (``<root>/esn/<holdout>``,
and ``ppn/`` if it trained PPN too; otherwise the shipped PPN). ``--limit``: the first that
many eligible pedestrians of each test file (``zonojax navigate --replay-limit``).
``--planner paper``: the paper's pedestrian rows (the planner ``esn-mpc`` trains through by
default); ``safety``: ``zonojax navigate``'s default ESN-MPC (Definition 1 rows, d = 0.5 m).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from zonojax.data import read_scene, split_files
from zonojax.learn import limit_openblas_threads
from zonojax.models import load_pretrained, weights_path
from zonojax.sim import env as E
from zonojax.sim import evaluate as R
from zonojax.sim.evaluate import esn_mpc, esn_mpc_config


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--weights", required=True)
    ap.add_argument("--holdout", default="univ")
    ap.add_argument("--limit", type=int, default=12)
    ap.add_argument("--planner", choices=("paper", "safety"), default="paper")
    ap.add_argument("--data-dir", default=None)
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    limit_openblas_threads(1)

    h = args.holdout
    root = Path(args.weights)
    ppn0, esn0 = load_pretrained("ppn", h), load_pretrained("esn", h)
    esn1 = load_pretrained("esn", h, root)
    ppn1 = load_pretrained("ppn", h, root) if weights_path("ppn", h, root).is_file() else ppn0
    cfg = esn_mpc_config(safety_distance=None if args.planner == "paper" else 0.5)
    env = E.EnvConfig()
    scenes = [read_scene(f) for f in split_files(args.data_dir, h, "test")]
    out = {"holdout": h, "limit": args.limit, "planner": args.planner,
           "weights": str(root), "results": {}}
    for label, ppn, esn in (("pretrained", ppn0, esn0), ("fine-tuned", ppn1, esn1)):
        planner = esn_mpc(ppn, esn, config=cfg, capacity=30)
        per_all = []
        for scene in scenes:
            trials = R.replay_trials(scene, env, limit=args.limit)
            if trials is None:
                continue
            _, per = R.run_replay(trials, planner, env, progress=False, label=label)
            per_all.append(per)
        merged = {k: np.concatenate([p[k] for p in per_all]) for k in per_all[0]}
        s = R.summarize_replay(merged)
        out["results"][label] = s
        print(f"{label:10s} trials {s['trials']:3d}  ADE {s['ade_mean']:.3f} m  FDE "
              f"{s['fde_mean']:.3f} m  success {100 * s['success_rate']:.0f} %  collisions "
              f"{100 * s['collision_rate']:.0f} % (robot-caused "
              f"{100 * s['robot_caused_collision_rate']:.0f} %)  median min distance "
              f"{s['min_distance_median']:.2f} m", flush=True)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=2)


if __name__ == "__main__":
    main()
