#!/usr/bin/python3
"""run.xdmf and `rheodem export --lammps-dump` read back: every reference, dimension, value and error message.

  /usr/bin/python3 tests/h5/test_export.py RHEODEM WORKDIR

Runs a small sheared scene on 2 ranks whose box tilts past Lx/2 and flips (frames every 10 steps), then checks
  1. run.xdmf (xml.etree + h5py): well-formed XDMF 2, one Grid per frame of run.h5 with its time, every DataItem's
     declared dimensions and type equal to the dataset it names, and each HyperSlab, applied to run.h5, equal to
     that frame's positions, velocities, ... (also after moving the directory: the references are relative); with
     ParaView's python (pvpython or the paraview module) also that ParaView reads every frame;
  2. the LAMMPS dump: per snapshot the step, the triclinic bounds (reproducing Lx, Ly, Lz and the tilt, with
     xlo = -xy/2), every atom's id, type, diameter, x..wz equal to run.h5 (the dump's numbers read back exactly),
     positions inside the LAMMPS cell up to the skin, --frames slices; with LAMMPS (lmp) also that `rerun` reads
     every snapshot with the same box, velocities, and positions equal up to the periodic wrap it applies;
  3. errors: a missing file, a text file, an HDF5 file without the run layout, a truncated run.h5, a run file with
     no frames, bad --frames, an unwritable output: each a non-zero exit, a message naming the problem, and no
     output (an earlier file at the output path left as it was).
Exit status 1 with a list of failures otherwise.
"""
import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET

import h5py
import numpy as np

from common import ENV, fresh_work, report, run_command

SKIN = 0.1  # run.skin: positions may lie this far outside the primary cell between rebuilds
SCENE = """
[particles]
count = 200
[packing]
phi = 0.5
[shear]
gammadot_hat = 0.05
[run]
strain = 0.6
sample_every = 10
skin = %g
progress_seconds = 0
[output]
trajectory_every = 10
""" % SKIN
NO_FRAMES = """
[particles]
count = 20
[packing]
phi = 0.3
[shear]
gammadot_hat = 0.01
[run]
steps = 2
progress_seconds = 0
[output]
trajectory_every = 0
"""
PER_FRAME = {"velocity": "velocity", "angular_velocity": "angular_velocity", "force": "force", "image": "image"}
FIXED = {"diameter": "diameter", "id": "id", "species": "species"}
COLUMNS = "id type diameter x y z vx vy vz wx wy wz".split()


# ---------------------------------------------------------------------------------------------------- XDMF
NUMBER_TYPES = {("Float", 8): np.float64, ("Float", 4): np.float32, ("Int", 8): np.int64, ("Int", 4): np.int32}


def dims(item):
    return tuple(int(d) for d in item.get("Dimensions").split())


def resolve(item, xdmf_dir, files, failures, where):
    """The array a DataItem stands for (HDF or HyperSlab of HDF), after checking what it declares."""
    if item.get("ItemType") == "HyperSlab":
        selection, source = list(item)
        sel = np.array(selection.text.split(), dtype=np.int64).reshape(dims(selection))
        data = resolve(source, xdmf_dir, files, failures, where)
        if data is None:
            return None
        if sel.shape != (3, data.ndim):
            failures.append(f"{where}: hyperslab selection {sel.shape} for a rank-{data.ndim} dataset")
            return None
        start, stride, count = sel
        index = tuple(slice(s, s + st * c, st) for s, st, c in zip(start, stride, count))
        out = data[index]
        if out.shape != tuple(count) or np.any(start + stride * (count - 1) >= data.shape):
            failures.append(f"{where}: hyperslab {sel.tolist()} reaches outside the dataset {data.shape}")
        if dims(item) != out.shape:
            failures.append(f"{where}: hyperslab declares {dims(item)}, selects {out.shape}")
        return out
    if item.get("Format") != "HDF":
        failures.append(f"{where}: DataItem format {item.get('Format')}, expected HDF")
        return None
    name, _, path = item.text.strip().partition(":")
    if os.path.isabs(name):
        failures.append(f"{where}: absolute file reference {name} (the directory could not be moved)")
    full = os.path.join(xdmf_dir, name)
    if full not in files:
        files[full] = h5py.File(full, "r")
    f = files[full]
    if path not in f:
        failures.append(f"{where}: {name}:{path} does not exist")
        return None
    data = f[path][()]
    if dims(item) != data.shape:
        failures.append(f"{where}: {path} declared {dims(item)}, is {data.shape}")
    want = NUMBER_TYPES.get((item.get("NumberType", "Float"), int(item.get("Precision", "4"))))
    if want != data.dtype:
        failures.append(f"{where}: {path} declared {item.get('NumberType')}/{item.get('Precision')}, is {data.dtype}")
    return data


