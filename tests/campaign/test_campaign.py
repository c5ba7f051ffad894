#!/usr/bin/python3
"""Campaigns through the real executable: `rheodem sweep` and `rheodem collect`.

  /usr/bin/python3 tests/campaign/test_campaign.py RHEODEM SOURCE_DIR WORKDIR PART

PART is one of
  bad-sweeps   bad sweep files (unknown key, empty axis, non-positive range, a coupling loop, ...) exit with status 2
               and exactly one message, and nothing is written or run;
  ensemble     `rheodem collect` on a campaign whose summaries hold chosen numbers: every flow-curve mean and error
               against a hand computation (the formula of analysis/Ensemble.hpp), also for A_12 and xi from
               analysis.json and the stress fractions from stress.csv, the counts of realisations and steady runs,
               --steady-only, the per-run table, a run of another scene left out;
  local        a local campaign on 1 worker (the reference) and on 2 workers, the second SIGKILLed (runner and runs)
               while a run is between checkpoints and then resumed: finished runs are not run again, the killed run
               continues from its checkpoint, and the flow curve and every run's stress.csv equal the reference;
               the same after a SIGINT to the runner (each run checkpoints and stops once, exit status 75);
               a failing run is recorded with its message while the others finish; --status; runs on 2 ranks;
  stops        no stop request is lost however early it comes: a `rheodem run` started with SIGTERM pending stops
               after its first step with a checkpoint; so does a run sent SIGTERM the instant its runner has forked
               it (before its exec; the runner stopped too exits 75), and a 2-rank run whose mpirun gets SIGUSR1
               while the ranks set up; an array task asked to stop while it waits for a run's lock starts nothing
               and exits 75 (requeue).
Exit status 1 with a list of failures otherwise.
"""
import csv
import fcntl
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time

ENV = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
           OMPI_MCA_rmaps_base_oversubscribe="1")
FAILURES = []


def check(condition, what):
    if not condition:
        FAILURES.append(what)
    return condition


def rheodem(exe, *args, expect=0, timeout=600):
    r = subprocess.run([exe, *args], capture_output=True, text=True, env=ENV, timeout=timeout)
    if expect is not None and r.returncode != expect:
        sys.exit(f"expected exit {expect}, got {r.returncode}: rheodem {' '.join(args)}\n{r.stdout}\n{r.stderr}")
    return r


def write(path, text):
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with open(path, "w") as f:
        f.write(text)


def read_csv(path):
    with open(path) as f:
        return list(csv.DictReader(f))


# ---------------------------------------------------------------------------------------------------------------
def bad_sweeps(exe, source, work):
    base = os.path.join(source, "scenes", "default.toml")
    cases = {
        "unknown key": ("[axes]\npacking.phii = [0.5, 0.55]\n", "unknown scene key 'packing.phii'"),
        "unknown key in [set]": ("[set]\nfluid.viscosity = 1\n", "unknown scene key 'fluid.viscosity'"),
        "empty axis": ("[axes]\npacking.phi = []\n", "the axis has no values"),
        "log range through zero": ("[axes]\nshear.gammadot_hat = { from = 0, to = 1e-2, points = 3, scale = \"log\" }\n",
                                   "a log range needs positive ends"),
        "negative log range": ("[axes]\nshear.gammadot_hat = { from = -1e-3, to = 1e-2, points = 3, scale = \"log\" }\n",
                               "a log range needs positive ends"),
        "no points": ("[axes]\nrun.strain = { from = 1, to = 2, points = 0 }\n", "points >= 1"),
        "coupling loop": ("[couplings]\nshear.gammadot_hat = \"St * fluid.eta_hat\"\nfluid.eta_hat = \"shear.gammadot_hat / St\"\n"
                          "[axes]\nSt = [0.1, 1]\n",
                          "[couplings] form a loop: shear.gammadot_hat -> fluid.eta_hat -> shear.gammadot_hat"),
        "bad value in one run": ("[axes]\npacking.phi = [0.5, 0.9]\n", "packing.phi must lie in (0, 0.74)"),
    }
    for name, (body, expect) in cases.items():
        sweep = os.path.join(work, name.replace(" ", "-") + ".toml")
        out = os.path.join(work, "out-" + name.replace(" ", "-"))
        write(sweep, f'base = "{base}"\n' + body)
        for action in ([], ["--run"], ["--slurm"]):
            r = rheodem(exe, "sweep", sweep, "--out", out, *action, expect=None)
            lines = [l for l in r.stderr.splitlines() if l.strip()]
            check(r.returncode == 2, f"{name} {action}: exit {r.returncode}, not 2")
            check(len(lines) == 1 and lines[0].startswith("rheodem: error: ") and expect in lines[0],
                  f"{name} {action}: expected one message with '{expect}', got:\n{r.stderr}")
            check(not os.path.exists(out), f"{name} {action}: {out} was written")


