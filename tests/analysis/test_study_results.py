#!/usr/bin/python3
"""scripts/study_results.py: the study's runs kept in the repository, put back, and every table and figure
regenerated from them alone.

  /usr/bin/python3 tests/analysis/test_study_results.py RHEODEM SOURCE_DIR WORKDIR

Two tiny sets run for real (100 spheres, a strain of 0.02): `tiny` (2 phi x 2 rates) and `no-tangential` (the same
without tangential lubrication, one phi). Then:
  1. store keeps each finished run's summary.json and nothing else (no run.h5, no checkpoint);
  2. restore into a fresh expansion of the sweep: `rheodem sweep --status` counts every run done;
  3. regenerate: tables/tiny.csv has the flow curve `rheodem collect` gives on the original campaign (same numbers),
     tables/no-tangential.csv its own, flow_curve.csv only the rows of tiny (with set = tiny); the fit is skipped with a
     note (no run of 0.02 strain is steady) and the figures are written; a second regenerate gives the same tables byte for byte;
  4. a store without any set that has a sweep file, and a missing store: exit non-zero with a message naming it;
  5. the study itself: regenerate from the repository's store (docs/validation/runs, jobs/study) into a temporary
     directory gives the committed tables byte for byte and the committed fit (model_fit.csv, to 1e-9), and draws
     the figures: what docs/validation/ shows is what the stored runs give.
Exit status 1 with a list of failures otherwise.
"""
import csv
import os
import shutil
import subprocess
import sys

PYTHON = "/usr/bin/python3"
failures = []


def check(condition, what):
    print(("ok   " if condition else "FAIL ") + what)
    if not condition:
        failures.append(what)


def run(command, env=None, expect=0):
    result = subprocess.run(command, capture_output=True, text=True, timeout=600, env=env)
    if expect is not None and result.returncode != expect:
        sys.exit(f"{' '.join(command)}: exit {result.returncode}, expected {expect}\n{result.stdout}\n{result.stderr}")
    return result


def write(path, text):
    with open(path, "w") as f:
        f.write(text)


def rows_of(path):
    with open(path) as f:
        return list(csv.DictReader(f))


SWEEP = """base = "{base}"
realisations = 1
[set]
particles.count = 100
run.strain = 0.02
run.discard_strain = 0.01
{extra}
[axes]
shear.gammadot_hat = [1e-3, 3e-3]
packing.phi = {phis}
"""


