"""ESN-MPC benchmark: our JAX solver vs CasADi+IPOPT on identical scenarios, interleaved.

    python experiments/bench_mpc.py                       # CPU: latency + agreement + vmap 64
    python experiments/bench_mpc.py --agreement 200       # + 200-scenario IPOPT cross-check
    python experiments/bench_mpc.py --gpu --sizes 1024 4096 16384   # batched throughput only
    python experiments/bench_mpc.py --gpu --sizes 16384 --lanes 2048 4096   # + work queue
    python experiments/bench_mpc.py --nan-check 10000     # randomized edge cases, no NaN
    python experiments/bench_mpc.py --nan-check 10000 --nan-via vmap --polish   # jax.vmap(solve)
    python experiments/bench_mpc.py --cold-starts 2       # the two-start configuration
    python experiments/bench_mpc.py --polish              # with the second pass

Networks: the shipped pretrained PPN/ESN if ``zonojax.models.load_pretrained`` has them,
else the hand-built stand-ins of ``zonojax.mpc.demo_params`` (said in the output).
Every scenario gives the planner ``n`` pedestrians inside its 4 m sensing radius, padded to
a fixed ``P = 30`` (one compilation for every crowd size). Compile time is reported
separately; latency is wall time of one ``solve`` after compilation (``block_until_ready``),
measured twice: interleaved (each scenario: ours cold, ours warm, IPOPT, so each solver runs
right after the other, its caches cold) and back to back (each solver alone over the same
scenarios, ours ``--repeats`` times), plus ours after ``--pause`` s of idling before each call
(a controller's duty cycle).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import platform
import time

import jax
import jax.numpy as jnp
import numpy as np
from _timing import first_and_median, timed

from zonojax import mpc

P_MAX = 30
# statuses whose plan keeps every constraint (solved, capped, stalled short of the stationarity test)
HOLDS = (mpc.SOLVED, mpc.FEASIBLE, mpc.STALLED)


def networks():
    from zonojax import models
    if hasattr(models, "load_pretrained"):
        try:
            return models.load_pretrained("ppn"), models.load_pretrained("esn"), "pretrained"
        except FileNotFoundError:
            pass
    pp, ep = mpc.demo_params()
    return pp, ep, "demo (untrained constant-velocity stand-ins)"


def scenario(rng, pp, ep, n, p_max=P_MAX, edge=False):
    return mpc.random_problem(rng, pp, ep, n, p_max, goal=(10.0, 10.0), edge_cases=edge)


def violation(prob, cfg, u):
    m = mpc.plan_margins(prob, cfg, jnp.asarray(u, prob.x0.dtype))
    parts = [np.max(m.velocity), np.max(m.containment), np.max(m.input)]
    if m.collision.size:
        parts.append(np.max(m.collision))
    return max(0.0, max(float(p) for p in parts))


def stats(ts):
    ts = np.asarray(ts) * 1e3
    return {"median_ms": float(np.median(ts)), "p95_ms": float(np.percentile(ts, 95)),
            "n": int(ts.size)}


def latency(args, pp, ep, cfg, out):
    from zonojax.mpc import ReferenceSolver

    rng = np.random.default_rng(args.seed)
    # the first calls (the scenario drawn inside the timed call, as always)
    out["compile_s"] = timed(lambda: mpc.solve(scenario(rng, pp, ep, 5), cfg))[1]
    ws_probe = mpc.shift_warm_start(mpc.solve(scenario(rng, pp, ep, 5), cfg))
    out["compile_warm_s"] = timed(lambda: mpc.solve(scenario(rng, pp, ep, 5), cfg,
                                                    ws_probe))[1]
    rows = []
    for n in args.peds:
        ref, build = timed(ReferenceSolver, pp, ep, n, cfg, max_iter=args.ipopt_iter)
        t_cold, t_warm, t_ip, gaps, v_ours, v_ip = [], [], [], [], [], []
        n_ours_ok = n_ip_ok = n_both = 0
        probs, rprobs = [], []
        for k in range(args.scenarios):
            prob = scenario(rng, pp, ep, n)
            probs.append(prob)
            # ours, cold
            sol, t = timed(mpc.solve, prob, cfg)
            t_cold.append(t)
            # ours, warm-started from the shifted previous plan of a slightly older
            # observation (what the closed loop does every step)
            ws = mpc.shift_warm_start(sol)
            t_warm.append(timed(mpc.solve, prob, cfg, ws)[1])
            # IPOPT on the identical NLP (its time: the IPOPT call only)
            hist = np.asarray(prob.ped_history[:n]) if n else np.zeros((0, 8, 2))
            rprob = mpc.make_problem(prob.x0, prob.goal, hist, pp, ep, max_pedestrians=n)
            rprobs.append(rprob)
            r = ref.solve(rprob)
            t_ip.append(r["solve_time_s"])
            vo, vi = float(sol.stats.max_violation), violation(rprob, cfg, r["u"])
            v_ours.append(vo)
            v_ip.append(vi)
            ok_o = int(sol.status) in HOLDS
            ok_i = vi <= 1e-4
            n_ours_ok += ok_o
            n_ip_ok += ok_i
            if ok_o and ok_i:
                n_both += 1
                gaps.append((float(sol.stats.cost) - r["cost"]) / abs(r["cost"]))
        # back to back: each solver alone over the same scenarios (its code and data in
        # cache; the interleaved numbers above each run right after the other solver)
        t_blk, t_ip_blk = [], []
        for _ in range(args.repeats):
            for prob in probs:
                t_blk.append(timed(mpc.solve, prob, cfg)[1])
        for rprob in rprobs:
            t_ip_blk.append(ref.solve(rprob)["solve_time_s"])
        # paused: each solve after the process idled for --pause s, as in a control loop
        # (2.5 Hz on the Digit); the CPU's caches and XLA's worker threads go cold
        t_pause = []
        for prob in probs:
            time.sleep(args.pause)
            t_pause.append(timed(mpc.solve, prob, cfg)[1])
        row = {"peds": n, "ours_cold": stats(t_cold), "ours_warm": stats(t_warm),
               "ipopt": stats(t_ip), "ipopt_build_s": build,
               "ours_cold_back_to_back": stats(t_blk),
               "ours_cold_after_pause": stats(t_pause), "pause_s": args.pause,
               "ipopt_back_to_back": stats(t_ip_blk),
               "ratio_median_back_to_back": float(np.median(t_ip_blk) / np.median(t_blk)),
               "ratio_median_ipopt_over_ours_cold": float(np.median(t_ip) / np.median(t_cold)),
               "ratio_median_ipopt_over_ours_warm": float(np.median(t_ip) / np.median(t_warm)),
               "feasible_ours": n_ours_ok, "feasible_ipopt": n_ip_ok, "feasible_both": n_both,
               "cost_gap_median": float(np.median(gaps)) if gaps else None,
               "cost_gap_max": float(np.max(gaps)) if gaps else None,
               "violation_ours_max_when_feasible": float(max(
                   [v for v in v_ours if v <= 1e-4], default=0.0)),
               "violation_ipopt_median": float(np.median(v_ip))}
        rows.append(row)
        print(f"peds {n:2d}: ours cold {row['ours_cold']['median_ms']:7.2f} ms "
              f"(p95 {row['ours_cold']['p95_ms']:7.2f}), warm {row['ours_warm']['median_ms']:7.2f}"
              f" ms | IPOPT {row['ipopt']['median_ms']:8.2f} ms (p95 {row['ipopt']['p95_ms']:8.2f})"
              f" | ratio {row['ratio_median_ipopt_over_ours_cold']:6.1f}x cold, "
              f"{row['ratio_median_ipopt_over_ours_warm']:6.1f}x warm | back to back ours "
              f"{row['ours_cold_back_to_back']['median_ms']:7.2f} ms IPOPT "
              f"{row['ipopt_back_to_back']['median_ms']:8.2f} ms "
              f"({row['ratio_median_back_to_back']:5.1f}x) | after {args.pause} s pause "
              f"{row['ours_cold_after_pause']['median_ms']:7.2f} ms | feasible ours "
              f"{n_ours_ok}/{args.scenarios} IPOPT {n_ip_ok}/{args.scenarios} | cost gap "
              f"median {row['cost_gap_median']} max {row['cost_gap_max']}", flush=True)
    out["latency"] = rows


def agreement(args, pp, ep, cfg, out):
    """Random scenarios with 0-30 pedestrians: cost gap and violations vs IPOPT."""
    from zonojax.mpc import ReferenceSolver

    rng = np.random.default_rng(args.seed + 1)
    refs, cases = {}, []
    for k in range(args.agreement):
        n = int(rng.choice([0, 2, 5, 10, 15, 20, 30]))  # a few crowd sizes: one IPOPT build each
        prob = scenario(rng, pp, ep, n)
        sol = mpc.solve(prob, cfg)
        if n not in refs:
            refs[n] = ReferenceSolver(pp, ep, n, cfg, max_iter=args.ipopt_iter)
        hist = np.asarray(prob.ped_history[:n]) if n else np.zeros((0, 8, 2))
        rprob = mpc.make_problem(prob.x0, prob.goal, hist, pp, ep, max_pedestrians=n)
        r = refs[n].solve(rprob)
        vi = violation(rprob, cfg, r["u"])
        cases.append({"peds": n, "ours_status": mpc.STATUS_NAMES[int(sol.status)],
                      "ours_cost": float(sol.stats.cost),
                      "ours_violation": float(sol.stats.max_violation),
                      "ipopt_status": r["status"], "ipopt_cost": r["cost"],
                      "ipopt_violation": vi})
        if (k + 1) % 20 == 0:
            print(f"agreement {k + 1}/{args.agreement}", flush=True)
    holds = {mpc.STATUS_NAMES[k] for k in HOLDS}
    both = [c for c in cases if c["ours_status"] in holds and c["ipopt_violation"] <= 1e-4]
    gaps = [(c["ours_cost"] - c["ipopt_cost"]) / abs(c["ipopt_cost"]) for c in both]
    out["agreement"] = {
        "scenarios": len(cases), "both_feasible": len(both),
        "ours_only_feasible": sum(c["ours_status"] in holds
                                  and c["ipopt_violation"] > 1e-4 for c in cases),
        "ipopt_only_feasible": sum(c["ours_status"] not in holds
                                   and c["ipopt_violation"] <= 1e-4 for c in cases),
        "neither_feasible": sum(c["ours_status"] not in holds
                                and c["ipopt_violation"] > 1e-4 for c in cases),
        "within_1pct_or_lower": int(sum(g <= 0.01 for g in gaps)),
        "cost_gap_median": float(np.median(gaps)) if gaps else None,
        "cost_gap_max": float(np.max(gaps)) if gaps else None,
        "ours_violation_max_when_feasible": float(max(
            [c["ours_violation"] for c in both], default=0.0)),
        "worse_than_1pct": [c for c, g in zip(both, gaps) if g > 0.01],
    }
    print(json.dumps({k: v for k, v in out["agreement"].items() if k != "worse_than_1pct"}))


def throughput(args, pp, ep, cfg, out, sizes):
    """solves/s of ``solve_batch`` on ``b`` random problems (0-30 pedestrians), plain vmap
    and, for each ``--lanes`` value below ``b``, the work queue, on the same problems."""
    rng = np.random.default_rng(args.seed + 2)
    base = [scenario(rng, pp, ep, int(rng.integers(0, 31))) for _ in range(256)]
    rows = []
    for b in sizes:
        probs, stack_s = timed(lambda b=b: mpc.stack_problems([base[i % len(base)]
                                                               for i in range(b)]))
        print(f"batch {b:6d}: stack_problems {stack_s:.3f} s", flush=True)
        ref = None
        for lanes in [None] + sorted({x for x in args.lanes if x < b}):
            def run(probs=probs, lanes=lanes):
                return jax.block_until_ready(mpc.solve_batch(probs, cfg, lanes=lanes))

            sols, comp, t, _ = first_and_median(run, (), args.repeats)
            st = np.asarray(sols.status)
            it = np.asarray(sols.stats.iterations)
            row = {"batch": b, "lanes": lanes, "stack_s": stack_s, "first_call_s": comp,
                   "median_s": t,
                   "solves_per_s": b / t, "solved_or_feasible": int(np.sum(np.isin(st, HOLDS))),
                   "mean_iterations": float(it.mean()), "max_iterations": int(it.max()),
                   "nan": int(np.sum(~np.isfinite(np.asarray(sols.u))))}
            if ref is None:
                ref, ref_t = sols, t
            else:  # the same problems as the plain vmap: how often the plan is the same
                du = np.abs(np.asarray(sols.u) - np.asarray(ref.u)).max(axis=(1, 2))
                row["plans_within_1mm_of_vmap"] = int(np.sum(du <= 1e-3))
                row["speedup_vs_vmap"] = ref_t / t
            rows.append(row)
            print(f"batch {b:6d} lanes {lanes!s:>6}: {t * 1e3:9.2f} ms -> {b / t:10.0f} "
                  f"solves/s (first call {comp:.1f} s, solved/feasible "
                  f"{row['solved_or_feasible']}/{b}, iterations mean {it.mean():.1f})",
                  flush=True)
    out["throughput"] = rows


def nan_check(args, pp, ep, cfg, out):
    rng = np.random.default_rng(args.seed + 3)
    chunk = min(args.chunk, args.nan_check)
    bad = counts = 0
    status = np.zeros(len(mpc.STATUS_NAMES), int)
    # "batch": solve_batch (its own second-pass queue); "vmap": jax.vmap of the single
    # solve, the path a user's own vmap takes (with --polish, the one-loop two-pass solve)
    vmapped = jax.jit(jax.vmap(lambda p: mpc.solve(p, cfg), in_axes=(mpc.problem_batch_axes(),)))
    solve_all = mpc.solve_batch if args.nan_via == "batch" else lambda ps, _cfg: vmapped(ps)
    for start in range(0, args.nan_check, chunk):
        probs = [scenario(rng, pp, ep, int(rng.integers(0, 31)), edge=True)
                 for _ in range(chunk)]
        sols = jax.block_until_ready(solve_all(mpc.stack_problems(probs), cfg))
        u = np.asarray(sols.u)
        bad += int(np.sum(~np.all(np.isfinite(u), axis=(1, 2))))
        counts += chunk
        status += np.bincount(np.asarray(sols.status), minlength=len(status))
        print(f"nan-check {counts}/{args.nan_check}: non-finite plans {bad}", flush=True)
    out["nan_check"] = {"scenarios": counts, "non_finite_plans": bad, "via": args.nan_via,
                        "status_counts": dict(zip(mpc.STATUS_NAMES.values(), status.tolist()))}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--peds", type=int, nargs="+", default=[0, 5, 15, 30])
    ap.add_argument("--scenarios", type=int, default=20, help="scenarios per crowd size")
    ap.add_argument("--ipopt-iter", type=int, default=50)
    ap.add_argument("--agreement", type=int, default=0)
    ap.add_argument("--gpu", action="store_true", help="batched throughput only (no casadi)")
    ap.add_argument("--sizes", type=int, nargs="+", default=None)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--lanes", type=int, nargs="*", default=[],
                    help="also time solve_batch(..., lanes=L) (work queue) for each L")
    ap.add_argument("--pause", type=float, default=0.3,
                    help="idle time (s) before each 'after pause' solve")
    ap.add_argument("--nan-check", type=int, default=0)
    ap.add_argument("--chunk", type=int, default=500)
    ap.add_argument("--nan-via", choices=("batch", "vmap"), default="batch",
                    help="NaN check through solve_batch (default) or jax.vmap(solve)")
    ap.add_argument("--skip-latency", action="store_true")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--cold-starts", type=int, default=1,
                    help="MPCConfig.cold_starts (1 = default; 2 = also from zero inputs)")
    ap.add_argument("--polish", action=argparse.BooleanOptionalAction,
                    default=mpc.MPCConfig().polish,
                    help="MPCConfig.polish, the second pass after a capped FEASIBLE end "
                         "(default: the config's)")
    ap.add_argument("--max-iter", type=int, default=None,
                    help="MPCConfig.max_iter (default: the config's)")
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    pp, ep, kind = networks()
    cfg = mpc.MPCConfig(cold_starts=args.cold_starts, polish=args.polish)
    if args.max_iter is not None:
        cfg = dataclasses.replace(cfg, max_iter=args.max_iter)
    out = {"machine": {"platform": platform.platform(), "processor": platform.processor(),
                       "devices": [str(d) for d in jax.devices()], "jax": jax.__version__},
           "networks": kind,
           "config": {"max_iter": cfg.max_iter, "P": P_MAX, "cold_starts": cfg.cold_starts,
                      "infeasible_patience": cfg.infeasible_patience, "polish": cfg.polish,
                      "grid_points": cfg.grid_points}}
    print(f"devices {out['machine']['devices']}, networks: {kind}", flush=True)
    if args.gpu:
        throughput(args, pp, ep, cfg, out, args.sizes or [1024, 4096, 16384])
    else:
        if not args.skip_latency:
            latency(args, pp, ep, cfg, out)
        if args.agreement:
            agreement(args, pp, ep, cfg, out)
        throughput(args, pp, ep, cfg, out, args.sizes or [64])
    if args.nan_check:
        nan_check(args, pp, ep, cfg, out)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=1)
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
