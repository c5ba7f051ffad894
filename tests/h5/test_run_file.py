#!/usr/bin/python3
"""run.h5 written on 1, 2 and 3 ranks: identical frames, and every row of the schema in docs/output.md present.

  /usr/bin/python3 tests/h5/test_run_file.py RHEODEM DOCS_OUTPUT_MD WORKDIR

Runs a small lubricated, frictional, sheared scene with parallel.deterministic = true (bit-identical on any rank
count) on 1, 2 and 3 ranks, then checks with h5py (the reader users have): the frames agree bit for bit, the
schema table's paths, shapes and types hold, the stress records match stress.csv, the frame steps follow the
cadence, and the resolved scene names the dt that was used. Exit status 1 with a list of failures otherwise.
"""
import csv
import os
import re
import sys

import h5py
import numpy as np

import common

RANKS = (1, 2, 3)
STEPS, EVERY = 600, 150
SCENE = """
[particles]
count = 400
[packing]
phi = 0.56
[fluid]
eta_hat = 2e-3
[shear]
gammadot_hat = 0.01
[run]
steps = %d
sample_every = 25
progress_seconds = 0
[parallel]
deterministic = true
[output]
trajectory_every = %d
observables_every = 50
pairs_every = %d
""" % (STEPS, EVERY, EVERY)


def run(rheodem, scene, ranks, out):
    # one override, so that parameters/scene is seen to list them; one rank under mpiexec too
    common.run(rheodem, ranks, [scene, "--out", out, "--set", "particles.seed=3"], mpiexec_for_one=True)


def schema_rows(doc):
    """The rows of the table in the section "## Schema" (the run file's; later sections describe other files)."""
    rows = []
    section = None
    for line in open(doc, encoding="utf-8"):
        if line.startswith("## "):
            section = line[3:].strip()
        if section != "Schema":
            continue
        m = re.match(r"\|\s*`(/[^`]*)`\s*\|\s*([^|]+?)\s*\|\s*([^|]+?)\s*\|", line)
        if m:
            rows.append(m.groups())
    return rows


