#!/usr/bin/python3
"""Collects the summary.json of every run under a sweep directory into one CSV (a flow-curve table).

  /usr/bin/python3 jobs/collect.py sweep/ > flow_curve.csv
"""
import csv
import glob
import json
import os
import sys

SCALARS = ["phi", "gammadot_hat", "eta_hat", "St", "N", "steps", "strain", "dt", "wall_seconds"]
STATS = ["sigma_xy", "pressure", "sigma_xy_contact", "sigma_xy_fluid", "sigma_xy_kinetic", "pressure_contact",
         "pressure_fluid", "pressure_kinetic", "eta_s", "mu", "I_V", "I_I"]


def main():
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    paths = sorted(glob.glob(os.path.join(sys.argv[1], "*", "summary.json")))
    if not paths:
        sys.exit(f"no */summary.json under {sys.argv[1]}")
    out = csv.writer(sys.stdout)
    out.writerow(["run"] + SCALARS + [f"{s}{suffix}" for s in STATS for suffix in ("", "_stderr")])
    for p in paths:
        with open(p) as f:
            s = json.load(f)
        row = [os.path.basename(os.path.dirname(p))] + [s.get(k) for k in SCALARS]
        for k in STATS:
            v = s.get(k)
            row += [v["mean"], v["stderr"]] if isinstance(v, dict) else ["", ""]
        out.writerow(row)


if __name__ == "__main__":
    main()
