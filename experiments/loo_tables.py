"""Leave-one-out tables of the shipped PPN and ESN (from their weight cards; no data needed).

    PYTHONPATH=. python experiments/loo_tables.py > tables.md
"""

from __future__ import annotations

from zonojax.models import load_card

HOLDOUTS = ("eth", "hotel", "univ", "zara1", "zara2")


def _row(cells):
    return "| " + " | ".join(cells) + " |"


def main():
    for net in ("ppn", "esn"):
        cards = {}
        for h in HOLDOUTS:
            try:
                cards[h] = load_card(net, h)
            except FileNotFoundError:
                pass
        if not cards:
            continue
        base = (["cv_observed"] if net == "ppn"
                else ["cv_observed", "cv_next", "straight_to_goal"])
        print(f"\n### {net.upper()} (ADE / FDE in m over the 7 zonotope centres vs the "
              f"ground-truth midpoints; prior-mean latent)\n")
        head = (["holdout", "samples", "ADE / FDE", "best-of-20"] + [f"{b}" for b in base]
                + ["containment (mid / pairs)", "area m²", "train s"])
        print(_row(head))
        print(_row(["---"] * len(head)))
        avg = {k: [] for k in ["ade", "fde", "b_ade", "b_fde"] + base}
        for h, c in cards.items():
            m = c["test_metrics"]
            cells = [h, str(m["n_samples"]), f"{m['ade']:.3f} / {m['fde']:.3f}",
                     f"{m['best_of_20']['ade']:.3f} / {m['best_of_20']['fde']:.3f}"]
            for b in base:
                bb = m["baselines"][b]
                cells.append(f"{bb['ade']:.3f} / {bb['fde']:.3f}")
                avg[b].append((bb["ade"], bb["fde"]))
            cells += [f"{m['containment']:.3f} / {m['containment_segments']:.3f}",
                      f"{m['area']:.3f}", f"{c['train_seconds']:.0f}"]
            avg["ade"].append(m["ade"])
            avg["fde"].append(m["fde"])
            avg["b_ade"].append(m["best_of_20"]["ade"])
            avg["b_fde"].append(m["best_of_20"]["fde"])
            print(_row(cells))
        if len(cards) == len(HOLDOUTS):
            mean = lambda xs: sum(xs) / len(xs)  # noqa: E731
            cells = ["**mean**", "", f"{mean(avg['ade']):.3f} / {mean(avg['fde']):.3f}",
                     f"{mean(avg['b_ade']):.3f} / {mean(avg['b_fde']):.3f}"]
            for b in base:
                cells.append(f"{mean([a for a, _ in avg[b]]):.3f} / "
                             f"{mean([f for _, f in avg[b]]):.3f}")
            cells += ["", "", ""]
            print(_row(cells))


if __name__ == "__main__":
    main()