# ---------------------------------------------------------------------------------------------------------------
ENSEMBLE_SWEEP = """base = "{base}"
realisations = 3
[set]
particles.count = 100
run.strain = 0.02
run.discard_strain = 0.01
[axes]
packing.phi = [0.5, 0.55]
"""
# (sigma_xy mean, stderr) and eta_s of each of the 3 realisations of each point; chosen so that point 0 is dominated by
# the spread between realisations and point 1 by the within-run errors.
VALUES = {0: [(1.0, 0.1), (1.2, 0.1), (1.4, 0.2)], 1: [(2.0, 0.5), (2.01, 0.5), (2.02, 0.5)]}


def fake_summary(scene_text, m, s, steady):
    summary = {"phi": 0.5, "gammadot_hat": 5e-4, "eta_hat": 2.15e-3, "St": 5e-4 / 2.15e-3, "N": 100,
               "completed": True, "wall_seconds": 1.5,
               "sigma_xy": {"mean": m, "stderr": s}, "eta_s": {"mean": 10 * m, "stderr": 10 * s},
               "mu": None, "averaging": {"from_step": 10, "block_samples": 1}, "scene": scene_text}
    if steady is not None:
        summary["stopping"] = {"mode": "steady", "steady": steady, "reason": "test"}
    return summary


def hand_ensemble(values):
    r = len(values)
    mean = sum(m for m, _ in values) / r
    within = math.sqrt(sum(s * s for _, s in values)) / r
    between = math.sqrt(sum((m - mean) ** 2 for m, _ in values) / (r * (r - 1)))
    return mean, max(within, between), within, between


