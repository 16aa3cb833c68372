"""``zonojax train esn-mpc``: fine-tune ESN (and PPN) end to end through ESN-MPC
(``zonojax.learn``; docs/learning.md)."""

from __future__ import annotations

import json
import shlex

from zonojax.cli._common import HOLDOUTS, model_parsers, nonnegative_int, positive_int


def register(sub) -> None:
    p = model_parsers(sub, "train", "train a model").add_parser(
        "esn-mpc", help="fine-tune a holdout's ESN through ESN-MPC on real crowds (planner "
                        "loss: the plan against the replaced person's next steps)")
    p.set_defaults(func=run)
    p.add_argument("--holdout", required=True, choices=HOLDOUTS,
                   help="the scene left out: training uses the other scenes' windows only")
    p.add_argument("--data-dir", default=None, help="ETH/UCY root (default: $ZONOJAX_DATA)")
    p.add_argument("--seed", type=int, default=0, help="batch order")
    p.add_argument("--steps", type=nonnegative_int, default=100, help="optimiser steps")
    p.add_argument("--batch", type=positive_int, default=16, help="samples per step")
    p.add_argument("--lr", type=float, default=1e-3, help="Adam learning rate")
    p.add_argument("--val-size", type=positive_int, default=64,
                   help="validation samples (evenly spaced over the validation split)")
    p.add_argument("--val-every", type=nonnegative_int, default=0,
                   help="validate every this many steps too (0: before and after only)")
    p.add_argument("--planner", choices=("paper", "safety"), default="paper",
                   help="ESN-MPC's pedestrian rows: the paper's (ESN (+) PPN zonotopes) or "
                        "Definition 1's safety distance from PPN's zonotopes")
    p.add_argument("--train-ppn", action="store_true", help="train PPN too")
    p.add_argument("--train-cost", action="store_true",
                   help="train the cost weights W1, W2, v_terminal too (recorded in the card)")
    p.add_argument("--clearance-weight", type=float, default=1.0,
                   help="weight of the clearance hinge (real neighbours closer than d)")
    p.add_argument("--out", default=None,
                   help="weights root to write <out>/esn/<holdout>.msgpack + .json into "
                        "(default: runs/esn-mpc in the working directory; never the "
                        "package's weights unless named here; the package's "
                        "zonojax/weights/finetuned is the set that `--weights finetuned` "
                        "of navigate / plan / full-order reads)")
    p.add_argument("--blas-threads", type=positive_int, default=1,
                   help="threads of the OpenBLAS behind jaxlib's LAPACK (the KKT solves): 1 "
                        "by default, as its busy-waiting pool slows the gradient many-fold "
                        "on a shared CPU")
    p.add_argument("--json", default=None, help="write the card here too")


def run(args) -> int:
    from zonojax.learn import DEFAULT_OUT, limit_openblas_threads, train_esn_mpc

    if not args.lr > 0:
        raise ValueError(f"--lr must be > 0, got {args.lr}")
    if not args.clearance_weight >= 0:
        raise ValueError(f"--clearance-weight must be >= 0, got {args.clearance_weight}")
    # the command that reproduces the run (the data folder as DATA, as in the other cards)
    command = (f"zonojax train esn-mpc --holdout {args.holdout} --data-dir DATA "
               f"--seed {args.seed} --steps {args.steps} --batch {args.batch} --lr {args.lr} "
               f"--val-size {args.val_size} --val-every {args.val_every} "
               f"--planner {args.planner} "
               f"--clearance-weight {args.clearance_weight}"
               + (" --train-ppn" if args.train_ppn else "")
               + (" --train-cost" if args.train_cost else "")
               + ("" if args.out is None else f" --out {shlex.quote(str(args.out))}"))
    limit_openblas_threads(args.blas_threads)
    _, card, paths = train_esn_mpc(
        args.holdout, args.data_dir, seed=args.seed, steps=args.steps, batch_size=args.batch,
        lr=args.lr, val_size=args.val_size, val_every=args.val_every, planner=args.planner,
        train_ppn=args.train_ppn, train_cost=args.train_cost,
        clearance_weight=args.clearance_weight,
        out=DEFAULT_OUT if args.out is None else args.out, command=command)
    if card["val_loss_start"] is not None:
        print(f"validation loss {card['val_loss_start']:.4f} -> {card['val_loss']:.4f} m, "
              f"ADE {card['val_ade_start']:.4f} -> {card['val_ade']:.4f} m")
    if card.get("cost_weights"):
        print("cost weights " + ", ".join(f"{k} {v:.4g}" for k, v in card["cost_weights"].items()))
    print(f"wrote {', '.join(str(p) for p in paths)} (+ .json); {card['seconds_per_step']} s "
          f"per step (median {card['median_step_seconds']} s), compile "
          f"{card['compile_seconds']} s")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(card, fh, indent=2)
    return 0
