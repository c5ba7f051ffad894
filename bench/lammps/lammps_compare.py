#!/usr/bin/python3
"""Run rheodem's sheared-suspension scene in LAMMPS and report LAMMPS's speed.

Usage
-----
  /usr/bin/python3 bench/lammps/lammps_compare.py --state STATE.csv --box LX LY LZ [--tilt XY] \
      --eta-hat 2.15e-3 --gammadot-hat 1e-3 --dt 0.02 --steps 2000 \
      [--workdir DIR] [--lmp /usr/bin/lmp] [--json OUT.json] [--no-scaled-units] [--skin 0.2] [--repeat N]

STATE.csv is rheodem's particle format: header ``id,diameter,x,y,z,vx,vy,vz,wx,wy,wz``, one
particle per line, positions in the orthogonal box [0,L) per axis, the periodic box sheared
with tilt xy (Lees-Edwards: the image across y is shifted by xy in x), lab-frame velocities.
All inputs are in rheodem's units (docs/model.md §M1): d_small = 1, rho = 1, k_n = 1, so
eta_f = eta-hat, gammadot = gammadot-hat and dt is in t0 = sqrt(rho d^3 / k_n).

The script writes a LAMMPS data file and input into --workdir, runs ``lmp`` on one core
(no mpirun, OMP_NUM_THREADS=1), parses the "Loop time" line and the timing breakdown, and
prints (and with --json writes) n_atoms, steps, loop_seconds, particle_steps_per_second,
breakdown, and the shear stress sigma_xy = -pxy (virial only) converted to rheodem's units.

LAMMPS set-up (why each choice: see README.md next to this file)
-------------------------------------------------------------
  units lj; atom_style sphere; newton off; comm_modify vel yes  (lubricate/poly needs both)
  neighbor SKIN bin; neigh_modify every 1 delay 0 check yes
  pair_style hybrid/overlay gran/hooke/history kn kt 0 0 mu_p 0 lubricate/poly eta 1 0 rin rout 1 0
      granular first: lubricate/poly leaves the ghost velocities in the frame with the
      streaming velocity subtracted, so a style computed after it would see wrong ghost
      velocities.  gran/hooke/history: Hookean normal k_n delta, tangential spring k_t with
      history and Coulomb cap mu_p, gamma_n = gamma_t = 0, dampflag 0 (no contact damping).
      lubricate/poly flags:
        flaglog = 1  the tangential ("shear") lubrication force and its torque exist only with
                     flaglog = 1 (flaglog = 0 gives the pure squeeze 3 pi eta d_ij^2 / (2h) term
                     and nothing else).  Side effects: log corrections to the squeeze term and
                     a rotational "pumping" torque that rheodem's model does not have.
        flagfld = 0  no Fast-Lubrication-Dynamics isotropic one-body drag (R0, RT0) and no RS0
                     stresslet: rheodem's model has pair lubrication only.
        flagHI  = 1  the pairwise lubrication loop itself (flagHI = 0 skips it entirely).
        flagVF  = 0  volume-fraction corrections only change R0/RT0/RS0, which are used only by
                     the FLD terms that flagfld = 0 switches off.
      pair_coeff I J lubricate/poly rin_IJ rout_IJ  per type pair, centre-to-centre:
        rin  = r_i + r_j + h_in  d_ij,  h_in  = 0.001   (d_ij = d_i d_j / (d_i + d_j))
        rout = r_i + r_j + h_out d_ij,  h_out = 0.05
      (the global rin/rout on the pair_style line apply to the 1-1 pair only).
  fix nve/sphere; fix deform 1 xy erate gammadot remap v flip yes
  compute pressure NULL virial  -> pxy; sigma_xy = -pxy (LAMMPS: P = +(1/V) sum r_ij f_ij,
      docs/model.md §M9: sigma = -(1/V) sum r_ij F_ij), kinetic part sigma^V NOT included.
  Each distinct diameter is one atom type (sorted ascending: d = 1 -> type 1, 1.4 -> type 2).

Scaled units (--scaled-units, the default)
------------------------------------------
lubricate/poly under fix deform shifts the angular velocity by 0.5 * d(xy)/dt = 0.5 gammadot Ly
instead of 0.5 gammadot, so the tangential lubrication sees a vorticity Ly times too large.
We therefore run LAMMPS in a length unit in which the gradient-direction box edge is 1:
L0 = Ly (for a cubic box: every edge becomes 1).  With x' = x / L0 and time unchanged:

  quantity           scaled value            why (dimensions, time unit unchanged)
  length, d, box     x / L0
  density rho        rho L0^3                mass m' = rho L0^3 pi (d/L0)^3 / 6 = m: unchanged
  velocity           v / L0
  angular velocity   omega                   1/time
  dt, gammadot       unchanged               time, 1/time; erate is a strain rate
  force              F / L0                  m a' = m a / L0
  k_n, k_t           unchanged               k' = F'/delta' = (F/L0)/(delta/L0) = k
  mu_p               unchanged               dimensionless
  viscosity eta      eta L0                  F ~ eta d v: F/L0 = eta' (d/L0)(v/L0) -> eta' = eta L0
  torque             T / L0^2                (F/L0)(r/L0); inertia I' = I / L0^2, so the
                                             angular acceleration is unchanged
  stress, pressure   sigma L0                (F/L0)/(A/L0^2); we report sigma = sigma' / L0

So with rheodem's units (k_n = 1, rho = 1) the LAMMPS numbers are: kn = 1, kt = 2/7,
mu_p = 1, dt and gammadot as given, density = L0^3, eta = eta_hat * L0.  Check with the
dimensionless groups: eta'/sqrt(kn' rho' d') = eta L0 / sqrt(kn rho L0^3 d / L0) = eta_hat,
gammadot' sqrt(rho' d'^3 / kn') = gammadot sqrt(rho d^3 / kn) = gammadot_hat.
With --no-scaled-units, L0 = 1 (everything in rheodem's units, the vorticity bug included).

Other conventions
-----------------
* Positions are wrapped into the LAMMPS triclinic cell: first in y (an image across y moves
  x by -/+ xy and vx by -/+ gammadot Ly, Lees-Edwards), then in x along the tilted cell
  (shifts by Lx, velocity unchanged), then in z.  A tilt with |xy| > Lx/2 is replaced by the
  equivalent xy - Lx round(xy/Lx) (same lattice), as fix deform ... flip yes would do.
* LAMMPS's streaming profile is gammadot (y - ylo), rheodem's is gammadot (y - Ly/2): the two
  differ by a uniform velocity, to which pair forces are blind (flagfld = 0), so the file's
  velocities are used as they are.
* --skin is given in units of d_small (default 0.2, i.e. 0.2 / L0 in the scaled unit).
"""
import argparse
import json
import math
import os
import re
import subprocess
import sys
import resource
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))


