#!/usr/bin/python3
"""Keeps the regime study's finished runs in the repository, and puts them back into a campaign directory.

  /usr/bin/python3 scripts/study_results.py store   CAMPAIGN_DIR SET   # campaign -> docs/validation/runs/SET
  /usr/bin/python3 scripts/study_results.py restore CAMPAIGN_DIR SET   # docs/validation/runs/SET -> campaign
  /usr/bin/python3 scripts/study_results.py regenerate [--rheodem BIN] [--out DIR]   # every table and figure

A campaign's large files (run.h5, checkpoints) never enter the repository; what does is each finished run's
summary.json (and analysis.json and radial.csv where `rheodem analyze` ran), which is all `rheodem collect` and the figures read.
`store` copies those of every completed run; `restore` copies them back into a campaign expanded on a fresh machine
(`rheodem sweep jobs/study/SET.toml --out CAMPAIGN_DIR`), where `rheodem sweep --run` then finds those runs done
(their scene hashes match the manifest) and runs only the rest. docs/validation/plan.md has the sets.

`regenerate` rebuilds every table and figure of docs/validation/ from the stored runs alone: for each stored set
SET with a sweep file jobs/study/SET.toml it expands the sweep into a temporary campaign, puts the stored runs back
and runs `rheodem collect` (tables/SET.csv: the ensemble flow curve, one row per state point with a finished run);
tables/flow_curve.csv joins the sets run with the full pair laws (every set but SEPARATE_SETS: no-tangential, whose
state points would otherwise mix with theirs); then scripts/fit_model.py (fit/)
and scripts/plot_regimes.py (figures/, with the stored analysis.json files of every set) run on it, once a state
point has a steady realisation. --rheodem: the executable (default build/rheodem); --out: where to write (default
docs/validation). RHEODEM_STUDY_STORE and RHEODEM_STUDY_SWEEPS move the store and the
sweep files (tests).
"""
import csv
import json
import os
import shutil
import subprocess
import sys
import tempfile

KEPT = ("summary.json", "analysis.json", "radial.csv")
ROOT = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
STORE = os.environ.get("RHEODEM_STUDY_STORE", os.path.join(ROOT, "docs", "validation", "runs"))
SWEEPS = os.environ.get("RHEODEM_STUDY_SWEEPS", os.path.join(ROOT, "jobs", "study"))
# Tabled on their own, never joined into flow_curve.csv: sets whose pair laws differ from the study's base scene
# (no-tangential), whose state points would otherwise mix with theirs.
SEPARATE_SETS = ("no-tangential",)


def completed(path):
    try:
        with open(path) as f:
            return json.load(f).get("completed", False) is True
    except (OSError, ValueError):
        return False


def copy_runs(source, target, only_completed):
    copied = 0
    if not os.path.isdir(source):
        sys.exit(f"study_results: {source} is not a directory")
    for name in sorted(os.listdir(source)):
        run = os.path.join(source, name)
        if not os.path.isfile(os.path.join(run, "summary.json")):
            continue
        if only_completed and not completed(os.path.join(run, "summary.json")):
            continue
        for kept in KEPT:
            if os.path.isfile(os.path.join(run, kept)):
                os.makedirs(os.path.join(target, name), exist_ok=True)
                tmp = os.path.join(target, name, kept + ".tmp")
                shutil.copyfile(os.path.join(run, kept), tmp)
                os.replace(tmp, os.path.join(target, name, kept))
        copied += 1
    return copied


def run_checked(command, what, cwd=None):
    result = subprocess.run(command, capture_output=True, text=True, cwd=cwd)
    if result.returncode != 0:
        sys.exit(f"study_results: {what} failed (exit {result.returncode}):\n{result.stderr.strip()}")
    return result.stdout


def collect_set(rheodem, name, work):
    """The ensemble flow curve of one stored set, as rows of dicts (empty when none of its runs is finished)."""
    sweep = os.path.join(SWEEPS, name + ".toml")
    campaign = os.path.join(work, name)
    run_checked([rheodem, "sweep", sweep, "--out", campaign], f"expanding {sweep}")
    copy_runs(os.path.join(STORE, name), os.path.join(campaign, "runs"), only_completed=False)
    run_checked([rheodem, "collect", campaign], f"rheodem collect of set {name}")
    with open(os.path.join(campaign, "flow_curve.csv")) as f:
        return [row for row in csv.DictReader(f) if int(row["realisations"]) > 0]


