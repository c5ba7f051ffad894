#!/usr/bin/python3
"""Speed of two rheodem builds side by side (e.g. before and after a change), on the same sheared states.

  /usr/bin/python3 bench/compare_builds.py --old /tmp/oldbuild/rheodem --new build/rheodem [--repeat 5] [--ranks 2]

For N = 2000 (3000 steps) and N = 30 000 (300 steps) at phi = 0.50 (--cases N:phi,...) it shears a packing to strain
0.2 with the new build, then alternates the two builds on that state and prints the median particle-steps/s of each
and their ratio, and the median force-phase time per step. With --ghz the force time is also given in cycles per
half-list entry and per interacting pair (contacts + lubricated pairs of the run's last stress sample).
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
    ap.add_argument("--cases", default="2000:0.5,30000:0.5", help="N:phi of each case (default 2000:0.5,30000:0.5)")
    ap.add_argument("--ghz", type=float, default=0.0, help="CPU clock, for cycles per pair (lscpu / /proc/cpuinfo)")
    ap.add_argument("--set", action="append", default=[], help="extra key=value for the timed runs (both builds)")
    args = ap.parse_args()
    for case in args.cases.split(","):
        n, phi = int(case.split(":")[0]), float(case.split(":")[1])
        steps = 3000 if n <= 5000 else 300
        prep = os.path.join(args.work, f"prep-{n}-{phi}")
        run(args.new, os.path.join(ROOT, "scenes", "default.toml"),
            [f"particles.count={n}", f"packing.phi={phi}", "shear.gammadot_hat=1e-3", "run.dt=0.02", "run.strain=0.2",
             "run.discard_strain=0"], prep)
        with open(os.path.join(prep, "final_state.csv")) as f:
            box = dict(kv.split("=") for kv in f.readline()[1:].split() if "=" in kv)
        sets = [f"initial.file={prep}/final_state.csv", f"box.lengths=[{box['lx']},{box['ly']},{box['lz']}]",
                f"box.strain={box['strain']}", f"run.steps={steps}", "run.dt=0.02"] + args.set
        rates = {"old": [], "new": []}
        force = {"old": [], "new": []}
        for _ in range(args.repeat):
            for name in ("old", "new"):
                s = run(getattr(args, name), os.path.join(ROOT, "bench", "bench-base.toml"), sets,
                        os.path.join(args.work, name), args.ranks)
                rates[name].append(s["particle_steps_per_second"])
                force[name].append(1e3 * s["timers_seconds"]["force"] / s["steps"])
        old, new = statistics.median(rates["old"]), statistics.median(rates["new"])
        f_old, f_new = statistics.median(force["old"]), statistics.median(force["new"])
        line = (f"N={n} phi={phi} ranks={args.ranks}: old {old:.3g}  new {new:.3g}  new/old {new / old:.3f}  "
                f"force ms/step old {f_old:.4f} new {f_new:.4f} (old/new {f_old / f_new:.3f})")
        entries = s.get("neighbor_pairs_per_particle", 0.0) * n
        interacting = interacting_pairs(s)
        if args.ghz > 0 and entries > 0:
            cyc = lambda ms, count: ms * 1e-3 * args.ghz * 1e9 / count  # noqa: E731
            line += f"  cycles/entry old {cyc(f_old, entries):.1f} new {cyc(f_new, entries):.1f}"
            if interacting:
                line += (f"  cycles/interacting pair old {cyc(f_old, interacting):.1f} new "
                         f"{cyc(f_new, interacting):.1f} ({interacting / n:.2f} per particle)")
        print(line, flush=True)


def interacting_pairs(summary):
    """Interacting pairs (contacts + lubricated pairs, mean over the run's stress samples) of the whole system; the
    summary's coordination numbers count each pair twice (Z = 2 pairs / N)."""
    c, l = summary.get("contacts_per_particle"), summary.get("lubricated_per_particle")
    if not isinstance(c, dict) or not isinstance(l, dict):
        return 0.0
    return ((c.get("mean") or 0.0) + (l.get("mean") or 0.0)) * summary["N"] / 2

if __name__ == "__main__":
    main()
