#!/usr/bin/python3
"""`rheodem analyze` on a real run: the same results on 1, 2 and 3 ranks, consistency with run.h5, error cases.

  /usr/bin/python3 tests/analysis/test_analyze.py RHEODEM WORKDIR

Runs one small sheared, lubricated, frictional scene (600 spheres, phi 0.55, eta_hat 0.01, gammadot_hat 0.01, strain
0.6 of which 0.2 discarded; trajectory frames every 500 steps, several per averaging window T = 2 / (gammadot Ly);
pair records every 250 steps), then checks
  1. `rheodem analyze --no-plots` on 1, 2 and 3 ranks (mpiexec -n k) into separate directories: exit 0, exactly the
     six result files, the CSVs byte-identical, analysis.json identical except "seconds" and "ranks" (which says
     k), every dataset and attribute of analysis.h5 equal;
  2. against run.h5, read with h5py: the pair frames used (analysis.h5 /frames/pair_steps, fabric.csv, the JSON
     counts) are exactly those at strain >= from_strain (default run.discard_strain); the velocity frames used are
     those at strain >= from_strain in whole windows of floor(T / spacing) frames; the fabric tensors of every
     steady pair frame recomputed in numpy from pairs/normal and pairs/gap (contact h < 0, lubrication
     0 < h <= 0.05 d_ij, d_ij = d_i d_j / (d_i + d_j)) equal fabric.csv's rows and analysis.h5 /fabric; the contact
     A_xy mean is negative and is the mean of the rows; stress_contributions.csv is the stress records at strain
     >= from_strain, its fractions sigma^C_xy / sigma_xy and sigma^F_xy / sigma_xy those of observables/stress_*;
     the JSON fractions are the ratios of the means; the radial distributions are normalised;
  3. --from-strain 0.35 (between frames): fewer pair and velocity frames, exactly as expected from run.h5;
  4. error cases, each on 1 and 2 ranks: exit status 2, one "rheodem: error:" line naming the file and the
     problem, nothing written to a fresh --out directory — a run without pair records (names output.pairs_every),
     --from-strain beyond the end, steady frames spanning less than one window, frames further apart than the
     window (names output.trajectory_every), an unsheared run, a missing file, a text file, an HDF5 file without
     the layout, run.h5 truncated to half its size;
  3c. a run with fluid.h_outer = 0.1: its lubrication network (fabric, counts) is 0 < h <= 0.1 d_ij;
  5. the same failures (on 2 ranks) with --out a directory holding an earlier analysis: its files stay
     byte-identical and no other file appears.
Exit status 1 with a list of failures otherwise.
"""
import json
import math
import os
import shutil
import subprocess
import sys
import time
import tomllib

import h5py
import numpy as np

RANKS = (1, 2, 3)
TIMEOUT = 300
RESULTS = ("analysis.h5", "analysis.json", "fabric.csv", "radial.csv", "correlation.csv", "stress_contributions.csv")
ENV = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
           OMPI_MCA_rmaps_base_oversubscribe="1")
FROM_STRAIN = 0.2  # run.discard_strain of SCENE, the default --from-strain
LATER_STRAIN = 0.35  # between pair frames (every 0.0111 strain) and trajectory frames (every 0.0222)
SCENE = """
[particles]
count = 600
seed = 2
[packing]
phi = 0.55
[fluid]
eta_hat = 0.01
[shear]
gammadot_hat = 0.01
[run]
strain = 0.6
discard_strain = %g
sample_every = 10
progress_seconds = 0
[output]
trajectory_every = 500
pairs_every = 250
""" % FROM_STRAIN

failures = []
START = time.monotonic()


def log(msg):
    print(f"[{time.monotonic() - START:6.1f} s] {msg}", flush=True)


def fail(msg):
    failures.append(msg)
    print("FAIL: " + msg, flush=True)


