"""What the h5 tests share: the environment that lets mpiexec run as root and oversubscribe the cores (the CI
container), the command line of a rheodem subcommand on k ranks, a run that must end with a given exit status, a
fresh work directory holding the test's scene, and the closing report.

The tests run as scripts (`/usr/bin/python3 tests/h5/test_X.py ...`), so their own directory is first on sys.path
and `import common` finds this file.
"""
import os
import shutil
import subprocess
import sys

ENV = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
           OMPI_MCA_rmaps_base_oversubscribe="1")


def command(rheodem, ranks, args, subcommand="run", mpiexec_for_one=False):
    """`rheodem SUBCOMMAND ARGS...` on `ranks` ranks: under mpiexec, except one rank is the binary alone unless
    mpiexec_for_one."""
    launcher = ["mpiexec", "-n", str(ranks)] if ranks > 1 or mpiexec_for_one else []
    return launcher + [rheodem, subcommand] + list(args)


def run_command(cmd, expect=0, timeout=None):
    """Runs `cmd` with ENV, output captured; ends the test (with the command and its output) when the exit status
    is not `expect` (None: any status)."""
    r = subprocess.run(cmd, capture_output=True, text=True, env=ENV, timeout=timeout)
    if expect is not None and r.returncode != expect:
        sys.exit(f"expected exit {expect}, got {r.returncode}:\n{' '.join(cmd)}\n{r.stdout}\n{r.stderr}")
    return r


def run(rheodem, ranks, args, expect=0, timeout=None, **how):
    """`rheodem run ARGS...` on `ranks` ranks (command's options in `how`), checked as run_command does."""
    return run_command(command(rheodem, ranks, args, **how), expect, timeout)


def fresh_work(work, scene_text, name="scene.toml"):
    """Empties (or makes) the directory `work` and writes the scene into it; returns the scene's path."""
    shutil.rmtree(work, ignore_errors=True)
    os.makedirs(work)
    scene = os.path.join(work, name)
    with open(scene, "w") as f:
        f.write(scene_text)
    return scene


def report(failures, passed, title="FAILED:"):
    """Prints the failures under `title`, or the line `passed`; returns the exit status (1 or 0)."""
    if failures:
        print(title + "\n  " + "\n  ".join(failures))
        return 1
    print(passed)
    return 0
