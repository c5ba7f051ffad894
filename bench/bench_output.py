#!/usr/bin/python3
"""Cost of writing run.h5 and checkpoints: N = 30 000, one trajectory frame every 1000 steps, against no output;
then frames + pair records + checkpoints, each every 1000 steps.

  /usr/bin/python3 bench/bench_output.py                 # 1 rank, 3 repeats
  /usr/bin/python3 bench/bench_output.py --ranks 2 --repeat 5

The same sheared state (phi 0.5, eta_hat 2.15e-3, gammadot_hat 1e-3, dt 0.02) runs --steps steps with
output.trajectory_every = 0, = 1000, and = 1000 with output.pairs_every = output.checkpoint_every = 1000, in turn,
each --repeat times. Printed: median wall ms/step of each, the overhead (with / without − 1), the time spent writing
(summary.json run_file.frame_seconds: frames and pair records; checkpoint.seconds) as a fraction of the wall time,
the seconds per checkpoint and the sizes of run.h5 and checkpoint.h5. Target (issue "Parallel HDF5 output"):
overhead < 3% for one frame every 1000 steps.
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
    configs = {
        "none": ["output.trajectory_every=0"],
        "frames": [f"output.trajectory_every={args.every}"],
        "all": [f"output.trajectory_every={args.every}", f"output.pairs_every={args.every}",
                f"output.checkpoint_every={args.every}"],
    }
    times = {name: [] for name in configs}
    share, checkpoint_each, sizes = {name: [] for name in configs}, [], {}
    for _ in range(args.repeat):
        for name, extra in configs.items():
            out = os.path.join(work, name)
            s = rheodem(args, args.ranks, os.path.join(HERE, "bench-base.toml"), base + extra, out)
            # The end-of-run checkpoint is written after the timed loop: take out only those inside it.
            inside = s["checkpoint"]["seconds"] * (s["checkpoint"]["written"] - 1) / max(1, s["checkpoint"]["written"])
            times[name].append(1e3 * s["wall_seconds"] / s["steps"])
            share[name].append((s["run_file"]["frame_seconds"] + inside) / s["wall_seconds"])
            if name == "all":
                checkpoint_each.append(s["checkpoint"]["seconds"] / s["checkpoint"]["written"])
            sizes[name] = [os.path.getsize(os.path.join(out, f)) / 2**20 for f in ("run.h5", "checkpoint.h5")]
    none = statistics.median(times["none"])
    frames = args.steps // args.every + 1
    print(f"# N = {args.n}, {args.ranks} rank(s), {args.steps} steps, median of {args.repeat}")
    print("| output | ms/step | overhead | writes / wall | run.h5 | checkpoint.h5 |")
    print("|---|---|---|---|---|---|")
    print(f"| no trajectory (end checkpoint only) | {none:.3f} | - | - | {sizes['none'][0]:.1f} MiB | - |")
    for name, label in (("frames", f"frames every {args.every} steps ({frames} frames)"),
                        ("all", f"+ pairs and checkpoints every {args.every} steps")):
        t = statistics.median(times[name])
        print(f"| {label} | {t:.3f} | {t / none - 1:+.2%} | {statistics.median(share[name]):.2%} | "
              f"{sizes[name][0]:.1f} MiB | {sizes[name][1]:.1f} MiB |")
    print(f"# one checkpoint: {statistics.median(checkpoint_each) * 1e3:.0f} ms")

if __name__ == "__main__":
    main()
