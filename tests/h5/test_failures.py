#!/usr/bin/python3
"""Failures during a run never hang it and never destroy results.

  /usr/bin/python3 tests/h5/test_failures.py RHEODEM WORKDIR

1. A write failure on one rank while the others go on into a collective write ends every rank within seconds with
   one message naming the cause and exit status 1, never a hang (each run under a timeout):
   - rank 0 of 2 and of 3 cannot write run.xdmf (a directory named run.xdmf.tmp is in the way);
   - rank 1 of 2 and of 3 fails writing a trajectory frame (RHEODEM_INJECT_WRITE_FAILURE, io/RunFile.hpp);
   - the disk fills up (a 600 KiB tmpfs as --out) on 1, 2 and 3 ranks: the message says the disk is full.
2. Results are never destroyed by a later run:
   - a new run in a directory holding a run's results is refused (exit 2) and the results stay byte for byte;
   - with --overwrite it replaces them;
   - a run whose initial.file is in its own output directory is refused even with --overwrite;
   - `--restart A/checkpoint.h5 --out B` refuses a B holding another run's results and leaves A and B as they were;
     into an empty B it continues the run there and leaves every file of A as it was.
Exit status 1 with a list of failures otherwise.
"""
import hashlib
import os
import shutil
import signal
import subprocess
import sys
import time

from common import ENV, command, fresh_work, report

SCENE = """
[particles]
count = 200
seed = 2
[packing]
phi = 0.5
[fluid]
eta_hat = 2.15e-3
[shear]
gammadot_hat = 1e-3
[run]
steps = %d
sample_every = 10
progress_seconds = 0
[output]
trajectory_every = %d
"""
TIMEOUT = 60  # a healthy run of this scene takes ~1 s; a hang is what the timeout catches


def run(rheodem, ranks, args, env=None):
    """(exit status, stdout, stderr, seconds); exit status None when the run hung past TIMEOUT (then its whole
    process group, launcher and ranks, is killed)."""
    start = time.monotonic()
    process = subprocess.Popen(command(rheodem, ranks, args), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               text=True, env=env or ENV, start_new_session=True)
    try:
        stdout, stderr = process.communicate(timeout=TIMEOUT)
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)
        stdout, stderr = process.communicate()
        return None, stdout, stderr, TIMEOUT
    return process.returncode, stdout, stderr, time.monotonic() - start


def error_lines(stderr):
    return [line for line in stderr.splitlines() if line.startswith("rheodem: error")]


def expect_clean_failure(failures, what, result, status, must_name):
    code, _, stderr, seconds = result
    if code is None:
        failures.append(f"{what}: hung (killed after {TIMEOUT} s)")
        return
    if code != status:
        failures.append(f"{what}: exit {code}, expected {status}\n{stderr}")
    lines = error_lines(stderr)
    if len(lines) != 1:
        failures.append(f"{what}: {len(lines)} error lines, expected one:\n{stderr}")
    elif must_name not in lines[0]:
        failures.append(f"{what}: the message does not name {must_name!r}: {lines[0]}")
    if seconds > 20:
        failures.append(f"{what}: took {seconds:.0f} s to stop")


def digest(directory):
    """File name -> SHA-256 of every file in `directory`."""
    out = {}
    for name in sorted(os.listdir(directory)):
        with open(os.path.join(directory, name), "rb") as f:
            out[name] = hashlib.sha256(f.read()).hexdigest()
    return out


def write_failures(rheodem, work, scene, failures):
    for ranks in (2, 3):
        out = os.path.join(work, f"xdmf-{ranks}")
        os.makedirs(os.path.join(out, "run.xdmf.tmp"))
        expect_clean_failure(failures, f"run.xdmf blocked, {ranks} ranks", run(rheodem, ranks, [scene, "--out", out]),
                             1, "run.xdmf")
        out = os.path.join(work, f"inject-{ranks}")
        env = dict(ENV, RHEODEM_INJECT_WRITE_FAILURE="1:2")
        expect_clean_failure(failures, f"rank 1 of {ranks} fails a frame write",
                             run(rheodem, ranks, [scene, "--out", out], env), 1, "rank 1")


