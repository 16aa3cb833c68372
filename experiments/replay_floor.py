"""The speed-capped follower's replay errors, per held-out scene (Definition 2's floor).

For every replay trial of ``zonojax navigate --replay`` (same eligible pedestrians, same
``--replay-limit``), the ADE/FDE of a follower that walks the replaced person's exact path,
never faster than the LIP's steady top speed (``zonojax.sim.evaluate.follower_errors``):
the part of a planner's ADE that the robot's speed bound alone forces.

    python experiments/replay_floor.py [--replay-limit 20] [--json floor.json]
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from zonojax.data import read_scene, split_files
from zonojax.sim import env as E
from zonojax.sim import evaluate as V

HOLDOUTS = ("univ", "eth", "hotel", "zara1", "zara2")


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--replay-limit", type=int, default=None,
                   help="first N eligible pedestrians per test file (navigate's option)")
    p.add_argument("--data-dir", default=None)
    p.add_argument("--json", default=None)
    args = p.parse_args(argv)
    env = E.EnvConfig()
    print(f"steady top speed {V.steady_top_speed(env.lip):.3f} m/s")
    print(f"{'scene':6s} {'trials':>6s} {'ADE floor m':>11s} {'FDE floor m':>11s} "
          f"{'person m/s (median)':>19s}")
    out = {"steady_top_speed": V.steady_top_speed(env.lip), "replay_limit": args.replay_limit,
           "scenes": {}}
    for h in HOLDOUTS:
        ade, fde, speed = [], [], []
        for f in split_files(args.data_dir, h, "test"):
            tr = V.replay_trials(read_scene(f), env, limit=args.replay_limit)
            if tr is None:
                continue
            a, b = V.follower_errors(tr.real_paths, tr.horizons, env.lip)
            ade.append(a)
            fde.append(b)
            for path, hz in zip(tr.real_paths, tr.horizons):
                seg = np.linalg.norm(np.diff(path[:hz + 1], axis=0), axis=1)
                speed.append(np.median(seg) / env.lip.step_time)
        ade, fde = np.concatenate(ade), np.concatenate(fde)
        row = {"trials": len(ade), "ade_floor_mean": float(ade.mean()),
               "fde_floor_mean": float(fde.mean()),
               "person_speed_median": float(np.median(speed))}
        out["scenes"][h] = row
        print(f"{h:6s} {row['trials']:6d} {row['ade_floor_mean']:11.2f} "
              f"{row['fde_floor_mean']:11.2f} {row['person_speed_median']:19.2f}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=2)


if __name__ == "__main__":
    main()