def ensemble(exe, source, work):
    base = os.path.join(source, "scenes", "default.toml")
    sweep = os.path.join(work, "ensemble.toml")
    camp = os.path.join(work, "ensemble")
    write(sweep, ENSEMBLE_SWEEP.format(base=base))
    rheodem(exe, "sweep", sweep, "--out", camp)
    manifest = json.load(open(os.path.join(camp, "manifest.json")))
    steady_of = {0: True, 1: False, 2: None}  # per seed: steady, not steady, no stopping record (fixed length)
    for run in manifest["runs"]:
        d = os.path.join(camp, os.path.dirname(run["scene"]))
        scene = open(os.path.join(d, "scene.toml")).read()
        m, s = VALUES[run["point"]][run["seed"] - 1]
        json.dump(fake_summary(scene, m, s, steady_of[run["seed"] - 1]), open(os.path.join(d, "summary.json"), "w"))
        # stress.csv: sigma_xy = 2, contact part 0.5, fluid part 1.5 at every sample after from_step
        rows = ["step,sigma_xy,contact_xy,fluid_xy"] + [f"{k * 10},2,0.5,1.5" for k in range(1, 21)]
        write(os.path.join(d, "stress.csv"), "\n".join(rows) + "\n")
        if run["point"] == 0:  # `rheodem analyze` results for the first point only, as analysis.json lays them out
            analysis = {"fabric": {"contact": {"A12": {"mean": -m / 10, "stderr": s / 10}},
                                   "lubrication": {"empty": True}},
                        "correlation": {"xi": {"mean": 3 * m, "stderr": 3 * s, "stderr_method": "test"}}}
            json.dump(analysis, open(os.path.join(d, "analysis.json"), "w"))
    # A fourth "realisation" of point 0 from another scene must not count: overwrite one summary's scene.
    stale = os.path.join(camp, "runs", "phi=0.55_seed=3", "summary.json")
    s = json.load(open(stale))
    s["scene"] = "# another scene\n" + s["scene"]
    json.dump(s, open(stale, "w"))
    rheodem(exe, "collect", camp)
    rows = read_csv(os.path.join(camp, "flow_curve.csv"))
    check(len(rows) == 2, f"flow_curve.csv has {len(rows)} rows, not 2")
    j = json.load(open(os.path.join(camp, "flow_curve.json")))
    for point, values in ((0, VALUES[0]), (1, VALUES[1][:2])):
        mean, err, within, between = hand_ensemble(values)
        row = rows[point]
        check(row["packing.phi"] == ["0.5", "0.55"][point], f"point {point}: packing.phi {row['packing.phi']}")
        check(int(row["realisations"]) == len(values), f"point {point}: realisations {row['realisations']}")
        check(int(row["runs_not_done"]) == 3 - len(values), f"point {point}: runs_not_done {row['runs_not_done']}")
        check(int(row["steady"]) == 1 and int(row["steady_unknown"]) == (1 if point == 0 else 0),
              f"point {point}: steady {row['steady']}, unknown {row['steady_unknown']}")
        scaled = [("sigma_xy", 1.0), ("eta_s", 10.0)] + ([("A12_contact", -0.1), ("xi", 3.0)] if point == 0 else [])
        for name, scale in scaled:
            got, got_err = float(row[name]), float(row[name + "_stderr"])
            check(math.isclose(got, scale * mean, rel_tol=1e-14) and math.isclose(got_err, abs(scale) * err, rel_tol=1e-13),
                  f"point {point} {name}: {got} +- {got_err}, by hand {scale * mean} +- {scale * err}")
        q = j["points"][point]["quantities"]["sigma_xy"]
        check(math.isclose(q["stderr_within"], within, rel_tol=1e-13) and
              math.isclose(q["stderr_between"], between, rel_tol=1e-13) and q["n"] == len(values),
              f"point {point}: flow_curve.json sigma_xy {q}, by hand within {within}, between {between}")
        check(math.isclose(float(row["contact_fraction"]), 0.25, rel_tol=1e-14) and
              math.isclose(float(row["fluid_fraction"]), 0.75, rel_tol=1e-14),
              f"point {point}: fractions {row['contact_fraction']}, {row['fluid_fraction']}")
        check("mu" not in row, "mu, null in every summary, should have no column")
    check(rows[1]["A12_contact"] == "" and rows[1]["xi"] == "" and "A12_lubrication" not in rows[1],
          f"point 1 has no analysis.json, and no run a lubrication fabric: {rows[1]}")
    runs = read_csv(os.path.join(camp, "runs.csv"))
    check(len(runs) == 6, f"runs.csv has {len(runs)} rows")
    check(runs[5]["state"] == "pending" and runs[5]["included"] == "no", f"the stale run: {runs[5]}")
    check(runs[0]["state"] == "done" and float(runs[0]["sigma_xy"]) == 1.0, f"run 0: {runs[0]}")
    # --steady-only leaves out the runs that say they are not steady and those that do not say.
    rheodem(exe, "collect", camp, "--steady-only")
    rows = read_csv(os.path.join(camp, "flow_curve.csv"))
    check(rows[0]["realisations"] == "1" and float(rows[0]["sigma_xy"]) == 1.0 and
          float(rows[0]["sigma_xy_stderr"]) == 0.1, f"--steady-only point 0: {rows[0]}")


# ---------------------------------------------------------------------------------------------------------------
LOCAL_SWEEP = """base = "{base}"
realisations = 2
[set]
particles.count = 150
run.strain = {strain}
run.discard_strain = 0.1
run.progress_seconds = 0
output.checkpoint_every = 3000
output.trajectory_every = 0
[axes]
packing.phi = [0.50, 0.54]
"""


def descendants(pid):
    children = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                fields = open(f"/proc/{entry}/stat").read().rsplit(")", 1)[1].split()
                children.setdefault(int(fields[1]), []).append(int(entry))
            except (OSError, IndexError):
                pass
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        for c in children.get(p, []):
            out.append(c)
            todo.append(c)
    return out


def task_records(camp):
    manifest = json.load(open(os.path.join(camp, "manifest.json")))
    out = {}
    for run in manifest["runs"]:
        path = os.path.join(camp, "runs", run["name"], "task.json")
        out[run["name"]] = json.load(open(path)) if os.path.exists(path) else None
    return out