def check_xdmf(xdmf, run_h5, failures, label):
    xdmf_dir = os.path.dirname(xdmf)
    try:
        root = ET.parse(xdmf).getroot()
    except ET.ParseError as e:
        failures.append(f"{label}: run.xdmf is not well-formed XML: {e}")
        return
    if root.tag != "Xdmf" or root.get("Version") != "2.0":
        failures.append(f"{label}: root <{root.tag} Version={root.get('Version')}>, expected <Xdmf Version=2.0>")
    collection = root.find("Domain/Grid")
    if collection is None or collection.get("GridType") != "Collection" or \
            collection.get("CollectionType") != "Temporal":
        failures.append(f"{label}: no Temporal collection under Domain")
        return
    grids = collection.findall("Grid")
    with h5py.File(run_h5, "r") as h:
        times = h["particles/all/position/time"][()]
        n = h["particles/all/id"].shape[0]
        ref = {name: h["particles/all/" + name][()] for name in FIXED.values()}
        ref["position"] = h["particles/all/position/value"][()]
        for a, d in PER_FRAME.items():
            ref[a] = h[f"particles/all/{d}/value"][()]
    if len(grids) != len(times):
        failures.append(f"{label}: {len(grids)} grids for the {len(times)} frames of run.h5")
    files = {}
    for k, grid in enumerate(grids):
        where = f"{label} grid {k}"
        t = grid.find("Time")
        if t is None or k >= len(times) or float(t.get("Value")) != times[k]:
            failures.append(f"{where}: time {None if t is None else t.get('Value')}, run.h5 has "
                            f"{times[k] if k < len(times) else 'no frame'}")
        topo = grid.find("Topology")
        if topo is None or topo.get("TopologyType") != "Polyvertex" or int(topo.get("NumberOfElements")) != n or \
                topo.get("NodesPerElement") != "1":
            failures.append(f"{where}: topology is not Polyvertex with {n} one-node elements")
        geometry = grid.find("Geometry")
        if geometry is None or geometry.get("GeometryType") != "XYZ":
            failures.append(f"{where}: no XYZ geometry")
            continue
        xyz = resolve(geometry.find("DataItem"), xdmf_dir, files, failures, where + " geometry")
        if xyz is None or xyz.reshape(-1, 3).shape != (n, 3) or \
                k >= len(ref["position"]) or not np.array_equal(xyz.reshape(n, 3), ref["position"][k]):
            failures.append(f"{where}: geometry is not frame {k} of position/value")
        seen = set()
        for attribute in grid.findall("Attribute"):
            name = attribute.get("Name")
            seen.add(name)
            data = resolve(attribute.find("DataItem"), xdmf_dir, files, failures, f"{where} {name}")
            if data is None:
                continue
            if attribute.get("Center") != "Node":
                failures.append(f"{where} {name}: Center {attribute.get('Center')}, expected Node")
            if name in PER_FRAME:
                want, kind = ref[name][k] if k < len(ref[name]) else None, "Vector"
                data = data.reshape(-1, 3)
            elif name in FIXED:
                want, kind = ref[FIXED[name]], "Scalar"
            else:
                failures.append(f"{where}: unexpected attribute {name}")
                continue
            if attribute.get("AttributeType") != kind:
                failures.append(f"{where} {name}: AttributeType {attribute.get('AttributeType')}, expected {kind}")
            if want is None or not np.array_equal(data, want):
                failures.append(f"{where} {name}: values differ from run.h5")
        missing = (set(PER_FRAME) | set(FIXED)) - seen
        if missing:
            failures.append(f"{where}: attributes {sorted(missing)} missing")
    for f in files.values():
        f.close()


