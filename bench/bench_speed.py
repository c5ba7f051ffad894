#!/usr/bin/python3
"""Single-core speed of rheodem against LAMMPS, with the per-phase breakdown and the kernel-variant gains.

For each (N, phi) it prepares a sheared state (rheodem, strain --prep-strain at eta_hat = 2.15e-3,
gammadot_hat = 1e-3, dt = 0.02), then times, side by side and alternating, rheodem and LAMMPS
(bench/lammps/lammps_compare.py: gran/hooke/history + lubricate/poly under hybrid/overlay, fix deform
remap v) on that same state for the same number of steps, and prints particle-steps/s and the ratio.
With --variants it also times the compiled pair-kernel variants on the N = 2000, phi = 0.50 state.

  /usr/bin/python3 bench/bench_speed.py                      # full table (about 10 minutes)
  /usr/bin/python3 bench/bench_speed.py --sizes 2000 --phis 0.5 --repeat 1 --variants

The machine is shared and noisy: each timing is the best of --repeat runs, and rheodem and LAMMPS
are run alternately so that a slow spell hits both.
"""
import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)


def rheodem(exe, scene, sets, out):
    cmd = [exe, "run", scene, "--out", out, "--overwrite", "--set", "run.progress_seconds=0"]
    for s in sets:
        cmd += ["--set", s]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        sys.exit(f"rheodem failed ({r.returncode}): {' '.join(cmd)}\n{r.stderr}")
    with open(os.path.join(out, "summary.json")) as f:
        return json.load(f)


def read_box(state_csv):
    with open(state_csv) as f:
        line = f.readline()
    fields = dict(kv.split("=") for kv in line[1:].split() if "=" in kv)
    return [float(fields["lx"]), float(fields["ly"]), float(fields["lz"])], float(fields["strain"])


def prepare(args, n, phi, work):
    out = os.path.join(work, f"prep-{n}-{phi}")
    rheodem(args.rheodem, os.path.join(ROOT, "scenes", "default.toml"),
            [f"particles.count={n}", f"packing.phi={phi}", "fluid.eta_hat=2.15e-3", "shear.gammadot_hat=1e-3",
             "run.dt=0.02", f"run.strain={args.prep_strain}", "run.discard_strain=0"], out)
    state = os.path.join(out, "final_state.csv")
    lengths, strain = read_box(state)
    return state, lengths, strain


def time_rheodem(args, state, lengths, strain, steps, work, extra=()):
    sets = [f"initial.file={state}", f"box.lengths=[{lengths[0]!r},{lengths[1]!r},{lengths[2]!r}]",
            f"box.strain={strain!r}", "fluid.eta_hat=2.15e-3", "shear.gammadot_hat=1e-3", "run.dt=0.02",
            f"run.steps={steps}", "run.sample_every=50"] + list(extra)
    # run.steps needs an unsheared scene in general; here it is given with a shear rate on purpose (a fixed
    # amount of work), so run.strain from the base scene must not be set: use the bench scene.
    return rheodem(args.rheodem, os.path.join(HERE, "bench-base.toml"), sets, os.path.join(work, "timed"))


def time_lammps(args, state, lengths, strain, steps, work):
    js = os.path.join(work, "lammps.json")
    cmd = ["/usr/bin/python3", os.path.join(HERE, "lammps", "lammps_compare.py"), "--state", state, "--box",
           *map(repr, lengths), "--tilt", repr(strain * lengths[1]), "--eta-hat", "2.15e-3", "--gammadot-hat",
           "1e-3", "--dt", "0.02", "--steps", str(steps), "--workdir", os.path.join(work, "lmp"), "--json", js,
           "--quiet"]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        sys.exit(f"LAMMPS comparison failed: {' '.join(cmd)}\n{r.stdout}\n{r.stderr}")
    with open(js) as f:
        return json.load(f)


