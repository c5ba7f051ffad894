#!/usr/bin/python3
"""Run time against error, and the stability limit, of the time step.

For each case (a scene and its overrides) it runs the same initial state at dt = f x dt_auto for several factors
f, where dt_auto is rheodem's automatic time step (src/core/TimeStep.hpp), and reports for each f: whether the run
stayed stable, the wall time, and the steady-state sigma_xy and pressure with their deviation from the smallest-dt
run (in units of the combined standard error, so a deviation of ~1-2 is statistical noise).

  /usr/bin/python3 bench/bench_accuracy.py                 # default cases (about 10 minutes on one core)
  /usr/bin/python3 bench/bench_accuracy.py --factors 0.5,1,2 --cases viscous

This is how the automatic-step fractions were chosen: the largest factor that is both stable and within the
statistical error of the reference should sit a few times above f = 1.
"""
import argparse
import json
import math
import os
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

CASES = {
    # lubrication-limited step: viscous regime at phi = 0.5
    "viscous": ["packing.phi=0.5", "fluid.eta_hat=2.15e-3", "shear.gammadot_hat=1e-3", "run.strain=1.0",
                "run.discard_strain=0.3"],
    # contact-limited step: dense, nearly dry, rate-independent regime
    "quasistatic": ["packing.phi=0.62", "fluid.eta_hat=2e-5", "shear.gammadot_hat=1e-3", "run.strain=0.6",
                    "run.discard_strain=0.2"],
    # soft, intermediate regime (gammadot_hat -> 1, small eta_hat)
    "intermediate": ["packing.phi=0.5", "fluid.eta_hat=5e-5", "shear.gammadot_hat=0.2", "run.strain=10",
                     "run.discard_strain=3", "run.sample_every=5"],
    # contact-limited step: collisional regime
    "inertial": ["packing.phi=0.5", "fluid.eta_hat=1e-6", "shear.gammadot_hat=2e-3", "run.strain=1.5",
                 "run.discard_strain=0.5"],
}


def run(exe, sets, out):
    cmd = [exe, "run", os.path.join(ROOT, "scenes", "default.toml"), "--out", out, "--set", "run.progress_seconds=0"]
    for s in sets:
        cmd += ["--set", s]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode == 3:
        # unstable: during the steps, or at the end by its energy balance (docs/model.md M15)
        summary = os.path.join(out, "summary.json")
        if os.path.exists(summary) and "energy balance" in r.stderr:
            with open(summary) as f:
                print(f"  (dt {sets[-1]}: stopped by its energy balance, residual "
                      f"{json.load(f)['energy_balance']['residual']:.3g})")
        return None
    if r.returncode != 0:
        sys.exit(f"rheodem failed ({r.returncode}): {' '.join(cmd)}\n{r.stderr}")
    with open(os.path.join(out, "summary.json")) as f:
        return json.load(f)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rheodem", default=os.path.join(ROOT, "build", "rheodem"))
    ap.add_argument("--cases", default="viscous,quasistatic,inertial,intermediate")
    ap.add_argument("--factors", default="0.25,0.5,1,2,4,8")
    ap.add_argument("--count", type=int, default=1000)
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    work = tempfile.mkdtemp(prefix="rheodem-accuracy-")
    results = []
    for case in args.cases.split(","):
        base = CASES[case] + [f"particles.count={args.count}"]
        probe = run(args.rheodem, base + ["run.strain=1e-4", "run.discard_strain=0"], os.path.join(work, "probe"))
        dt_auto = probe["dt"]
        print(f"\n# {case}: {' '.join(base)}; dt_auto = {dt_auto:.4g} ({probe['time_step']['limited_by']} limit)")
        print("| dt / dt_auto | dt | stable | wall s | sigma_xy | dev (stderr) | pressure | dev (stderr) | "
              "energy residual |")
        print("|---|---|---|---|---|---|---|---|---|")
        ref = None
        for f in sorted(map(float, args.factors.split(","))):
            s = run(args.rheodem, base + [f"run.dt={f * dt_auto!r}"], os.path.join(work, f"{case}-{f}"))
            if s is not None and "sigma_xy" not in s:
                print(f"| {f:g} | {f * dt_auto:.4g} | yes | {s['wall_seconds']:.1f} | too few samples | | | | |")
                continue
            if s is None:
                print(f"| {f:g} | {f * dt_auto:.4g} | no | | | | | | |", flush=True)
                results.append({"case": case, "factor": f, "dt": f * dt_auto, "stable": False})
                continue
            sxy, p = s["sigma_xy"], s["pressure"]
            ref = ref or s

            def dev(a, b):
                e = math.hypot(a["stderr"], b["stderr"])
                return (a["mean"] - b["mean"]) / e if e > 0 else 0.0

            d_s, d_p = dev(sxy, ref["sigma_xy"]), dev(p, ref["pressure"])
            print(f"| {f:g} | {f * dt_auto:.4g} | yes | {s['wall_seconds']:.1f} | {sxy['mean']:.4g} +- "
                  f"{sxy['stderr']:.2g} | {d_s:+.1f} | {p['mean']:.4g} +- {p['stderr']:.2g} | {d_p:+.1f} | "
                  f"{s['energy_balance']['residual']:.2g} |", flush=True)
            results.append({"case": case, "factor": f, "dt": f * dt_auto, "stable": True,
                            "wall_seconds": s["wall_seconds"], "sigma_xy": sxy, "pressure": p,
                            "dev_sigma_xy": d_s, "dev_pressure": d_p,
                            "energy_residual": s["energy_balance"]["residual"]})
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(results, fh, indent=1)


if __name__ == "__main__":
    main()
