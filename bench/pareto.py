#!/usr/bin/python3
"""Run time against error, per flow regime: where the automatic time step sits on the Pareto front.

  /usr/bin/python3 bench/pareto.py [--rheodem BIN] [--out DIR] [--regimes viscous,inertial,quasistatic,
      intermediate,soft-viscous] [--seeds 6] [--regime-seeds inertial=24,...] [--count 1000] [--workers 2]
      [--variants dt,skin,cadence,cutoff] [--dt-factors 0.5,1,2,4] [--update] [--prep 1.0] [--run 2.0] [--discard 0.5] [--reference-factor 0.25]

For each regime's state point (REGIMES below, N = --count) and each seed, one preparation run shears a fresh packing
to a strain of PREP (the start-up transient), and every variant then continues from that same state for a strain
of RUN (the first DISCARD of it discarded):

  reference        dt = dt_auto / 4 (the converged reference)
  dt x F           F in {0.5, 1, 2, 4}: the automatic step (dt_auto, src/core/TimeStep.cpp) and multiples
  skin S           run.skin in {0.05, 0.3} (default 0.1)
  cadence K        run.sample_every in {10, 200} (default 50)
  cutoff 0.1       fluid.h_outer = 0.1 d_ij instead of 0.05 (the paper says the cut-off changes nothing)
  auto             dt x 1 alone (the explicit automatic step); implicit1: the implicit variant at the default tol
  implicit [tol T] fluid.integration = "implicit" (docs/model.md M16) at its own automatic step (contacts and
                   shear alone), at the default fluid.implicit_tolerance (1e-3) and at each T of --tolerances
                   (default 1e-4,1e-6); the regimes viscous-1e-2 and viscous-1e-1
                   are the viscous point at eta_hat = 1e-2 and 0.1

The reference is dt = --reference-factor x dt_auto (0.25 unless given); PREP, RUN and DISCARD are --prep, --run and
--discard.

Variants from one preparation share their start, so each seed gives a paired difference against its reference;
the error of a variant is the mean over seeds of (q_variant - q_reference) / <q_reference>, with the standard error
of that mean (the seeds' spread). Its cost is the wall time per unit strain (summary.json wall_seconds / strain).

--regime-seeds gives a regime its own number of seeds: the collisional regimes decorrelate within the run, so their
paired differences are no better than unpaired ones and need more seeds. --update keeps the rows of DIR/pareto.csv
for the regimes not run this time (to add seeds to one regime without rerunning the others).

Writes DIR/pareto.csv (one row per regime and variant: cost, the errors of sigma_xy and P with their errors, the
energy residual), DIR/pareto.md (a table per regime, the front, the largest dt factor within 1% in sigma_xy) and
DIR/pareto.png (cost against |error of sigma_xy| per regime, the front joined, dt_auto marked).
"""
import argparse
import csv
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PREP, RUN, DISCARD = 1.0, 2.0, 0.5
REGIMES = {
    "viscous": {"packing.phi": 0.50, "fluid.eta_hat": 2.15e-3, "shear.gammadot_hat": 1e-3},
    "inertial": {"packing.phi": 0.50, "fluid.eta_hat": 1e-6, "shear.gammadot_hat": 2e-3},
    "quasistatic": {"packing.phi": 0.62, "fluid.eta_hat": 2e-5, "shear.gammadot_hat": 1e-3},
    "intermediate": {"packing.phi": 0.50, "fluid.eta_hat": 5e-5, "shear.gammadot_hat": 0.2},
    "soft-viscous": {"packing.phi": 0.50, "fluid.eta_hat": 2.15e-3, "shear.gammadot_hat": 0.2},
    "viscous-1e-2": {"packing.phi": 0.50, "fluid.eta_hat": 1e-2, "shear.gammadot_hat": 1e-3},
    "viscous-1e-1": {"packing.phi": 0.50, "fluid.eta_hat": 1e-1, "shear.gammadot_hat": 1e-3},
}
REFERENCE_FACTOR = 0.25
DT_FACTORS = (0.5, 1.0, 2.0, 4.0)
IMPLICIT_TOLERANCES = (1e-4, 1e-6)