def phases_per_step(summary):
    t = summary["timers_seconds"]
    steps = summary["steps"]
    return {k: 1e3 * t[k] / steps for k in ("neighbor", "force", "integrate", "comm", "output")}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rheodem", default=os.path.join(ROOT, "build", "rheodem"))
    ap.add_argument("--sizes", default="2000,30000")
    ap.add_argument("--phis", default="0.5,0.6")
    ap.add_argument("--steps", default="2000:3000,30000:300", help="N:steps for the timed runs")
    ap.add_argument("--prep-strain", type=float, default=0.2)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--variants", action="store_true", help="also time the pair-kernel variants")
    ap.add_argument("--no-lammps", action="store_true")
    ap.add_argument("--json", default=None, help="write all results here")
    args = ap.parse_args()
    have_lammps = not args.no_lammps and shutil.which("lmp") is not None
    steps_for = {int(k): int(v) for k, v in (kv.split(":") for kv in args.steps.split(","))}

    work = tempfile.mkdtemp(prefix="rheodem-bench-")
    results = []
    print(f"# rheodem single-core speed (best of {args.repeat}); eta_hat 2.15e-3, gammadot_hat 1e-3, dt 0.02")
    print("| N | phi | rheodem p-steps/s | LAMMPS p-steps/s | ratio | ms/step: neighbor | force | integrate | comm |"
          " output | pairs/particle |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for n in map(int, args.sizes.split(",")):
        for phi in map(float, args.phis.split(",")):
            state, lengths, strain = prepare(args, n, phi, work)
            steps = steps_for.get(n, max(100, 6_000_000 // n))
            best_r, best_l = None, None
            for _ in range(args.repeat):
                s = time_rheodem(args, state, lengths, strain, steps, work)
                if best_r is None or s["particle_steps_per_second"] > best_r["particle_steps_per_second"]:
                    best_r = s
                if have_lammps:
                    lj = time_lammps(args, state, lengths, strain, steps, work)
                    if best_l is None or lj["particle_steps_per_second"] > best_l["particle_steps_per_second"]:
                        best_l = lj
            ph = phases_per_step(best_r)
            lps = best_l["particle_steps_per_second"] if best_l else float("nan")
            ratio = best_r["particle_steps_per_second"] / lps if best_l else float("nan")
            pairs = best_r.get("neighbor_pairs_per_particle", float("nan"))
            print(f"| {n} | {phi:.2f} | {best_r['particle_steps_per_second']:.3g} | {lps:.3g} | {ratio:.2f} | "
                  f"{ph['neighbor']:.3f} | {ph['force']:.3f} | {ph['integrate']:.3f} | {ph['comm']:.3f} | "
                  f"{ph['output']:.3f} | {pairs:.2f} |", flush=True)
            results.append({"N": n, "phi": phi, "steps": steps, "rheodem": best_r, "lammps": best_l,
                            "ratio": ratio, "ms_per_step": ph})

    if args.variants:
        state, lengths, strain = prepare(args, 2000, 0.5, work)
        variants = [
            ("full: lubrication (n+t) + friction, tally every 50", []),
            ("no tangential lubrication", ["fluid.tangential=false"]),
            ("frictionless contact", ["contact.mu_p=0"]),
            ("dry frictional (no fluid)", ["fluid.eta_hat=0"]),
            ("dry frictionless", ["fluid.eta_hat=0", "contact.mu_p=0"]),
            ("full, stress tally every step", ["run.sample_every=1"]),
            ("full, deterministic summation", ["parallel.deterministic=true"]),
        ]
        print("\n# pair-kernel variants, N = 2000, phi = 0.50 (best of %d)" % args.repeat)
        print("| variant | force ms/step | total p-steps/s | force time vs full |")
        print("|---|---|---|---|")
        base = None
        for name, extra in variants:
            best = None
            for _ in range(args.repeat):
                s = time_rheodem(args, state, lengths, strain, 3000, work, extra)
                if best is None or s["particle_steps_per_second"] > best["particle_steps_per_second"]:
                    best = s
            f = phases_per_step(best)["force"]
            base = base or f
            print(f"| {name} | {f:.3f} | {best['particle_steps_per_second']:.3g} | {f / base:.2f} |", flush=True)
            results.append({"variant": name, "sets": extra, "force_ms_per_step": f, "summary": best})

    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=1)
    shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
