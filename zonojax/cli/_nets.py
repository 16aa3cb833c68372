"""``zonojax train {ppn,esn}`` and ``zonojax eval {ppn,esn}``.

``train`` and ``eval`` are shared parents: each model adds itself as a sub-command of them
(``zonojax train <model>``); whichever module registers first creates the parent (the
same protocol as ``zonojax.cli._sgan``).
"""

from __future__ import annotations

import json

from zonojax.cli._common import HOLDOUTS, model_parsers, positive_int


def register(sub) -> None:
    for net, what in (("ppn", "PPN (pedestrian prediction)"), ("esn", "ESN (ego social)")):
        p = model_parsers(sub, "train", "train a model").add_parser(
            net, help=f"train {what} zonotope network on ETH/UCY (leave-one-out)")
        p.set_defaults(net=net, func=run_train)
        p.add_argument("--holdout", required=True, choices=HOLDOUTS)
        p.add_argument("--data-dir", default=None,
                       help="ETH/UCY root (default: $ZONOJAX_DATA)")
        p.add_argument("--seed", type=int, default=0)
        p.add_argument("--epochs", type=positive_int, default=None,
                       help="override the default epochs")
        p.add_argument("--batch-size", type=positive_int, default=None)
        p.add_argument("--lr", type=float, default=None)
        p.add_argument("--out-dir", default=None,
                       help="weights root (default: the package's zonojax/weights, i.e. "
                            "overwrite the shipped weights)")
        if net == "esn":
            p.add_argument("--ppn-dir", default=None,
                           help="weights root holding ppn/<holdout> (default: --out-dir)")
        p.add_argument("--json", default=None, help="write the weight card here too")

        e = model_parsers(sub, "eval", "evaluate a model").add_parser(
            net, help=f"evaluate {what} on a holdout's test split")
        e.set_defaults(net=net, func=run_eval)
        e.add_argument("--holdout", required=True, choices=HOLDOUTS)
        e.add_argument("--data-dir", default=None,
                       help="ETH/UCY root (default: $ZONOJAX_DATA)")
        e.add_argument("--weights-dir", default=None, help="weights root (default: shipped)")
        e.add_argument("--samples", type=positive_int, default=20,
                       help="latent draws for best-of-K (>= 1)")
        e.add_argument("--scale", type=float, default=None,
                       help="latent std for best-of-K (default: PPN 1.3, ESN 1.0)")
        e.add_argument("--json", default=None, help="write the metrics here")
        e.add_argument("--dump", default=None, help="write per-sample predictions (.npz)")


def _table(m: dict) -> str:
    rows = [("model (prior mean)", m["ade"], m["fde"]),
            (f"model best-of-{m['best_of_20']['k']}", m["best_of_20"]["ade"],
             m["best_of_20"]["fde"])]
    rows += [(name, b["ade"], b["fde"]) for name, b in m["baselines"].items()]
    lines = [f"{'':22s} {'ADE (m)':>8s} {'FDE (m)':>8s}"]
    lines += [f"{n:22s} {a:8.4f} {f:8.4f}" for n, a, f in rows]
    lines.append(f"containment {m['containment']:.3f} (midpoints), "
                 f"{m['containment_segments']:.3f} (waypoint pairs); mean area "
                 f"{m['area']:.3f} m^2; {m['n_samples']} samples")
    return "\n".join(lines)


def run_train(args) -> int:
    from zonojax.models import default_config, train_holdout

    over = {k: v for k, v in (("epochs", args.epochs), ("batch_size", args.batch_size),
                              ("lr", args.lr)) if v is not None}
    cfg = default_config(args.net, seed=args.seed, **over)
    _, card, path = train_holdout(args.net, args.holdout, args.data_dir, config=cfg,
                                  out_root=args.out_dir,
                                  ppn_root=getattr(args, "ppn_dir", None))
    print(_table(card["test_metrics"]))
    print(f"wrote {path} (+ .json); training {card['train_seconds']} s, "
          f"compile {card['compile_seconds']} s")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(card, fh, indent=2)
    return 0


def run_eval(args) -> int:
    import numpy as np

    from zonojax.models import evaluate_holdout

    m, preds, _ = evaluate_holdout(args.net, args.holdout, args.data_dir,
                                   weights_root=args.weights_dir, n_samples=args.samples,
                                   scale=args.scale)
    print(f"{args.net} on {args.holdout} test ({m['sample_definition']}):")
    print(_table(m))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(m, fh, indent=2)
    if args.dump:
        np.savez_compressed(args.dump, **{k: np.asarray(v) for k, v in preds.items()})
    return 0