def variants(kinds):
    out = [("reference", {"dt_factor": REFERENCE_FACTOR})]
    if "dt" in kinds:
        out += [(f"dt x {f:g}", {"dt_factor": f}) for f in DT_FACTORS]
    if "skin" in kinds:
        out += [(f"skin {s:g}", {"run.skin": s}) for s in (0.05, 0.3)]
    if "cadence" in kinds:
        out += [(f"cadence {k}", {"run.sample_every": k}) for k in (10, 200)]
    if "cutoff" in kinds:
        out += [("cutoff 0.1", {"fluid.h_outer": 0.1})]
    if "implicit" in kinds:
        out += [("implicit", {"fluid.integration": '"implicit"'})]
        out += [(f"implicit tol {t:g}", {"fluid.integration": '"implicit"', "fluid.implicit_tolerance": t})
                for t in IMPLICIT_TOLERANCES]
    if "auto" in kinds and "dt" not in kinds:
        out += [("dt x 1", {"dt_factor": 1.0})]
    if "implicit1" in kinds:
        out += [("implicit", {"fluid.integration": '"implicit"'})]
    return out


def rheodem_run(exe, sets, out, extra=()):
    cmd = [exe, "run", os.path.join(ROOT, "bench", "bench-base.toml"), "--out", out, "--set", "run.progress_seconds=0",
           "--set", "output.trajectory_every=0", *extra]
    for key, value in sets.items():
        cmd += ["--set", f"{key}={value!r}" if not isinstance(value, str) else f"{key}={value}"]
    r = subprocess.run(cmd, capture_output=True, text=True)
    summary_path = os.path.join(out, "summary.json")
    summary = json.load(open(summary_path)) if os.path.isfile(summary_path) else None
    return r.returncode, summary, r.stdout + r.stderr  # the reasons a run gives are on either stream


def prepare(exe, work, regime, seed, count):
    out = os.path.join(work, f"{regime}-seed{seed}-prep")
    sets = dict(REGIMES[regime], **{"particles.count": count, "particles.seed": seed, "run.strain": PREP,
                                    "run.discard_strain": PREP / 2})
    code, summary, err = rheodem_run(exe, sets, out)
    if code != 0:
        sys.exit(f"pareto.py: the preparation of {regime}, seed {seed} failed (exit {code}): {err.strip()[-400:]}")
    return out, summary


def continue_from(prep_dir, prep_summary):
    text = open(os.path.join(prep_dir, "final_state.csv")).read()
    lx = float(text[text.index("lx=") + 3:].split()[0].rstrip(","))
    strain = float(text[text.index("strain=") + 7:].split()[0].rstrip(","))
    return {"initial.file": f'"{os.path.join(prep_dir, "final_state.csv")}"', "box.lengths": f"[{lx!r},{lx!r},{lx!r}]",
            "box.strain": strain}, prep_summary["dt"]


def run_variant(exe, work, regime, seed, name, change, start, dt_auto, count):
    sets = dict(REGIMES[regime], **start, **{"particles.count": count, "run.strain": RUN, "run.discard_strain": DISCARD})
    change = dict(change)
    if "dt_factor" in change:
        sets["run.dt"] = change.pop("dt_factor") * dt_auto
    sets.update(change)
    out = os.path.join(work, f"{regime}-seed{seed}-{name.replace(' ', '_')}")
    code, summary, err = rheodem_run(exe, sets, out)
    row = {"regime": regime, "seed": seed, "variant": name, "exit": code}
    if code == 0 and summary and "sigma_xy" in summary:
        row.update(sigma_xy=summary["sigma_xy"]["mean"], pressure=summary["pressure"]["mean"],
                   wall_per_strain=summary["wall_seconds"] / RUN, dt=summary["dt"],
                   residual=summary.get("energy_balance", {}).get("residual", math.nan),
                   sweeps=summary["time_step"].get("implicit_sweeps_mean", 0.0),
                   sweeps_max=summary["time_step"].get("implicit_sweeps_max", 0))
    else:  # the line that says why: an error, the stop of an unstable run, or no average; else the last one
        lines = [x for x in err.strip().splitlines() if x.strip()]
        why = [x for x in lines if any(w in x for w in ("error", "unstable", "no steady-state average"))]
        row["message"] = f"exit {code}: " + ((why or lines or [""])[0].removeprefix("rheodem: ")[:200])
    return row


