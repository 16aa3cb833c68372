"""Wall time of a batch of closed-loop trials (default: 1000 trials x 100 steps x 30
pedestrians, SGAN crowd, ESN-MPC with the shipped UNIV weights), sharded over all visible
devices. Compile time is reported separately; the run is the full 100 steps (no early stop)
with nothing recorded but the trajectories.

    python experiments/bench_navigate.py --trials 1000 --json bench.json

``--lanes L [L ...]``: also run ESN-MPC with each step's trials solved as one work queue of
``L`` lanes (``esn_mpc(..., lanes=L)``), on the same trials in the same run, and report the
wall-time ratio to the lockstep vmap (without ``--lanes``: lockstep only, the default).
"""

from __future__ import annotations

import argparse
import json

import jax
from _timing import timed


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--trials", type=int, default=1000)
    p.add_argument("--steps", type=int, default=100)
    p.add_argument("--pedestrians", type=int, default=30)
    p.add_argument("--also", type=int, nargs="*", default=[],
                   help="further crowd sizes to run after the timed one (same compile: the "
                        "crowd is padded to --pedestrians slots)")
    p.add_argument("--crowd", default="sgan")
    p.add_argument("--planner", default="esn_mpc")
    p.add_argument("--chunk", type=int, default=25)
    p.add_argument("--repeats", type=int, default=1)
    p.add_argument("--lanes", type=int, nargs="*", default=[],
                   help="work-queue lane counts to compare with the lockstep planner")
    p.add_argument("--json", default=None)
    a = p.parse_args()
    if any(n < 1 for n in a.lanes):
        p.error("--lanes must be >= 1")

    from zonojax.sim import env as E
    from zonojax.sim import evaluate as V
    from zonojax.sim.evaluate import make_crowd, make_planner
    from zonojax.utils import machine_info

    crowd = make_crowd(a.crowd)
    planner = make_planner(a.planner)
    env = E.EnvConfig(n_pedestrians=a.pedestrians, n_steps=a.steps)

    def timed_runs(pl):
        """``--repeats + 1`` runs (the first compiles; run ``r`` uses key ``r``, so every
        planner gets the same trials) and the best run time after the first."""
        runs = []
        for r in range(a.repeats + 1):
            res, total = timed(V.run_trials, env, crowd, pl, jax.random.PRNGKey(r), a.trials,
                               chunk=a.chunk)
            runs.append({"compile_s": res.compile_s, "run_s": res.run_s,
                         "total_s": total, "summary": res.summary()})
            print(json.dumps({k: v for k, v in runs[-1].items() if k != "summary"}),
                  flush=True)
        return runs, min(x["run_s"] for x in runs[1:] or runs)

    runs, lock = timed_runs(planner)
    out = {"trials": a.trials, "steps": a.steps, "pedestrians": a.pedestrians,
           "crowd": a.crowd, "planner": a.planner, "machine": machine_info(), "runs": runs,
           "trial_steps_per_s": a.trials * a.steps / lock}
    out["queue"] = {}
    for lanes in a.lanes:
        qruns, best = timed_runs(make_planner(a.planner, lanes=lanes))
        out["queue"][lanes] = {"runs": qruns, "trial_steps_per_s": a.trials * a.steps / best,
                               "run_s_ratio_to_lockstep": best / lock}
        print(json.dumps({"lanes": lanes, "compile_s": qruns[0]["compile_s"],
                          "run_s": [x["run_s"] for x in qruns], "lockstep_run_s":
                          [x["run_s"] for x in runs], "ratio": best / lock,
                          "success_rate": qruns[-1]["summary"]["success_rate"],
                          "collision_rate": qruns[-1]["summary"]["collision_rate"]}),
              flush=True)
    out["densities"] = {}
    for n in [a.pedestrians] + list(a.also):
        if n == a.pedestrians:
            s = runs[0]["summary"]
        else:
            e = E.EnvConfig(n_pedestrians=n, max_pedestrians=a.pedestrians, n_steps=a.steps)
            res = V.run_trials(e, crowd, planner, jax.random.PRNGKey(0), a.trials,
                               chunk=a.chunk)
            s = res.summary()
        out["densities"][n] = s
        print(json.dumps({"pedestrians": n, "success_rate": s["success_rate"],
                          "collision_rate": s["collision_rate"],
                          "min_distance_median": s["min_distance"]["median"],
                          "steps_to_goal_median": s["steps_to_goal"]["median"],
                          "velocity_median": s["mean_velocity"]["median"],
                          "status_counts": s["status_counts"][:4], "wall_s": s["wall_s"]}),
              flush=True)
        if a.json:
            with open(a.json, "w") as f:
                json.dump(out, f, indent=1)
    print(json.dumps({k: v for k, v in out.items() if k not in ("runs", "densities", "queue")}))


if __name__ == "__main__":
    main()