# ---------------------------------------------------------------------------- input
def read_state(path):
    with open(path) as fh:
        skip = 1
        line = fh.readline()
        while line.startswith("#"):  # rheodem writes the box and strain as a comment line first
            skip += 1
            line = fh.readline()
        header = line.strip().split(",")
    want = ["id", "diameter", "x", "y", "z", "vx", "vy", "vz", "wx", "wy", "wz"]
    if [h.strip() for h in header] != want:
        raise SystemExit("%s: header must be %s, got %s" % (path, ",".join(want), ",".join(header)))
    a = np.loadtxt(path, delimiter=",", skiprows=skip, ndmin=2)
    if a.shape[1] != len(want):
        raise SystemExit("%s: expected %d columns, got %d" % (path, len(want), a.shape[1]))
    return {
        "id": a[:, 0].astype(np.int64),
        "d": a[:, 1].copy(),
        "x": a[:, 2:5].copy(),
        "v": a[:, 5:8].copy(),
        "w": a[:, 8:11].copy(),
    }


def diameter_types(d, max_types=8):
    """Map each distinct diameter (to 12 significant digits) to a type 1..K, ascending."""
    key = np.array([float("%.12g" % q) for q in d])
    uniq = np.unique(key)
    if len(uniq) > max_types:
        raise SystemExit("%d distinct diameters; this script handles at most %d" % (len(uniq), max_types))
    if np.any(uniq <= 0):
        raise SystemExit("diameters must be > 0")
    types = np.searchsorted(uniq, key) + 1
    return types, uniq


