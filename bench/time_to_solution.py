#!/usr/bin/python3
"""Time to solution: wall time per unit strain, one core, rheodem (explicit and implicit lubrication at their
automatic steps) against LAMMPS at the largest step at which it stays stable, measured here.

For each (phi, eta_hat) it prepares a sheared state as bench_speed.py does (N spheres, strain --prep-strain at
eta_hat = 2.15e-3), then on that state:
  * rheodem with `fluid.integration = "explicit"` and `"implicit"` at the automatic dt (docs/model.md §M8, §M16):
    the time per step, the dt, hence the wall time per unit strain = t_step / (gammadot_hat dt);
  * LAMMPS (bench/lammps/lammps_compare.py: gran/hooke/history + lubricate/poly, fix deform remap v): dt is
    doubled from rheodem's explicit automatic step until a trial over the strain --trial-strain fails, then
    bisected --bisections times between the last stable and the first failed step (in log dt). A trial fails when
    LAMMPS stops with an error (lost atoms, a NaN) or its mean virial pressure over the trial leaves [1/2, 2] x the
    one at the smallest step: the explicit lubrication's instability grows geometrically, so the edge is sharp.
    Every trial covers the same strain from the same state, so its mean pressure against the smallest step's is
    the step's pressure error (plus the noise of one short run): the table gives the largest stable step and the
    largest below which every trial's pressure stays within --tolerance (1%) of the smallest step's, each timed (best of --repeat,
    alternating with rheodem's runs).
The sigma_xy error of rheodem's automatic steps is measured by bench/pareto.py (explicit) and the implicit
comparison in bench/README.md (<= 1% at phi = 0.50).

  /usr/bin/python3 bench/time_to_solution.py --json tts.json            # phi 0.5, 0.6 x eta_hat 2.15e-3, 1e-2, 0.1
  /usr/bin/python3 bench/time_to_solution.py --phis 0.5 --etas 1e-2 --repeat 1
"""
import argparse
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, HERE)
import bench_speed as bs  # noqa: E402


def rheodem_run(args, state, lengths, strain, eta, extra, out):
    """One rheodem run continuing the state with the settings extra: its summary, or None when it stopped (e.g.
    exit 3: unstable or its energy balance off, docs/model.md §M15)."""
    sets = [f"initial.file={state}", f"box.lengths=[{lengths[0]!r},{lengths[1]!r},{lengths[2]!r}]",
            f"box.strain={strain!r}", f"fluid.eta_hat={eta!r}", f"shear.gammadot_hat={args.gammadot_hat!r}",
            "run.progress_seconds=0"] + list(extra)
    cmd = [args.rheodem, "run", os.path.join(HERE, "bench-base.toml"), "--out", out, "--overwrite"]
    cmd += [a for kv in sets for a in ("--set", kv)]
    if subprocess.run(cmd, capture_output=True, text=True).returncode != 0:
        return None
    with open(os.path.join(out, "summary.json")) as f:
        return json.load(f)


def rheodem_step(args, state, lengths, strain, eta, integration, steps, work, dt=None):
    """One timed rheodem run from the state at the automatic dt (or dt): (seconds per step, dt, summary); None
    when a run at a given dt stops. A run at the automatic step must not stop: that ends the benchmark."""
    extra = [f"fluid.integration={integration}", f"run.steps={steps}", "run.sample_every=50"]
    if dt is not None:
        extra.append(f"run.dt={dt!r}")
    s = rheodem_run(args, state, lengths, strain, eta, extra, os.path.join(work, "timed"))
    if s is None:
        if dt is not None:
            return None
        sys.exit(f"time_to_solution.py: rheodem stopped at its automatic step ({integration}, eta_hat {eta:g})")
    return s["N"] / s["particle_steps_per_second"], s["dt"], s