PV_SCRIPT = """
import sys
from paraview.simple import XDMFReader
r = XDMFReader(FileNames=[sys.argv[1]])
r.UpdatePipelineInformation()
times = list(r.TimestepValues)
r.UpdatePipeline(times[-1])
print(len(times), r.GetDataInformation().GetNumberOfPoints(), ' '.join(sorted(r.PointData.keys())))
"""


def check_paraview(xdmf, frames, n, failures):
    """ParaView's XDMF reader on run.xdmf, where ParaView is installed (not needed by the build)."""
    pv = shutil.which("pvpython")
    cmd = [pv] if pv else None
    if cmd is None and subprocess.run([sys.executable, "-c", "import paraview.simple"],
                                      capture_output=True).returncode == 0:
        cmd = [sys.executable]
    if cmd is None:
        print("ParaView (pvpython, python3-paraview) not installed: ParaView's reader not run")
        return
    r = subprocess.run(cmd + ["-c", PV_SCRIPT, xdmf], capture_output=True, text=True)
    line = r.stdout.strip().splitlines()[-1].split() if r.returncode == 0 and r.stdout.strip() else []
    want = sorted(set(PER_FRAME) | set(FIXED))
    if len(line) < 2 or int(line[0]) != frames or int(line[1]) != n or sorted(line[2:]) != want:
        failures.append(f"ParaView: expected {frames} times, {n} points, arrays {want}; got "
                        f"{r.stdout.strip()} {r.stderr.strip()[-2000:]}")
    else:
        print(f"ParaView read run.xdmf: {frames} times of {n} points with {want}")


# ---------------------------------------------------------------------------------------------- LAMMPS dump
def parse_dump(path):
    """Snapshots of a LAMMPS text dump: (step, header line of the box, bounds 3x3, column names, rows as text)."""
    lines = open(path).read().split("\n")
    snapshots, i = [], 0
    while i < len(lines) and lines[i]:
        assert lines[i] == "ITEM: TIMESTEP", f"line {i + 1}: {lines[i]!r}"
        step = int(lines[i + 1])
        assert lines[i + 2] == "ITEM: NUMBER OF ATOMS", f"line {i + 3}: {lines[i + 2]!r}"
        n = int(lines[i + 3])
        box_header = lines[i + 4]
        bounds = np.array([[float(v) for v in lines[i + 5 + a].split()] for a in range(3)])
        assert lines[i + 8].startswith("ITEM: ATOMS "), f"line {i + 9}: {lines[i + 8]!r}"
        columns = lines[i + 8].split()[2:]
        rows = [lines[i + 9 + r].split() for r in range(n)]
        snapshots.append((step, box_header, bounds, columns, rows))
        i += 9 + n
    return snapshots


def lammps_box(bounds):
    """xlo, xhi, ylo, yhi, zlo, zhi, xy from the bounding box of LAMMPS' dump doc (xz = yz = 0)."""
    xy = bounds[0, 2]
    xlo = bounds[0, 0] - min(0.0, xy)
    xhi = bounds[0, 1] - max(0.0, xy)
    return xlo, xhi, bounds[1, 0], bounds[1, 1], bounds[2, 0], bounds[2, 1], xy


