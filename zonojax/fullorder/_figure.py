"""The paper's full-body tracking figure (label ``fig:full_body``): position, heading and
sagittal velocity, desired (ROM plan) vs actual (full-order robot)."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def plot_tracking(res, path: str | Path, trial: int | None = None):
    """Three panels for one trial (the first that did not fall, else 0); returns the path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plans, actual, fell = np.asarray(res.plans), np.asarray(res.actual), np.asarray(res.fell)
    if trial is None:
        ok = np.where(~fell)[0]
        trial = int(ok[0]) if ok.size else 0
    p, a = plans[trial], actual[trial]
    tr = np.asarray(res.trace)[trial]
    tc = getattr(res, "plan_t", None)  # when each plan state is due
    if tc is None:  # results saved before plan_t existed: no lead-in
        from zonojax.fullorder._plans import contact_times

        tc = contact_times(p.shape[0])
    fig, ax = plt.subplots(1, 3, figsize=(13, 3.6))
    ax[0].plot(p[:, 0], p[:, 1], "o--", ms=3, label="desired (ROM plan)")
    ax[0].plot(tr[:, 1], tr[:, 2], "-", lw=1.2, label="actual CoM")
    ax[0].plot(a[:, 0], a[:, 1], "x", ms=4, label="actual at contacts")
    ax[0].set_xlabel("x [m]")
    ax[0].set_ylabel("y [m]")
    ax[0].axis("equal")
    ax[0].set_title("CoM position")
    ax[0].legend(fontsize=7)
    ax[1].step(tc, np.degrees(p[:, 3]), where="post", label="desired")
    ax[1].plot(tr[:, 0], np.degrees(tr[:, 4]), lw=1.0, label="actual")
    ax[1].set_xlabel("t [s]")
    ax[1].set_ylabel("heading [deg]")
    ax[1].set_title("heading")
    ax[1].legend(fontsize=7)
    ax[2].plot(tc, p[:, 2], "o--", ms=3, label="desired (at contact)")
    ax[2].plot(tr[:, 0], tr[:, 3], lw=0.8, alpha=0.7, label="actual")
    ax[2].plot(tc, a[:, 2], "x", ms=4, label="actual at contact")
    ax[2].set_xlabel("t [s]")
    ax[2].set_ylabel("sagittal velocity [m/s]")
    ax[2].set_title("sagittal velocity")
    ax[2].legend(fontsize=7)
    fig.suptitle(
        f"Full-order Digit v3 tracking a LIP plan (trial {trial}{', fell' if fell[trial] else ''})"
    )
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path
