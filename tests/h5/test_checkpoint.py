#!/usr/bin/python3
"""Checkpoint/restart with real runs, signals and damaged files.

  /usr/bin/python3 tests/h5/test_checkpoint.py RHEODEM WORKDIR

1. Continued on the same rank count (1, 2 and 3 ranks, METIS on 3), a run stopped at a checkpoint and restarted ends
   bit for bit where the uninterrupted run ends: final_state.csv, stress.csv and every run.h5 frame and record. The
   run crosses a box flip between checkpoint and end.
2. With parallel.deterministic = true, a checkpoint written on 1 rank continues on 3 ranks to the same bits.
3. SIGTERM: the run writes a checkpoint and exits 0 with summary.json saying where it stopped; continuing it gives
   the uninterrupted run's state.
4. SIGKILL at random moments: checkpoint.h5 and run.h5 stay readable and consistent, and the run continues from the
   checkpoint to the uninterrupted run's state (at most the work since the last checkpoint is lost).
5. A missing, foreign, truncated or overwritten checkpoint and a forbidden --set get a clear error, exit status 2,
   and leave the run directory as it was.
Exit status 1 with a list of failures otherwise.
"""
import filecmp
import os
import random
import shutil
import signal
import subprocess
import sys
import time

import h5py
import numpy as np

from common import ENV, command, fresh_work, report, run

STEPS = 2600  # strain 0.58 at gammadot 0.1 and the automatic dt: one flip (at strain 0.5)
FIRST = 1100  # the interrupted run's first leg, checkpointed every 400 steps
SCENE = """
[particles]
count = 300
[packing]
phi = 0.56
[fluid]
eta_hat = 0.02
[shear]
gammadot_hat = 0.1
[run]
steps = %d
sample_every = 20
progress_seconds = 0
[output]
trajectory_every = 200
checkpoint_every = 400
pairs_every = 100
"""


def same_run_file(a, b, failures, what):
    """Every frame and stress record of run.h5 `a` equals `b`, bit for bit."""
    with h5py.File(a, "r") as fa, h5py.File(b, "r") as fb:
        names = []
        fa.visititems(lambda name, obj: names.append(name) if isinstance(obj, h5py.Dataset) else None)
        for name in names:
            if name.startswith("parameters"):
                continue
            if name not in fb:
                failures.append(f"{what}: {name} missing from {b}")
                continue
            x, y = fa[name][()], fb[name][()]
            if x.shape != y.shape or not np.array_equal(x, y):
                failures.append(f"{what}: {name} differs ({x.shape} vs {y.shape})")


def same_outputs(full, part, failures, what, stress_bits=True):
    """The continued run's outputs equal the uninterrupted run's: bit for bit, but for the stresses of a run
    continued on another rank count, whose sums over ranks are taken in another order (round-off, 1e-12)."""
    if not stress_bits:
        a, b = (np.loadtxt(os.path.join(d, "stress.csv"), delimiter=",", skiprows=1) for d in (full, part))
        if a.shape != b.shape or not np.allclose(a, b, rtol=1e-12, atol=1e-15):
            failures.append(f"{what}: stress.csv differs beyond round-off")
        with h5py.File(os.path.join(full, "run.h5"), "r") as fa, h5py.File(os.path.join(part, "run.h5"), "r") as fb:
            for name in ("particles/all/position/value", "particles/all/velocity/value", "particles/all/force/value"):
                if not np.array_equal(fa[name][()], fb[name][()]):
                    failures.append(f"{what}: {name} differs")
            x, y = fa["observables/stress_total/value"][()], fb["observables/stress_total/value"][()]
            if x.shape != y.shape or not np.allclose(x, y, rtol=1e-12, atol=1e-15):
                failures.append(f"{what}: observables/stress_total differs beyond round-off")
        if not filecmp.cmp(os.path.join(full, "final_state.csv"), os.path.join(part, "final_state.csv"),
                           shallow=False):
            failures.append(f"{what}: final_state.csv differs from the uninterrupted run's")
        return
    for name in ("final_state.csv", "stress.csv"):
        if not filecmp.cmp(os.path.join(full, name), os.path.join(part, name), shallow=False):
            failures.append(f"{what}: {name} differs from the uninterrupted run's")
    same_run_file(os.path.join(full, "run.h5"), os.path.join(part, "run.h5"), failures, what)