def main():
    exe, source, work = sys.argv[1:4]
    shutil.rmtree(work, ignore_errors=True)
    sweeps, store, campaigns = (os.path.join(work, d) for d in ("sweeps", "store", "campaigns"))
    for d in (sweeps, store, campaigns):
        os.makedirs(d)
    base = os.path.join(source, "scenes", "default.toml")
    write(os.path.join(sweeps, "tiny.toml"), SWEEP.format(base=base, extra="", phis="[0.50, 0.55]"))
    write(os.path.join(sweeps, "no-tangential.toml"),
          SWEEP.format(base=base, extra="fluid.tangential = false", phis="[0.50]"))
    env = dict(os.environ, RHEODEM_STUDY_STORE=store, RHEODEM_STUDY_SWEEPS=sweeps)
    script = os.path.join(source, "scripts", "study_results.py")

    for name in ("tiny", "no-tangential"):
        camp = os.path.join(campaigns, name)
        run([exe, "sweep", os.path.join(sweeps, name + ".toml"), "--out", camp, "--run", "--workers", "1"])
        run([exe, "collect", camp])
        run([PYTHON, script, "store", camp, name], env=env)

    # 1. only the small files are kept
    kept = sorted(os.path.relpath(os.path.join(d, f), store) for d, _, fs in os.walk(store) for f in fs)
    check(len(kept) == 6 and all(k.endswith("summary.json") for k in kept),
          f"store keeps one summary.json per finished run and nothing else: {kept}")

    # 2. put back into a fresh expansion, the runs count as done
    fresh = os.path.join(work, "fresh")
    run([exe, "sweep", os.path.join(sweeps, "tiny.toml"), "--out", fresh])
    run([PYTHON, script, "restore", fresh, "tiny"], env=env)
    status = run([exe, "sweep", fresh, "--status"]).stdout
    check("done 4," in status and "pending 0" in status, f"restored runs are done again: {status.strip()}")

    # 3. regenerate from the store alone
    out = os.path.join(work, "out")
    printed = run([PYTHON, script, "regenerate", "--rheodem", exe, "--out", out], env=env).stdout
    tiny = rows_of(os.path.join(out, "tables", "tiny.csv"))
    original = rows_of(os.path.join(campaigns, "tiny", "flow_curve.csv"))
    check(len(tiny) == 4 and [(r["phi"], r["gammadot_hat"], r["sigma_xy"], r["pressure"]) for r in tiny] ==
          [(r["phi"], r["gammadot_hat"], r["sigma_xy"], r["pressure"]) for r in original],
          "tables/tiny.csv holds the flow curve of the original campaign")
    no_tangential = rows_of(os.path.join(out, "tables", "no-tangential.csv"))
    original_nt = rows_of(os.path.join(campaigns, "no-tangential", "flow_curve.csv"))
    check(len(no_tangential) == 2 and no_tangential[0]["sigma_xy"] == original_nt[0]["sigma_xy"],
          "tables/no-tangential.csv holds its own flow curve")
    joined = rows_of(os.path.join(out, "tables", "flow_curve.csv"))
    check(len(joined) == 4 and all(r["set"] == "tiny" for r in joined),
          "flow_curve.csv joins the full-law sets only (no-tangential kept apart)")
    # 0.02 of strain is never steady: fit and figures (tested on their own, and on the study below) are skipped
    check(all(r["steady"] == "0" for r in joined) and "fit and figures skipped" in printed
          and not os.path.exists(os.path.join(out, "fit")), "without a steady state point the fit is skipped, said so")
    tables = {f: open(os.path.join(out, "tables", f), "rb").read() for f in os.listdir(os.path.join(out, "tables"))}
    run([PYTHON, script, "regenerate", "--rheodem", exe, "--out", out], env=env)
    again = {f: open(os.path.join(out, "tables", f), "rb").read() for f in os.listdir(os.path.join(out, "tables"))}
    check(tables == again, "a second regenerate writes the same tables")

    # 4. bad stores
    empty = os.path.join(work, "empty-store")
    os.makedirs(empty)
    result = run([PYTHON, script, "regenerate", "--rheodem", exe, "--out", os.path.join(work, "bad")],
                 env=dict(env, RHEODEM_STUDY_STORE=empty), expect=None)
    check(result.returncode != 0 and "no stored set" in result.stderr and empty in result.stderr,
          f"an empty store is refused by name: {result.stderr.strip()}")
    missing = os.path.join(work, "no-such-store")
    result = run([PYTHON, script, "regenerate", "--rheodem", exe, "--out", os.path.join(work, "bad")],
                 env=dict(env, RHEODEM_STUDY_STORE=missing), expect=None)
    check(result.returncode != 0 and missing in result.stderr, f"a missing store is refused: {result.stderr.strip()}")
    check(not os.path.exists(os.path.join(work, "bad")), "nothing is written for a bad store")

    # 5. the study's own store reproduces what is committed
    study_out = os.path.join(work, "study")
    committed = os.path.join(source, "docs", "validation")
    printed = run([PYTHON, script, "regenerate", "--rheodem", exe, "--out", study_out]).stdout
    names = sorted(os.listdir(os.path.join(committed, "tables")))
    check(names == sorted(os.listdir(os.path.join(study_out, "tables"))), f"the same tables as committed: {names}")
    for name in names:
        check(open(os.path.join(committed, "tables", name), "rb").read() ==
              open(os.path.join(study_out, "tables", name), "rb").read(), f"tables/{name} as committed")
    fit_rows = [rows_of(os.path.join(d, "fit", "model_fit.csv")) for d in (committed, study_out)]
    check(len(fit_rows[0]) == len(fit_rows[1]) and all(
        a["quantity"] == b["quantity"] and a["status"] == b["status"] and
        (a["value"] == b["value"] or abs(float(a["value"]) - float(b["value"])) <= 1e-9 * abs(float(a["value"])))
        for a, b in zip(*fit_rows)), "fit/model_fit.csv as committed")
    figures = sorted(f for f in os.listdir(os.path.join(committed, "figures")) if f.endswith(".png"))
    check(figures and all(os.path.getsize(os.path.join(study_out, "figures", f)) > 10000 for f in figures),
          f"every committed figure is drawn again: {figures}")

    if failures:
        print(f"{len(failures)} failure(s):\n  " + "\n  ".join(failures))
        sys.exit(1)


if __name__ == "__main__":
    main()