def full_disk(rheodem, work, failures):
    mount = os.path.join(work, "tiny")
    os.makedirs(mount)
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=600k", "tmpfs", mount]).returncode != 0:
        print("test_failures: cannot mount a tmpfs (not root?): the full-disk cases are skipped")
        return
    try:
        scene = os.path.join(mount, "scene.toml")
        with open(scene, "w") as f:
            f.write(SCENE % (400, 5))  # 81 frames of ~25 KB: 2 MB, more than the disk holds
        for ranks in (1, 2, 3):
            out = os.path.join(mount, f"out-{ranks}")
            expect_clean_failure(failures, f"full disk, {ranks} rank(s)", run(rheodem, ranks, [scene, "--out", out]),
                                 1, "full")
            shutil.rmtree(out, ignore_errors=True)
    finally:
        subprocess.run(["umount", mount], check=False)


def results_kept(rheodem, work, scene, failures):
    a, b, c = (os.path.join(work, name) for name in ("A", "B", "C"))
    for out in (a, b):
        code, _, stderr, _ = run(rheodem, 1, [scene, "--out", out])
        if code != 0:
            failures.append(f"setting up {out}: exit {code}\n{stderr}")
            return
    before_a, before_b = digest(a), digest(b)

    result = run(rheodem, 1, [scene, "--set", "particles.seed=3", "--out", a])
    expect_clean_failure(failures, "a new run in a used directory", result, 2, "--overwrite")
    if digest(a) != before_a:
        failures.append("a refused run changed the files of the directory it was refused")

    initial = os.path.join(a, "final_state.csv")
    with open(initial) as f:
        box = f.readline().split()
    lengths = "[" + ",".join(word.split("=")[1] for word in box[2:5]) + "]"
    result = run(rheodem, 1, [scene, "--set", f'initial.file="{initial}"', "--set", f"box.lengths={lengths}",
                              "--set", f"box.strain={box[5].split('=')[1]}", "--out", a, "--overwrite"])
    expect_clean_failure(failures, "initial.file among the outputs, --overwrite", result, 2, "input")
    if digest(a) != before_a:
        failures.append("a run refused for overwriting its input changed its directory")

    result = run(rheodem, 1, ["--restart", os.path.join(a, "checkpoint.h5"), "--set", "run.steps=200", "--out", b])
    expect_clean_failure(failures, "--restart into another run's directory", result, 2, "--overwrite")
    if digest(a) != before_a or digest(b) != before_b:
        failures.append("a refused --restart --out changed a directory")

    code, _, stderr, _ = run(rheodem, 1, ["--restart", os.path.join(a, "checkpoint.h5"), "--set", "run.steps=200",
                                          "--out", c])
    if code != 0:
        failures.append(f"--restart into an empty directory: exit {code}\n{stderr}")
    elif digest(a) != before_a:
        failures.append("--restart A/checkpoint.h5 --out C changed files of A")
    elif not {"summary.json", "run.h5", "checkpoint.h5", "final_state.csv"} <= set(os.listdir(c)):
        failures.append(f"--restart --out C wrote {sorted(os.listdir(c))}")

    code, _, stderr, _ = run(rheodem, 1, [scene, "--set", "particles.seed=3", "--out", b, "--overwrite"])
    if code != 0:
        failures.append(f"--overwrite: exit {code}\n{stderr}")
    elif digest(b)["final_state.csv"] == before_b["final_state.csv"]:
        failures.append("--overwrite did not replace the earlier results")


def main():
    rheodem, work = sys.argv[1], sys.argv[2]
    scene = fresh_work(work, SCENE % (100, 20))
    failures = []
    write_failures(rheodem, work, scene, failures)
    full_disk(rheodem, work, failures)
    results_kept(rheodem, work, scene, failures)
    return report(failures, "test_failures: every failure ended every rank with one message; no result was lost",
                  title="test_failures: FAILED")


if __name__ == "__main__":
    sys.exit(main())