def lammps_run(args, state, lengths, strain, eta, dt, steps, work):
    """One LAMMPS run; None when it failed (error exit), else its JSON result."""
    js = os.path.join(work, "lammps.json")
    if os.path.exists(js):
        os.unlink(js)
    cmd = ["/usr/bin/python3", os.path.join(HERE, "lammps", "lammps_compare.py"), "--state", state, "--box",
           *map(repr, lengths), "--tilt", repr(strain * lengths[1]), "--eta-hat", repr(eta), "--gammadot-hat",
           repr(args.gammadot_hat), "--dt", repr(dt), "--steps", str(steps), "--workdir", os.path.join(work, "lmp"),
           "--json", js, "--quiet", "--timeout", "900"]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0 or not os.path.exists(js):
        return None
    with open(js) as f:
        return json.load(f)


def rheodem_trial(args, state, lengths, strain, eta, dt, steps, work):
    """The mean pressure of one explicit rheodem run at a given dt, None when it stopped."""
    s = rheodem_run(args, state, lengths, strain, eta, [f"run.dt={dt!r}", f"run.steps={steps}", "run.sample_every=10"],
                    os.path.join(work, "trial"))
    return s["pressure"]["mean"] if s else None


def stable(p, reference_pressure, who="LAMMPS"):
    """(stable, why, pressure ratio to the reference) of a trial's mean pressure p (None: the run stopped)."""
    if p is None:
        return False, f"{who} stopped with an error", None
    if not math.isfinite(p) or p <= 0:
        return False, f"pressure {p}", None
    ratio = p / reference_pressure if reference_pressure else 1.0
    if not 0.5 <= ratio <= 2.0:
        return False, f"pressure {p:.3g}, {ratio:.3g} x the smallest step's", ratio
    return True, f"pressure {p:.3g}, {ratio:.4g} x the smallest step's", ratio


def trial_steps(args, dt):
    return max(200, int(round(args.trial_strain / (args.gammadot_hat * dt))))


def lammps_pressure(args, state, lengths, strain, eta, dt, work):
    res = lammps_run(args, state, lengths, strain, eta, dt, trial_steps(args, dt), work)
    return res.get("pressure_virial_mean") if res else None


def largest_stable_dt(args, pressure_at, dt0, log, who="LAMMPS"):
    """Doubling from dt0 until a failure, then bisection in log dt, for the stability edge and then the accuracy
    edge; pressure_at(dt) is a trial's mean pressure (None: it stopped). Returns (dt, trials), trials a list of
    (dt, stable, why, pressure ratio)."""
    trials = []
    first = pressure_at(dt0)
    ok, why, ratio = stable(first, None, who)
    trials.append((dt0, ok, why, ratio))
    log(f"    {who} dt {dt0:.4g}: {'stable' if ok else 'unstable'} ({why})")
    if not ok:
        return None, trials
    reference = first
    good, bad = dt0, None

    def trial(dt):
        ok, why, ratio = stable(pressure_at(dt), reference, who)
        trials.append((dt, ok, why, ratio))
        log(f"    {who} dt {dt:.4g}: {'stable' if ok else 'unstable'} ({why})")
        return ok

    while bad is None and good < args.dt_cap:
        dt = min(2.0 * good, args.dt_cap)
        good, bad = (dt, None) if trial(dt) else (good, dt)
    for _ in range(args.bisections if bad is not None else 0):
        dt = math.sqrt(good * bad)
        good, bad = (dt, bad) if trial(dt) else (good, dt)
    # the same bisection for the accuracy edge: between the accurate step and the next step tried
    for _ in range(args.bisections):
        accurate = within_tolerance(trials, args.tolerance)
        beyond = [d for d, *_ in trials if d > accurate]
        if accurate is None or not beyond:
            break
        trial(math.sqrt(accurate * min(beyond)))
    return good, trials