def kill_mid_run(exe, camp, workers):
    """Starts the runner and SIGKILLs it and its runs once a run is done and another has a checkpoint."""
    runner = subprocess.Popen([exe, "sweep", camp, "--run", "--workers", str(workers)], env=ENV,
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    deadline = time.time() + 300
    victim = None
    while time.time() < deadline and runner.poll() is None and victim is None:
        time.sleep(0.05)
        records = task_records(camp)
        done = [n for n, r in records.items() if r and r["state"] == "done"]
        for name, r in records.items():
            d = os.path.join(camp, "runs", name)
            if done and r and r["state"] == "running" and os.path.exists(os.path.join(d, "checkpoint.h5")) and \
                    not os.path.exists(os.path.join(d, "summary.json")):
                victim = name
    if victim is None:
        runner.kill()
        runner.wait()
        return None, {}
    os.kill(runner.pid, signal.SIGSTOP)  # frozen, it starts nothing while its runs are listed
    for p in descendants(runner.pid) + [runner.pid]:
        os.kill(p, signal.SIGKILL)
    runner.wait()
    if os.path.exists(os.path.join(camp, "runs", victim, "summary.json")):
        return None, {}  # it finished just before the kill: not the case to test
    return victim, task_records(camp)


def same_results(ref, camp, what):
    a, b = open(os.path.join(ref, "flow_curve.csv")).read(), open(os.path.join(camp, "flow_curve.csv")).read()
    check(a == b, f"{what}: flow_curve.csv differs from the uninterrupted campaign's")
    for name in os.listdir(os.path.join(ref, "runs")):
        sa = open(os.path.join(ref, "runs", name, "stress.csv")).read()
        sb = open(os.path.join(camp, "runs", name, "stress.csv")).read()
        check(sa == sb, f"{what}: {name}/stress.csv differs from the uninterrupted run's")


def local(exe, source, work):
    base = os.path.join(source, "scenes", "default.toml")
    sweep = os.path.join(work, "local.toml")
    write(sweep, LOCAL_SWEEP.format(base=base, strain=1.0))  # about 1e5 steps: long enough to be caught mid-run
    ref, camp = os.path.join(work, "reference"), os.path.join(work, "killed")
    t0 = time.time()
    rheodem(exe, "sweep", sweep, "--out", ref, "--run", "--workers", "1")
    print(f"reference campaign (4 runs, 1 worker): {time.time() - t0:.1f} s")
    rheodem(exe, "collect", ref)
    status = rheodem(exe, "sweep", ref, "--status").stdout
    check("done 4, running 0, failed 0, pending 0" in status and "wall time spent" in status, f"status:\n{status}")

    for attempt in range(3):  # a run may end in the instant of the kill: try again on a fresh campaign
        shutil.rmtree(camp, ignore_errors=True)
        rheodem(exe, "sweep", sweep, "--out", camp)
        victim, before = kill_mid_run(exe, camp, workers=2)
        if victim:
            break
    if not check(victim is not None, "no run was caught between its checkpoints and its end in 3 tries"):
        return
    finished = {n: os.stat(os.path.join(camp, "runs", n, "summary.json")).st_mtime_ns
                for n, r in before.items() if r and r["state"] == "done"}
    status = rheodem(exe, "sweep", camp, "--status").stdout
    check("with a checkpoint to continue from" in status and "ETA" in status, f"status after the kill:\n{status}")
    t0 = time.time()
    out = rheodem(exe, "sweep", camp, "--run", "--workers", "1").stdout  # resumed on another worker count
    print(f"resumed after SIGKILL of {victim} with {len(finished)} run(s) done: {time.time() - t0:.1f} s")
    after = task_records(camp)
    for n, mtime in finished.items():
        check(os.stat(os.path.join(camp, "runs", n, "summary.json")).st_mtime_ns == mtime and after[n]["attempts"] == 1,
              f"finished run {n} was run again")
    check(after[victim]["attempts"] == 2 and after[victim]["action"] == "restart" and after[victim]["state"] == "done",
          f"the killed run {victim}: {after[victim]}")
    log = open(os.path.join(camp, "runs", victim, "log.txt")).read()
    check("rheodem: continuing from" in log, f"{victim} was not continued from its checkpoint:\n{log[-2000:]}")
    again = rheodem(exe, "sweep", camp, "--run").stdout
    check("0 to run" in again, f"a third --run ran something:\n{again}")
    rheodem(exe, "collect", camp)
    same_results(ref, camp, "2 workers, SIGKILL, resumed on 1")
    interrupt_and_resume(exe, sweep, ref, os.path.join(work, "interrupted"))
    failing_and_two_ranks(exe, source, base, work)


def interrupt_and_resume(exe, sweep, ref, camp):
    """SIGINT (a Ctrl-C) to a runner of 2 workers: both runs checkpoint and stop once, the runner exits 75, and the
    campaign resumed ends as the uninterrupted one."""
    rheodem(exe, "sweep", sweep, "--out", camp)
    runner = subprocess.Popen([exe, "sweep", camp, "--run", "--workers", "2"], env=ENV, stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT, text=True)
    logs = [os.path.join(camp, "runs", n, "log.txt") for n in ("phi=0.5_seed=1", "phi=0.5_seed=2")]
    deadline = time.time() + 120
    while time.time() < deadline and not all(os.path.exists(l) and "rheodem: output in" in open(l).read() for l in logs):
        time.sleep(0.05)
    time.sleep(0.5)
    runner.send_signal(signal.SIGINT)
    out = runner.communicate(timeout=120)[0]
    check(runner.returncode == 75, f"SIGINT: the runner exited {runner.returncode}, not 75:\n{out}")
    stopped = 0
    for name, r in task_records(camp).items():
        if name.startswith("phi=0.5_") and r["state"] != "done":  # (a run may have ended before the signal)
            log = open(os.path.join(camp, "runs", name, "log.txt")).read()
            stopped += check(r["state"] == "stopped" and log.count("rheodem: stopped by SIGTERM") == 1,
                             f"SIGINT: {name} did not stop once with a checkpoint: {r}\n{log[-1500:]}")
    check(stopped > 0, "SIGINT: no run was stopped")
    rheodem(exe, "sweep", camp, "--run", "--workers", "2")
    rheodem(exe, "collect", camp)
    same_results(ref, camp, "SIGINT to the runner, resumed")


def failing_and_two_ranks(exe, source, base, work):
    """A run that fails is reported with its message and the others finish; runs on 2 ranks through a launcher."""
    sweep = os.path.join(work, "failing.toml")
    write(sweep, f'base = "{base}"\n[set]\nparticles.count = 150\nrun.strain = 0.05\nrun.discard_strain = 0.01\n'
                 "output.trajectory_every = 0\n[axes]\nrun.dt = [0.02, 0.9]\n")  # 0.9: unstable mid-run (exit 3)
    camp = os.path.join(work, "failing")
    r = rheodem(exe, "sweep", sweep, "--out", camp, "--run", "--workers", "2", "--ranks", "2", "--launcher",
                f"bash {source}/scripts/mpirun.sh -n {{ranks}}", expect=1)
    records = task_records(camp)
    bad, good = records["dt=0.9"], records["dt=0.02"]
    check(bad["state"] == "failed" and "exited with status 3: rheodem: error: unstable" in bad["error"],
          f"the failing run: {bad}")
    check(good["state"] == "done", f"the other run: {good}")
    check("FAILED" in r.stdout and bad["error"] in r.stdout, f"runner output:\n{r.stdout}")
    summary = json.load(open(os.path.join(camp, "runs", "dt=0.02", "summary.json")))
    check(summary["ranks"] == 2, f"--ranks 2 ran on {summary['ranks']} rank(s)")
    status = rheodem(exe, "sweep", camp, "--status").stdout
    check("failed 1" in status and bad["error"] in status, f"status with a failed run:\n{status}")
    rheodem(exe, "collect", camp)
    rows = read_csv(os.path.join(camp, "flow_curve.csv"))
    check([r["realisations"] for r in rows] == ["1", "0"], f"flow curve with a failed run: {rows}")


STOP_SWEEP = """base = "{base}"
[set]
particles.count = {count}
run.strain = 1.0
run.discard_strain = 0.1
run.progress_seconds = 0
output.trajectory_every = 0
[axes]
packing.phi = [0.50]
"""


def catches_stop_signals(pid):
    """Whether process pid has handlers for SIGTERM, SIGINT and SIGUSR1 (/proc/PID/status, SigCgt)."""
    try:
        caught = int(next(l for l in open(f"/proc/{pid}/status") if l.startswith("SigCgt:")).split()[1], 16)
    except (OSError, StopIteration):
        return False
    bits = [1 << (s - 1) for s in (signal.SIGTERM, signal.SIGINT, signal.SIGUSR1)]
    return all(caught & b for b in bits)


def is_rheodem_run(pid, exe):
    try:
        argv = open(f"/proc/{pid}/cmdline").read().split("\0")
    except OSError:
        return False
    return len(argv) > 1 and os.path.basename(argv[0]) == os.path.basename(exe) and argv[1] == "run"


def stopped_once(camp, name, what, signal_name="SIGTERM"):
    """The run checkpointed and stopped on one signal (its log, summary and checkpoint say so)."""
    d = os.path.join(camp, "runs", name)
    log = open(os.path.join(d, "log.txt")).read() if os.path.exists(os.path.join(d, "log.txt")) else ""
    summary = json.load(open(os.path.join(d, "summary.json"))) if os.path.exists(os.path.join(d, "summary.json")) \
        else {}
    check(log.count("rheodem: stopped by " + signal_name) == 1 and summary.get("completed") is False and
          os.path.exists(os.path.join(d, "checkpoint.h5")), f"{what}: not stopped with a checkpoint:\n{log[-1500:]}")
    return summary


def stop_pending_at_exec(exe, sweep, work, name):
    """SIGTERM pending (blocked) when `rheodem run` starts, as a campaign runner's child can have it: the run
    stops after its first step with a checkpoint."""
    held = os.path.join(work, "held")
    rheodem(exe, "sweep", sweep, "--out", held)

    def term_pending():
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGTERM})
        os.kill(os.getpid(), signal.SIGTERM)

    d = os.path.join(held, "runs", name)
    with open(os.path.join(d, "log.txt"), "w") as log:
        try:
            r = subprocess.run([exe, "run", os.path.join(d, "scene.toml"), "--out", d], env=ENV, stdout=log,
                               stderr=subprocess.STDOUT, preexec_fn=term_pending, timeout=120)
            check(r.returncode == 0, f"run with SIGTERM pending at its start exited {r.returncode}")
        except subprocess.TimeoutExpired:
            check(False, "a run with SIGTERM pending at its start did not stop (the signal stayed blocked)")
    summary = stopped_once(held, name, "SIGTERM pending at the start")
    check(summary.get("steps", 0) <= 2, f"SIGTERM pending at the start: stopped only at step {summary.get('steps')}")