def mpiexec(rheodem, ranks, args):
    cmd = ["mpiexec", "-n", str(ranks), rheodem] + list(args)
    try:
        r = subprocess.run(cmd, capture_output=True, text=True, env=ENV, timeout=TIMEOUT)
    except subprocess.TimeoutExpired:
        fail(f"timed out after {TIMEOUT} s: {' '.join(cmd)}")
        return subprocess.CompletedProcess(cmd, -1, "", "")
    return r


def run(rheodem, scene, out, sets=()):
    args = ["run", scene, "--out", out]
    for s in sets:
        args += ["--set", s]
    r = mpiexec(rheodem, 1, args)
    if r.returncode != 0:
        sys.exit(f"rheodem run failed ({r.returncode}): {' '.join(args)}\n{r.stdout}\n{r.stderr}")
    return os.path.join(out, "run.h5")


def analyze(rheodem, run_file, out, ranks=1, extra=()):
    return mpiexec(rheodem, ranks, ["analyze", run_file, "--no-plots", "--out", out] + list(extra))


def read_csv(path):
    with open(path) as fh:
        header = fh.readline().strip().split(",")
        rows = [line.rstrip("\n").split(",") for line in fh if line.strip()]
    return header, rows


def column(path, name):
    header, rows = read_csv(path)
    k = header.index(name)
    return np.array([float(r[k]) if r[k] != "" else math.nan for r in rows])


def h5_contents(path):
    """Every dataset's value and every attribute, by path."""
    out = {}
    with h5py.File(path, "r") as f:
        def visit(name, obj):
            for key, value in obj.attrs.items():
                out[f"{name}@{key}"] = value
            if isinstance(obj, h5py.Dataset):
                out[name] = obj[()]
        for key, value in f.attrs.items():
            out[f"@{key}"] = value
        f.visititems(visit)
    return out


def equal_values(a, b):
    a, b = np.asarray(a), np.asarray(b)
    if a.shape != b.shape or a.dtype.kind != b.dtype.kind:
        return False
    if a.dtype.kind == "f":
        return np.array_equal(a, b, equal_nan=True)
    return np.array_equal(a, b)


def without_timing(doc):
    doc = dict(doc)
    doc.pop("seconds", None)
    doc.pop("ranks", None)
    return doc


def snapshot(directory):
    if not os.path.isdir(directory):
        return {}
    out = {}
    for name in sorted(os.listdir(directory)):
        with open(os.path.join(directory, name), "rb") as fh:
            out[name] = fh.read()
    return out


# ---------------------------------------------------------------------------------------------------------------
# 1. rank independence


def check_ranks(rheodem, run_file, work):
    dirs = {}
    for k in RANKS:
        out = os.path.join(work, f"analysis-{k}")
        r = analyze(rheodem, run_file, out, k)
        if r.returncode != 0:
            fail(f"analyze on {k} ranks exited {r.returncode}:\n{r.stdout}\n{r.stderr}")
            continue
        names = sorted(os.listdir(out))
        if names != sorted(RESULTS):
            fail(f"analyze on {k} ranks wrote {names}, expected {sorted(RESULTS)} (--no-plots: no PNG, no .tmp)")
        dirs[k] = out
    if 1 not in dirs:
        return None
    ref = dirs[1]
    ref_json = json.load(open(os.path.join(ref, "analysis.json")))
    ref_h5 = h5_contents(os.path.join(ref, "analysis.h5"))
    if len(ref_h5) < 20:
        fail(f"analysis.h5 holds only {len(ref_h5)} datasets and attributes")
    for k, out in dirs.items():
        for name in RESULTS:
            if name.endswith(".csv"):
                a = open(os.path.join(ref, name), "rb").read()
                b = open(os.path.join(out, name), "rb").read()
                if not a.count(b"\n") > 1:
                    fail(f"{ref}/{name} has no data rows")
                if a != b:
                    fail(f"{name} on {k} ranks differs from 1 rank")
        doc = json.load(open(os.path.join(out, "analysis.json")))
        if doc.get("ranks") != k:
            fail(f"analysis.json on {k} ranks says ranks = {doc.get('ranks')}")
        if not isinstance(doc.get("seconds"), (int, float)) or doc["seconds"] < 0:
            fail(f"analysis.json on {k} ranks: seconds = {doc.get('seconds')}")
        if without_timing(doc) != without_timing(ref_json):
            diff = [key for key in set(doc) | set(ref_json) if doc.get(key) != ref_json.get(key)]
            fail(f"analysis.json on {k} ranks differs from 1 rank in {sorted(diff)}")
        contents = h5_contents(os.path.join(out, "analysis.h5"))
        if sorted(contents) != sorted(ref_h5):
            fail(f"analysis.h5 on {k} ranks: entries {sorted(set(contents) ^ set(ref_h5))} differ from 1 rank's")
        for key in ref_h5:
            if key in contents and not equal_values(contents[key], ref_h5[key]):
                fail(f"analysis.h5 on {k} ranks: {key} differs from 1 rank")
    return ref