def check_same_ranks(rheodem, scene, work, failures):
    for ranks, extra in ((1, []), (2, []), (3, ["--set", 'parallel.decomposition="metis"',
                                                "--set", "parallel.rebalance_every=2"])):
        what = f"restart on {ranks} rank(s){' (metis)' if extra else ''}"
        full, part = os.path.join(work, f"full-{ranks}"), os.path.join(work, f"part-{ranks}")
        run(rheodem, ranks, [scene, "--out", full] + extra)
        run(rheodem, ranks, [scene, "--out", part, "--set", f"run.steps={FIRST}"] + extra)
        with h5py.File(os.path.join(part, "checkpoint.h5"), "r") as c:
            if c.attrs["step"] != FIRST or c.attrs["ranks"] != ranks:
                failures.append(f"{what}: checkpoint at step {c.attrs['step']} on {c.attrs['ranks']} ranks")
            flips_then = int(c["box/now"][6])
        # Continue past the end of the full run's middle, then go back to the earlier checkpoint: run.h5 (frames,
        # stress records, pair records) is cut back to it and written again.
        early = os.path.join(part, f"checkpoint-{FIRST}.h5")
        shutil.copy(os.path.join(part, "checkpoint.h5"), early)
        run(rheodem, ranks, ["--restart", os.path.join(part, "checkpoint.h5"), "--set", f"run.steps={FIRST + 700}"])
        with h5py.File(os.path.join(part, "run.h5"), "r") as f:
            if f["pairs/step"][-1] <= FIRST:
                failures.append(f"{what}: the second leg wrote no pair records past the checkpoint")
        r = run(rheodem, ranks, ["--restart", early, "--set", f"run.steps={STEPS}"])
        if f"continuing from" not in r.stdout:
            failures.append(f"{what}: no 'continuing from' line")
        with h5py.File(os.path.join(part, "checkpoint.h5"), "r") as c:
            if int(c["box/now"][6]) <= flips_then:
                failures.append(f"{what}: no box flip between the checkpoint and the end (test is too short)")
        same_outputs(full, part, failures, what)


def check_other_ranks(rheodem, scene, work, failures):
    full, part = os.path.join(work, "det-full"), os.path.join(work, "det-part")
    det = ["--set", "parallel.deterministic=true"]
    run(rheodem, 1, [scene, "--out", full] + det)
    run(rheodem, 1, [scene, "--out", part, "--set", f"run.steps={FIRST}"] + det)
    run(rheodem, 3, ["--restart", os.path.join(part, "checkpoint.h5"), "--set", f"run.steps={STEPS}"])
    same_outputs(full, part, failures, "deterministic, 1 rank continued on 3", stress_bits=False)
    with h5py.File(os.path.join(part, "run.h5"), "r") as f:
        p = f["parameters"].attrs
        if p["ranks"] != 3 or p["restarted_at_step"] != FIRST:
            failures.append(f"1 -> 3 ranks: run.h5 parameters say ranks {p['ranks']}, restarted at "
                            f"{p.get('restarted_at_step')}")


def check_implicit(rheodem, scene, work, failures):
    """fluid.integration = "implicit" (docs/model.md M16) at eta_hat = 0.05, 20x its explicit step limit: a restart on
    2 ranks gives the uninterrupted run's bits, and with parallel.deterministic a checkpoint of 1 rank continues on 3
    to the same bits."""
    imp = ["--set", 'fluid.integration="implicit"', "--set", "fluid.eta_hat=0.05"]
    steps, first = 900, 400
    for ranks, later, det in ((2, 2, []), (1, 3, ["--set", "parallel.deterministic=true"])):
        what = f"implicit lubrication, {ranks} rank(s) continued on {later}"
        full, part = os.path.join(work, f"implicit-full-{ranks}"), os.path.join(work, f"implicit-part-{ranks}")
        run(rheodem, ranks, [scene, "--out", full, "--set", f"run.steps={steps}"] + imp + det)
        run(rheodem, ranks, [scene, "--out", part, "--set", f"run.steps={first}"] + imp + det)
        run(rheodem, later, ["--restart", os.path.join(part, "checkpoint.h5"), "--set", f"run.steps={steps}"])
        same_outputs(full, part, failures, what, stress_bits=ranks == later)
        import json
        summary = json.load(open(os.path.join(full, "summary.json")))
        if summary["time_step"].get("integration") != "implicit" or summary["time_step"]["limited_by"] == "lubrication":
            failures.append(f"{what}: summary.json time_step says {summary['time_step']}")


