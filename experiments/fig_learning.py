"""Learning curves of the shipped fine-tuned ESN (``zonojax/weights/finetuned``), from
their cards: the training loss per step (running mean over 20 steps) and the validation
loss and ADE of all plans at the validated steps, one colour per holdout.

    python experiments/fig_learning.py [--out docs/img/fig_learning.png] [--root DIR]

``--root``: a weights root written by ``zonojax train esn-mpc --out DIR`` (default: the
package's fine-tuned set).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from zonojax.models import load_card

HOLDOUTS = ("eth", "hotel", "univ", "zara1", "zara2")


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", default="docs/img/fig_learning.png")
    p.add_argument("--root", default=None)
    args = p.parse_args(argv)
    fig, ax = plt.subplots(1, 2, figsize=(10, 3.8))
    for i, h in enumerate(HOLDOUTS):
        card = (load_card("esn", h, root=args.root) if args.root
                else load_card("esn", h, weights="finetuned"))
        col = f"C{i}"
        loss = np.asarray(card["loss_curve"], float)
        k = min(20, len(loss))
        smooth = np.convolve(loss, np.ones(k) / k, mode="valid")
        ax[0].plot(np.arange(k, len(loss) + 1), smooth, color=col, label=h)
        val = card["validation"]
        steps = [v["step"] for v in val]
        ax[1].plot(steps, [v["loss"] for v in val], "o-", color=col, label=f"{h} loss")
        ax[1].plot(steps, [v["ade_all"] for v in val], "s--", color=col, alpha=0.6)
    ax[0].set(xlabel="step", ylabel="training loss (m), running mean of 20",
              title="training batches (16 samples)")
    ax[1].set(xlabel="step", ylabel="m",
              title="validation (128): loss (o), ADE of all plans (s)")
    ax[0].legend(fontsize=8)
    for a in ax:
        a.grid(alpha=0.3)
    fig.tight_layout()
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
