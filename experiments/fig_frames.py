"""The paper's storyboard figure (label ``fig:frames``): snapshots of one ESN-MPC trial in a
30-pedestrian SGAN crowd — the robot's ESN zonotopes, the pedestrians' PPN zonotopes, the
plan — plus the same trial as a GIF.

    python experiments/fig_frames.py [--pedestrians 30] [--trials 4] [--seed 0] [--out figures/]

A thin wrapper over ``zonojax navigate --out``: the trial drawn is the successful one that
took the most steps (the most eventful), else trial 0. Writes ``fig_frames.png`` and
``fig_frames.gif``.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
from pathlib import Path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pedestrians", type=int, default=30)
    ap.add_argument("--trials", type=int, default=4, help="trials to pick the drawn one from")
    ap.add_argument("--crowd", default="sgan")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="figures")
    ap.add_argument("--no-gif", action="store_true")
    ap.add_argument("--small", action="store_true", default=bool(os.environ.get("ZONOJAX_SMALL")),
                    help="1 trial, 20 steps (smoke run)")
    args = ap.parse_args(argv)
    from zonojax.cli import main as zonojax

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    trials, steps = (1, 20) if args.small else (args.trials, 100)
    with tempfile.TemporaryDirectory() as tmp:
        cmd = ["navigate", "--trials", str(trials), "--steps", str(steps), "--seed",
               str(args.seed), "--pedestrians", str(args.pedestrians), "--crowd", args.crowd,
               "--timing-steps", "0", "--out", tmp, *(["--no-gif"] if args.no_gif else [])]
        print("zonojax " + " ".join(cmd), file=sys.stderr)
        rc = zonojax(cmd)
        if rc:
            return rc
        shutil.copy(Path(tmp) / "frames.png", out / "fig_frames.png")
        if not args.no_gif:
            shutil.copy(Path(tmp) / "trial.gif", out / "fig_frames.gif")
    print(f"wrote {out}/fig_frames.png" + ("" if args.no_gif else f", {out}/fig_frames.gif"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