def fractional(x, box):
    xlo, xhi, ylo, yhi, zlo, zhi, xy = box
    sy = (x[:, 1] - ylo) / (yhi - ylo)
    sx = (x[:, 0] - xlo - xy * sy) / (xhi - xlo)
    return np.column_stack([sx, sy, (x[:, 2] - zlo) / (zhi - zlo)])


def check_dump(dump, run_h5, frames, failures, label):
    snaps = parse_dump(dump)
    with h5py.File(run_h5, "r") as h:
        steps = h["particles/all/position/step"][()]
        edges = h["particles/all/box/edges/value"][()]
        ids, diam, species = (h["particles/all/" + d][()] for d in ("id", "diameter", "species"))
        x, v, w = (h[f"particles/all/{d}/value"][()] for d in ("position", "velocity", "angular_velocity"))
    if len(snaps) != len(frames):
        failures.append(f"{label}: {len(snaps)} snapshots, expected frames {frames}")
        return snaps
    n = len(ids)
    for (step, box_header, bounds, columns, rows), k in zip(snaps, frames):
        where = f"{label} frame {k}"
        if step != steps[k]:
            failures.append(f"{where}: step {step}, run.h5 has {steps[k]}")
        if box_header != "ITEM: BOX BOUNDS xy xz yz pp pp pp":
            failures.append(f"{where}: box header {box_header!r}")
        if columns != COLUMNS:
            failures.append(f"{where}: columns {columns}")
            continue
        box = lammps_box(bounds)
        xlo, xhi, ylo, yhi, zlo, zhi, xy = box
        lx, ly, lz, tilt = edges[k, 0, 0], edges[k, 1, 1], edges[k, 2, 2], edges[k, 1, 0]
        if xy != tilt or bounds[1, 2] != 0 or bounds[2, 2] != 0:
            failures.append(f"{where}: tilts {bounds[:, 2]}, run.h5 has xy = {tilt}")
        if not (abs(xhi - xlo - lx) <= 1e-13 * lx and abs(xlo + 0.5 * tilt) <= 1e-13 * lx and
                ylo == 0 and yhi == ly and zlo == 0 and zhi == lz):
            failures.append(f"{where}: box {box}, run.h5 has L = ({lx}, {ly}, {lz}), xy = {tilt} (xlo = -xy/2)")
        if len(rows) != n:
            failures.append(f"{where}: {len(rows)} atoms, run.h5 has {n}")
            continue
        table = np.array([[float(t) for t in r] for r in rows])
        if not np.array_equal(np.array([int(r[0]) for r in rows]), ids + 1):
            failures.append(f"{where}: ids are not run.h5's id + 1")
        if not np.array_equal(np.array([int(r[1]) for r in rows]), species + 1):
            failures.append(f"{where}: types are not run.h5's species + 1")
        for name, got, want in (("diameter", table[:, 2], diam), ("x y z", table[:, 3:6], x[k]),
                                ("vx vy vz", table[:, 6:9], v[k]), ("wx wy wz", table[:, 9:12], w[k])):
            if not np.array_equal(got, want):
                failures.append(f"{where}: {name} differ from run.h5 (max |diff| {np.abs(got - want).max()})")
        s = fractional(table[:, 3:6], box)
        tol = SKIN / np.array([lx, ly, lz]) * 1.5
        if np.any(s < -tol) or np.any(s > 1 + tol):
            failures.append(f"{where}: fractional coordinates in [{s.min(axis=0)}, {s.max(axis=0)}], "
                            f"outside [0, 1] by more than the skin")
    return snaps


LAMMPS_IN = """units lj
atom_style atomic
boundary p p p
region box prism 0 1 0 1 0 1 0 0 0
create_box {types} box
mass * 1.0
pair_style zero 1.0
pair_coeff * *
read_dump {dump} {first} x y z vx vy vz box yes add keep
dump back all custom 1 {back} id type x y z vx vy vz
dump_modify back sort id format float %.17g
rerun {dump} dump x y z vx vy vz box yes
"""