def stop_at_fork(exe, sweep, work, name):
    """A stop sent to the run the instant the runner has forked it (before its exec, as `scancel --full` or a time
    limit signals every process), and to the runner: the run checkpoints after its first step, the runner exits 75."""
    early = os.path.join(work, "early")
    rheodem(exe, "sweep", sweep, "--out", early)
    runner = subprocess.Popen([exe, "sweep", early, "--run"], env=ENV, stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT, text=True)
    deadline = time.time() + 60
    children = []
    while time.time() < deadline and not children:  # no sleep: the fork-to-exec instant is what is tested
        children = descendants(runner.pid)
    for p in children:
        os.kill(p, signal.SIGTERM)
    runner.send_signal(signal.SIGTERM)
    try:
        out = runner.communicate(timeout=120)[0]
    except subprocess.TimeoutExpired:
        for p in descendants(runner.pid) + [runner.pid]:
            os.kill(p, signal.SIGKILL)
        out = runner.communicate()[0]
        check(False, "a run sent SIGTERM as it was started went on (the request was lost)")
    check(runner.returncode == 75, f"early stop: the runner exited {runner.returncode}, not 75:\n{out}")
    check(task_records(early)[name]["state"] == "stopped", f"early stop: {task_records(early)[name]}")
    summary = stopped_once(early, name, "SIGTERM to a run as it was started")
    check(summary.get("steps", 0) <= 2, f"SIGTERM to a run as it was started: stopped at step {summary.get('steps')}")


