#!/usr/bin/python3
"""A_12 of the lubrication (gap) network split into approaching and separating pairs, from a run's pair records.

    /usr/bin/python3 scripts/gap_fabric.py RUN_DIR [RUN_DIR ...] [--from-fraction F]

Reads RUN_DIR/run.h5 (/pairs: gap, normal, relative_velocity per recorded pair) and prints, over the pair frames
after the fraction F (default 0.375: the 1.5 of 4 strain the microstructure runs discard) of the run's frames, the
fabric A_12 = <n_x n_y> (docs/model.md §M11) of the contact network (h < 0), of the gap network (0 < h, within the
lubrication cut-off), and of the gap network's approaching ((v_i - v_j)·n < 0) and separating pairs, with the pair
counts. It explains the sign of the lubrication network's A_12 (docs/validation.md, microstructure).
"""
import sys

import h5py
import numpy as np


def fabric_split(run_dir, from_fraction):
    with h5py.File(run_dir + "/run.h5", "r") as f:
        pairs = f["pairs"]
        count = pairs["count"][:]
        start = np.concatenate([[0], np.cumsum(count)])
        first, last = start[int(len(count) * from_fraction)], start[-1]
        gap = pairs["gap"][first:last]
        normal = pairs["normal"][first:last]
        approach = np.einsum("ij,ij->i", pairs["relative_velocity"][first:last], normal) < 0
    networks = {"contact": gap < 0, "gap": gap > 0, "approaching": (gap > 0) & approach,
                "separating": (gap > 0) & ~approach}
    return {name: (float(np.mean(normal[m, 0] * normal[m, 1])) if m.any() else float("nan"), int(m.sum()))
            for name, m in networks.items()}


def main(argv):
    from_fraction = 0.375
    if "--from-fraction" in argv:
        k = argv.index("--from-fraction")
        from_fraction = float(argv[k + 1])
        del argv[k:k + 2]
    if not argv:
        sys.exit(__doc__)
    for run in argv:
        split = fabric_split(run, from_fraction)
        print(run + ": " + ", ".join(f"{name} A12 {a:+.4f} ({n} pairs)" for name, (a, n) in split.items()))


if __name__ == "__main__":
    main(sys.argv[1:])
