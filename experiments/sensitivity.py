"""Gradient sensitivity study of ESN-MPC (shipped UNIV weights), checked against finite
differences.

    python experiments/sensitivity.py [--out figures/] [--grid 15] [--small]

Writes ``sensitivity_heatmap.png`` (a pedestrian moved over a grid: first step, clearance
and ``|d u0 / d p_ped|``), ``sensitivity_layers.png`` (which network modules matter),
``sensitivity.json`` (every derivative and its finite-difference check).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np


def rel_err(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-6))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="figures")
    ap.add_argument("--grid", type=int, default=15, help="heat-map points per side")
    ap.add_argument("--small", action="store_true", default=bool(os.environ.get("ZONOJAX_SMALL")))
    args = ap.parse_args(argv)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from zonojax import mpc
    from zonojax import sensitivity as sens
    from zonojax.models import load_pretrained
    from zonojax.viz import draw_goal, draw_zonotopes

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    grid = 7 if args.small else args.grid
    cfg = mpc.MPCConfig()
    problem = sens.example_problem(load_pretrained("ppn", "univ"), load_pretrained("esn", "univ"))
    report = {}
    t0 = time.perf_counter()
    sol = mpc.solve(problem, cfg)
    base = sens.outputs(problem, cfg)
    report["base"] = {"u0": np.asarray(base.u0).tolist(), "clearance": float(base.clearance),
                      "status": mpc.STATUS_NAMES[int(sol.status)]}
    print(f"[1/5] base plan: u0 = {np.round(np.asarray(base.u0), 4)}, clearance "
          f"{float(base.clearance):.3f} m, {report['base']['status']} ({time.perf_counter() - t0:.0f} s)")

    def flat(p):
        o = sens.outputs(p, cfg)
        return np.concatenate([np.asarray(o.u0), [float(o.clearance)]])

    # (a) moving each pedestrian, (b) the goal: unrolled forward mode vs central differences
    h = 1e-2
    jp = np.asarray(sens.pedestrian_sensitivity(problem, cfg))  # (3, P, 2)
    fd_p = sens.finite_difference(
        lambda s: flat(problem.replace(ped_history=problem.ped_history.at[:3].add(
            jnp.asarray(s, jnp.float32)[:, None, :]))),
        np.zeros((3, 2)), h)
    jg = np.asarray(sens.goal_sensitivity(problem, cfg))
    fd_g = sens.finite_difference(
        lambda g: flat(problem.replace(goal=jnp.asarray(g, jnp.float32))),
        np.asarray(problem.goal), h)
    report["pedestrians"] = {"jacobian": jp[:, :3].tolist(), "fd": fd_p.tolist(),
                             "rel_err": rel_err(jp[:, :3], fd_p)}
    report["goal"] = {"jacobian": jg.tolist(), "fd": fd_g.tolist(), "rel_err": rel_err(jg, fd_g)}
    print(f"[2/5] d/d pedestrians and d/d goal: FD rel. err {report['pedestrians']['rel_err']:.2e}"
          f", {report['goal']['rel_err']:.2e}")

    # (c) network modules: relative scaling of each module's weights
    layers = {f"{n}.{m}": np.asarray(v) for (n, m), v in sens.layer_sensitivity(problem, cfg).items()}
    check = max(layers, key=lambda k: np.abs(layers[k][:2]).max())
    net, mod = check.split(".")
    eps = 1e-2

    def scaled(e):
        return flat(sens.scale_module(problem, net, mod, 1 + e))

    fd_l = (scaled(eps) - scaled(-eps)) / (2 * eps)
    report["layers"] = {k: v.tolist() for k, v in layers.items()}
    report["layers_check"] = {"module": check, "jvp": layers[check].tolist(), "fd": fd_l.tolist(),
                              "rel_err": rel_err(layers[check], fd_l)}
    print(f"[3/5] module sensitivities; FD check on {check}: rel. err "
          f"{report['layers_check']['rel_err']:.2e}")

    # (d) cost weights: forward mode w.r.t. MPCProblem.w_pos / w_heading (traced problem
    # data) vs re-solving with the weights moved by +-0.01, in float64 with tight tolerances
    # (float32 re-solves are too noisy for derivatives this small), on the crowded scenario
    # and on the same one with the pedestrians gone and a far goal
    hw = 0.01
    report["weights"] = {}
    cfg64 = dataclasses.replace(cfg, tol_opt=1e-9, tol_feas=1e-9, max_iter=80, inner_iter=20)
    with jax.enable_x64(True):
        prob64 = sens.as_float64(problem)
        far = prob64.replace(goal=jnp.array([10.0, 10.0]), ped_mask=jnp.zeros_like(prob64.ped_mask))
        for label, prob in (("crowd", prob64), ("free", far)):
            w = sens.weight_sensitivity(prob, cfg64)
            entry = {}
            for name, field in (("W1", "w_pos"), ("W2", "w_heading")):
                val = getattr(prob, field)
                up = mpc.solve(prob.replace(**{field: val + hw}), cfg64).u
                um = mpc.solve(prob.replace(**{field: val - hw}), cfg64).u
                fd = (np.asarray(up, float) - np.asarray(um, float)) / (2 * hw)
                entry[name] = {"forward": np.asarray(w[name]["u"]).tolist(), "fd": fd.tolist(),
                               "abs_err": float(np.max(np.abs(w[name]["u"] - fd))),
                               "max_abs": float(np.max(np.abs(w[name]["u"])))}
            report["weights"][label] = entry
    ww = report["weights"]
    print("[4/5] d plan / d W1, W2 (forward mode) vs FD: " + "; ".join(
        f"{lab}: W1 |d| {ww[lab]['W1']['max_abs']:.1e} (err {ww[lab]['W1']['abs_err']:.1e}), "
        f"W2 |d| {ww[lab]['W2']['max_abs']:.1e} (err {ww[lab]['W2']['abs_err']:.1e})"
        for lab in ww))

    # heat map: pedestrian 0 moved over a grid ahead of the robot
    xs = np.linspace(0.8, 4.5, grid)
    ys = np.linspace(3.0, 7.0, grid)
    t1 = time.perf_counter()
    hm = sens.heatmap(problem, cfg, 0, xs, ys, velocity=(-0.5, 0.0))
    print(f"[5/5] heat map {grid}x{grid} ({time.perf_counter() - t1:.0f} s)")
    fig, axes = plt.subplots(1, 4, figsize=(19, 4.4))
    panels = [("u_f", "first foot placement u_f [m]", "viridis"),
              ("u_dtheta", "first heading change [rad]", "coolwarm"),
              ("clearance", "predicted clearance [m]", "RdYlGn"),
              ("grad_norm", "|d u0 / d p_ped|", "magma")]
    for ax, (key, title, cmap) in zip(axes, panels):
        im = ax.pcolormesh(xs, ys, hm[key], shading="auto", cmap=cmap)
        fig.colorbar(im, ax=ax)
        ax.plot(0.0, 5.0, "c^", ms=10)
        for k in (1, 2):
            ax.plot(*np.asarray(problem.ped_history[k]).T, "g.-")
        draw_zonotopes(ax, sol.ego_zonotopes, color="tab:cyan", alpha=0.1)
        ax.set_title(title)
        ax.set_aspect("equal")
    draw_goal(axes[0], problem.goal)
    fig.suptitle("ESN-MPC response to where pedestrian 1 stands (walking -x at 0.5 m/s)")
    fig.tight_layout()
    fig.savefig(out / "sensitivity_heatmap.png", dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(10, 3.8))
    names = list(layers)
    vals = np.array([layers[k] for k in names])
    x = np.arange(len(names))
    for j, (lab, col) in enumerate([("u_f", "tab:blue"), ("u_dtheta", "tab:orange"),
                                    ("clearance", "tab:green")]):
        ax.bar(x + (j - 1) * 0.27, np.abs(vals[:, j]), 0.27, label=lab, color=col)
    ax.set_xticks(x, names, rotation=45, ha="right")
    ax.set_yscale("symlog", linthresh=1e-4)
    ax.set_ylabel("|d output / d log-scale of module|")
    ax.legend()
    ax.set_title("Which network modules move the first step and the clearance")
    fig.tight_layout()
    fig.savefig(out / "sensitivity_layers.png", dpi=110)
    plt.close(fig)
    report["heatmap"] = {k: np.asarray(v).tolist() for k, v in hm.items()}
    report["heatmap"]["x"], report["heatmap"]["y"] = xs.tolist(), ys.tolist()
    (out / "sensitivity.json").write_text(json.dumps(report, indent=1))
    print(f"wrote {out}/sensitivity_heatmap.png, sensitivity_layers.png, sensitivity.json "
          f"({time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
