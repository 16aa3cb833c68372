"""Plan derivatives: implicit (at the KKT point: ``mpc.solve_implicit``, and
``mpc.plan_jacobian`` / ``mpc.plan_jvp`` with ``implicit=True``) vs unrolled (through the
solver's iterations, the same functions' default) on the same problem, side by side in one
run; first call (trace + compile + run) apart from the warm median, the two routes' warm
calls interleaved.

Rows: the plain solve (baseline); d u / d goal (2 columns); d u / d pedestrian histories
(P x 8 x 2 columns); one directional derivative along the ESN weights; and the gradient of
a scalar of the plan w.r.t. every ESN weight, which only the implicit route can take in
reverse mode (the unrolled solver is a ``lax.while_loop``: no reverse mode), so its
unrolled column is the forward-mode cost of the same gradient, ``n_weights`` directional
derivatives, estimated from the measured one (marked ``est.``). The two routes' largest
difference is reported over all entries and over the well-determined ones (steps 0-1, and
``u_f`` of every step: see ``_well_determined``).

  python experiments/bench_sensitivity.py [--reps 15] [--max-pedestrians 4] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import platform

import jax
import jax.numpy as jnp
import numpy as np
from _timing import interleaved_medians, timed

from zonojax import mpc
from zonojax import sensitivity as sens
from zonojax.models import load_pretrained


def _well_determined(values):
    """Mask over ``values (N, 2, ...)`` of the plan entries whose derivative is well
    determined: every input of steps 0-1 and ``u_f`` of every step. The late headings
    ``u_dtheta`` of steps 2.. barely move the cost (only their sum reaches theta_N), so
    their derivatives are ill-conditioned for any method (finite differences included)."""
    n = values.shape[0]
    step = np.arange(n).reshape((n, 1) + (1,) * (values.ndim - 2))
    comp = np.arange(2).reshape((1, 2) + (1,) * (values.ndim - 2))
    return np.broadcast_to((step < 2) | (comp == 0), values.shape)


def _cases(problem, cfg):
    """``{row: (unrolled fn, implicit fn, args)}``; every fn runs one jitted program."""
    leaves, treedef = jax.tree_util.tree_flatten(problem.esn_params)
    keys = jax.random.split(jax.random.PRNGKey(0), len(leaves))
    direction = jax.tree_util.tree_unflatten(
        treedef, [jax.random.normal(k, x.shape, x.dtype) for k, x in zip(keys, leaves)])
    tangent = jax.tree_util.tree_map(jnp.zeros_like, problem).replace(esn_params=direction)

    def jacobian(field, implicit):
        return lambda p: mpc.plan_jacobian(p, cfg, field, implicit=implicit)

    def jvp(implicit):
        return lambda p, t: mpc.plan_jvp(p, t, cfg, implicit=implicit)[1]

    @jax.jit
    def implicit_grad(p):
        return jax.grad(lambda ep: jnp.sum(mpc.solve_implicit(p.replace(esn_params=ep), cfg).u[0]))(
            p.esn_params)

    return {
        "solve (no derivative)": (jax.jit(lambda p: mpc.solve(p, cfg).u),
                                  jax.jit(lambda p: mpc.solve_implicit(p, cfg).u), (problem,)),
        "d u / d goal (2 cols)": (jacobian("goal", False), jacobian("goal", True), (problem,)),
        "d u / d ped_history": (jacobian("ped_history", False), jacobian("ped_history", True),
                                (problem,)),
        "jvp along ESN weights": (jvp(False), jvp(True), (problem, tangent)),
        "grad w.r.t. ESN weights": (None, implicit_grad, (problem,)),
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=15)
    ap.add_argument("--max-pedestrians", type=int, default=4)
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    if args.reps < 1:
        ap.error("--reps must be >= 1")

    cfg = mpc.MPCConfig()
    problem = sens.example_problem(load_pretrained("ppn", "univ"), load_pretrained("esn", "univ"),
                                   max_pedestrians=args.max_pedestrians)
    n_weights = sum(x.size for x in jax.tree_util.tree_leaves(problem.esn_params))
    print(f"# {platform.processor() or platform.machine()}, {jax.devices()[0].device_kind}, "
          f"jax {jax.__version__}; example problem, P = {args.max_pedestrians}, "
          f"{n_weights} ESN weights; reps {args.reps}", flush=True)
    rows = {}
    jvp_median = None
    for name, (unrolled, implicit, fn_args) in _cases(problem, cfg).items():
        row = {}
        fns = [f for f in (unrolled, implicit) if f is not None]
        outs, firsts = zip(*[timed(f, *fn_args) for f in fns])
        # interleaved, so that the VM's drift (ms-scale calls vary ~2x over minutes here) hits
        # every fn alike
        medians = interleaved_medians(fns, [fn_args] * len(fns), args.reps)
        timings = [{"first_call_s": t, "median_s": m} for t, m in zip(firsts, medians)]
        if unrolled is not None:
            (u_out, i_out), (row["unrolled"], row["implicit"]) = outs, timings
        else:
            (i_out,), (row["implicit"],) = outs, timings
        if unrolled is not None:
            gap = np.abs(np.asarray(u_out) - np.asarray(i_out))
            row["max_abs_difference"] = float(np.max(gap))
            well = _well_determined(gap)
            row["max_abs_difference_well_determined"] = float(np.max(gap[well]))
            # relative to the largest derivative entry: the jvp's scale is the direction's
            scale = max(float(np.max(np.abs(np.asarray(u_out)))), 1e-30)
            row["max_relative_difference_well_determined"] = float(np.max(gap[well])) / scale
        if name.startswith("jvp"):
            jvp_median = row["unrolled"]["median_s"]
        if unrolled is None and jvp_median is not None:
            row["unrolled_estimate_median_s"] = n_weights * jvp_median
        rows[name] = row
        un = row.get("unrolled")
        im = row["implicit"]
        un_med = un["median_s"] if un else row.get("unrolled_estimate_median_s")
        tag = "" if un else " est."
        un_first = f"{un['first_call_s']:7.2f}" if un else "      -"
        print(f"{name:26s} first call  unrolled {un_first} s  implicit {im['first_call_s']:7.2f} s"
              f" | warm median  unrolled {un_med * 1e3:9.2f} ms{tag}  implicit "
              f"{im['median_s'] * 1e3:8.2f} ms  ratio {un_med / im['median_s']:7.2f}x"
              + (f" | max |diff| {row['max_abs_difference']:.1e}"
                 f" (well-determined {row['max_abs_difference_well_determined']:.1e},"
                 f" {row['max_relative_difference_well_determined']:.1e} of the largest)"
                 if "max_abs_difference" in row else ""), flush=True)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"machine": platform.platform(), "device": jax.devices()[0].device_kind,
                       "max_pedestrians": args.max_pedestrians, "n_esn_weights": n_weights,
                       "reps": args.reps, "rows": rows}, fh, indent=2)


if __name__ == "__main__":
    main()