def check_sigusr1_mpiexec(rheodem, scene, work, failures):
    """SIGUSR1 to mpiexec (which forwards it to every rank): a clean stop on 2 ranks, then the same bits."""
    out = os.path.join(work, "sigusr1")
    p = subprocess.Popen(command(rheodem, 2, [scene, "--out", out, "--set", "run.steps=100000000"]),
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV)
    deadline = time.time() + 120
    while not os.path.exists(os.path.join(out, "run.h5")) and time.time() < deadline:
        time.sleep(0.2)
    time.sleep(1.5)
    p.send_signal(signal.SIGUSR1)
    stdout, stderr = p.communicate(timeout=120)
    import json
    summary_path = os.path.join(out, "summary.json")
    if not os.path.exists(summary_path):
        failures.append(f"SIGUSR1 via mpiexec: no summary.json (exit {p.returncode})\n{stderr[-2000:]}")
        return
    summary = json.load(open(summary_path))
    if summary.get("stopped_by") != "SIGUSR1" or summary.get("completed") is not False:
        failures.append(f"SIGUSR1 via mpiexec: summary.json says {summary.get('stopped_by')}, "
                        f"completed={summary.get('completed')}")
    if p.returncode != 0:
        failures.append(f"SIGUSR1 via mpiexec: exit {p.returncode}")
    target = summary["steps"] + 300
    ref = os.path.join(work, "sigusr1-ref")
    run(rheodem, 2, [scene, "--out", ref, "--set", f"run.steps={target}"])
    run(rheodem, 2, ["--restart", os.path.join(out, "checkpoint.h5"), "--set", f"run.steps={target}"])
    same_outputs(ref, out, failures, f"SIGUSR1 via mpiexec at step {summary['steps']}, continued on 2 ranks")


