#!/usr/bin/python3
"""Cost of `rheodem analyze`: N = 30 000, 400 trajectory frames and 100 pair frames, on 1 and 2 ranks.

  /usr/bin/python3 bench/bench_analyze.py                     # 1 and 2 ranks, 3 repeats
  /usr/bin/python3 bench/bench_analyze.py --ranks 1,2 --repeat 5 --keep

The sheared state of bench_scaling's `prepare` (phi 0.5, eta_hat 2.15e-3, gammadot_hat 1e-3, dt 0.02; sheared to
--prep-strain) runs --steps steps with run.sample_every = 10, output.trajectory_every = --trajectory-every and
output.pairs_every = --pairs-every (on --run-ranks ranks), so that run.h5 holds steps / trajectory_every + 1
velocity frames and steps / pairs_every pair frames. Then `rheodem analyze RUN.h5 --from-strain 0 --no-plots` runs
--repeat times at each rank count (alternating, so a slow spell of the shared machine hits all), every rank under
/usr/bin/time -v. Printed: the median wall seconds of the command (mpiexec included) and of the analysis itself
(analysis.json "seconds"), the frames used, and the largest "Maximum resident set size" of any rank (the median
over the repeats). Target (issue "rheodem analyze"): < 60 s on 2 cores, memory bounded by a few frames whatever the
length of the run. The temporary directory (several GB) is removed at the end unless --keep.
"""
import argparse
import json
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, HERE)
from bench_scaling import ENV, prepare, rheodem  # noqa: E402  (the same runner and sheared-state preparation)

TIME = "/usr/bin/time"
GAMMADOT, DT = 1e-3, 0.02  # of bench_scaling.prepare


def analyze(args, ranks, run_file, out):
    """One timed analysis: (wall seconds, analysis.json, peak RSS of each rank in MiB or None)."""
    wrap = [TIME, "-v"] if os.access(TIME, os.X_OK) else []
    cmd = ["mpiexec", "-n", str(ranks)] + wrap + [args.rheodem, "analyze", run_file, "--from-strain", "0",
                                                   "--no-plots", "--out", out]
    start = time.monotonic()
    r = subprocess.run(cmd, capture_output=True, text=True, env=ENV)
    wall = time.monotonic() - start
    if r.returncode != 0:
        sys.exit(f"failed ({r.returncode}): {' '.join(cmd)}\n{r.stdout[-2000:]}\n{r.stderr[-2000:]}")
    with open(os.path.join(out, "analysis.json")) as f:
        doc = json.load(f)
    rss = [int(k) / 1024 for k in re.findall(r"Maximum resident set size \(kbytes\): (\d+)", r.stderr)]
    if wrap and len(rss) != ranks:
        sys.exit(f"expected {ranks} resident-set sizes from {TIME} -v, found {len(rss)}:\n{r.stderr[-2000:]}")
    return wall, doc, rss or None


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rheodem", default=os.path.join(ROOT, "build", "rheodem"))
    ap.add_argument("--n", type=int, default=30000)
    ap.add_argument("--prep-strain", type=float, default=0.05)
    ap.add_argument("--steps", type=int, default=4000)
    ap.add_argument("--trajectory-every", type=int, default=10)
    ap.add_argument("--pairs-every", type=int, default=40)
    ap.add_argument("--run-ranks", type=int, default=2, help="ranks of the run that writes run.h5")
    ap.add_argument("--ranks", default="1,2", help="rank counts of the timed analyses")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--keep", action="store_true", help="keep the temporary directory (run.h5 is several GB)")
    args = ap.parse_args()
    if args.pairs_every % 10 or args.trajectory_every < 1:
        sys.exit("--pairs-every must be a multiple of run.sample_every = 10, --trajectory-every >= 1")
    ranks = [int(r) for r in args.ranks.split(",")]
    work = tempfile.mkdtemp(prefix="rheodem-analyze-")
    try:
        base = prepare(args, args.n, 0.5, work, strain=args.prep_strain)
        ly = float(next(s for s in base if s.startswith("box.lengths=")).split("=")[1].strip("[]").split(",")[1])
        window = 2.0 / (GAMMADOT * ly)
        per_window = int(window / (args.trajectory_every * DT) + 1e-9)
        if per_window < 1:
            sys.exit(f"frames every {args.trajectory_every * DT} t0 are further apart than the window "
                     f"T = 2 / (gammadot Ly) = {window:.3g} t0: lower --trajectory-every")
        out = os.path.join(work, "run")
        summary = rheodem(args, args.run_ranks, os.path.join(HERE, "bench-base.toml"),
                          base + [f"run.steps={args.steps}", "run.sample_every=10",
                                  f"output.trajectory_every={args.trajectory_every}",
                                  f"output.pairs_every={args.pairs_every}"], out)
        run_file = os.path.join(out, "run.h5")
        size = os.path.getsize(run_file) / 2**30
        walls, seconds, peaks = {r: [] for r in ranks}, {r: [] for r in ranks}, {r: [] for r in ranks}
        docs = {}
        for _ in range(args.repeat):
            for r in ranks:
                wall, doc, rss = analyze(args, r, run_file, os.path.join(work, f"analysis-{r}"))
                walls[r].append(wall)
                seconds[r].append(doc["seconds"])
                if rss:
                    peaks[r].append(max(rss))
                docs[r] = doc
        if not os.access(TIME, os.X_OK):
            print(f"# {TIME} not found: no per-rank memory")
        fr = docs[ranks[0]]["frames"]
        print(f"# N = {summary['N']}, run.h5 {size:.2f} GiB ({args.steps} steps on {args.run_ranks} rank(s): frames "
              f"every {args.trajectory_every} steps, pairs every {args.pairs_every}); window T = {fr['window_time']:.3g}"
              f" t0 = {fr['frames_per_window']} frames, {fr['windows']} window(s); median of {args.repeat}")
        print("| ranks | seconds (mpiexec) | seconds (analysis.json) | pair frames | velocity frames | "
              "peak RSS per rank |")
        print("|---|---|---|---|---|---|")
        for r in ranks:
            f = docs[r]["frames"]
            peak = f"{statistics.median(peaks[r]):.0f} MiB" if peaks[r] else "-"
            print(f"| {r} | {statistics.median(walls[r]):.1f} | {statistics.median(seconds[r]):.1f} | "
                  f"{f['pair_frames']} | {f['velocity_frames']} | {peak} |", flush=True)
    finally:
        if args.keep:
            print(f"# kept {work}")
        else:
            shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
