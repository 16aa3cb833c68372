"""ESN-MPC's safety settings side by side: the closed-loop measures of ``zonojax navigate``
(same trials: ``PRNGKey(seed)``, crowds padded to the largest density) for several
:func:`zonojax.sim.evaluate.esn_mpc_config` variants, one table and one JSON.

    python experiments/sweep_safety.py --trials 100 --json sweep.json \\
        --variant default \\
        --variant recovery_horizon=4 \\
        --variant prediction_inflation=0.15,recovery_horizon=10

A variant is ``default`` (the shipped settings) or comma-separated ``name=value`` overrides
of ``esn_mpc_config``'s arguments (``safety_distance``, ``prediction_inflation``,
``clearance_growth``, ``recovery_horizon``, ``speed_inflation``, ``recovery_hysteresis``).
"""

from __future__ import annotations

import argparse
import inspect
import json
import sys
import time

import jax
import numpy as np


def parse_variant(text: str) -> dict:
    from zonojax.sim.evaluate import esn_mpc_config

    if text == "default":
        return {}
    allowed = set(inspect.signature(esn_mpc_config).parameters) - {"ped_penalty",
                                                                    "safety_margin"}
    out = {}
    for item in text.split(","):
        name, sep, value = item.partition("=")
        if not sep or name not in allowed:
            raise SystemExit(f"sweep_safety: bad variant item {item!r}; expected name=value "
                             f"with name in {sorted(allowed)}")
        try:
            out[name] = int(value) if name == "recovery_horizon" else float(value)
        except ValueError:
            raise SystemExit(f"sweep_safety: {name} needs a number, got {value!r}") from None
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--trials", type=int, default=100)
    p.add_argument("--steps", type=int, default=100)
    p.add_argument("--pedestrians", type=int, nargs="+", default=[5, 15, 30])
    p.add_argument("--crowd", nargs="+", default=["sgan", "social_force"])
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--variant", action="append", default=None)
    p.add_argument("--json", default=None)
    a = p.parse_args()

    from zonojax.models import load_pretrained
    from zonojax.sim import env as E
    from zonojax.sim import evaluate as V

    variants = [(v, parse_variant(v)) for v in (a.variant or ["default"])]
    ppn, esn = load_pretrained("ppn", "univ"), load_pretrained("esn", "univ")
    n_max = max(a.pedestrians)
    rows, t0 = [], time.perf_counter()
    for crowd_name in a.crowd:
        crowd = V.make_crowd(crowd_name)
        for label, kw in variants:
            planner = V.esn_mpc(ppn, esn, config=V.esn_mpc_config(**kw))
            for n in a.pedestrians:
                env = E.EnvConfig(n_pedestrians=n, max_pedestrians=n_max, n_steps=a.steps)
                res = V.run_trials(env, crowd, planner, jax.random.PRNGKey(a.seed), a.trials,
                                   progress=True, label=f"[{crowd_name} {label} {n}] ",
                                   stop_when_done=True)
                s = res.summary()
                counts = np.asarray(res.metrics.status_counts).sum(0)
                rows.append({"crowd": crowd_name, "variant": label, "pedestrians": n,
                             "success_rate": s["success_rate"],
                             "collision_rate": s["collision_rate"],
                             "robot_caused_collision_rate": s["robot_caused_collision_rate"],
                             "min_distance_median": s["min_distance"]["median"],
                             "steps_to_goal_median": s["steps_to_goal"]["median"],
                             "status_counts": counts.tolist(),
                             "wall_s": res.run_s, "compile_s": res.compile_s})
                r = rows[-1]
                print(f"{crowd_name:12s} {label:50s} {n:2d}  succ {r['success_rate']:.2f}  "
                      f"coll {r['collision_rate']:.2f}  robot {r['robot_caused_collision_rate']:.2f}"
                      f"  min d {r['min_distance_median']:.2f}  steps "
                      f"{r['steps_to_goal_median'] or float('nan'):.0f}", flush=True)
                write(a.json, rows, a, time.perf_counter() - t0)  # after every row
    total = time.perf_counter() - t0
    print(f"total {total:.1f} s on {jax.devices()[0].device_kind}", file=sys.stderr)
    write(a.json, rows, a, total)


def write(path, rows, a, total) -> None:
    if path:
        with open(path, "w") as f:
            json.dump({"rows": rows, "trials": a.trials, "seed": a.seed, "total_s": total,
                       "device": jax.devices()[0].device_kind, "jax": jax.__version__}, f,
                      indent=1)


if __name__ == "__main__":
    main()
