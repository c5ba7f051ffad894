#!/usr/bin/python3
"""`cmake --install` and the installed program, away from the source and build trees.

  /usr/bin/python3 tests/install/test_install.py CMAKE BUILD_DIR WORKDIR VERSION GIT_COMMIT

  1. `cmake --install BUILD_DIR --prefix WORKDIR/prefix`: exit 0; bin/rheodem, the run-time and model scripts under
     share/rheodem/scripts (plot_analysis.py executable), the example scenes under share/rheodem/scenes and the
     documentation under share/doc/rheodem (README.md, ARCHITECTURE.md, docs/model.md, ...);
  2. the prefix is then moved to WORKDIR/relocated, so that only paths relative to the executable can work;
  3. relocated/bin/rheodem --version: exit 0 and exactly "rheodem VERSION (git GIT_COMMIT)";
  4. relocated/bin/rheodem run of the installed scenes/physics-test.toml with 200 spheres to strain 0.8 (about 390
     steps, through a box flip), run from WORKDIR: exit 0, summary.json with a finite positive sigma_xy and
     pressure, run.h5, final_state.csv;
  5. relocated/bin/rheodem analyze of that run with the figures: exit 0, analysis.json, and the figures drawn by the
     relocated copy of plot_analysis.py (its path on stdout, the PNG files written).
Exit status 1 with a list of failures otherwise.
"""
import json
import math
import os
import shutil
import subprocess
import sys

CMAKE, BUILD, WORK, VERSION, COMMIT = sys.argv[1:6]
ENV = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
TIMEOUT = 240
failures = []


def fail(msg):
    failures.append(msg)
    print("FAIL: " + msg, flush=True)


def run(args, **kw):
    print("$ " + " ".join(args), flush=True)
    return subprocess.run(args, capture_output=True, text=True, timeout=TIMEOUT, env=ENV, **kw)


def main():
    shutil.rmtree(WORK, ignore_errors=True)
    os.makedirs(WORK)
    prefix = os.path.join(WORK, "prefix")
    r = run([CMAKE, "--install", BUILD, "--prefix", prefix])
    if r.returncode != 0:
        fail(f"cmake --install exited {r.returncode}:\n{r.stdout}\n{r.stderr}")
        return
    expected = ["bin/rheodem", "share/rheodem/scripts/plot_analysis.py", "share/rheodem/scripts/regime_model.py",
                "share/rheodem/scripts/fit_model.py", "share/rheodem/scripts/plot_regimes.py",
                "share/rheodem/scripts/script_io.py",
                "share/rheodem/scenes/default.toml", "share/rheodem/scenes/physics-test.toml",
                "share/doc/rheodem/README.md", "share/doc/rheodem/ARCHITECTURE.md",
                "share/doc/rheodem/docs/model.md", "share/doc/rheodem/docs/analysis.md",
                "share/doc/rheodem/docs/output.md"]
    for path in expected:
        if not os.path.isfile(os.path.join(prefix, path)):
            fail(f"cmake --install did not install {path}")
    for path in ("bin/rheodem", "share/rheodem/scripts/plot_analysis.py"):
        if not os.access(os.path.join(prefix, path), os.X_OK):
            fail(f"{path} is not executable")

    relocated = os.path.join(WORK, "relocated")
    os.rename(prefix, relocated)
    exe = os.path.join(relocated, "bin", "rheodem")

    r = run([exe, "--version"], cwd=WORK)
    want = f"rheodem {VERSION} (git {COMMIT})"
    if r.returncode != 0 or r.stdout.strip() != want or r.stderr.strip():
        fail(f"--version: exit {r.returncode}, stdout {r.stdout!r}, stderr {r.stderr!r}; expected {want!r}")

    out = os.path.join(WORK, "run")
    scene = os.path.join(relocated, "share", "rheodem", "scenes", "physics-test.toml")
    r = run([exe, "run", scene, "--set", "particles.count=200", "--set", "shear.gammadot_hat=0.1",
             "--set", "run.strain=0.8", "--set", "run.discard_strain=0.2", "--set", "run.sample_every=10",
             "--set", "output.trajectory_every=20", "--set", "output.pairs_every=20",
             "--set", "run.progress_seconds=0", "--out", out], cwd=WORK)
    if r.returncode != 0:
        fail(f"run exited {r.returncode}:\n{r.stdout}\n{r.stderr}")
        return
    for name in ("summary.json", "run.h5", "final_state.csv", "stress.csv"):
        if not os.path.isfile(os.path.join(out, name)):
            fail(f"run did not write {name}")
    try:
        with open(os.path.join(out, "summary.json")) as f:
            summary = json.load(f)
        for key in ("sigma_xy", "pressure"):
            value = summary[key]["mean"]
            if not (math.isfinite(value) and value > 0):
                fail(f"summary.json {key} = {value}, expected finite and positive")
        if summary["N"] != 200 or not 300 <= summary["steps"] <= 500:
            fail(f"summary.json: N = {summary['N']}, steps = {summary['steps']}")
    except (OSError, ValueError, KeyError, TypeError) as e:
        fail(f"summary.json unreadable: {e!r}")

    r = run([exe, "analyze", os.path.join(out, "run.h5")], cwd=WORK)
    if r.returncode != 0:
        fail(f"analyze exited {r.returncode}:\n{r.stdout}\n{r.stderr}")
        return
    script = os.path.join(relocated, "share", "rheodem", "scripts", "plot_analysis.py")
    if f"figures by {script}" not in r.stdout:
        fail(f"analyze did not run the installed {script}:\n{r.stdout}\n{r.stderr}")
    if "warning" in r.stderr:
        fail(f"analyze warned:\n{r.stderr}")
    for name in ("analysis.json", "analysis.h5", "radial_forces.png", "fabric.png", "stress_contributions.png"):
        if not os.path.isfile(os.path.join(out, name)) or os.path.getsize(os.path.join(out, name)) == 0:
            fail(f"analyze did not write {name}")


if __name__ == "__main__":
    main()
    if failures:
        print(f"{len(failures)} failure(s)")
        sys.exit(1)
    print("install: all checks passed")
