"""Crowd-model throughput: crowd steps per second for 5 / 15 / 30 pedestrians x 1 / 1000
parallel scenes, every model side by side, compile time apart from run time.

One "crowd step" is one scene advanced by 0.4 s. Each timed call runs ``--steps`` steps
in a ``lax.scan`` under ``jax.vmap`` over scenes (as the closed loop does); we report the
median of ``--reps`` calls after one compile-and-warm-up call.

  python experiments/bench_crowds.py [--json out.json] [--reps 5] [--steps 10]
"""

from __future__ import annotations

import argparse
import json
import platform

import jax
import jax.numpy as jnp
from _timing import first_and_median

from zonojax.sim import crowds


def _params(name, holdout="univ"):
    if name == "sgan":
        try:
            return crowds.load_sgan(holdout), "shipped weights"
        except FileNotFoundError:
            return crowds.SGANParams(crowds.init_sgan(jax.random.key(0))[0]), "random weights"
    return crowds.default_params(name), ""


def bench_one(params, n_agents, n_scenes, steps, reps):
    keys = jax.random.split(jax.random.key(0), n_scenes)
    state = jax.vmap(lambda k: crowds.init_random(k, n_agents, n_agents))(keys)
    t = jnp.arange(8, dtype=jnp.float32)[:, None] * 0.4
    robot = jnp.broadcast_to(jnp.array([0.0, 7.0]) + t * jnp.array([0.8, 0.0]), (n_scenes, 8, 2))

    def roll(s, r, k):
        def body(c, kk):
            return crowds.step(params, c, r, kk), None
        return jax.lax.scan(body, s, jax.random.split(k, steps))[0]

    f = jax.jit(jax.vmap(roll))
    out, compile_s, med, _ = first_and_median(
        f, (state, robot, keys), reps,
        next_args=lambda i, prev: (prev, robot, jax.random.split(jax.random.key(i + 1),
                                                                 n_scenes)))
    return {"compile_s": compile_s, "median_s": med,
            "steps_per_s": n_scenes * steps / med,
            "finite": bool(jnp.isfinite(out.history).all())}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", nargs="*", default=["constant_velocity", "social_force", "sgan"])
    ap.add_argument("--agents", nargs="*", type=int, default=[5, 15, 30])
    ap.add_argument("--scenes", nargs="*", type=int, default=[1, 1000])
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    dev = jax.devices()[0]
    print(f"device: {dev.device_kind} ({jax.default_backend()}), host {platform.node()}, "
          f"jax {jax.__version__}; {args.steps} steps per call, median of {args.reps}")
    rows = []
    print(f"{'model':18s} {'agents':>6s} {'scenes':>6s} {'compile s':>9s} {'call ms':>9s} "
          f"{'steps/s':>11s} {'vs cv':>7s}")
    for n in args.agents:
        for b in args.scenes:
            base = None
            for name in args.models:
                params, note = _params(name)
                r = bench_one(params, n, b, args.steps, args.reps)
                base = r["steps_per_s"] if name == "constant_velocity" else base
                ratio = r["steps_per_s"] / base if base else float("nan")
                rows.append({"model": name, "agents": n, "scenes": b, "note": note,
                             "ratio_vs_cv": ratio, **r})
                print(f"{name:18s} {n:6d} {b:6d} {r['compile_s']:9.2f} "
                      f"{1e3 * r['median_s']:9.2f} {r['steps_per_s']:11.0f} {ratio:7.3f}",
                      flush=True)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"device": dev.device_kind, "backend": jax.default_backend(),
                       "steps": args.steps, "reps": args.reps, "rows": rows}, fh, indent=2)


if __name__ == "__main__":
    main()