def stop_mpirun_during_setup(exe, source, base, work, name):
    """SIGUSR1 to mpirun as soon as its 2 ranks have their stop handlers, before their set-up of 30 000 spheres
    (packing, neighbour lists: about a second): mpirun forwards it, the ranks checkpoint after their first step."""
    mpi = os.path.join(work, "mpi")
    big = os.path.join(work, "big.toml")
    write(big, STOP_SWEEP.format(base=base, count=30000))
    rheodem(exe, "sweep", big, "--out", mpi)
    d = os.path.join(mpi, "runs", name)
    with open(os.path.join(d, "log.txt"), "w") as log:
        launcher = subprocess.Popen(["bash", os.path.join(source, "scripts", "mpirun.sh"), "-n", "2", exe, "run",
                                     os.path.join(d, "scene.toml"), "--out", d], env=ENV, stdout=log,
                                    stderr=subprocess.STDOUT)
        deadline = time.time() + 60
        ranks = []
        while time.time() < deadline and not (len(ranks) == 2 and all(catches_stop_signals(r) for r in ranks)):
            ranks = [p for p in descendants(launcher.pid) if is_rheodem_run(p, exe)]
            time.sleep(0.002)
        launcher.send_signal(signal.SIGUSR1)  # bash exec'd mpiexec: the same process
        try:
            launcher.wait(timeout=120)
        except subprocess.TimeoutExpired:
            launcher.kill()
            launcher.wait()
            check(False, "a 2-rank run sent SIGUSR1 during its set-up did not stop")
    check(launcher.returncode == 0, f"2-rank run sent SIGUSR1 during its set-up: mpirun exited {launcher.returncode}")
    summary = stopped_once(mpi, name, "2-rank run sent SIGUSR1 during its set-up", signal_name="SIGUSR1")
    check(summary.get("steps", 0) <= 2, f"2-rank run sent SIGUSR1 during its set-up: stopped at step {summary.get('steps')}")


