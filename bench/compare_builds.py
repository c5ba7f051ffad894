#!/usr/bin/python3
"""Speed of two rheodem builds side by side (e.g. before and after a change), on the same sheared states.

  /usr/bin/python3 bench/compare_builds.py --old /tmp/oldbuild/rheodem --new build/rheodem [--repeat 5] [--ranks 2]

For N = 2000 (3000 steps) and N = 30 000 (300 steps) at phi = 0.50 it shears a packing to strain 0.2 with the new
build, then alternates the two builds on that state and prints the median particle-steps/s of each and their ratio.
With --ranks N > 1 the timed runs use N MPI ranks (scripts/mpirun.sh); the preparation always runs on one.
"""
import argparse
import json
import os
import statistics
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def run(exe, scene, sets, out, ranks=1):
    launcher = ["bash", os.path.join(ROOT, "scripts", "mpirun.sh"), "-n", str(ranks)] if ranks > 1 else []
    cmd = launcher + [exe, "run", scene, "--out", out, "--overwrite", "--set", "run.progress_seconds=0"]
    cmd += sum([["--set", s] for s in sets], [])
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode:
        sys.exit(f"{' '.join(cmd)}\n{r.stderr}")
    with open(os.path.join(out, "summary.json")) as f:
        return json.load(f)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--old", required=True)
    ap.add_argument("--new", default=os.path.join(ROOT, "build", "rheodem"))
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--work", default="/tmp/rheodem-compare")
    ap.add_argument("--ranks", type=int, default=1, help="MPI ranks of the timed runs (default 1)")
    args = ap.parse_args()
    for n, steps in ((2000, 3000), (30000, 300)):
        prep = os.path.join(args.work, f"prep-{n}")
        run(args.new, os.path.join(ROOT, "scenes", "default.toml"),
            [f"particles.count={n}", "shear.gammadot_hat=1e-3", "run.dt=0.02", "run.strain=0.2",
             "run.discard_strain=0"], prep)
        with open(os.path.join(prep, "final_state.csv")) as f:
            box = dict(kv.split("=") for kv in f.readline()[1:].split() if "=" in kv)
        sets = [f"initial.file={prep}/final_state.csv", f"box.lengths=[{box['lx']},{box['ly']},{box['lz']}]",
                f"box.strain={box['strain']}", f"run.steps={steps}", "run.dt=0.02"]
        rates = {"old": [], "new": []}
        for _ in range(args.repeat):
            for name in ("old", "new"):
                s = run(getattr(args, name), os.path.join(ROOT, "bench", "bench-base.toml"), sets,
                        os.path.join(args.work, name), args.ranks)
                rates[name].append(s["particle_steps_per_second"])
        old, new = statistics.median(rates["old"]), statistics.median(rates["new"])
        print(f"N={n} ranks={args.ranks}: old {old:.3g}  new {new:.3g}  new/old {new / old:.3f}", flush=True)


if __name__ == "__main__":
    main()
