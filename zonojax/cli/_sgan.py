"""``zonojax train sgan`` and ``zonojax eval sgan``: our Social-GAN crowd model.

``train`` and ``eval`` are shared parents: each model adds itself as a sub-command of them
(``zonojax train <model>``); whichever module registers first creates the parent.
"""

from __future__ import annotations

import json
import platform
import time

from zonojax.cli._common import HOLDOUTS, model_parsers, positive_int

PUBLISHED = {
    # Gupta et al. 2018, Table 1: ADE / FDE (m), 8 observed / 12 predicted, best of 20.
    "source": "Gupta et al., Social GAN, CVPR 2018, Table 1 (t_pred = 12, 4.8 s)",
    "sgan_20v_20": {"eth": [0.81, 1.52], "hotel": [0.72, 1.61], "univ": [0.60, 1.26],
                    "zara1": [0.34, 0.69], "zara2": [0.42, 0.84], "avg": [0.58, 1.18]},
    "sgan_20vp_20": {"eth": [0.87, 1.62], "hotel": [0.67, 1.37], "univ": [0.76, 1.52],
                     "zara1": [0.35, 0.68], "zara2": [0.42, 0.84], "avg": [0.61, 1.21]},
    "linear": {"eth": [1.33, 2.94], "hotel": [0.39, 0.72], "univ": [0.82, 1.59],
               "zara1": [0.62, 1.21], "zara2": [0.77, 1.48], "avg": [0.79, 1.59]},
}
SUBSET_SCENES = 24


def register(sub) -> None:
    tr = model_parsers(sub, "train", "train a model").add_parser(
        "sgan", help="train our Social-GAN crowd model on ETH/UCY (leave-one-out)")
    tr.add_argument("--holdout", required=True, choices=HOLDOUTS, help="held-out dataset")
    tr.add_argument("--data-dir", default=None, help="ETH/UCY root (default: $ZONOJAX_DATA)")
    tr.add_argument("--out", default=None, help="weights folder (default: the package's "
                                                "zonojax/weights/sgan)")
    tr.add_argument("--iterations", type=positive_int, default=None)
    tr.add_argument("--batch-size", type=positive_int, default=None)
    tr.add_argument("--best-k", type=positive_int, default=None)
    tr.add_argument("--seed", type=int, default=0)
    tr.add_argument("--max-seconds", type=float, default=None,
                    help="stop early after this much training time (the card records the "
                         "iterations done; rerun with --iterations that many to reproduce)")
    tr.add_argument("--json", default=None, help="also write the card here")
    tr.set_defaults(func=run_train)

    ev = model_parsers(sub, "eval", "evaluate a model").add_parser(
        "sgan", help="best-of-20 ADE/FDE (8 obs / 12 pred) of SGAN vs constant velocity")
    ev.add_argument("--holdout", required=True, choices=HOLDOUTS)
    ev.add_argument("--data-dir", default=None, help="ETH/UCY root (default: $ZONOJAX_DATA)")
    ev.add_argument("--weights-dir", default=None, help="default: the shipped weights")
    ev.add_argument("--num-samples", type=positive_int, default=20)
    ev.add_argument("--subset", type=positive_int, default=None,
                    help="only the first N (>= 1) test scenes (file order)")
    ev.add_argument("--seed", type=int, default=0)
    ev.add_argument("--json", default=None, help="write the metrics here")
    ev.set_defaults(func=run_eval)


def _fmt(m):
    return (f"SGAN best-of-{m['num_samples']}: ADE {m['ade']:.3f} FDE {m['fde']:.3f} m "
            f"(per agent {m['ade_agent']:.3f} / {m['fde_agent']:.3f}); constant velocity "
            f"ADE {m['cv_ade']:.3f} FDE {m['cv_fde']:.3f} m; {m['scenes']} scenes, "
            f"{m['agents']} agents")