def check_pairs(f, failures):
    """Pair records: every interacting pair once, sorted, and their forces give back the stresses (Eq. 3)."""
    steps = f["pairs/step"][()]
    if list(steps) != list(range(EVERY, STEPS + 1, EVERY)):
        failures.append(f"pair frame steps {list(steps)}, expected every {EVERY}")
    ids_all = f["particles/all/id"][()]
    radius = 0.5 * f["particles/all/diameter"][()]
    obs_steps = list(f["observables/stress_total/step"][()])
    offsets, counts = f["pairs/offset"][()], f["pairs/count"][()]
    if f["pairs/id"].shape[0] != offsets[-1] + counts[-1] or np.any(offsets[1:] != offsets[:-1] + counts[:-1]):
        failures.append("pairs: offsets and counts do not tile the rows")
    for k, s in enumerate(steps):
        rows = slice(offsets[k], offsets[k] + counts[k])
        ij = f["pairs/id"][rows]
        if not np.all(ij[:, 0] < ij[:, 1]):
            failures.append(f"pairs at step {s}: not every id_i < id_j")
        order = np.lexsort((ij[:, 1], ij[:, 0]))
        if not np.array_equal(order, np.arange(len(ij))) or len(np.unique(ij, axis=0)) != len(ij):
            failures.append(f"pairs at step {s}: not sorted by (id_i, id_j) or not unique")
        gap, n = f["pairs/gap"][rows], f["pairs/normal"][rows]
        r = n * (gap + radius[np.searchsorted(ids_all, ij[:, 0])] + radius[np.searchsorted(ids_all, ij[:, 1])])[:, None]
        q = obs_steps.index(s)
        if counts[k] != f["observables/contacts/value"][q] + f["observables/lubricated_pairs/value"][q]:
            failures.append(f"pairs at step {s}: {counts[k]} records, the tally counted "
                            f"{f['observables/contacts/value'][q]} + {f['observables/lubricated_pairs/value'][q]}")
        if np.sum(gap < 0) != f["observables/contacts/value"][q]:
            failures.append(f"pairs at step {s}: {np.sum(gap < 0)} with h < 0, the tally counted contacts "
                            f"{f['observables/contacts/value'][q]}")
        edges = f["particles/all/box/edges/value"][0]
        volume = edges[0, 0] * edges[1, 1] * edges[2, 2]
        for name, obs in (("contact_force", "stress_contact"), ("lubrication_force", "stress_fluid")):
            sigma = -np.einsum("pa,pb->ab", r, f["pairs/" + name][rows]) / volume
            want = f[f"observables/{obs}/value"][q]
            if not np.allclose(sigma, want, rtol=1e-9, atol=1e-12 * np.abs(want).max()):
                failures.append(f"pairs at step {s}: {obs} from the pair records {sigma[0, 1]} vs {want[0, 1]}")
        # The relative velocity is v_i − v_j as the force law saw it: the half-step velocities v(n) − dt f(n) / 2m of
        # the frame at the same step, with j's Lees–Edwards image shift n_y γ̇ L_y e_x, n from the recorded r_ij.
        frame_steps = list(f["particles/all/position/step"][()])
        if s in frame_steps:
            k_frame = frame_steps.index(s)
            x = f["particles/all/position/value"][k_frame]
            v = f["particles/all/velocity/value"][k_frame]
            force = f["particles/all/force/value"][k_frame]
            mass = np.pi * (2 * radius) ** 3 / 6
            dt = f["parameters"].attrs["dt"]
            v_half = v - 0.5 * dt * force / mass[:, None]
            i, j = np.searchsorted(ids_all, ij[:, 0]), np.searchsorted(ids_all, ij[:, 1])
            image_y = np.round((x[i, 1] - x[j, 1] - r[:, 1]) / edges[1, 1])
            gammadot = float(re.search(r"^gammadot_hat = (\S+)$",
                                       f["parameters/scene_resolved"][()].decode(), re.M).group(1))
            expect = v_half[i] - v_half[j]
            expect[:, 0] -= image_y * gammadot * edges[1, 1]
            got = f["pairs/relative_velocity"][rows]
            scale = np.abs(v).max()
            if not np.allclose(got, expect, rtol=0, atol=1e-9 * scale):
                failures.append(f"pairs at step {s}: relative velocity differs from the frame's half-step v_i - v_j "
                                f"by up to {np.abs(got - expect).max()}")
            if not np.any(image_y != 0):
                failures.append(f"pairs at step {s}: no pair across the y boundary to check the Lees-Edwards shift")
    if not np.any(f["pairs/tangential_displacement"][()]):
        failures.append("pairs: no tangential history recorded in a frictional scene")


def check_schema(f, rows, n, frames, records, failures, pair_frames=0, pair_rows=0):
    sizes = {"F": frames, "N": n, "S": records, "Q": pair_frames, "M": pair_rows}
    types = {"float64": np.float64, "int64": np.int64, "int32": np.int32}
    for path, shape, kind in rows:
        if path not in f:
            failures.append(f"schema: {path} missing")
            continue
        obj = f[path]
        if shape == "group":
            if not isinstance(obj, h5py.Group):
                failures.append(f"schema: {path} is not a group")
            continue
        if not isinstance(obj, h5py.Dataset):
            failures.append(f"schema: {path} is not a dataset")
            continue
        want = () if shape == "scalar" else tuple(sizes[p] if p in sizes else int(p) for p in shape.split("×"))
        if obj.shape != want:
            failures.append(f"schema: {path} has shape {obj.shape}, the schema says {want} ({shape})")
        if kind == "string":
            if obj.dtype.kind != "S":
                failures.append(f"schema: {path} is {obj.dtype}, not a string")
        elif obj.dtype != types[kind]:
            failures.append(f"schema: {path} is {obj.dtype}, the schema says {kind}")