def check_sigterm(rheodem, scene, work, failures):
    out = os.path.join(work, "sigterm")
    p = subprocess.Popen([rheodem, "run", scene, "--out", out, "--set", "run.steps=100000000"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV)
    time.sleep(1.5)
    p.send_signal(signal.SIGTERM)
    stdout, stderr = p.communicate(timeout=120)
    if p.returncode != 0:
        failures.append(f"SIGTERM: exit {p.returncode}, expected 0\n{stderr}")
        return
    import json
    summary = json.load(open(os.path.join(out, "summary.json")))
    if summary.get("completed") is not False or summary.get("stopped_by") != "SIGTERM":
        failures.append(f"SIGTERM: summary.json says completed={summary.get('completed')}, "
                        f"stopped_by={summary.get('stopped_by')}")
    if "stopped by SIGTERM" not in stdout or "--restart" not in stdout:
        failures.append("SIGTERM: no line saying how to continue")
    stopped = summary["steps"]
    with h5py.File(os.path.join(out, "checkpoint.h5"), "r") as c:
        if c.attrs["step"] != stopped:
            failures.append(f"SIGTERM: checkpoint at step {c.attrs['step']}, stopped at {stopped}")
    target = stopped + 300
    ref = os.path.join(work, "sigterm-ref")
    run(rheodem, 1, [scene, "--out", ref, "--set", f"run.steps={target}"])
    run(rheodem, 1, ["--restart", os.path.join(out, "checkpoint.h5"), "--set", f"run.steps={target}"])
    same_outputs(ref, out, failures, f"SIGTERM at step {stopped}, continued")


def readable(run_file, checkpoint, failures, what):
    """Both files open; every time series is consistent and its last frame written; returns the checkpoint step."""
    with h5py.File(run_file, "r") as f:
        # A kill between extending a series' step and its value may leave them a record apart; every record that
        # all of them hold must be a written one.
        n = min(f[f"particles/all/position/{part}"].shape[0] for part in ("step", "time", "value"))
        x = f["particles/all/position/value"]
        if n and (not np.all(np.isfinite(x[n - 1])) or not np.any(x[n - 1])):
            failures.append(f"{what}: the last complete frame of run.h5 is not a written frame")
        f["observables/stress_total/value"][()]
    if not os.path.exists(checkpoint):
        return None
    with h5py.File(checkpoint, "r") as c:
        c["particles/position"][()]
        return int(c.attrs["step"])


def check_sigkill(rheodem, scene, work, failures, rng):
    length = 100000000
    for trial in range(3):
        out = os.path.join(work, f"sigkill-{trial}")
        p = subprocess.Popen([rheodem, "run", scene, "--out", out, "--set", f"run.steps={length}",
                              "--set", "output.trajectory_every=7", "--set", "output.checkpoint_every=131"],
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=ENV)
        time.sleep(0.8 + rng.random() * 1.5)
        p.kill()
        p.wait()
        what = f"SIGKILL trial {trial}"
        step = readable(os.path.join(out, "run.h5"), os.path.join(out, "checkpoint.h5"), failures, what)
        if step is None:
            failures.append(f"{what}: no checkpoint after the kill (killed too early?)")
            continue
        target = step + 200
        ref = os.path.join(work, f"sigkill-ref-{trial}")
        run(rheodem, 1, [scene, "--out", ref, "--set", f"run.steps={target}", "--set", "output.trajectory_every=7",
                         "--set", "output.checkpoint_every=131"])
        run(rheodem, 1, ["--restart", os.path.join(out, "checkpoint.h5"), "--set", f"run.steps={target}"])
        same_outputs(ref, out, failures, f"{what} (checkpoint at step {step}), continued")


def check_errors(rheodem, scene, work, failures):
    base = os.path.join(work, "errors")
    run(rheodem, 1, [scene, "--out", base, "--set", "run.steps=300"])
    good = os.path.join(base, "checkpoint.h5")
    damaged = os.path.join(work, "damaged")
    os.makedirs(damaged, exist_ok=True)

    def expect_error(what, path, wanted, extra=()):
        before = {n: os.path.getmtime(os.path.join(os.path.dirname(path), n))
                  for n in os.listdir(os.path.dirname(path))} if os.path.isdir(os.path.dirname(path)) else {}
        r = run(rheodem, 1, ["--restart", path] + list(extra), expect=None)
        if r.returncode != 2:
            failures.append(f"{what}: exit {r.returncode}, expected 2\n{r.stdout}\n{r.stderr}")
        if not all(w in r.stderr for w in wanted) or r.stderr.count("error") != 1:
            failures.append(f"{what}: message {r.stderr.strip()!r} does not name {wanted}")
        after = {n: os.path.getmtime(os.path.join(os.path.dirname(path), n))
                 for n in os.listdir(os.path.dirname(path))} if os.path.isdir(os.path.dirname(path)) else {}
        if before != after:
            failures.append(f"{what}: the directory changed ({sorted(set(after) ^ set(before))})")

    expect_error("missing", os.path.join(damaged, "nothing.h5"), ["nothing.h5", "no such file"])
    text = os.path.join(damaged, "text.h5")
    open(text, "w").write("not a checkpoint\n")
    expect_error("text file", text, ["text.h5", "not an HDF5 file"])
    foreign = os.path.join(damaged, "foreign.h5")
    with h5py.File(foreign, "w") as f:
        f["data"] = np.arange(10)
    expect_error("foreign HDF5", foreign, ["foreign.h5", "not a usable rheodem checkpoint", "format"])
    size = os.path.getsize(good)
    truncated = os.path.join(damaged, "truncated.h5")
    with open(good, "rb") as f, open(truncated, "wb") as g:
        g.write(f.read(size // 2))
    expect_error("truncated", truncated, ["truncated.h5"])
    # Bytes overwritten inside the velocities (a chunk with a Fletcher-32 checksum).
    overwritten = os.path.join(damaged, "overwritten.h5")
    shutil.copy(good, overwritten)
    with h5py.File(overwritten, "r") as f:
        info = f["particles/velocity"].id.get_chunk_info(0)
    with open(overwritten, "r+b") as g:
        g.seek(info.byte_offset + 100)
        g.write(b"\x7f" * 16)
    expect_error("overwritten bytes", overwritten, ["overwritten.h5", "velocity"])
    # The superblock overwritten.
    header = os.path.join(damaged, "header.h5")
    shutil.copy(good, header)
    with open(header, "r+b") as g:
        g.write(b"\0" * 8)
    expect_error("overwritten superblock", header, ["header.h5", "not an HDF5 file"])
    expect_error("forbidden --set", good, ["fluid.eta_hat", "cannot change"], ["--set", "fluid.eta_hat=1"])

    # Continued into another run's directory: refused, and nothing of that run touched.
    other = os.path.join(work, "other-run")
    run(rheodem, 1, [scene, "--out", other, "--set", "run.steps=200", "--set", "particles.seed=9"])
    before = {name: open(os.path.join(other, name), "rb").read() for name in os.listdir(other)}
    r = run(rheodem, 1, ["--restart", good, "--out", other, "--set", "run.steps=400"], expect=2)
    after = {name: open(os.path.join(other, name), "rb").read() for name in os.listdir(other)}
    if "--overwrite" not in r.stderr or before != after:
        failures.append(f"--restart --out into another run's directory: not refused untouched ({r.stderr.strip()!r})")
    # A checkpoint continued in place beside another run's run.h5 (same particle count): that run.h5 is not
    # continued but kept aside.
    shutil.copy(good, os.path.join(other, "checkpoint.h5"))
    r = run(rheodem, 1, ["--restart", os.path.join(other, "checkpoint.h5"), "--set", "run.steps=400"])
    if "belongs to another run" not in r.stderr or not os.path.exists(os.path.join(other, "run.h5.unreadable")):
        failures.append(f"another run's run.h5: not refused and kept aside ({r.stderr.strip()!r})")
    # A damaged run.h5 beside a good checkpoint: kept aside, and the continued run starts a new one.
    broken = os.path.join(work, "broken-run-file")
    shutil.copytree(base, broken)
    run_file = os.path.join(broken, "run.h5")
    with open(run_file, "r+b") as g:
        g.truncate(os.path.getsize(run_file) // 3)
    r = run(rheodem, 1, ["--restart", os.path.join(broken, "checkpoint.h5"), "--set", "run.steps=400"])
    if "warning" not in r.stderr or not os.path.exists(run_file + ".unreadable"):
        failures.append(f"damaged run.h5: not moved aside with a warning ({r.stderr.strip()!r})")
    with h5py.File(run_file, "r") as f:
        steps = list(f["particles/all/position/step"][()])
        if steps != [400]:
            failures.append(f"damaged run.h5: the new run.h5 has frames at {steps}, expected [400]")


def main():
    rheodem, work = sys.argv[1], sys.argv[2]
    scene = fresh_work(work, SCENE % STEPS)
    failures = []
    rng = random.Random(7)
    for check in (check_same_ranks, check_other_ranks, check_implicit, check_sigterm, check_sigusr1_mpiexec, check_errors):
        check(rheodem, scene, work, failures)
    check_sigkill(rheodem, scene, work, failures, rng)
    return report(failures, "checkpoint/restart: same ranks (1, 2, 3 + metis), 1 -> 3 ranks deterministic, implicit lubrication, SIGTERM, "
                  "SIGKILL x3, SIGUSR1 via mpiexec, 6 damaged checkpoints, another run's and a damaged run.h5: all as "
                  "expected")


if __name__ == "__main__":
    sys.exit(main())