def rheodem_fractional(x, edges):
    """Fractional coordinates in rheodem's cell, sheared about its mid-plane (src/core/Box.hpp)."""
    lx, ly, lz, xy = edges[0, 0], edges[1, 1], edges[2, 2], edges[1, 0]
    sy = x[:, 1] / ly
    return np.column_stack([(x[:, 0] - xy * (sy - 0.5)) / lx, sy, x[:, 2] / lz])


def check_lammps(dump, ours, edges, work, failures):
    """LAMMPS' rerun over every snapshot: it must read them all with our box, atoms and velocities, and wrap into
    its cell exactly the atoms that lie outside rheodem's cell (so that the two cells are one)."""
    lmp = shutil.which("lmp")
    if not lmp:
        print("LAMMPS (lmp) not installed: LAMMPS' rerun not run")
        return
    back = os.path.join(work, "lammps_back.dump")
    script = os.path.join(work, "in.rerun")
    types = max(int(r[1]) for r in ours[0][4])
    with open(script, "w") as fh:
        fh.write(LAMMPS_IN.format(types=types, dump=dump, first=ours[0][0], back=back))
    r = subprocess.run([lmp, "-in", script, "-log", "none", "-screen", "none"], capture_output=True, text=True,
                       cwd=work, env=ENV)
    if r.returncode != 0 or not os.path.exists(back):
        failures.append(f"LAMMPS rerun failed ({r.returncode}): {r.stdout[-2000:]} {r.stderr[-2000:]}")
        return
    theirs = parse_dump(back)
    if [s[0] for s in theirs] != [s[0] for s in ours]:
        failures.append(f"LAMMPS read steps {[s[0] for s in theirs]}, the dump has {[s[0] for s in ours]}")
        return
    moved_total = 0
    for (step, _, bounds, _, rows), (_, _, lbounds, lcolumns, lrows), e in zip(ours, theirs, edges):
        where = f"LAMMPS step {step}"
        if not np.allclose(lbounds, bounds, rtol=1e-15, atol=1e-15 * np.abs(bounds).max()):
            failures.append(f"{where}: box bounds {lbounds.tolist()}, ours {bounds.tolist()}")
        table = np.array([[float(t) for t in r] for r in rows])
        lt = np.array([[float(t) for t in r] for r in lrows])
        if lcolumns != "id type x y z vx vy vz".split() or not np.array_equal(lt[:, :2], table[:, :2]):
            failures.append(f"{where}: ids or types differ")
            continue
        if not np.array_equal(lt[:, 5:8], table[:, 6:9]):
            failures.append(f"{where}: velocities differ")
        # LAMMPS wraps into its cell: the shift must be a lattice vector of run.h5's box, and only atoms outside
        # rheodem's cell may move (so LAMMPS' cell is rheodem's, origin -xy/2 included).
        ds = rheodem_fractional(lt[:, 2:5], e) - rheodem_fractional(table[:, 3:6], e)
        if np.abs(ds - np.round(ds)).max() > 1e-9:
            failures.append(f"{where}: LAMMPS moved atoms by a non-lattice vector ({np.abs(ds - np.round(ds)).max()})")
        s = rheodem_fractional(table[:, 3:6], e)
        outside = np.any((s < -1e-12) | (s >= 1 + 1e-12), axis=1)
        inside = np.all((s > 1e-12) & (s < 1 - 1e-12), axis=1)
        moved = np.any(np.round(ds) != 0, axis=1)
        moved_total += np.count_nonzero(moved)
        if np.any(moved & inside) or np.any(outside & ~moved):
            failures.append(f"{where}: LAMMPS wrapped {np.count_nonzero(moved & inside)} atoms inside our cell and "
                            f"left {np.count_nonzero(outside & ~moved)} outside it: its cell is not ours")
    print(f"LAMMPS rerun read {len(theirs)} snapshots: same box and velocities, {moved_total} atom positions "
          f"outside the cell wrapped by a lattice vector")


