"""Paper figure ``fig:full_body``: full-order Digit tracking the ESN-MPC plan.

    python experiments/fig_full_body.py [--trials 4] [--steps 25] [--out figures/]
    python experiments/fig_full_body.py --plan-source random      # random LIP plans instead
    python experiments/fig_full_body.py --from figures/full_order_trials.npz --out figures/

The first form runs trials (``zonojax full-order --plan-source esn-mpc``: ESN-MPC navigates
15 SGAN pedestrians and Digit tracks the executed plan; other ``full-order`` options pass
through); the last redraws from a saved run. Needs ``$ZONOJAX_DIGIT_MODEL``.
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
    ap.add_argument("--out", type=Path, default=Path("figures"))
    ap.add_argument("--plan-source", default="esn-mpc", choices=("esn-mpc", "random"))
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
                "--plan-source",
                args.plan_source,
                *rest,
            ]
        )
    import numpy as np

    from zonojax.fullorder import TrialResult, plot_tracking

    z = np.load(args.src)
    res = TrialResult(z["plans"], z["actual"], z["fell"], z["fall_time"], z["trace"], {},
                      plan_t=z["plan_t"] if "plan_t" in z.files else None)
    args.out.mkdir(parents=True, exist_ok=True)
    print(plot_tracking(res, args.out / "fig_full_body.png", args.trial))
    return 0


if __name__ == "__main__":
    sys.exit(main())