def _sequences(sg, args, part: str, seq_len: int):
    """``sg.load_sequences`` of ``part``, with a clear error if it has no scenes at all
    (files too short for one ``seq_len``-frame sequence): SGAN cannot train or be scored
    on nothing."""
    from zonojax.data import resolve_data_dir

    seqs, hashes = sg.load_sequences(args.data_dir, args.holdout, part, seq_len)
    if not seqs:
        folder = resolve_data_dir(args.data_dir) / args.holdout / part
        raise ValueError(
            f"no {part} scenes in {str(folder)!r} (holdout {args.holdout}): SGAN needs "
            f">= 2 pedestrians present together at {seq_len} consecutive annotated frames")
    return seqs, hashes


def run_train(args) -> int:
    import dataclasses

    import jax

    from zonojax.sim.crowds import sgan as sg

    over = {k: v for k, v in (("iterations", args.iterations), ("batch_size", args.batch_size),
                              ("best_k", args.best_k)) if v is not None}
    cfg = sg.SGANConfig(seed=args.seed, **over)
    print(f"SGAN train, holdout {args.holdout}: {cfg}")
    seqs, h_train = _sequences(sg, args, "train", cfg.obs_len + cfg.pred_len)
    val, h_val = _sequences(sg, args, "val", cfg.obs_len + cfg.pred_len)
    test, h_test = _sequences(sg, args, "test", cfg.obs_len + cfg.pred_len)
    data = sg.pad_sequences(seqs)
    print(f"  {data.count} training scenes ({data.agents} agents); buckets "
          f"{ {b: t.shape[0] for b, (t, _) in data.buckets.items()} }")
    t0 = time.perf_counter()
    gv, _, hist = sg.train(cfg, data, max_seconds=args.max_seconds)
    seconds = time.perf_counter() - t0
    done = hist[-1]["iteration"] if hist else 0
    cfg = dataclasses.replace(cfg, iterations=done)
    params = sg.SGANParams(gv, cfg)
    metrics = {"test": sg.evaluate(params, sg.pad_sequences(test)),
               "val": sg.evaluate(params, sg.pad_sequences(val)),
               "subset": sg.evaluate(params, sg.pad_sequences(test[:SUBSET_SCENES]))}
    metrics["subset"]["scenes_from"] = f"first {SUBSET_SCENES} test scenes in file order"
    print("  test: " + _fmt(metrics["test"]))
    card = {
        "model": "sgan", "holdout": args.holdout, "config": dataclasses.asdict(cfg),
        "seed": args.seed, "training_seconds": round(seconds, 1),
        "device": f"{jax.devices()[0].device_kind} ({jax.default_backend()})",
        "host": platform.node(), "jax": jax.__version__,
        "command": f"zonojax train sgan --holdout {args.holdout} --iterations {done} "
                   f"--batch-size {cfg.batch_size} --best-k {cfg.best_k} --seed {args.seed}",
        "data": {"train": h_train, "val": h_val, "test": h_test,
                 "train_scenes": data.count, "train_agents": data.agents},
        "losses": hist, "metrics": metrics, "published": PUBLISHED,
    }
    out = args.out or str(sg.WEIGHTS_DIR)
    w, c = sg.save_sgan(f"{out}/{args.holdout}", gv, card)
    print(f"  wrote {w} and {c} ({seconds:.0f} s training, {done} iterations)")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(card, fh, indent=2)
    return 0


def run_eval(args) -> int:
    from zonojax.sim.crowds import sgan as sg

    cfg = sg.load_card(args.holdout, args.weights_dir)["config"]  # cheap: a JSON card
    test, _ = _sequences(sg, args, "test", cfg.get("obs_len", 8) + cfg.get("pred_len", 12))
    if args.subset is not None:
        test = test[: args.subset]
    params = sg.load_sgan(args.holdout, args.weights_dir)
    m = sg.evaluate(params, sg.pad_sequences(test), args.num_samples, args.seed)
    pub = {k: v.get(args.holdout) for k, v in PUBLISHED.items() if isinstance(v, dict)}
    m.update(holdout=args.holdout, published=pub, published_source=PUBLISHED["source"])
    print(f"holdout {args.holdout}: " + _fmt(m))
    print(f"  published (ADE, FDE): SGAN-20V-20 {pub['sgan_20v_20']}, SGAN-20VP-20 "
          f"{pub['sgan_20vp_20']}, linear {pub['linear']}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(m, fh, indent=2)
    return 0