# ------------------------------------------------------------------------------------------------------ errors
def check_errors(rheodem, work, run_h5, failures):
    def export(src, out, *extra):
        return subprocess.run([rheodem, "export", src, "--lammps-dump", out, *extra], capture_output=True,
                              text=True, env=ENV)

    text = os.path.join(work, "scene.toml")
    plain = os.path.join(work, "plain.h5")
    with h5py.File(plain, "w") as f:
        f.create_group("particles/other")
        f["particles/other/x"] = np.zeros(3)
    truncated = os.path.join(work, "truncated.h5")
    with open(run_h5, "rb") as fh:
        data = fh.read()
    with open(truncated, "wb") as fh:
        fh.write(data[:len(data) // 2])
    empty = os.path.join(work, "no_frames", "run.h5")
    missing = os.path.join(work, "missing.h5")
    cases = [
        (missing, [], "missing.h5: no such file"),
        (text, [], "scene.toml: not an HDF5 file"),
        (plain, [], "plain.h5: not a rheodem run file (no /particles/all/position)"),
        (truncated, [], "truncated.h5: cannot be opened as HDF5 (truncated or damaged?)"),
        (empty, [], "no_frames/run.h5: no trajectory frames"),
        (run_h5, ["--frames", "5:3"], "--frames 5:3: selects no frame"),
        (run_h5, ["--frames", "0:4:0"], "--frames 0:4:0: the step 0 must be at least 1"),
        (run_h5, ["--frames", "x"], "--frames x: 'x' is not an integer"),
        (run_h5, ["--frames", "99"], "--frames 99: frame 99 does not exist: the run file has 17 frames"),
        (run_h5, ["--frames", "0:99"], "--frames 0:99: stop 99 is outside the frames"),
        (run_h5, ["--frames", "1:2:3:4"], "--frames 1:2:3:4: expected k, a:b or a:b:c"),
    ]
    for src, extra, message in cases:
        for earlier in (None, "an earlier file\n"):
            out = os.path.join(work, "error.dump")
            for p in (out, out + ".tmp"):
                if os.path.exists(p):
                    os.remove(p)
            if earlier:
                with open(out, "w") as fh:
                    fh.write(earlier)
            r = export(src, out, *extra)
            what = f"export {os.path.basename(src)} {' '.join(extra)}"
            if r.returncode != 2:
                failures.append(f"{what}: exit {r.returncode}, expected 2 (bad input)")
            if message not in r.stderr:
                failures.append(f"{what}: stderr {r.stderr.strip()!r} does not say {message!r}")
            if os.path.exists(out + ".tmp"):
                failures.append(f"{what}: left {out}.tmp behind")
            if earlier is None and os.path.exists(out):
                failures.append(f"{what}: left an output file")
            if earlier and (not os.path.exists(out) or open(out).read() != earlier):
                failures.append(f"{what}: the earlier file at the output path was changed")
    # Output that cannot be written: an I/O failure (exit 1), nothing left.
    out = os.path.join(work, "no_such_dir", "x.dump")
    r = export(run_h5, out)
    if r.returncode != 1 or "cannot write" not in r.stderr or os.path.exists(os.path.dirname(out)):
        failures.append(f"export into a missing directory: exit {r.returncode}, stderr {r.stderr.strip()!r}")
    # The run file as its own output: refused, run.h5 untouched.
    before = open(run_h5, "rb").read()
    r = export(run_h5, run_h5)
    if r.returncode != 2 or "is the run file itself" not in r.stderr or open(run_h5, "rb").read() != before:
        failures.append(f"export onto the run file: exit {r.returncode}, stderr {r.stderr.strip()!r}")
    print(f"{2 * len(cases) + 2} error cases: each a clear message, a non-zero exit and no output")


def main():
    rheodem, work = sys.argv[1:3]
    scene = fresh_work(work, SCENE)
    failures = []
    out = os.path.join(work, "run")
    run_command(["mpiexec", "-n", "2", rheodem, "run", scene, "--out", out])
    run_h5, xdmf = os.path.join(out, "run.h5"), os.path.join(out, "run.xdmf")
    with h5py.File(run_h5, "r") as h:
        frames = h["particles/all/position/value"].shape[0]
        n = h["particles/all/id"].shape[0]
        tilt = h["particles/all/box/edges/value"][:, 1, 0]
    if frames != 17 or not tilt.max() > 0 > tilt.min() or not np.any(np.diff(tilt) < 0):
        failures.append(f"the scene should give 17 frames with growing tilt and a flip; got {frames}, tilt {tilt}")

    # 1. XDMF, in place and moved elsewhere (relative references)
    check_xdmf(xdmf, run_h5, failures, "run.xdmf")
    if os.path.exists(xdmf + ".tmp"):
        failures.append("run.xdmf.tmp left behind")
    moved = os.path.join(work, "moved")
    shutil.copytree(out, moved)
    check_xdmf(os.path.join(moved, "run.xdmf"), os.path.join(moved, "run.h5"), failures, "moved run.xdmf")
    check_paraview(xdmf, frames, n, failures)

    # 2. LAMMPS dump: all frames, then slices
    dump = os.path.join(work, "all.dump")
    run_command([rheodem, "export", run_h5, "--lammps-dump", dump])
    ours = check_dump(dump, run_h5, list(range(frames)), failures, "dump")
    for spec, want in (("1:-1:3", list(range(frames))[1:-1:3]), ("-1", [frames - 1]), ("::5", list(range(0, frames, 5))),
                       ("14:", list(range(14, frames)))):
        sliced = os.path.join(work, "slice.dump")
        run_command([rheodem, "export", run_h5, "--lammps-dump", sliced, "--frames", spec])
        check_dump(sliced, run_h5, want, failures, f"dump --frames {spec}")
    if not os.path.exists(dump + ".tmp") and len(ours) == frames:
        with h5py.File(run_h5, "r") as h:
            check_lammps(dump, ours, h["particles/all/box/edges/value"][()], work, failures)
    else:
        failures.append("the dump is incomplete or its .tmp was left behind")
    # Under mpiexec: rank 0 exports, every rank exits with its code.
    par = os.path.join(work, "par.dump")
    run_command(["mpiexec", "-n", "2", rheodem, "export", run_h5, "--lammps-dump", par])
    if open(par).read() != open(dump).read():
        failures.append("the dump written under mpiexec -n 2 differs from the serial one")
    r = subprocess.run(["mpiexec", "-n", "2", rheodem, "export", run_h5, "--lammps-dump", par, "--frames", "x"],
                       capture_output=True, text=True, env=ENV)
    if r.returncode == 0 or r.stderr.count("is not an integer") != 1:
        failures.append(f"bad --frames on 2 ranks: exit {r.returncode}, stderr {r.stderr.strip()!r} (one message)")

    # 3. errors
    empty_scene = os.path.join(work, "no_frames.toml")
    with open(empty_scene, "w") as fh:
        fh.write(NO_FRAMES)
    run_command([rheodem, "run", empty_scene, "--out", os.path.join(work, "no_frames")])
    if os.path.exists(os.path.join(work, "no_frames", "run.xdmf")):
        failures.append("a run without trajectory wrote run.xdmf")
    check_errors(rheodem, work, run_h5, failures)

    return report(failures, f"run.xdmf: {frames} frames of {n} particles, every reference and hyperslab checked; "
                  "LAMMPS dump: every atom of every frame checked")


if __name__ == "__main__":
    sys.exit(main())