def aggregate(rows, regime, names):
    by = {(r["seed"], r["variant"]): r for r in rows if r["regime"] == regime}
    seeds = sorted({r["seed"] for r in rows if r["regime"] == regime})
    refs = [by[(s, "reference")] for s in seeds if "sigma_xy" in by.get((s, "reference"), {})]
    ref_mean = {q: statistics.fmean(r[q] for r in refs) for q in ("sigma_xy", "pressure")} if refs else {}
    table = []
    for name in names:
        runs = [(by.get((s, name)), by.get((s, "reference"))) for s in seeds]
        done = [(v, r) for v, r in runs if v and r and "sigma_xy" in v and "sigma_xy" in r]
        entry = {"regime": regime, "variant": name, "seeds": len(done), "failed": len(runs) - len(done)}
        reasons = [v.get("message", "") for v, _ in runs if v and "sigma_xy" not in v]
        if reasons:
            entry["failure"] = max(set(reasons), key=reasons.count)
        if done:
            entry["wall_per_strain"] = statistics.fmean(v["wall_per_strain"] for v, _ in done)
            entry["dt"] = done[0][0]["dt"]
            entry["residual"] = max((abs(v["residual"]) for v, _ in done), default=math.nan)
            entry["sweeps"] = statistics.fmean(v["sweeps"] for v, _ in done)
            entry["sweeps_max"] = max(v["sweeps_max"] for v, _ in done)
            for q in ("sigma_xy", "pressure"):
                d = [(v[q] - r[q]) / ref_mean[q] for v, r in done]
                entry[f"error_{q}"] = statistics.fmean(d)
                entry[f"error_{q}_stderr"] = statistics.stdev(d) / math.sqrt(len(d)) if len(d) > 1 else math.nan
        table.append(entry)
    return table


def kept_rows(path, rerun):
    """The entries of an earlier pareto.csv for the regimes not in rerun, by regime (numbers parsed back)."""
    if not os.path.isfile(path):
        sys.exit(f"pareto.py: --update: {path} does not exist")
    kept = {}
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            if row["regime"] in rerun:
                continue
            entry = {}
            for k, v in row.items():
                if v == "":
                    continue
                try:
                    entry[k] = int(v) if k in ("seeds", "failed") else float(v)
                except ValueError:
                    entry[k] = v
            kept.setdefault(row["regime"], []).append(entry)
    return kept


def front(entries):
    """Entries not beaten in both cost and |error of sigma_xy| by another (the reference excluded)."""
    pts = [e for e in entries if e["variant"] != "reference" and "error_sigma_xy" in e]
    return [e for e in pts if not any(o is not e and o["wall_per_strain"] <= e["wall_per_strain"] and
                                      abs(o["error_sigma_xy"]) <= abs(e["error_sigma_xy"]) and
                                      (o["wall_per_strain"], abs(o["error_sigma_xy"])) !=
                                      (e["wall_per_strain"], abs(e["error_sigma_xy"])) for o in pts)]


def within_one_percent(entry):
    """|error| + its standard error within 1%: the difference is resolved below 1%."""
    err = entry.get("error_sigma_xy_stderr", math.nan)
    return "error_sigma_xy" in entry and math.isfinite(err) and abs(entry["error_sigma_xy"]) + err <= 0.01


