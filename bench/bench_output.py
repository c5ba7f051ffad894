#!/usr/bin/python3
"""Cost of writing run.h5: N = 30 000, one trajectory frame every 1000 steps, against no trajectory.

  /usr/bin/python3 bench/bench_output.py                 # 1 rank, 3 repeats
  /usr/bin/python3 bench/bench_output.py --ranks 2 --repeat 5

The same sheared state (phi 0.5, eta_hat 2.15e-3, gammadot_hat 1e-3, dt 0.02) runs --steps steps with
output.trajectory_every = 0 and = 1000, alternating, each --repeat times. Printed: median wall ms/step of each,
the overhead (with / without − 1), the time spent writing frames (summary.json run_file.frame_seconds) as a
fraction of the wall time of the run with frames, and the size of run.h5. Target (issue "Parallel HDF5 output"): overhead < 3%.
"""
import argparse
import os
import statistics
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, HERE)
from bench_scaling import prepare, rheodem  # noqa: E402  (the same runner and sheared-state preparation)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rheodem", default=os.path.join(ROOT, "build", "rheodem"))
    ap.add_argument("--n", type=int, default=30000)
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--every", type=int, default=1000)
    ap.add_argument("--ranks", type=int, default=1)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    work = tempfile.mkdtemp(prefix="rheodem-output-")
    base = prepare(args, args.n, 0.5, work, strain=0.05) + [f"run.steps={args.steps}"]
    times = {0: [], args.every: []}
    output_share, size = [], 0
    for _ in range(args.repeat):
        for every in times:
            out = os.path.join(work, f"e{every}")
            s = rheodem(args, args.ranks, os.path.join(HERE, "bench-base.toml"),
                        base + [f"output.trajectory_every={every}"], out)
            times[every].append(1e3 * s["wall_seconds"] / s["steps"])
            if every:
                output_share.append(s["run_file"]["frame_seconds"] / s["wall_seconds"])
                size = os.path.getsize(os.path.join(out, "run.h5"))
    none, with_frames = statistics.median(times[0]), statistics.median(times[args.every])
    frames = args.steps // args.every + 1
    print(f"# N = {args.n}, {args.ranks} rank(s), {args.steps} steps, median of {args.repeat}")
    print("| trajectory | ms/step | overhead | frame writes / wall | run.h5 |")
    print("|---|---|---|---|---|")
    print(f"| none | {none:.3f} | - | - | - |")
    print(f"| every {args.every} steps ({frames} frames) | {with_frames:.3f} | {with_frames / none - 1:+.2%} | "
          f"{statistics.median(output_share):.2%} | {size / 2**20:.1f} MiB |")


if __name__ == "__main__":
    main()