def write_table(path, rows):
    columns = []
    for row in rows:
        columns += [c for c in row if c not in columns]
    tmp = path + ".tmp"
    with open(tmp, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=columns, restval="")
        writer.writeheader()
        writer.writerows(rows)
    os.replace(tmp, path)


def regenerate(arguments):
    rheodem, out = os.path.join(ROOT, "build", "rheodem"), os.path.join(ROOT, "docs", "validation")
    while arguments:
        key = arguments.pop(0)
        if key not in ("--rheodem", "--out") or not arguments:
            sys.exit(__doc__)
        value = arguments.pop(0)
        rheodem, out = (value, out) if key == "--rheodem" else (rheodem, value)
    if not os.path.isdir(STORE):
        sys.exit(f"study_results: {STORE} is not a directory")
    sets = sorted(d for d in os.listdir(STORE) if os.path.isfile(os.path.join(SWEEPS, d + ".toml")))
    if not sets:
        sys.exit(f"study_results: no stored set in {STORE} has a sweep file in {SWEEPS}")
    tables = os.path.join(out, "tables")
    os.makedirs(tables, exist_ok=True)
    joined = []
    with tempfile.TemporaryDirectory(prefix="rheodem-study-") as work:
        for name in sets:
            rows = collect_set(rheodem, name, work)
            write_table(os.path.join(tables, name + ".csv"), rows)
            print(f"study_results: tables/{name}.csv: {len(rows)} state points")
            if name not in SEPARATE_SETS:
                joined += [dict(row, set=name) for row in rows]
    flow_curve = os.path.join(tables, "flow_curve.csv")
    write_table(flow_curve, joined)
    print(f"study_results: tables/flow_curve.csv: {len(joined)} state points of {len(sets)} set(s)")
    scripts = os.path.join(ROOT, "scripts")
    fit = os.path.join(out, "fit")
    if not any(int(row["steady"]) > 0 for row in joined):
        # fit_model.py and plot_regimes.py refuse a table without a steady row: nothing to fit or draw yet.
        print("study_results: fit and figures skipped: no state point has a steady realisation yet")
        return
    # Run from --out with relative paths, so that the fit's files name the table as tables/flow_curve.csv.
    print(run_checked([sys.executable, os.path.join(scripts, "fit_model.py"), os.path.join("tables", "flow_curve.csv"),
                       "--out", "fit", "--quiet"], "the fit (scripts/fit_model.py)", cwd=out), end="")
    plot = [sys.executable, os.path.join(scripts, "plot_regimes.py"), flow_curve, "--out", os.path.join(out, "figures"),
            "--fit", os.path.join(fit, "model_fit.json")]
    if any(os.path.isfile(os.path.join(STORE, name, run, "analysis.json")) for name in sets
           for run in os.listdir(os.path.join(STORE, name))):
        plot += ["--analysis-dir", STORE]  # every stored set's analysis.json (the microstructure sets have them)
    print(run_checked(plot, "the figures (scripts/plot_regimes.py)"), end="")


def main():
    if len(sys.argv) >= 2 and sys.argv[1] == "regenerate":
        regenerate(sys.argv[2:])
        return
    if len(sys.argv) != 4 or sys.argv[1] not in ("store", "restore"):
        sys.exit(__doc__)
    mode, campaign, name = sys.argv[1:]
    runs, kept = os.path.join(campaign, "runs"), os.path.join(STORE, name)
    if mode == "store":
        n = copy_runs(runs, kept, only_completed=True)
        print(f"study_results: {n} finished runs of {campaign} kept in {os.path.normpath(kept)}")
    else:
        if not os.path.isdir(runs):
            sys.exit(f"study_results: {runs} does not exist: expand the sweep first (rheodem sweep SWEEP --out DIR)")
        n = copy_runs(kept, runs, only_completed=False)
        print(f"study_results: {n} finished runs put back into {runs}")


if __name__ == "__main__":
    main()
