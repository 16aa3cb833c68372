"""The paper's results figure (label ``fig:results``): velocity, steps to goal, success,
solve frequency and minimum pedestrian distance of ESN-MPC for 5 / 15 / 30 SGAN
pedestrians, optionally with the baselines in the same harness.

    python experiments/fig_results.py [--trials 10] [--baselines] [--crowd sgan social_force]
                                      [--out figures/]

A thin wrapper over ``zonojax navigate``: writes ``fig_results.png`` and
``fig_results.json`` (every metric, medians and quartiles) to ``--out``. Other
``zonojax navigate`` options can follow ``--``.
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
    ap.add_argument("--trials", type=int, default=10, help="trials per crowd size (paper: 10)")
    ap.add_argument("--crowd", nargs="+", default=["sgan"])
    ap.add_argument("--baselines", action="store_true")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="figures")
    ap.add_argument("--small", action="store_true", default=bool(os.environ.get("ZONOJAX_SMALL")),
                    help="2 trials, 30 steps (smoke run)")
    args, extra = ap.parse_known_args(argv)
    extra = [a for a in extra if a != "--"]
    from zonojax.cli import main as zonojax

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    trials, steps = (2, 30) if args.small else (args.trials, 100)
    with tempfile.TemporaryDirectory() as tmp:
        cmd = ["navigate", "--trials", str(trials), "--steps", str(steps), "--seed",
               str(args.seed), "--pedestrians", "5", "15", "30", "--crowd", *args.crowd,
               "--json", str(out / "fig_results.json"), "--out", tmp, "--no-gif",
               *(["--baselines"] if args.baselines else []), *extra]
        print("zonojax " + " ".join(cmd), file=sys.stderr)
        rc = zonojax(cmd)
        if rc:
            return rc
        shutil.copy(Path(tmp) / "results.png", out / "fig_results.png")
    print(f"wrote {out}/fig_results.png, {out}/fig_results.json")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
