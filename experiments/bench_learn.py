"""Cost of learning through ESN-MPC: time per sample of the batched forward solve and of the
planner loss with its implicit gradient (zonojax.learn), on real planner samples.

    python experiments/bench_learn.py                        # univ training samples, B = 16
    python experiments/bench_learn.py --batch 32 --planner safety --json out.json

Per program: the first call (compile included) and the median over ``--repeats`` further
calls, each on a different batch of ``--batch`` training samples of the holdout (shipped
networks, ``P = 10`` slots). The machine's load average is recorded beside each program:
on a shared 2-core CPU other jobs slow these timings several-fold. Programs: ``jax.vmap(mpc.solve)`` (the forward solve),
``learn.planner_loss`` (the forward through ``solve_implicit``), ``planner_loss_and_grad``
w.r.t. ESN, and w.r.t. ESN and PPN. ``--density N``: also, for ``N`` validation samples (evenly
spaced; rounded up to whole batches), how many end at a KKT point and on how many of those the plan's gradient w.r.t. ESN
and w.r.t. PPN is non-zero (per-sample gradients; zero where no row that the network shapes
is active).
"""

from __future__ import annotations

import argparse
import json
import os
import platform

import jax
import numpy as np
from _timing import first_and_median

from zonojax import learn, mpc
from zonojax.models import load_pretrained


def _time(fn, batches):
    """First call on ``batches[0]``, then the median over one call on each further batch."""
    _, first, med, runs = first_and_median(fn, (batches[0],), len(batches) - 1,
                                           next_args=lambda i, _out: (batches[i + 1],))
    return first, float(med), runs


def density(nets, cfg, lc, args):
    va = learn.load_planner_samples(None, args.holdout, "val", 10, cfg.horizon, cfg.lip)
    n = -(-args.density // args.batch) * args.batch  # whole batches: one compilation
    sel = va.samples.take(learn.val_subset(len(va.samples), n))

    def per_sample(s):
        def f(n):
            ade, hinge, valid, status = learn.sample_loss(n, s, cfg, lc)
            return ade + lc.clearance_weight * hinge, (valid, status)
        (_, (valid, status)), g = jax.value_and_grad(f, has_aux=True)(nets)
        norms = {k: jax.numpy.sqrt(sum(jax.numpy.sum(x * x) for x in jax.tree_util.tree_leaves(g[k])))
                 for k in g}
        return valid, status, norms

    fn = jax.jit(jax.vmap(per_sample))
    valid, status, ge, gp = [], [], [], []
    for i in range(0, len(sel), args.batch):
        v, st, nrm = fn(learn.as_batch(sel.take(np.arange(i, i + args.batch))))
        valid.append(np.asarray(v))
        status.append(np.asarray(st))
        ge.append(np.asarray(nrm["esn"]))
        gp.append(np.asarray(nrm["ppn"]))
    valid, ge, gp = np.concatenate(valid), np.concatenate(ge), np.concatenate(gp)
    return {"samples": len(sel), "kkt_point": int(valid.sum()),
            "statuses": learn.count_statuses(np.concatenate(status)),
            "esn_gradient_nonzero": int(((ge > 0) & valid).sum()),
            "ppn_gradient_nonzero": int(((gp > 0) & valid).sum()),
            "finite": bool(np.isfinite(ge).all() and np.isfinite(gp).all())}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--holdout", default="univ")
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--planner", choices=learn.PLANNERS, default="paper")
    ap.add_argument("--density", type=int, default=0)
    ap.add_argument("--blas-threads", type=int, default=1,
                    help="OpenBLAS threads (0: leave as the environment set them)")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)

    blas = learn.limit_openblas_threads(args.blas_threads) if args.blas_threads else []
    cfg = learn.planner_config(args.planner)
    lc = learn.LossConfig()
    nets = {"ppn": load_pretrained("ppn", args.holdout), "esn": load_pretrained("esn", args.holdout)}
    tr = learn.load_planner_samples(None, args.holdout, "train", 10, cfg.horizon, cfg.lip)
    rng = np.random.default_rng(0)
    idx = rng.choice(len(tr.samples), (args.repeats + 1, args.batch), replace=False)
    batches = [learn.as_batch(tr.samples.take(i)) for i in idx]

    solve = jax.jit(jax.vmap(lambda p: mpc.solve(p, cfg).u, in_axes=(mpc.problem_batch_axes(),)))
    loss = jax.jit(lambda b: learn.planner_loss(nets, b, cfg, lc))
    programs = {
        "forward solve (vmap mpc.solve)": lambda b: solve(learn.sample_problems(nets, b)),
        "planner loss (forward, solve_implicit)": loss,
        "loss + implicit gradient wrt ESN": lambda b: learn.planner_loss_and_grad(
            nets, b, cfg, lc, ("esn",)),
        "loss + implicit gradient wrt ESN and PPN": lambda b: learn.planner_loss_and_grad(
            nets, b, cfg, lc, ("esn", "ppn")),
    }
    out = {"holdout": args.holdout, "batch": args.batch, "planner": args.planner,
           "repeats": args.repeats, "machine": f"{platform.machine()} "
           f"{jax.devices()[0].platform} ({jax.devices()[0].device_kind})",
           "jax_version": jax.__version__, "programs": {},
           "load_average_start": os.getloadavg(),
           "blas_threads": args.blas_threads or os.environ.get("OPENBLAS_NUM_THREADS"),
           "blas_libraries_limited": blas}
    for name, fn in programs.items():
        first, med, runs = _time(fn, batches)
        out["programs"][name] = {"first_call_s": round(first, 2), "median_s": round(med, 4),
                                 "per_sample_ms": round(1e3 * med / args.batch, 2),
                                 "runs_s": [round(r, 4) for r in runs]}
        out["programs"][name]["load_average"] = os.getloadavg()
        print(f"{name:42s} first call {first:6.1f} s, then {med:.3f} s per batch of "
              f"{args.batch} = {1e3 * med / args.batch:.1f} ms per sample", flush=True)
    out["statuses"] = learn.count_statuses(np.concatenate(
        [np.asarray(loss(b)[1].status) for b in batches]))
    print("statuses over the batches:", out["statuses"])
    if args.density:
        out["gradient_density"] = density(nets, cfg, lc, args)
        print("gradient density:", out["gradient_density"])
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=2)


if __name__ == "__main__":
    main()
