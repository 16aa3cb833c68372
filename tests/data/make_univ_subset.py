"""Regenerate ``univ_test_subset.npz``: the 64 fixed UNIV test windows (with neighbours)
whose metrics the shipped weight cards record (``zonojax.models.check_subset``).

    PYTHONPATH=. python tests/data/make_univ_subset.py --data-dir /path/to/eth_ucy
"""

import argparse
from pathlib import Path

import numpy as np

from zonojax.data import load_split
from zonojax.models import check_subset

if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--data-dir", default=None)
    args = ap.parse_args()
    w = load_split(args.data_dir, "univ", "test").windows.with_neighbors()
    sub = w.take(check_subset(len(w)))
    k = int(sub.neighbors_mask.sum(1).max())
    out = Path(__file__).with_name("univ_test_subset.npz")
    np.savez_compressed(
        out, past=sub.past, future=sub.future, goal=sub.goal, end=sub.end,
        next_disp=sub.next_disp, neighbors_past=sub.neighbors_past[:, :k],
        neighbors_future=sub.neighbors_future[:, :k], neighbors_mask=sub.neighbors_mask[:, :k],
        origin=sub.origin, scene=sub.scene, frame=sub.frame, ped_id=sub.ped_id)
    print(out, out.stat().st_size, "bytes,", len(sub), "windows, K =", k)
