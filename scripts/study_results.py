#!/usr/bin/python3
"""Keeps the regime study's finished runs in the repository, and puts them back into a campaign directory.

  /usr/bin/python3 scripts/study_results.py store   CAMPAIGN_DIR SET   # campaign -> docs/validation/runs/SET
  /usr/bin/python3 scripts/study_results.py restore CAMPAIGN_DIR SET   # docs/validation/runs/SET -> campaign

A campaign's large files (run.h5, checkpoints) never enter the repository; what does is each finished run's
summary.json (and analysis.json where `rheodem analyze` ran), which is all `rheodem collect` and the figures read.
`store` copies those of every completed run; `restore` copies them back into a campaign expanded on a fresh machine
(`rheodem sweep jobs/study/SET.toml --out CAMPAIGN_DIR`), where `rheodem sweep --run` then finds those runs done
(their scene hashes match the manifest) and runs only the rest. docs/validation/plan.md has the sets.
"""
import json
import os
import shutil
import sys

KEPT = ("summary.json", "analysis.json")
STORE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "docs", "validation", "runs")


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


def main():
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