def report(tables, seeds, count):
    lines = [f"N = {count}, {seeds} seed(s) per regime (the seeds column counts each variant's); from a state "
             f"sheared to a strain of {PREP:g}, a strain of {RUN:g} per variant with {DISCARD:g} discarded; errors "
             f"relative to {REFERENCE_FACTOR:g} dt_auto, paired by seed.", ""]
    for regime, entries in tables.items():
        on_front = {e["variant"] for e in front(entries)}
        lines += [f"### {regime}", "", "| variant | dt | wall s / strain | error σ_xy | error P | max |residual| | "
                  "sweeps mean (max) | seeds (failed) | front |", "|---|---|---|---|---|---|---|---|---|"]
        for e in entries:
            if "error_sigma_xy" not in e:
                why = e.get("failure", "")
                lines.append(f"| {e['variant']} | {why[:90]} | | | | | | {e['seeds']} ({e['failed']}) | |")
                continue
            sweeps = f"{e['sweeps']:.3g} ({int(e['sweeps_max'])})" if e.get("sweeps") else ""  # implicit runs only
            lines.append(f"| {e['variant']} | {e['dt']:.4g} | {e['wall_per_strain']:.3g} | "
                         f"{100 * e['error_sigma_xy']:+.2f}% ± {100 * e['error_sigma_xy_stderr']:.2f} | "
                         f"{100 * e['error_pressure']:+.2f}% ± {100 * e['error_pressure_stderr']:.2f} | "
                         f"{e['residual']:.2g} | {sweeps} | {e['seeds']} ({e['failed']}) | "
                         f"{'yes' if e['variant'] in on_front else ''} |")
        ok = [f for f in DT_FACTORS if any(e["variant"] == f"dt x {f:g}" and within_one_percent(e) for e in entries)]
        margin = max(ok) if ok else None
        lines += ["", f"Largest dt factor resolved within 1% in σ_xy: {margin:g} (the automatic step's margin)"
                  if margin else "No dt factor is resolved within 1% in σ_xy (more seeds, or the step is too large).",
                  ""]
    return lines


def figure(tables, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, len(tables), figsize=(4.2 * len(tables), 4.0), squeeze=False)
    for ax, (regime, entries) in zip(axes[0], tables.items()):
        pts = [e for e in entries if e["variant"] != "reference" and "error_sigma_xy" in e]
        for e in pts:
            auto = e["variant"] == "dt x 1"
            ax.errorbar(e["wall_per_strain"], max(abs(e["error_sigma_xy"]), 1e-5), yerr=e["error_sigma_xy_stderr"],
                        fmt="*" if auto else "o", ms=11 if auto else 5, color="C3" if auto else "C0", capsize=2)
            ax.annotate(e["variant"], (e["wall_per_strain"], max(abs(e["error_sigma_xy"]), 1e-5)), fontsize=6,
                        xytext=(3, 3), textcoords="offset points")
        f = sorted(front(entries), key=lambda e: e["wall_per_strain"])
        ax.plot([e["wall_per_strain"] for e in f], [max(abs(e["error_sigma_xy"]), 1e-5) for e in f], "k--", lw=0.8)
        ax.axhline(0.01, color="grey", lw=0.6, ls=":")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("wall time per unit strain (s)")
        ax.set_ylabel("|error of σ_xy| against dt_auto/4")
        ax.set_title(regime, fontsize=10)
    fig.suptitle("Run time against error per regime (star: the automatic step; dashed: the front)", fontsize=11)
    fig.tight_layout()
    tmp = path + ".tmp.png"
    fig.savefig(tmp, dpi=110)
    os.replace(tmp, path)