def wrap_triclinic(x, v, lx, ly, lz, xy, gammadot):
    """Wrap positions into the triclinic cell [0,Lx)+xy*y/Ly, [0,Ly), [0,Lz) (Lees-Edwards images)."""
    x = x.copy()
    v = v.copy()
    ny = np.floor(x[:, 1] / ly)
    x[:, 1] -= ny * ly
    x[:, 0] -= ny * xy
    v[:, 0] -= ny * gammadot * ly
    x[:, 2] -= np.floor(x[:, 2] / lz) * lz
    lam = x[:, 1] / ly
    x[:, 0] -= np.floor((x[:, 0] - xy * lam) / lx) * lx
    # guard the half-open intervals against round-off
    for k, l in ((1, ly), (2, lz)):
        x[x[:, k] >= l, k] -= l
        x[x[:, k] < 0, k] = 0.0
    lam = x[:, 1] / ly
    hi = x[:, 0] >= lx + xy * lam
    x[hi, 0] -= lx
    lo = x[:, 0] < xy * lam
    x[lo, 0] += lx
    return x, v


# ---------------------------------------------------------------------------- writers
def fmt(q):
    return "%.17g" % q


def write_data(path, st, types, uniq, box, xy, scale, rho):
    lx, ly, lz = box
    n = len(st["d"])
    with open(path, "w") as fh:
        fh.write("LAMMPS data file written by bench/lammps/lammps_compare.py (length unit L0 = %s)\n\n" % fmt(scale))
        fh.write("%d atoms\n%d atom types\n\n" % (n, len(uniq)))
        fh.write("0 %s xlo xhi\n0 %s ylo yhi\n0 %s zlo zhi\n%s 0 0 xy xz yz\n\n" % (fmt(lx), fmt(ly), fmt(lz), fmt(xy)))
        fh.write("Atoms # sphere\n\n")
        for k in range(n):
            fh.write("%d %d %s %s %s %s %s\n" % (k + 1, types[k], fmt(st["d"][k]), fmt(rho),
                                                 fmt(st["x"][k, 0]), fmt(st["x"][k, 1]), fmt(st["x"][k, 2])))
        fh.write("\nVelocities\n\n")
        for k in range(n):
            vv, ww = st["v"][k], st["w"][k]
            fh.write("%d %s %s %s %s %s %s\n" % (k + 1, fmt(vv[0]), fmt(vv[1]), fmt(vv[2]),
                                                 fmt(ww[0]), fmt(ww[1]), fmt(ww[2])))


def lubrication_cutoffs(uniq, h_in, h_out, scale):
    """Centre-to-centre inner/outer cut-offs per type pair (scaled)."""
    out = []
    for i in range(len(uniq)):
        for j in range(i, len(uniq)):
            di, dj = uniq[i], uniq[j]
            dij = di * dj / (di + dj)
            base = 0.5 * (di + dj)
            out.append((i + 1, j + 1, (base + h_in * dij) / scale, (base + h_out * dij) / scale))
    return out


