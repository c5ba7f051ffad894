#!/usr/bin/python3
"""Runs that stop when steady and accurate (run.until = "steady"), with real runs.

  /usr/bin/python3 tests/h5/test_steady_stop.py RHEODEM WORKDIR

1. The stopping decision is the same on every rank count: with parallel.deterministic, 1, 2 and 3 ranks stop at the
   same step with the same final state; summary.json's stopping block says steady, the target reached, the
   achieved errors at or below it and a transient end inside the run.
2. It is restartable: killed (SIGKILL) after a checkpoint and continued with --restart, the run stops at the step
   of the uninterrupted run, with the same final state.
3. A run that cannot reach its target by run.max_strain ends with exit 0, target_reached false and the reason, and
   says so on the console.
4. A tighter target (3.5% against 8%, which the run passes when its errors are first known) runs longer, to its
   target or to run.max_strain with the reason.
5. A fixed-length run whose run.discard_strain ends before the transient does gets a warning.
Exit status 1 with a list of failures otherwise.
"""
import filecmp
import json
import os
import subprocess
import sys
import time

import common
from common import ENV, fresh_work, report

SCENE = """
[particles]
count = 300
seed = 4
[packing]
phi = 0.5
[fluid]
eta_hat = 2.15e-3
[shear]
gammadot_hat = 1e-2
[run]
until = "steady"
max_strain = 16
min_strain = 1
target_error = 0.08
sample_every = 20
progress_seconds = 0
[parallel]
deterministic = true
[output]
trajectory_every = 0
checkpoint_every = 2000
"""


def run(rheodem, ranks, args, expect=0):
    return common.run(rheodem, ranks, args, expect, timeout=600)


def summary(directory):
    with open(os.path.join(directory, "summary.json")) as f:
        return json.load(f)


def same_decision_on_every_rank_count(rheodem, work, scene, failures):
    reference = None
    for ranks in (1, 2, 3):
        out = os.path.join(work, f"ranks-{ranks}")
        run(rheodem, ranks, [scene, "--out", out])
        s = summary(out)
        stop = s["stopping"]
        if not (stop["steady"] and stop["target_reached"] and stop["errors_converged"] and stop["mode"] == "steady"
                and s["completed"]):
            failures.append(f"{ranks} ranks: not a steady, completed stop: {stop}")
        if max(stop["achieved_error"].values()) > stop["target_error"]:
            failures.append(f"{ranks} ranks: errors {stop['achieved_error']} above the target")
        if not 0 < stop["transient_end_strain"] < s["strain"] < 16:
            failures.append(f"{ranks} ranks: transient end {stop['transient_end_strain']}, stop at {s['strain']}")
        if s["averaging"]["from_strain"] < stop["transient_end_strain"] - 1e-12:
            failures.append(f"{ranks} ranks: averages from {s['averaging']['from_strain']}, before the transient end")
        if reference is None:
            reference = (out, s["steps"])
        elif s["steps"] != reference[1] or not filecmp.cmp(os.path.join(out, "final_state.csv"),
                                                           os.path.join(reference[0], "final_state.csv"), False):
            failures.append(f"{ranks} ranks stopped at step {s['steps']}, 1 rank at {reference[1]} (or other state)")
    return reference


def restart_continues_the_decision(rheodem, work, scene, reference, failures):
    out = os.path.join(work, "killed")
    cmd = [rheodem, "run", scene, "--out", out]
    process = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=ENV)
    checkpoint = os.path.join(out, "checkpoint.h5")
    deadline = time.monotonic() + 120
    while not os.path.exists(checkpoint) and process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    process.kill()
    process.wait()
    if not os.path.exists(checkpoint):
        failures.append("the killed run wrote no checkpoint")
        return
    if os.path.exists(os.path.join(out, "summary.json")):
        failures.append("the run finished before it could be killed: make it longer")
        return
    run(rheodem, 1, ["--restart", checkpoint])
    s = summary(out)
    if s["steps"] != reference[1] or not filecmp.cmp(os.path.join(out, "final_state.csv"),
                                                     os.path.join(reference[0], "final_state.csv"), False):
        failures.append(f"killed and continued: stopped at step {s['steps']}, the uninterrupted run at {reference[1]}")


def unreachable_target(rheodem, work, scene, failures):
    out = os.path.join(work, "unreachable")
    r = run(rheodem, 1, [scene, "--set", "run.max_strain=1.5", "--set", "run.target_error=0.001", "--out", out])
    s = summary(out)
    stop = s["stopping"]
    if stop["target_reached"] or not stop["reason"]:
        failures.append(f"an unreachable target: {stop}")
    if "warning: not steady" not in r.stderr and "warning: target" not in r.stderr:
        failures.append(f"an unreachable target: the console does not say so:\n{r.stderr}")
    if abs(s["strain"] - 1.5) > 0.01:
        failures.append(f"an unreachable target: stopped at strain {s['strain']}, not run.max_strain")


def tighter_target_runs_longer(rheodem, work, scene, reference, failures):
    out = os.path.join(work, "tighter")
    run(rheodem, 1, [scene, "--set", "run.target_error=0.035", "--out", out])
    s, r = summary(out), summary(reference[0])
    stop = s["stopping"]
    reached = stop["target_reached"] and max(stop["achieved_error"].values()) <= 0.035
    at_the_limit = not stop["target_reached"] and stop["reason"] and abs(s["strain"] - 16) < 0.01
    if not (s["steps"] > r["steps"] and (reached or at_the_limit)):
        failures.append(f"target 0.035: {s['steps']} steps, errors {s['stopping']['achieved_error']}; "
                        f"target 0.08: {r['steps']} steps")


def short_discard_warned(rheodem, work, failures):
    scene = os.path.join(work, "fixed.toml")
    with open(scene, "w") as f:
        f.write(SCENE.replace('until = "steady"\nmax_strain = 16\nmin_strain = 1\ntarget_error = 0.08\n',
                              "strain = 3\ndiscard_strain = 0.01\n"))
    out = os.path.join(work, "fixed")
    r = run(rheodem, 1, [scene, "--out", out])
    stop = summary(out)["stopping"]
    if stop["mode"] != "length" or "warning" not in stop or "discard_strain" not in r.stderr:
        failures.append(f"a fixed-length run with too short a discard: no warning ({stop}, {r.stderr!r})")


def main():
    rheodem, work = sys.argv[1], sys.argv[2]
    scene = fresh_work(work, SCENE)
    failures = []
    reference = same_decision_on_every_rank_count(rheodem, work, scene, failures)
    restart_continues_the_decision(rheodem, work, scene, reference, failures)
    unreachable_target(rheodem, work, scene, failures)
    tighter_target_runs_longer(rheodem, work, scene, reference, failures)
    short_discard_warned(rheodem, work, failures)
    if failures:
        return report(failures, "", title="test_steady_stop: FAILED")
    s = summary(reference[0])
    return report(failures, f"test_steady_stop: stopped at strain {s['strain']:.3g} (transient end "
                  f"{s['stopping']['transient_end_strain']:.3g}) on 1, 2 and 3 ranks and after a kill; unreachable "
                  "targets reported")


if __name__ == "__main__":
    sys.exit(main())