def main():
    rheodem, doc, work = sys.argv[1:4]
    scene = common.fresh_work(work, SCENE)
    failures = []
    files = {}
    for r in RANKS:
        out = os.path.join(work, f"ranks{r}")
        run(rheodem, scene, r, out)
        files[r] = h5py.File(os.path.join(out, "run.h5"), "r")

    rows = schema_rows(doc)
    if len(rows) < 20:
        failures.append(f"schema: only {len(rows)} rows read from {doc}")
    frames = STEPS // EVERY + 1
    ref = files[1]
    n = ref["particles/all/id"].shape[0]
    records = ref["observables/stress_total/value"].shape[0]
    for r, f in files.items():
        check_schema(f, rows, n, frames, records, failures, f["pairs/step"].shape[0], f["pairs/id"].shape[0])
        if f["parameters"].attrs["ranks"] != r:
            failures.append(f"{r} ranks: parameters.ranks = {f['parameters'].attrs['ranks']}")
    if n != 400:
        failures.append(f"{n} particle rows, expected 400")
    if not np.all(np.diff(ref["particles/all/id"][()]) > 0):
        failures.append("ids are not ascending")

    steps = ref["particles/all/position/step"][()]
    if list(steps) != list(range(0, STEPS + 1, EVERY)):
        failures.append(f"frame steps {list(steps)}, expected every {EVERY} from 0 to {STEPS}")
    obs_steps = ref["observables/stress_total/step"][()]
    if list(obs_steps) != list(range(50, STEPS + 1, 50)):
        failures.append(f"stress record steps {list(obs_steps)}, expected every 50")

    # Identical frames whatever the rank count (deterministic summation).
    datasets = ["particles/all/" + p + "/value" for p in
                ("position", "image", "velocity", "angular_velocity", "force", "box/edges")]
    datasets += ["particles/all/id", "particles/all/diameter", "particles/all/species", "observables/contacts/value",
                 "observables/lubricated_pairs/value"]
    datasets += ["pairs/" + p for p in ("step", "time", "offset", "count", "id", "normal", "gap", "contact_force",
                                        "lubrication_force", "relative_velocity", "tangential_displacement")]
    check_pairs(ref, failures)
    for r, f in files.items():
        for d in datasets:
            a, b = ref[d][()], f[d][()]
            if a.shape != b.shape or not np.array_equal(a, b):
                diff = np.abs(a - b).max() if a.shape == b.shape else "shape"
                failures.append(f"{r} ranks: {d} differs from 1 rank (max |diff| {diff})")
        # The stress is a sum over ranks (MPI_Allreduce): its rounding depends on the grouping, nothing else.
        for d in ("observables/stress_total/value", "observables/stress_contact/value"):
            a, b = ref[d][()], f[d][()]
            scale = np.abs(a).max()
            if a.shape != b.shape or not np.all(np.abs(a - b) <= 1e-12 * scale):
                failures.append(f"{r} ranks: {d} differs from 1 rank beyond round-off of the rank sum")

    # The stress records are the samples of stress.csv at the observables cadence.
    with open(os.path.join(work, "ranks2", "stress.csv")) as fh:
        table = [row for row in csv.DictReader(line for line in fh if not line.startswith("#"))]
    by_step = {int(row["step"]): row for row in table}
    total = files[2]["observables/stress_total/value"][()]
    for k, s in enumerate(files[2]["observables/stress_total/step"][()]):
        row = by_step.get(int(s))
        if row is None:
            failures.append(f"stress record at step {s} not in stress.csv")
            continue
        xy = float(row["contact_xy"]) + float(row["fluid_xy"]) + float(row["kinetic_xy"])
        if not np.isclose(total[k, 0, 1], xy, rtol=1e-12, atol=1e-300):
            failures.append(f"step {s}: stress_total xy {total[k, 0, 1]} vs stress.csv {xy}")

    resolved = ref["parameters/scene_resolved"][()].decode()
    dt = ref["parameters"].attrs["dt"]
    m = re.search(r"^dt = (\S+)$", resolved, re.M)
    if not m or float(m.group(1)) != dt:
        failures.append(f"scene_resolved does not give the dt used ({dt})")
    if "trajectory_every = 150" not in resolved:
        failures.append("scene_resolved does not give output.trajectory_every = 150")
    if "--set particles.seed=3" not in ref["parameters/scene"][()].decode():
        failures.append("parameters/scene does not list the --set overrides")
    if tuple(ref["h5md"].attrs["version"]) != (1, 1):
        failures.append(f"h5md version {ref['h5md'].attrs['version']}")

    for f in files.values():
        f.close()
    return common.report(failures, f"run.h5 on {RANKS} ranks: {frames} identical frames of {n} particles, "
                         f"{records} stress records, {len(rows)} schema rows checked")


if __name__ == "__main__":
    sys.exit(main())