def main():
    global PREP, RUN, DISCARD, REFERENCE_FACTOR, DT_FACTORS, IMPLICIT_TOLERANCES
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rheodem", default=os.path.join(ROOT, "build", "rheodem"))
    ap.add_argument("--out", default=os.path.join(ROOT, "docs", "accuracy"))
    ap.add_argument("--regimes", default=",".join(REGIMES))
    ap.add_argument("--variants", default="dt,skin,cadence,cutoff")
    ap.add_argument("--seeds", type=int, default=6)
    ap.add_argument("--regime-seeds", default="", help="per-regime seeds, e.g. inertial=24,quasistatic=16")
    ap.add_argument("--update", action="store_true", help="keep DIR/pareto.csv's rows of the regimes not run")
    ap.add_argument("--count", type=int, default=1000)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--prep", type=float, default=PREP)
    ap.add_argument("--run", type=float, default=RUN)
    ap.add_argument("--discard", type=float, default=DISCARD)
    ap.add_argument("--reference-factor", type=float, default=REFERENCE_FACTOR)
    ap.add_argument("--dt-factors", default=",".join(f"{f:g}" for f in DT_FACTORS),
                    help="the factors of the 'dt' variants (default 0.5,1,2,4)")
    ap.add_argument("--tolerances", default=",".join(f"{t:g}" for t in IMPLICIT_TOLERANCES),
                    help="the fluid.implicit_tolerance values of the 'implicit' variants beside the default")
    ap.add_argument("--no-figure", action="store_true")
    args = ap.parse_args()
    try:
        DT_FACTORS = tuple(float(f) for f in args.dt_factors.split(","))
    except ValueError:
        sys.exit(f"pareto.py: --dt-factors: '{args.dt_factors}' is not a comma-separated list of numbers")
    try:
        IMPLICIT_TOLERANCES = tuple(float(t) for t in args.tolerances.split(","))
    except ValueError:
        sys.exit(f"pareto.py: --tolerances: '{args.tolerances}' is not a comma-separated list of numbers")
    PREP, RUN, DISCARD, REFERENCE_FACTOR = args.prep, args.run, args.discard, args.reference_factor
    regimes = args.regimes.split(",")
    if any(r not in REGIMES for r in regimes):
        sys.exit(f"pareto.py: unknown regime in {regimes}; known: {list(REGIMES)}")
    seeds = {g: args.seeds for g in regimes}
    for item in filter(None, args.regime_seeds.split(",")):
        g, _, n = item.partition("=")
        if g not in REGIMES or not n.isdigit() or int(n) < 2:
            sys.exit(f"pareto.py: --regime-seeds: '{item}' is not REGIME=N (N >= 2) with a regime of {list(REGIMES)}")
        seeds[g] = int(n)
    names = variants(args.variants.split(","))
    os.makedirs(args.out, exist_ok=True)
    kept = kept_rows(os.path.join(args.out, "pareto.csv"), regimes) if args.update else {}
    with tempfile.TemporaryDirectory(prefix="rheodem-pareto-") as work, ThreadPoolExecutor(args.workers) as pool:
        preps = {(g, s): pool.submit(prepare, args.rheodem, work, g, s, args.count)
                 for g in regimes for s in range(1, seeds[g] + 1)}
        starts = {k: continue_from(*f.result()) for k, f in preps.items()}
        jobs = [pool.submit(run_variant, args.rheodem, work, g, s, name, change, *starts[(g, s)], args.count)
                for (g, s) in starts for name, change in names]
        rows = [j.result() for j in jobs]
    fresh = {g: aggregate(rows, g, [n for n, _ in names]) for g in regimes}
    tables = {g: fresh[g] if g in fresh else kept[g] for g in REGIMES if g in fresh or g in kept}
    flat = [e for entries in tables.values() for e in entries]
    columns = sorted({k for e in flat for k in e}, key=lambda k: (k not in ("regime", "variant"), k))
    with open(os.path.join(args.out, "pareto.csv.tmp"), "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=columns, restval="")
        writer.writeheader()
        writer.writerows(flat)
    os.replace(os.path.join(args.out, "pareto.csv.tmp"), os.path.join(args.out, "pareto.csv"))
    lines = report(tables, args.seeds, args.count)
    with open(os.path.join(args.out, "pareto.md.tmp"), "w") as f:
        f.write("\n".join(lines) + "\n")
    os.replace(os.path.join(args.out, "pareto.md.tmp"), os.path.join(args.out, "pareto.md"))
    if not args.no_figure:
        figure(tables, os.path.join(args.out, "pareto.png"))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
