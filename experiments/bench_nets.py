"""Inference throughput of PPN and ESN (samples/s), and the training times in the cards.

Side by side in one run: PPN alone, ESN alone, and the planner's chain (PPN for K
neighbours -> neighbour points -> ESN), jitted, at several batch sizes; compile time
reported separately; the median of ``--repeats`` timed calls.

    PYTHONPATH=. python experiments/bench_nets.py [--json bench_nets.json]
"""

from __future__ import annotations

import argparse
import json
import platform

import jax
import jax.numpy as jnp
import numpy as np
from _timing import first_and_median

from zonojax.models import (
    LATENT_DIM,
    esn_predict,
    load_card,
    load_pretrained,
    ppn_predict,
    predict_neighbors,
)

HOLDOUTS = ("eth", "hotel", "univ", "zara1", "zara2")


def _time(fn, args, repeats):
    _, compile_s, median_s, _ = first_and_median(fn, args, repeats)
    return compile_s, median_s


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batches", type=int, nargs="*", default=[1, 64, 4096])
    ap.add_argument("--neighbors", type=int, default=8)
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    pp, pe = load_pretrained("ppn", "univ"), load_pretrained("esn", "univ")
    rng = np.random.default_rng(0)
    k = args.neighbors

    @jax.jit
    def ppn(past, nxt):
        return ppn_predict(pp, past, nxt, jnp.zeros(past.shape[:-2] + (LATENT_DIM,)))

    @jax.jit
    def esn(goal, pts, nxt):
        return esn_predict(pe, goal, pts, nxt, jnp.zeros(goal.shape[:-1] + (LATENT_DIM,)))

    @jax.jit
    def chain(nb_past, mask, goal, nxt):
        zons, pts = predict_neighbors(pp, nb_past, mask, nxt)
        return zons, esn_predict(pe, goal, pts, nxt, jnp.zeros(goal.shape[:-1] + (LATENT_DIM,)))

    rows = []
    print(f"device: {jax.devices()[0].device_kind} ({platform.machine()}), "
          f"median of {args.repeats}")
    print(f"{'batch':>6s} {'net':>14s} {'compile s':>10s} {'call ms':>9s} {'samples/s':>12s}")
    for b in args.batches:
        f = lambda *s: jnp.asarray(rng.normal(size=s), jnp.float32)
        cases = {
            "ppn": (ppn, (f(b, 8, 2), f(b, 2))),
            "esn": (esn, (f(b, 2), f(b, 8, 2), f(b, 2))),
            f"ppn x{k} + esn": (chain, (f(b, k, 8, 2), jnp.ones((b, k), bool), f(b, 2),
                                        f(b, 2))),
        }
        for name, (fn, a) in cases.items():
            c, t = _time(fn, a, args.repeats)
            rows.append({"batch": b, "net": name, "compile_s": c, "call_s": t,
                         "samples_per_s": b / t})
            print(f"{b:6d} {name:>14s} {c:10.2f} {1e3 * t:9.3f} {b / t:12.0f}")
    ratio = {r["batch"]: r["call_s"] for r in rows if r["net"] == "esn"}
    for r in rows:
        if r["net"] != "esn":
            r["ratio_to_esn"] = r["call_s"] / ratio[r["batch"]]
    train = []
    print(f"\n{'net':4s} {'holdout':7s} {'train s':>8s} {'compile s':>9s} {'total s':>8s} "
          f"{'epochs':>6s} {'machine'}")
    for net in ("ppn", "esn"):
        for h in HOLDOUTS:
            try:
                c = load_card(net, h)
            except FileNotFoundError:
                continue
            train.append({"net": net, "holdout": h, "train_s": c["train_seconds"],
                          "compile_s": c["compile_seconds"], "total_s": c["total_seconds"],
                          "epochs": c["config"]["epochs"], "machine": c["machine"]})
            print(f"{net:4s} {h:7s} {c['train_seconds']:8.1f} {c['compile_seconds']:9.1f} "
                  f"{c['total_seconds']:8.1f} {c['config']['epochs']:6d} {c['machine']}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"device": jax.devices()[0].device_kind, "inference": rows,
                       "training": train}, fh, indent=2)


if __name__ == "__main__":
    main()
