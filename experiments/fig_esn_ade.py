"""The paper's ESN figure (label ``fig:ADE``), from the shipped UNIV weights.

(a) ESN's displacement error per horizon step over the UNIV test samples (windows with
>= 1 neighbour): mean (solid) and the 25-75 % band, with the constant-velocity baselines;
(b) a snapshot: ESN zonotopes (cyan), the ground-truth midpoints (red), the goal (yellow
star) and the neighbours' PPN zonotopes and current positions (green).

    python experiments/fig_esn_ade.py [--data-dir DIR] [--out figures/fig_esn_ade.png]
        [--sample INDEX]

``--out`` is the PNG's path; a path without a suffix is a folder that receives
``fig_esn_ade.png``. Missing folders are made before the evaluation runs.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from zonojax.models import (
    baseline_cv,
    evaluate_holdout,
    load_pretrained,
    predict_neighbors,
)
from zonojax.models.losses import midpoints
from zonojax.viz import draw_goal, draw_sensing_radius, draw_zonotopes
from zonojax.zonotope import Zonotope


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data-dir", default=None)
    ap.add_argument("--holdout", default="univ")
    ap.add_argument("--out", type=Path, default=Path("figures") / "fig_esn_ade.png",
                    help="PNG path, or a folder (no suffix) for fig_esn_ade.png "
                         "(default: figures/fig_esn_ade.png)")
    ap.add_argument("--sample", type=int, default=None,
                    help="snapshot sample (default: one with 3-6 neighbours near the median "
                         "error)")
    args = ap.parse_args(argv)
    if not args.out.suffix:
        args.out = args.out / "fig_esn_ade.png"
    args.out.parent.mkdir(parents=True, exist_ok=True)

    m, preds, w = evaluate_holdout("esn", args.holdout, args.data_dir, n_samples=1)
    fut = preds["future"]
    err = np.linalg.norm(preds["center"] - np.asarray(midpoints(fut)), axis=-1)  # (N, 7)
    cv = np.linalg.norm(baseline_cv(w.next_disp) - np.asarray(midpoints(fut)), axis=-1)
    cvo = np.linalg.norm(baseline_cv(w.past[:, -1] - w.past[:, -2])
                         - np.asarray(midpoints(fut)), axis=-1)

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4.6))
    h = np.arange(1, 8)
    ax.fill_between(h, np.percentile(err, 25, 0), np.percentile(err, 75, 0), color="tab:cyan",
                    alpha=0.3, label="ESN 25-75 %")
    ax.plot(h, err.mean(0), "o-", color="tab:blue",
            label=f"ESN mean (ADE {m['ade']:.3f}, FDE {m['fde']:.3f} m)")
    ax.plot(h, cv.mean(0), "s--", color="gray",
            label=f"const. velocity, next step (ADE {cv.mean():.3f})")
    ax.plot(h, cvo.mean(0), "^:", color="k",
            label=f"const. velocity, observed (ADE {cvo.mean():.3f})")
    ax.set_xlabel("prediction horizon step (0.4 s)")
    ax.set_ylabel("displacement error (m)")
    ax.set_title(f"(a) ESN on {args.holdout.upper()} test, {m['n_samples']} samples")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)

    n_nb = w.neighbors_mask.sum(1)
    if args.sample is None:
        ok = np.flatnonzero((n_nb >= 3) & (n_nb <= 6) & (np.linalg.norm(w.goal, axis=1) < 6))
        med = np.median(err.mean(1))
        i = int(ok[np.argmin(np.abs(err.mean(1)[ok] - med))])
    else:
        i = args.sample
    pp = load_pretrained("ppn", args.holdout)
    k = int(n_nb[i])
    nz, _ = predict_neighbors(pp, w.neighbors_past[i:i + 1, :k], w.neighbors_mask[i:i + 1, :k],
                              w.next_disp[i:i + 1])
    draw_zonotopes(bx, Zonotope(np.asarray(nz.center[0]), np.asarray(nz.generators[0])),
                   color="tab:green", alpha=0.15)
    for j in range(k):
        bx.plot(*w.neighbors_past[i, j].T, "-", color="tab:green", lw=1)
        bx.plot(*w.neighbors_past[i, j, -1], "o", color="tab:green", ms=5)
    draw_zonotopes(bx, Zonotope(preds["center"][i], preds["generators"][i]), color="tab:cyan",
                   alpha=0.35, edgecolor="tab:blue", label="ESN zonotopes")
    bx.plot(*w.past[i].T, "k.-", lw=1, label="ego past")
    mid = np.asarray(midpoints(fut[i]))
    bx.plot(*mid.T, "o", color="red", ms=4, label="ground-truth midpoints")
    draw_goal(bx, w.goal[i])
    draw_sensing_radius(bx, np.zeros(2))
    bx.set_aspect("equal")
    bx.set_title(f"(b) snapshot: sample {i}, {k} neighbours (green: PPN)")
    bx.legend(fontsize=8, loc="best")
    fig.tight_layout()
    fig.savefig(args.out, dpi=130)
    print(f"wrote {args.out}; ADE {m['ade']:.4f} FDE {m['fde']:.4f} "
          f"containment {m['containment']:.3f} over {m['n_samples']} samples")


if __name__ == "__main__":
    main()
