#!/usr/bin/python3
"""The gain of runs that stop when steady and accurate, on a small campaign.

  /usr/bin/python3 bench/bench_campaign.py RHEODEM [--out DIR] [--workers N] [--phi LIST] [--rates LIST]
                                          [--seeds N] [--count N] [--target E] [--max-strain S]

1. The accuracy-targeted campaign: every point runs with run.until = "steady" to run.target_error (at most
   run.max_strain).
2. The fixed-strain campaign a careful user would otherwise run: every point for the longest strain any point of (1)
   needed, averaging after the latest transient end (1) found.
Both through `rheodem sweep --run` and `rheodem collect`. Prints (and writes DIR/bench_campaign.md) particle-steps,
run time and the largest relative error of sigma_xy and P over the points, for each, and the ratio.
"""
import argparse
import csv
import json
import os
import shutil
import subprocess
import sys
import time

BASE = """
[particles]
count = {count}
[packing]
phi = 0.5
[fluid]
eta_hat = 2.15e-3
[shear]
gammadot_hat = 1e-2
[run]
{run}
progress_seconds = 0
[output]
trajectory_every = 0
checkpoint_seconds = 600
"""
SWEEP = """
base = "base.toml"
realisations = {seeds}
[axes]
packing.phi = [{phi}]
shear.gammadot_hat = [{rates}]
[couplings]
run.sample_every = "max(1, round(0.005 / (shear.gammadot_hat * min(min(0.0722, 4.445e-5 / fluid.eta_hat), 0.01 / shear.gammadot_hat))))"
"""


def campaign(rheodem, directory, run_keys, args):
    os.makedirs(directory, exist_ok=True)
    with open(os.path.join(directory, "base.toml"), "w") as f:
        f.write(BASE.format(count=args.count, run=run_keys))
    with open(os.path.join(directory, "sweep.toml"), "w") as f:
        f.write(SWEEP.format(seeds=args.seeds, phi=args.phi, rates=args.rates))
    out = os.path.join(directory, "campaign")
    start = time.monotonic()
    for cmd in ([rheodem, "sweep", os.path.join(directory, "sweep.toml"), "--out", out, "--run", "--workers",
                 str(args.workers)], [rheodem, "collect", out]):
        r = subprocess.run(cmd, capture_output=True, text=True)
        if r.returncode != 0:
            sys.exit(f"{' '.join(cmd)} failed ({r.returncode}):\n{r.stdout}\n{r.stderr}")
    wall = time.monotonic() - start
    summaries = []
    for name in sorted(os.listdir(os.path.join(out, "runs"))):
        with open(os.path.join(out, "runs", name, "summary.json")) as f:
            summaries.append(json.load(f))
    with open(os.path.join(out, "flow_curve.csv")) as f:
        points = list(csv.DictReader(f))
    return wall, summaries, points


def largest_error(points):
    worst = 0.0
    for p in points:
        for q in ("sigma_xy", "pressure"):
            worst = max(worst, float(p[q + "_stderr"]) / abs(float(p[q])))
    return worst


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("rheodem")
    parser.add_argument("--out", default="bench-campaign")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--phi", default="0.50, 0.54, 0.58")
    parser.add_argument("--rates", default="3e-3, 1e-2, 3e-2")
    parser.add_argument("--seeds", type=int, default=2)
    parser.add_argument("--count", type=int, default=1000)
    parser.add_argument("--target", type=float, default=0.03)
    parser.add_argument("--max-strain", type=float, default=10.0)
    args = parser.parse_args()
    rheodem = os.path.abspath(args.rheodem)
    shutil.rmtree(args.out, ignore_errors=True)

    steady_keys = f'until = "steady"\ntarget_error = {args.target}\nmin_strain = 1\nmax_strain = {args.max_strain}'
    wall_s, runs_s, points_s = campaign(rheodem, os.path.join(args.out, "steady"), steady_keys, args)
    longest = max(s["strain"] for s in runs_s)
    latest_transient = max(s["stopping"]["transient_end_strain"] for s in runs_s)
    fixed_keys = f"strain = {longest:.6g}\ndiscard_strain = {latest_transient:.6g}"
    wall_f, runs_f, points_f = campaign(rheodem, os.path.join(args.out, "fixed"), fixed_keys, args)

    def steps(runs):
        return sum(s["N"] * s["steps"] for s in runs)

    def run_seconds(runs):
        return sum(s["wall_seconds"] for s in runs)

    reached = sum(1 for s in runs_s if s["stopping"]["target_reached"])
    rows = [("accuracy-targeted (run.until = steady)", runs_s, points_s, wall_s),
            (f"fixed strain {longest:.3g}, discard {latest_transient:.3g}", runs_f, points_f, wall_f)]
    lines = [f"Campaign: phi = [{args.phi}] x gammadot_hat = [{args.rates}] x {args.seeds} seeds, N = {args.count}, "
             f"target {args.target:g}, max strain {args.max_strain:g}; {reached} of {len(runs_s)} runs reached the "
             "target", "",
             "| campaign | particle-steps | run time (s) | campaign wall (s) | largest relative error (sigma_xy, P) |",
             "|---|---|---|---|---|"]
    for label, runs, points, wall in rows:
        lines.append(f"| {label} | {steps(runs):.3g} | {run_seconds(runs):.0f} | {wall:.0f} | "
                     f"{100 * largest_error(points):.2f}% |")
    lines += ["", f"fixed / targeted: particle-steps {steps(runs_f) / steps(runs_s):.2f}, run time "
              f"{run_seconds(runs_f) / run_seconds(runs_s):.2f}",
              "strain per run (targeted): " + ", ".join(f"{s['strain']:.2g}" for s in runs_s)]
    text = "\n".join(lines)
    print(text)
    with open(os.path.join(args.out, "bench_campaign.md"), "w") as f:
        f.write(text + "\n")


if __name__ == "__main__":
    main()