def within_tolerance(trials, tolerance):
    """The largest trial step below which every trial was stable with its pressure within tolerance of the
    smallest step's (the error need not grow monotonically with dt: a lucky step beyond a bad one does not count)."""
    best = None
    for dt, stable_, _, ratio in sorted(trials):
        if not stable_ or ratio is None or abs(ratio - 1) > tolerance:
            break
        best = dt
    return best


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rheodem", default=os.path.join(ROOT, "build", "rheodem"))
    ap.add_argument("--n", type=int, default=2000)
    ap.add_argument("--phis", default="0.5,0.6")
    ap.add_argument("--etas", default="2.15e-3,1e-2,0.1")
    ap.add_argument("--gammadot-hat", type=float, default=1e-3)
    ap.add_argument("--prep-strain", type=float, default=0.2)
    ap.add_argument("--steps", type=int, default=1000, help="steps of each timed run")
    ap.add_argument("--trial-strain", type=float, default=0.02, help="strain of each LAMMPS stability trial")
    ap.add_argument("--tolerance", type=float, default=0.01, help="pressure tolerance of the accurate LAMMPS step")
    ap.add_argument("--bisections", type=int, default=3)
    ap.add_argument("--dt-cap", type=float, default=0.2, help="largest LAMMPS step tried")
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    if shutil.which("lmp") is None:
        sys.exit("time_to_solution.py: LAMMPS (lmp) is not installed: apt-get install lammps")
    work = tempfile.mkdtemp(prefix="rheodem-tts-")
    log = lambda m: print(m, file=sys.stderr, flush=True)  # noqa: E731
    rows = []
    for phi in map(float, args.phis.split(",")):
        state, lengths, strain = bs.prepare(args, args.n, phi, work)
        for eta in map(float, args.etas.split(",")):
            log(f"phi {phi}, eta_hat {eta:g}")
            best = {}
            dts = {}
            for integration in ("explicit", "implicit"):
                _, dts[integration], _ = rheodem_step(args, state, lengths, strain, eta, integration, 20, work)
            dt_stable, trials = largest_stable_dt(
                args, lambda dt: lammps_pressure(args, state, lengths, strain, eta, dt, work), dts["explicit"], log)
            dt_accurate = within_tolerance(trials, args.tolerance)
            # rheodem's explicit scheme under the same criterion (its own energy-balance stop counts as a failure)
            _, r_trials = largest_stable_dt(
                args, lambda dt: rheodem_trial(args, state, lengths, strain, eta, dt, trial_steps(args, dt), work),
                dts["explicit"], log, "rheodem")
            dt_r_accurate = within_tolerance(r_trials, args.tolerance)
            lammps_dts = {"stable": dt_stable, "accurate": dt_accurate}
            lammps_step = {k: None for k in lammps_dts}
            for _ in range(args.repeat):
                for integration in ("explicit", "implicit"):
                    t, dt, s = rheodem_step(args, state, lengths, strain, eta, integration, args.steps, work)
                    if integration not in best or t < best[integration][0]:
                        best[integration] = (t, dt, s.get("time_step", {}).get("implicit_sweeps_mean"))
                # the trial step must also pass a timed run of --steps (longer: rheodem's energy balance may stop
                # it); else the next smaller trial step that was within the tolerance
                while dt_r_accurate:
                    timed = rheodem_step(args, state, lengths, strain, eta, "explicit", args.steps, work,
                                         dt_r_accurate)
                    if timed is not None:
                        t, dt, _ = timed
                        if "explicit_trial" not in best or t < best["explicit_trial"][0]:
                            best["explicit_trial"] = (t, dt, None)
                        break
                    log(f"    rheodem dt {dt_r_accurate:.4g}: stopped in a run of {args.steps} steps")
                    smaller = [d for d, ok, _, q in r_trials
                               if d < dt_r_accurate and ok and q is not None and abs(q - 1) <= args.tolerance]
                    dt_r_accurate = max(smaller) if smaller else None
                for key, dt in lammps_dts.items():
                    r = lammps_run(args, state, lengths, strain, eta, dt, args.steps, work) if dt else None
                    if r is not None:
                        t = r["loop_seconds"] / r["steps"]
                        lammps_step[key] = t if lammps_step[key] is None else min(lammps_step[key], t)
            per_strain = {k: v[0] / (args.gammadot_hat * v[1]) for k, v in best.items()}
            lammps_per_strain = {k: (lammps_step[k] / (args.gammadot_hat * lammps_dts[k]) if lammps_step[k] else None)
                                 for k in lammps_dts}
            fastest = min(("explicit", "implicit"), key=per_strain.get)
            row = {"phi": phi, "eta_hat": eta, "N": args.n, "gammadot_hat": args.gammadot_hat,
                   "rheodem": {k: {"dt": best[k][1], "seconds_per_step": best[k][0],
                                   "seconds_per_strain": per_strain[k], "implicit_sweeps_mean": best[k][2]}
                               for k in best},
                   "lammps": {k: {"dt": lammps_dts[k], "seconds_per_step": lammps_step[k],
                                  "seconds_per_strain": lammps_per_strain[k],
                                  "ratio": (lammps_per_strain[k] / per_strain[fastest] if lammps_per_strain[k]
                                            else None)} for k in lammps_dts},
                   "trials": [{"dt": d, "stable": ok, "why": w, "pressure_ratio": q} for d, ok, w, q in trials],
                   "rheodem_trials": [{"dt": d, "stable": ok, "why": w, "pressure_ratio": q}
                                      for d, ok, w, q in r_trials],
                   "fastest": fastest}
            rows.append(row)
            log(f"  rheodem s/strain {per_strain}; LAMMPS dt {lammps_dts}: s/strain {lammps_per_strain}")
    print(f"# time to solution, N = {args.n}, gammadot_hat = {args.gammadot_hat:g}, one core "
          f"(best of {args.repeat})")
    print(f"| phi | eta_hat | rheodem explicit: dt | s/strain | implicit: dt | s/strain | LAMMPS within "
          f"{args.tolerance:.0%} in P: dt | s/strain | ratio | LAMMPS largest stable: dt | P error | s/strain | ratio |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")

    def cells(lm, trials):
        if not lm["dt"]:
            return "none | | |"
        q = next(t["pressure_ratio"] for t in trials if t["dt"] == lm["dt"])
        return f"{lm['dt']:.3g} | {100 * (q - 1):+.0f}% | {lm['seconds_per_strain']:.3g} | {lm['ratio']:.1f}"

    for r in rows:
        e, i, lm = r["rheodem"]["explicit"], r["rheodem"]["implicit"], r["lammps"]
        acc = lm["accurate"]
        acc_cells = (f"{acc['dt']:.3g} | {acc['seconds_per_strain']:.3g} | {acc['ratio']:.1f}" if acc["dt"]
                     else "none | |")
        print(f"| {r['phi']:.2f} | {r['eta_hat']:g} | {e['dt']:.3g} | {e['seconds_per_strain']:.3g} | "
              f"{i['dt']:.3g} | {i['seconds_per_strain']:.3g} | {acc_cells} | {cells(lm['stable'], r['trials'])} |")
    print("ratio = LAMMPS s/strain over rheodem's faster integration's (explicit or implicit).")
    print(f"\n# the same criterion for both: the largest explicit step whose trial pressure stays within "
          f"{args.tolerance:.0%} of the smallest step's")
    print("| phi | eta_hat | rheodem explicit: dt | s/strain | LAMMPS: dt | s/strain | LAMMPS / rheodem |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        e, lm = r["rheodem"].get("explicit_trial"), r["lammps"]["accurate"]
        if e and lm["dt"]:
            print(f"| {r['phi']:.2f} | {r['eta_hat']:g} | {e['dt']:.3g} | {e['seconds_per_strain']:.3g} | "
                  f"{lm['dt']:.3g} | {lm['seconds_per_strain']:.3g} | "
                  f"{lm['seconds_per_strain'] / e['seconds_per_strain']:.1f} |")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)
    shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