def write_input(path, data_name, a, uniq, scale, n_steps):
    cuts = lubrication_cutoffs(uniq, a.h_in, a.h_out, scale)
    eta = a.eta_hat * scale
    skin = a.skin / scale
    thermo_every = max(1, n_steps // 4)
    L = []
    L.append("# generated by bench/lammps/lammps_compare.py -- rheodem sheared suspension")
    L.append("# length unit L0 = %s (rheodem d_small = 1 -> %s); eta = eta_hat * L0; density = L0^3"
             % (fmt(scale), fmt(1.0 / scale)))
    L.append("units           lj")
    L.append("dimension       3")
    L.append("boundary        p p p")
    L.append("atom_style      sphere")
    L.append("newton          off")
    L.append("comm_modify     vel yes")
    L.append("read_data       %s" % data_name)
    L.append("neighbor        %s bin      # %s d_small" % (fmt(skin), fmt(a.skin)))
    L.append("neigh_modify    every 1 delay 0 check yes")
    i1, j1, rin1, rout1 = cuts[0]
    L.append("pair_style      hybrid/overlay gran/hooke/history %s %s 0.0 0.0 %s 0 lubricate/poly %s %d 0 %s %s 1 0"
             % (fmt(a.kn), fmt(a.kt), fmt(a.mu_p), fmt(eta), a.flaglog, fmt(rin1), fmt(rout1)))
    L.append("pair_coeff      * * gran/hooke/history")
    for i, j, rin, rout in cuts:
        L.append("pair_coeff      %d %d lubricate/poly %s %s" % (i, j, fmt(rin), fmt(rout)))
    L.append("fix             integ all nve/sphere")
    L.append("fix             shear all deform 1 xy erate %s remap v flip yes" % fmt(a.gammadot_hat))
    L.append("compute         pvir all pressure NULL virial")
    L.append("fix             pvirts all ave/time %d 1 %d c_pvir[1] c_pvir[2] c_pvir[3] c_pvir[4] file pvir.txt format \" %%.12g\""
             % (a.stress_every, a.stress_every))
    L.append("thermo_style    custom step time atoms xy c_pvir[1] c_pvir[2] c_pvir[3] c_pvir[4]")
    L.append("thermo_modify   lost error norm no flush yes format float %.10g")
    L.append("thermo          %d" % thermo_every)
    L.append("timestep        %s" % fmt(a.dt))
    L.append("run             %d" % n_steps)
    with open(path, "w") as fh:
        fh.write("\n".join(L) + "\n")
    return "\n".join(L) + "\n"


# ---------------------------------------------------------------------------- parsing
LOOP_RE = re.compile(r"^Loop time of (\S+) on (\d+) procs for (\d+) steps with (\d+) atoms")


def parse_log(text):
    res = {}
    lines = text.splitlines()
    if lines and lines[0].startswith("LAMMPS ("):
        res["lammps_version"] = lines[0].strip()
    loop_idx = None
    for k, ln in enumerate(lines):
        m = LOOP_RE.match(ln)
        if m:
            loop_idx = k
            res["loop_seconds"] = float(m.group(1))
            res["procs"] = int(m.group(2))
            res["steps"] = int(m.group(3))
            res["n_atoms"] = int(m.group(4))
    if loop_idx is None:
        return res
    # thermo block: last header starting with "Step" before the loop line
    hdr = None
    for k in range(loop_idx - 1, -1, -1):
        if lines[k].split()[:1] == ["Step"]:
            hdr = k
            break
    if hdr is not None:
        cols = lines[hdr].split()
        rows = []
        for ln in lines[hdr + 1:loop_idx]:
            p = ln.split()
            if len(p) == len(cols):
                try:
                    rows.append([float(q) for q in p])
                except ValueError:
                    pass
        res["thermo_columns"] = cols
        res["thermo_rows"] = rows
    bd = {}
    for ln in lines[loop_idx:]:
        m = re.match(r"^(Pair|Bond|Kspace|Neigh|Comm|Output|Modify|Other)\s*\|(.*)$", ln)
        if m:
            f = [q.strip() for q in m.group(2).split("|")]
            try:
                bd[m.group(1)] = {"seconds": float(f[1]), "percent": float(f[-1])}
            except (ValueError, IndexError):
                pass
        for key, pat in (("neighbor_list_builds", r"^Neighbor list builds = (\d+)"),
                         ("dangerous_builds", r"^Dangerous builds = (\d+)"),
                         ("total_neighbors", r"^Total # of neighbors = (\d+)")):
            mm = re.match(pat, ln)
            if mm:
                res[key] = int(mm.group(1))
        mm = re.match(r"^Performance: .*?([\d.eE+-]+) timesteps/s", ln)
        if mm:
            res["timesteps_per_second"] = float(mm.group(1))
        mm = re.match(r"^([\d.]+)% CPU use with", ln)
        if mm:
            res["cpu_use_percent"] = float(mm.group(1))
    res["breakdown"] = bd
    return res


# ---------------------------------------------------------------------------- main
def main(argv=None):
    ap = argparse.ArgumentParser(description="Run rheodem's sheared suspension in LAMMPS and time it.",
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("--state", required=True, help="rheodem particle CSV")
    ap.add_argument("--box", nargs=3, type=float, required=True, metavar=("LX", "LY", "LZ"))
    ap.add_argument("--tilt", type=float, default=0.0, metavar="XY", help="box tilt xy (default 0)")
    ap.add_argument("--eta-hat", type=float, required=True)
    ap.add_argument("--gammadot-hat", type=float, required=True)
    ap.add_argument("--dt", type=float, required=True)
    ap.add_argument("--steps", type=int, required=True)
    ap.add_argument("--workdir", help="where to write data/input/log (default: a new temp dir)")
    ap.add_argument("--lmp", default="/usr/bin/lmp")
    ap.add_argument("--json", help="write the result JSON here")
    ap.add_argument("--scaled-units", action=argparse.BooleanOptionalAction, default=True,
                    help="run in a length unit with Ly = 1 (works around the lubricate/poly vorticity bug)")
    ap.add_argument("--skin", type=float, default=0.2, help="neighbour skin in units of d_small (default 0.2)")
    ap.add_argument("--kn", type=float, default=1.0,
                    help="normal contact stiffness (default 1 = the unit; eta-hat, gammadot-hat and dt are "
                         "passed on as eta_f, gammadot, dt in any case)")
    ap.add_argument("--kt", type=float, default=2.0 / 7.0, help="tangential stiffness (default 2/7)")
    ap.add_argument("--mu-p", type=float, default=1.0, help="Coulomb friction coefficient (default 1)")
    ap.add_argument("--h-in", type=float, default=1e-3, help="inner lubrication cut-off / d_ij")
    ap.add_argument("--h-out", type=float, default=0.05, help="outer lubrication cut-off / d_ij")
    ap.add_argument("--flaglog", type=int, choices=(0, 1), default=1,
                    help="lubricate/poly flaglog (default 1; 0 = squeeze 1/h term only, no tangential "
                         "lubrication: for checking the unit scaling, which then must not change anything)")
    ap.add_argument("--stress-every", type=int, default=10,
                    help="write the virial pressure tensor every N steps (pvir.txt) for the stress means")
    ap.add_argument("--repeat", type=int, default=1,
                    help="run lmp this many times and report the fastest (timings on a shared machine vary)")
    ap.add_argument("--timeout", type=float, default=None, help="seconds before lmp is killed")
    ap.add_argument("--quiet", action="store_true", help="print only the JSON")
    a = ap.parse_args(argv)

    lx, ly, lz = a.box
    if min(lx, ly, lz) <= 0:
        raise SystemExit("box edges must be > 0")
    if a.steps < 1:
        raise SystemExit("--steps must be >= 1")
    if a.repeat < 1:
        raise SystemExit("--repeat must be >= 1")
    workdir = a.workdir or tempfile.mkdtemp(prefix="lammps_compare_")
    os.makedirs(workdir, exist_ok=True)

    st = read_state(a.state)
    n = len(st["d"])
    types, uniq = diameter_types(st["d"])

    # equivalent tilt within [-Lx/2, Lx/2] (same Lees-Edwards lattice)
    xy = a.tilt - lx * round(a.tilt / lx)
    if abs(xy) > 0.5 * lx:   # round() ties
        xy -= math.copysign(lx, xy)
    x, v = wrap_triclinic(st["x"], st["v"], lx, ly, lz, xy, a.gammadot_hat)

    scale = ly if a.scaled_units else 1.0
    sst = {"d": st["d"] / scale, "x": x / scale, "v": v / scale, "w": st["w"]}
    rho = scale ** 3  # rheodem's rho = 1 (docs/model.md §M1)
    data_name = "data.suspension"
    in_name = "in.suspension"
    write_data(os.path.join(workdir, data_name), sst, types, uniq,
               (lx / scale, ly / scale, lz / scale), xy / scale, scale, rho)
    input_text = write_input(os.path.join(workdir, in_name), data_name, a, uniq, scale, a.steps)

    env = dict(os.environ, OMP_NUM_THREADS="1")

    def run_lmp(k):
        log_name = "log.lammps" if a.repeat == 1 else "log.%d.lammps" % k
        cmd = [a.lmp, "-nocite", "-echo", "none", "-log", log_name, "-screen", "screen.txt", "-in", in_name]
        t0 = time.time()
        ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        try:
            proc = subprocess.run(cmd, cwd=workdir, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                  text=True, timeout=a.timeout)
            rc, out = proc.returncode, proc.stdout
        except subprocess.TimeoutExpired as e:
            rc = 124
            out = e.stdout.decode() if isinstance(e.stdout, bytes) else (e.stdout or "")
            out += "\nERROR: lmp killed after --timeout %s s" % a.timeout
        except OSError as e:
            rc, out = 127, "ERROR: cannot run %s: %s" % (a.lmp, e)
        wall = time.time() - t0
        ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = (ru1.ru_utime - ru0.ru_utime) + (ru1.ru_stime - ru0.ru_stime)
        log_path = os.path.join(workdir, log_name)
        log = open(log_path).read() if os.path.exists(log_path) else ""
        screen_path = os.path.join(workdir, "screen.txt")
        screen = open(screen_path).read() if os.path.exists(screen_path) else ""
        errs = [ln for ln in (log + "\n" + screen + "\n" + out).splitlines() if "ERROR" in ln]
        return {"cmd": cmd, "rc": rc, "wall": wall, "cpu": cpu, "log": log, "errors": errs, "p": parse_log(log)}

    runs = []
    for k in range(a.repeat):
        r = run_lmp(k)
        runs.append(r)
        if r["rc"] != 0 or r["errors"] or "loop_seconds" not in r["p"]:
            break
    good = [r for r in runs if r["rc"] == 0 and not r["errors"] and "loop_seconds" in r["p"]]
    # report the fastest repeat (least disturbed by other load); the physics is deterministic
    best = min(good, key=lambda r: r["p"]["loop_seconds"]) if good else runs[-1]
    rc, cmd, wall, lmp_cpu, log, errors = best["rc"], best["cmd"], best["wall"], best["cpu"], best["log"], best["errors"]
    if len(good) < len(runs):
        errors = runs[-1]["errors"] or ["lmp exited with %d" % runs[-1]["rc"]]
        rc = runs[-1]["rc"]
    warnings = sorted(set(ln for ln in log.splitlines() if "WARNING" in ln))

    p = best["p"]
    ok = rc == 0 and "loop_seconds" in p and not errors and len(good) == len(runs)
    res = {
        "ok": ok,
        "lmp_returncode": rc,
        "errors": errors[:10],
        "warnings": warnings[:10],
        "command": " ".join(cmd),
        "workdir": os.path.abspath(workdir),
        "wall_seconds": wall,
        "lmp_cpu_seconds_total": lmp_cpu,
        "n_atoms": p.get("n_atoms", n),
        "n_types": int(len(uniq)),
        "diameters": [float(q) for q in uniq],
        "steps": p.get("steps", a.steps),
        "dt": a.dt,
        "eta_hat": a.eta_hat,
        "gammadot_hat": a.gammadot_hat,
        "box": [lx, ly, lz],
        "tilt": xy,
        "scaled_units": bool(a.scaled_units),
        "length_unit_L0": scale,
        "skin_d": a.skin,
        "loop_seconds": p.get("loop_seconds"),
        "repeats": len(runs),
        "loop_seconds_all": [r["p"].get("loop_seconds") for r in runs],
        "procs": p.get("procs"),
        "particle_steps_per_second": None,
        "breakdown": p.get("breakdown", {}),
    }
    for k in ("lammps_version", "neighbor_list_builds", "dangerous_builds", "total_neighbors", "timesteps_per_second",
              "cpu_use_percent"):
        if k in p:
            res[k] = p[k]
    if p.get("loop_seconds"):
        res["particle_steps_per_second"] = res["n_atoms"] * res["steps"] / p["loop_seconds"]
        # LAMMPS's "CPU use" = CPU time / wall time of the loop; below ~95 % the core was shared
        # and the wall-clock rate above understates LAMMPS.  Rate per CPU-second of the loop:
        if p.get("cpu_use_percent"):
            res["particle_steps_per_cpu_second"] = res["particle_steps_per_second"] / (p["cpu_use_percent"] / 100.0)
            if p["cpu_use_percent"] < 95.0:
                res["warnings"].append("LAMMPS CPU use %.1f%% < 95%%: the core was shared, timing is pessimistic"
                                       % p["cpu_use_percent"])
    rows, cols = p.get("thermo_rows"), p.get("thermo_columns")
    if rows:
        last = dict(zip(cols, rows[-1]))
        # virial stresses: LAMMPS P_ab = (1/V) sum r f  ->  Cauchy sigma_ab = -P_ab; back to PHYSICS units / L0
        res["final_step"] = int(last["Step"])
        res["final_atoms"] = int(last["Atoms"])
        res["final_tilt"] = last["Xy"] * scale          # after any flip: within [-Lx/2, Lx/2]
        res["applied_strain"] = a.gammadot_hat * a.dt * res["final_step"]
        res["sigma_xy_virial_final"] = -last["c_pvir[4]"] / scale
        res["pressure_virial_final"] = (last["c_pvir[1]"] + last["c_pvir[2]"] + last["c_pvir[3]"]) / 3.0 / scale
        if res["final_atoms"] != n:
            res["ok"] = False
            res["errors"].append("atom count changed: %d -> %d" % (n, res["final_atoms"]))
    # time series of the virial pressure tensor every --stress-every steps (columns: step pxx pyy pzz pxy)
    ts_path = os.path.join(workdir, "pvir.txt")
    if os.path.exists(ts_path):
        try:
            ts = np.loadtxt(ts_path, comments="#", ndmin=2)
        except ValueError:
            ts = np.zeros((0, 5))
        if ts.shape[0] > 0 and ts.shape[1] == 5:
            sxy = -ts[:, 4] / scale
            half = sxy[len(sxy) // 2:]
            res["stress_samples"] = int(len(sxy))
            res["sigma_xy_virial_mean"] = float(sxy.mean())
            res["sigma_xy_virial_mean_second_half"] = float(half.mean())
            res["pressure_virial_mean"] = float(ts[:, 1:4].mean() / scale)
            res["eta_s_virial_mean_second_half"] = res["sigma_xy_virial_mean_second_half"] / (a.eta_hat * a.gammadot_hat)
    res["lammps_input"] = input_text

    if not a.quiet:
        print("LAMMPS input (%s):" % os.path.join(workdir, in_name), file=sys.stderr)
        print(input_text, file=sys.stderr)
        if res["particle_steps_per_second"]:
            print("LAMMPS: N=%d, %d steps in %.3f s -> %.4g particle-steps/s (CPU use %s%%); breakdown %s"
                  % (res["n_atoms"], res["steps"], res["loop_seconds"], res["particle_steps_per_second"],
                     res.get("cpu_use_percent", "?"),
                     ", ".join("%s %.1f%%" % (k, v["percent"]) for k, v in res["breakdown"].items())),
                  file=sys.stderr)
        if "sigma_xy_virial_mean" in res:
            print("LAMMPS: strain %.4g, sigma_xy(virial) final %.6g, mean %.6g, mean of 2nd half %.6g "
                  "(eta_s %.4g), P(virial) final %.6g"
                  % (res["applied_strain"], res["sigma_xy_virial_final"], res["sigma_xy_virial_mean"],
                     res["sigma_xy_virial_mean_second_half"], res["eta_s_virial_mean_second_half"],
                     res["pressure_virial_final"]), file=sys.stderr)
        if not res["ok"]:
            print("LAMMPS run FAILED (rc %d): %s" % (rc, "; ".join(res["errors"]) or "no Loop time line"),
                  file=sys.stderr)
    # stdout: the JSON without the input text (that goes to stderr above and into --json)
    print(json.dumps({k: v for k, v in res.items() if k != "lammps_input"}, indent=1))
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(res, fh, indent=1)
    return 0 if res["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