# ---------------------------------------------------------------------------------------------------------------
# 2. and 3. consistency with run.h5


class RunData:
    def __init__(self, path):
        with h5py.File(path, "r") as f:
            self.dt = float(f["parameters"].attrs["dt"])
            self.ids = f["particles/all/id"][()]
            self.diameter = f["particles/all/diameter"][()]
            self.edges = f["particles/all/box/edges/value"][0]
            self.frame_step = f["particles/all/position/step"][()]
            self.frame_time = f["particles/all/position/time"][()]
            self.pair_step = f["pairs/step"][()]
            self.pair_time = f["pairs/time"][()]
            self.offset = f["pairs/offset"][()]
            self.count = f["pairs/count"][()]
            self.pair_id = f["pairs/id"][()]
            self.normal = f["pairs/normal"][()]
            self.gap = f["pairs/gap"][()]
            self.obs_step = f["observables/stress_total/step"][()]
            self.strain = f["observables/strain/value"][()]
            self.total = f["observables/stress_total/value"][()]
            self.contact = f["observables/stress_contact/value"][()]
            self.fluid = f["observables/stress_fluid/value"][()]
            self.kinetic = f["observables/stress_kinetic/value"][()]
            resolved = f["parameters/scene_resolved"][()]
        # The lubrication network is what the run lubricated: 0 < h <= fluid.h_outer d_ij, read from the run.
        self.h_outer = tomllib.loads(resolved.decode() if isinstance(resolved, bytes) else resolved)["fluid"]["h_outer"]
        self.gammadot = 0.01
        self.window = 2.0 / (self.gammadot * self.edges[1, 1])

    def steady_pairs(self, from_strain):
        return [k for k in range(len(self.pair_step)) if self.gammadot * self.pair_time[k] >= from_strain - 1e-9]

    def velocity_frames(self, from_strain):
        """Steps of the trajectory frames used: those at strain >= from_strain, in whole windows."""
        steady = [k for k in range(len(self.frame_step)) if self.gammadot * self.frame_time[k] >= from_strain - 1e-9]
        if len(steady) < 2:
            return steady, 0, []
        spacing = (self.frame_time[steady[-1]] - self.frame_time[steady[0]]) / (len(steady) - 1)
        per_window = int(math.floor(self.window / spacing + 1e-9))
        used = steady[:(len(steady) // per_window) * per_window] if per_window >= 1 else []
        return steady, per_window, [int(self.frame_step[k]) for k in used]

    def fabric(self, k):
        rows = slice(self.offset[k], self.offset[k] + self.count[k])
        ij, n, h = self.pair_id[rows], self.normal[rows], self.gap[rows]
        di = self.diameter[np.searchsorted(self.ids, ij[:, 0])]
        dj = self.diameter[np.searchsorted(self.ids, ij[:, 1])]
        dij = di * dj / (di + dj)
        out = []
        for mask in (h < 0, (h > 0) & (h <= self.h_outer * dij)):
            m = n[mask]
            a = np.einsum("pa,pb->ab", m, m) / len(m) - np.eye(3) / 3 if len(m) else np.zeros((3, 3))
            out.append((a, int(mask.sum())))
        return out


COMPONENTS = {"xx": (0, 0), "xy": (0, 1), "xz": (0, 2), "yy": (1, 1), "yz": (1, 2), "zz": (2, 2)}


def check_consistency(run, out, from_strain, label):
    doc = json.load(open(os.path.join(out, "analysis.json")))
    h5 = h5_contents(os.path.join(out, "analysis.h5"))
    if not np.isclose(doc["from_strain"], from_strain, rtol=0, atol=1e-15):
        fail(f"{label}: analysis.json from_strain = {doc['from_strain']}, expected {from_strain}")

    # Pair frames used: exactly those at strain >= from_strain.
    pairs = run.steady_pairs(from_strain)
    want = [int(run.pair_step[k]) for k in pairs]
    if len(want) < 10 or len(want) == len(run.pair_step):
        fail(f"{label}: test set-up: {len(want)} of {len(run.pair_step)} pair frames at strain >= {from_strain}")
    if list(h5.get("frames/pair_steps", [])) != want:
        fail(f"{label}: analysis.h5 /frames/pair_steps {list(h5.get('frames/pair_steps', []))}, expected {want}")
    fabric_steps = [int(s) for s in column(os.path.join(out, "fabric.csv"), "step")]
    if fabric_steps != want:
        fail(f"{label}: fabric.csv steps {fabric_steps}, expected {want}")
    fr = doc["frames"]
    if (fr["pair_frames"], fr["first_pair_step"], fr["last_pair_step"]) != (len(want), want[0], want[-1]):
        fail(f"{label}: analysis.json frames {fr}, expected {len(want)} pair frames {want[0]}..{want[-1]}")

    # Velocity frames used: those at strain >= from_strain, in whole windows.
    steady, per_window, used = run.velocity_frames(from_strain)
    if per_window < 2 or not used:
        fail(f"{label}: test set-up: window T = {run.window:.3g} holds {per_window} frames, {len(used)} used")
    if list(h5.get("frames/velocity_steps", [])) != used:
        fail(f"{label}: analysis.h5 /frames/velocity_steps {list(h5.get('frames/velocity_steps', []))}, "
             f"expected {used}")
    if used and (used[0] != int(run.frame_step[steady[0]]) or len(steady) - len(used) >= per_window):
        fail(f"{label}: the velocity frames used {used} are not the steady frames in whole windows")
    got = (fr["velocity_frames"], fr["frames_per_window"], fr["windows"], fr["first_velocity_step"])
    exp = (len(used), per_window, len(used) // max(per_window, 1), int(run.frame_step[steady[0]]))
    if got != exp:
        fail(f"{label}: analysis.json (velocity_frames, frames_per_window, windows, first_velocity_step) = {got}, "
             f"expected {exp}")
    if not np.isclose(fr["window_time"], run.window, rtol=1e-12):
        fail(f"{label}: window_time {fr['window_time']}, expected 2 / (gammadot Ly) = {run.window}")

    # Fabric of every steady pair frame, recomputed from the pair records.
    header, rows = read_csv(os.path.join(out, "fabric.csv"))
    if len(rows) != len(pairs):
        fail(f"{label}: fabric.csv has {len(rows)} rows, expected {len(pairs)}")
    for q, k in enumerate(pairs[:len(rows)]):
        row = dict(zip(header, rows[q]))
        for (a, count), net in zip(run.fabric(k), ("contact", "lubrication")):
            if count == 0 and net == "contact" and q == 0:
                fail(f"{label}: test set-up: no contacts in the first steady pair frame")
            if float(row[f"{net}_pairs"]) != count:
                fail(f"{label}: step {row['step']}: fabric.csv {net}_pairs {row[net + '_pairs']}, recomputed {count}")
            for c, (i, j) in COMPONENTS.items():
                if not abs(float(row[f"{net}_{c}"]) - a[i, j]) <= 1e-12:
                    fail(f"{label}: step {row['step']}: fabric.csv {net}_{c} = {row[net + '_' + c]}, recomputed "
                         f"from pairs/normal and pairs/gap {a[i, j]}")
            stored = h5.get(f"fabric/{net}")
            if stored is None or stored.shape != (len(pairs), 3, 3) or not np.allclose(stored[q], a, rtol=0,
                                                                                          atol=1e-12):
                fail(f"{label}: step {row['step']}: analysis.h5 /fabric/{net} differs from the recomputed tensor")
        if not np.isclose(float(row["strain"]), run.gammadot * run.pair_time[k], rtol=1e-12):
            fail(f"{label}: fabric.csv strain {row['strain']} at step {row['step']}")
    contact_xy = column(os.path.join(out, "fabric.csv"), "contact_xy")
    a12 = doc["fabric"]["contact"]["A12"]["mean"]
    if not a12 < 0:
        fail(f"{label}: contact fabric A_xy mean {a12} is not negative (compressive axis along x = -y)")
    if not np.isclose(a12, contact_xy.mean(), rtol=1e-9) or doc["fabric"]["contact"]["A"][0][1] != a12:
        fail(f"{label}: contact A12 mean {a12} is not the mean of fabric.csv's contact_xy ({contact_xy.mean()})")
    if not np.isclose(h5["fabric/mean"][0, 0, 1], a12, rtol=1e-15):
        fail(f"{label}: analysis.h5 /fabric/mean[0] xy {h5['fabric/mean'][0, 0, 1]} vs analysis.json {a12}")

    # Stress contributions: the records at strain >= from_strain, fractions from observables/stress_*.
    sel = np.nonzero(run.strain >= from_strain - 1e-9)[0]
    if len(sel) < 10 or len(sel) == len(run.strain):
        fail(f"{label}: test set-up: {len(sel)} of {len(run.strain)} stress records at strain >= {from_strain}")
    path = os.path.join(out, "stress_contributions.csv")
    header, rows = read_csv(path)
    if len(rows) != len(sel):
        fail(f"{label}: stress_contributions.csv has {len(rows)} rows, expected the {len(sel)} stress records at "
             f"strain >= {from_strain}")
    else:
        got = {name: column(path, name) for name in header}
        total = run.total[sel, 0, 1]
        expect = {
            "step": run.obs_step[sel], "strain": run.strain[sel], "sigma_xy": total,
            "sigma_xy_contact": run.contact[sel, 0, 1], "sigma_xy_fluid": run.fluid[sel, 0, 1],
            "sigma_xy_kinetic": run.kinetic[sel, 0, 1],
            "contact_fraction": run.contact[sel, 0, 1] / total, "fluid_fraction": run.fluid[sel, 0, 1] / total}
        for name, value in expect.items():
            if name not in got:
                fail(f"{label}: stress_contributions.csv has no column {name}")
            elif not np.allclose(got[name], value, rtol=1e-12, atol=0):
                worst = int(np.argmax(np.abs(got[name] - value)))
                fail(f"{label}: stress_contributions.csv {name} at step {run.obs_step[sel][worst]}: "
                     f"{got[name][worst]}, from run.h5 {value[worst]}")
        for name in ("contact_fraction", "fluid_fraction"):
            stored = h5.get(f"stress/{name}")
            if stored is None or stored.shape != (len(sel),) or not np.allclose(stored, expect[name], rtol=1e-12,
                                                                                 atol=0):
                fail(f"{label}: analysis.h5 /stress/{name} differs from run.h5's ratio")
        stress = doc["stress"]
        for name, part in (("contact_fraction", run.contact), ("fluid_fraction", run.fluid)):
            ratio = part[sel, 0, 1].mean() / total.mean()
            if name not in stress or not np.isclose(stress[name]["mean"], ratio, rtol=1e-9):
                fail(f"{label}: analysis.json stress.{name} {stress.get(name)}, expected the ratio of the means "
                     f"{ratio}")
        if "contact_fraction" in stress and not 0 < stress["contact_fraction"]["mean"] < 1:
            fail(f"{label}: contact fraction {stress['contact_fraction']['mean']} outside (0, 1)")

    # Radial distributions: forces normalised to a peak of 1, the relative-velocity shares summing to 1.
    for name in ("contact_force", "lubrication_force"):
        v = column(os.path.join(out, "radial.csv"), name)
        if len(v) != 72 or not np.isclose(v.max(), 1.0, rtol=1e-12) or v.min() < 0:
            fail(f"{label}: radial.csv {name}: {len(v)} bins, max {v.max()}, min {v.min()}")
    share = column(os.path.join(out, "radial.csv"), "relative_velocity")
    if not np.isclose(share.sum(), 1.0, rtol=1e-12):
        fail(f"{label}: radial.csv relative_velocity sums to {share.sum()}")
    return len(want), len(used)


# ---------------------------------------------------------------------------------------------------------------
# 4. and 5. error cases


def check_errors(rheodem, cases, work, keep):
    before = snapshot(keep)
    if sorted(before) != sorted(RESULTS):
        fail(f"test set-up: the earlier analysis in {keep} holds {sorted(before)}")
    for n, (name, run_file, extra, words) in enumerate(cases):
        for ranks in (1, 2):
            fresh = os.path.join(work, f"error-{n}-{ranks}")
            shutil.rmtree(fresh, ignore_errors=True)
            # the earlier analysis: on 2 ranks only (each failing mpiexec takes about 2 s to wind down)
            for out in (fresh, keep) if ranks == 2 else (fresh,):
                r = analyze(rheodem, run_file, out, ranks, extra)
                what = f"{name} on {ranks} rank(s), --out {'a fresh directory' if out == fresh else keep}"
                if r.returncode != 2:
                    fail(f"{what}: exit status {r.returncode}, expected 2\n{r.stdout}{r.stderr}")
                    continue
                errors = [line for line in r.stderr.splitlines() if line.startswith("rheodem: error:")]
                if len(errors) != 1:
                    fail(f"{what}: {len(errors)} 'rheodem: error:' lines, expected one:\n{r.stderr}")
                message = " ".join(errors)
                if run_file not in message:
                    fail(f"{what}: the message does not name {run_file}: {message!r}")
                if not any(w.lower() in message.lower() for w in words):
                    fail(f"{what}: the message names none of {words}: {message!r}")
                if "wrote" in r.stdout:
                    fail(f"{what}: stdout says it wrote results:\n{r.stdout}")
            left = snapshot(fresh)
            if left:
                fail(f"{name} on {ranks} rank(s): files left in the fresh --out directory: {sorted(left)}")
            after = snapshot(keep)
            if ranks == 2 and after != before:
                changed = sorted(k for k in set(before) | set(after) if before.get(k) != after.get(k))
                fail(f"{name} on {ranks} rank(s): the earlier analysis in {keep} changed: {changed}")
                for k, v in before.items():  # restore, so that the next case is checked on its own
                    with open(os.path.join(keep, k), "wb") as fh:
                        fh.write(v)
                for k in set(after) - set(before):
                    os.remove(os.path.join(keep, k))


def main():
    rheodem, work = os.path.abspath(sys.argv[1]), os.path.abspath(sys.argv[2])
    shutil.rmtree(work, ignore_errors=True)
    os.makedirs(work)
    scene = os.path.join(work, "scene.toml")
    with open(scene, "w") as fh:
        fh.write(SCENE)
    run_file = run(rheodem, scene, os.path.join(work, "run"))
    log(f"ran {run_file}")
    data = RunData(run_file)

    # 1. 1, 2, 3 ranks
    ref = check_ranks(rheodem, run_file, work)
    log(f"analyzed on {RANKS} ranks")
    counts = None
    if ref is not None:
        # 2. consistency with run.h5
        counts = check_consistency(data, ref, FROM_STRAIN, "default --from-strain")
    # 3. a later --from-strain: fewer frames, as run.h5 says
    later = os.path.join(work, "analysis-later")
    r = analyze(rheodem, run_file, later, 2, ["--from-strain", str(LATER_STRAIN)])
    if r.returncode != 0:
        fail(f"analyze --from-strain {LATER_STRAIN} exited {r.returncode}:\n{r.stdout}\n{r.stderr}")
    else:
        later_counts = check_consistency(data, later, LATER_STRAIN, f"--from-strain {LATER_STRAIN}")
        if counts and not (later_counts[0] < counts[0] and later_counts[1] < counts[1]):
            fail(f"--from-strain {LATER_STRAIN}: {later_counts} pair and velocity frames, not fewer than {counts}")

    log("checked against run.h5")
    # 3b. a dry run: the lubrication network is empty, so its fabric is reported as empty (not as zero)
    dry_scene = os.path.join(work, "dry.toml")
    with open(dry_scene, "w") as fh:
        fh.write(SCENE.replace("eta_hat = 0.01", "eta_hat = 0").replace("gammadot_hat = 0.01", "gammadot_hat = 0.001")
                 .replace("strain = 0.6", "strain = 0.35").replace("= 500", "= 50").replace("= 250", "= 500")
                 .replace(f"discard_strain = {FROM_STRAIN:g}", "discard_strain = 0.1"))
    dry = run(rheodem, dry_scene, os.path.join(work, "dry"))
    dry_out = os.path.join(work, "analysis-dry")
    r = analyze(rheodem, dry, dry_out, 2)
    if r.returncode != 0:
        fail(f"analyze of a dry run exited {r.returncode}:\n{r.stdout}\n{r.stderr}")
    else:
        doc = json.load(open(os.path.join(dry_out, "analysis.json")))
        if doc["fabric"]["lubrication"] != {"empty": True}:
            fail(f"dry run: lubrication fabric {doc['fabric']['lubrication']}, expected {{'empty': True}}")
        if not doc["fabric"]["contact"]["A12"]["mean"] < 0:
            fail(f"dry run: contact A12 {doc['fabric']['contact']['A12']} not negative")
        if doc["stress"]["fluid_fraction"]["mean"] != 0:
            fail(f"dry run: fluid fraction {doc['stress']['fluid_fraction']}")
        header, rows = read_csv(os.path.join(dry_out, "fabric.csv"))
        lub = [k for k, h in enumerate(header) if h.startswith("lubrication_") and h != "lubrication_pairs"]
        if not rows or any(row[k] != "" for row in rows for k in lub):
            fail("dry run: fabric.csv gives a lubrication fabric for an empty network")
    log("checked a dry run")
    # 3c. a run with fluid.h_outer = 0.1: the lubrication network is the run's window, not 0.05 d_ij
    wide_run = run(rheodem, scene, os.path.join(work, "wide"), ["fluid.h_outer=0.1"])
    wide = RunData(wide_run)
    wide_out = os.path.join(work, "analysis-wide")
    r = analyze(rheodem, wide_run, wide_out, 2)
    if r.returncode != 0:
        fail(f"analyze of a run with fluid.h_outer = 0.1 exited {r.returncode}:\n{r.stdout}\n{r.stderr}")
    else:
        k = wide.steady_pairs(FROM_STRAIN)[0]
        rows = slice(wide.offset[k], wide.offset[k] + wide.count[k])
        ij, h = wide.pair_id[rows], wide.gap[rows]
        d = lambda ids: wide.diameter[np.searchsorted(wide.ids, ids)]
        dij = d(ij[:, 0]) * d(ij[:, 1]) / (d(ij[:, 0]) + d(ij[:, 1]))
        if not np.any((h > 0.05 * dij) & (h <= 0.1 * dij)):
            fail("h_outer = 0.1: test set-up: no pair with 0.05 < h/d_ij <= 0.1 in the first steady frame")
        check_consistency(wide, wide_out, FROM_STRAIN, "fluid.h_outer = 0.1")
    log("checked a run with fluid.h_outer = 0.1")
    # 4. error cases: the runs and files they need
    no_pairs = run(rheodem, scene, os.path.join(work, "no-pairs"), ["output.pairs_every=0", "run.strain=0.3"])
    sparse = run(rheodem, scene, os.path.join(work, "sparse"), ["output.trajectory_every=6000"])
    with h5py.File(sparse, "r") as f:
        steady = [t for t in f["particles/all/position/time"][()] if 0.01 * t >= FROM_STRAIN]
        if len(steady) < 2 or not np.all(np.diff(steady) > data.window):
            fail(f"test set-up: the sparse run's steady frames at t = {steady} are not >= 2 frames more than "
                 f"T = {data.window} apart")
    unsheared_scene = os.path.join(work, "unsheared.toml")
    with open(unsheared_scene, "w") as fh:
        fh.write(SCENE.replace("gammadot_hat = 0.01", "gammadot_hat = 0").replace("strain = 0.6", "steps = 300")
                 .replace(f"discard_strain = {FROM_STRAIN:g}", "").replace("= 500", "= 100").replace("= 250", "= 100"))
    unsheared = run(rheodem, unsheared_scene, os.path.join(work, "unsheared"))
    text = os.path.join(work, "text.h5")
    with open(text, "w") as fh:
        fh.write("step,strain\n0,0\n" * 100)
    plain = os.path.join(work, "plain.h5")
    with h5py.File(plain, "w") as f:
        f["particles/all/id"] = np.arange(10)
        f.create_group("observables")
    truncated = os.path.join(work, "truncated.h5")
    with open(run_file, "rb") as src, open(truncated, "wb") as dst:
        dst.write(src.read(os.path.getsize(run_file) // 2))
    # steady frames spanning less than one window T: the last 0.15 strain of frames every 0.0222 strain, T = 0.21
    short_from = 0.6 - 0.15
    _, per_window, used = data.velocity_frames(short_from)
    if used or not data.steady_pairs(short_from):
        fail(f"test set-up: --from-strain {short_from} leaves {len(used)} velocity frames used")
    cases = [
        ("a run without pair records", no_pairs, [], ["output.pairs_every"]),
        ("--from-strain beyond the end", run_file, ["--from-strain", "0.7"], ["strain >= 0.7", "--from-strain"]),
        ("steady frames spanning less than one window T", run_file, ["--from-strain", str(short_from)],
         ["window"]),
        ("trajectory frames further apart than the window", sparse, [], ["output.trajectory_every"]),
        ("an unsheared run", unsheared, [], ["unsheared", "gammadot"]),
        ("a missing file", os.path.join(work, "no-such-dir", "run.h5"), [], ["no such file"]),
        ("a text file", text, [], ["not an HDF5", "not HDF5"]),
        ("an HDF5 file without the run-file layout", plain, [], ["not a rheodem run file"]),
        ("run.h5 truncated to half its size", truncated, [], ["truncated", "damaged"]),
    ]
    # 5. an earlier analysis in the --out directory must survive every failure
    keep = os.path.join(work, "earlier")
    r = analyze(rheodem, run_file, keep, 1)
    if r.returncode != 0:
        fail(f"analyze into {keep} exited {r.returncode}:\n{r.stderr}")
    log("made the error cases")
    check_errors(rheodem, cases, work, keep)
    log("checked the error cases")

    if failures:
        print(f"FAILED ({len(failures)}):\n  " + "\n  ".join(f.splitlines()[0] for f in failures))
        return 1
    print(f"rheodem analyze on {RANKS} ranks: identical results; {counts[0]} pair frames and {counts[1]} velocity "
          f"frames as run.h5 says; fabric, stress fractions and frames consistent with run.h5; {len(cases)} error "
          f"cases exit 2 leaving no files and an earlier analysis untouched")
    return 0


if __name__ == "__main__":
    sys.exit(main())
