"""Paper figure ``fig:full_body``: full-order Digit tracking a ROM plan.

    python experiments/fig_full_body.py --trials 4 --steps 25 --out figs/
    python experiments/fig_full_body.py --from figs/full_order_trials.npz --out figs/

The first form runs trials (``zonojax full-order``); the second redraws from a saved run.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def main(argv=None):
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--from", dest="src", type=Path, default=None)
    ap.add_argument("--out", type=Path, default=Path("figs"))
    ap.add_argument("--trials", type=int, default=4)
    ap.add_argument("--steps", type=int, default=25)
    ap.add_argument("--trial", type=int, default=None)
    args, rest = ap.parse_known_args(argv)
    if args.src is None:
        from zonojax.cli import main as cli

        return cli(
            [
                "full-order",
                "--trials",
                str(args.trials),
                "--steps",
                str(args.steps),
                "--out",
                str(args.out),
                *rest,
            ]
        )
    import numpy as np

    from zonojax.fullorder._figure import plot_tracking
    from zonojax.fullorder._sim import TrialResult

    z = np.load(args.src)
    res = TrialResult(z["plans"], z["actual"], z["fell"], z["fall_time"], z["trace"], {})
    args.out.mkdir(parents=True, exist_ok=True)
    print(plot_tracking(res, args.out / "fig_full_body.png", args.trial))
    return 0


if __name__ == "__main__":
    sys.exit(main())
