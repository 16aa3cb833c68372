"""``zonojax data-stats``: window and neighbour counts per holdout and part."""

from __future__ import annotations

import json

from zonojax.cli._common import HOLDOUTS, positive_int


def register(sub) -> None:
    p = sub.add_parser("data-stats", help="window and neighbour statistics of ETH/UCY")
    p.add_argument("--data-dir", default=None, help="ETH/UCY root (default: $ZONOJAX_DATA)")
    p.add_argument("--holdout", nargs="*", default=None, choices=HOLDOUTS,
                   help="holdouts (default: all five)")
    p.add_argument("--max-neighbors", type=positive_int, default=32,
                   help="neighbour slots per window (>= 1; default 32)")
    p.add_argument("--json", default=None, help="write the table here")
    p.set_defaults(func=run)


def run(args) -> int:
    from zonojax.data import HOLDOUTS, PARTS, load_split

    holdouts = args.holdout or list(HOLDOUTS)
    header = (f"{'holdout':8s} {'part':5s} {'files':>5s} {'rows':>7s} {'peds':>5s} "
              f"{'windows':>8s} {'w/ nbrs':>8s} {'nbr mean':>8s} {'nbr max':>7s} "
              f"{'dropped':>7s} {'frames*':>7s}")
    print(header)
    table = []
    for h in holdouts:
        for part in PARTS:
            s = load_split(args.data_dir, h, part, max_neighbors=args.max_neighbors).stats
            mean = s.neighbors_total / max(s.windows, 1)
            print(f"{h:8s} {part:5s} {s.files:5d} {s.rows:7d} {s.pedestrians:5d} "
                  f"{s.windows:8d} {s.windows_with_neighbors:8d} {mean:8.2f} "
                  f"{s.neighbors_max:7d} {s.neighbors_truncated:7d} "
                  f"{s.unique_frames_with_neighbors:7d}")
            table.append({"holdout": h, "part": part, **s.as_dict()})
    print("windows: ego present at 16 consecutive frames; w/ nbrs: >= 1 neighbour within 4 m;"
          " dropped: neighbours past --max-neighbors; frames*: unique frames with neighbours")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"stats": table}, fh, indent=2)
    return 0