def stop_while_waiting_for_lock(exe, base, work, name):
    """An array task asked to stop while another process holds its run's lock: nothing starts, exit 75."""
    small = os.path.join(work, "small.toml")
    write(small, STOP_SWEEP.format(base=base, count=150))
    waiting = os.path.join(work, "waiting")
    rheodem(exe, "sweep", small, "--out", waiting)
    lock = open(os.path.join(waiting, "runs", name, ".lock"), "w")
    fcntl.flock(lock, fcntl.LOCK_EX)
    task = subprocess.Popen([exe, "sweep", waiting, "--run-task", "0"], env=ENV, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    deadline = time.time() + 60
    while time.time() < deadline and not catches_stop_signals(task.pid):
        time.sleep(0.01)  # until it has its handlers (then it waits for the lock, up to two minutes)
    time.sleep(0.2)
    task.send_signal(signal.SIGTERM)
    lock.close()  # free now: a task that ignored the request would start the run
    out = task.communicate(timeout=60)[0]
    check(task.returncode == 75, f"task stopped while waiting: exit {task.returncode}, not 75:\n{out}")
    check(task_records(waiting)[name] is None and "stop requested before it started" in out,
          f"task stopped while waiting started its run: {task_records(waiting)[name]}\n{out}")


def stops(exe, source, work):
    base = os.path.join(source, "scenes", "default.toml")
    # 2000 spheres, strain 1: about 1e5 steps, so that a run that missed its request would still be going, or done.
    sweep = os.path.join(work, "runs.toml")
    write(sweep, STOP_SWEEP.format(base=base, count=2000))
    name = "phi=0.5"
    stop_pending_at_exec(exe, sweep, work, name)
    stop_at_fork(exe, sweep, work, name)
    stop_mpirun_during_setup(exe, source, base, work, name)
    stop_while_waiting_for_lock(exe, base, work, name)


def main():
    if len(sys.argv) != 5:
        sys.exit(__doc__)
    exe, source, work, part = sys.argv[1:]
    shutil.rmtree(work, ignore_errors=True)
    os.makedirs(work)
    {"bad-sweeps": bad_sweeps, "ensemble": ensemble, "local": local, "stops": stops}[part](exe, source, work)
    if FAILURES:
        print("FAILED:\n  " + "\n  ".join(FAILURES))
        sys.exit(1)
    print(f"campaign {part}: all checks passed")


if __name__ == "__main__":
    main()
