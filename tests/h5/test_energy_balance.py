#!/usr/bin/python3
"""The energy balance of docs/model.md §M15 in real runs.

  /usr/bin/python3 tests/h5/test_energy_balance.py RHEODEM WORKDIR

1. A healthy short run (viscous regime, the automatic step) reports a residual below the warning threshold in
   summary.json, on the console and in run.h5 (observables/energy and the attribute energy_residual); the power-in
   column is γ̇ V σ_yx of the same records, and every dissipation is >= 0.
2. The same run at 4x the automatic step (over-corrected lubrication, bench/bench_accuracy.py) ends with exit 3 and
   the energy-balance diagnosis, its summary.json saying "unstable"; sampled often enough, it stops during the run,
   at the first check of the last 100 samples, with its last good state.
Exit status 1 with a list of failures otherwise.
"""
import json
import os
import shutil
import subprocess
import sys

import h5py
import numpy as np

SCENE = """
[particles]
count = 300
seed = 1
[packing]
phi = 0.5
[contact]
mu_p = 1.0
[fluid]
eta_hat = 2.15e-3
[shear]
gammadot_hat = 1e-2
[run]
strain = 0.4
discard_strain = 0.1
progress_seconds = 0
[output]
trajectory_every = 0
"""
WARN = 0.1  # analysis::kEnergyResidualWarn


def run(rheodem, scene, out, sets=()):
    cmd = [rheodem, "run", scene, "--out", out] + [a for s in sets for a in ("--set", s)]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=300)


def main():
    rheodem, work = sys.argv[1], sys.argv[2]
    shutil.rmtree(work, ignore_errors=True)
    os.makedirs(work)
    scene = os.path.join(work, "scene.toml")
    with open(scene, "w") as f:
        f.write(SCENE)
    failures = []

    healthy = os.path.join(work, "healthy")
    r = run(rheodem, scene, healthy)
    if r.returncode != 0:
        sys.exit(f"healthy run: exit {r.returncode}\n{r.stdout}\n{r.stderr}")
    s = json.load(open(os.path.join(healthy, "summary.json")))
    e = s["energy_balance"]
    if not (e["residual"] is not None and abs(e["residual"]) < WARN and e["verdict"] == "ok"):
        failures.append(f"healthy run: residual {e['residual']}, verdict {e['verdict']}")
    if "energy balance residual" not in r.stdout:
        failures.append("healthy run: no energy balance line on the console")
    if "warning: the energy balance" in r.stderr:
        failures.append("healthy run: warned about its energy balance")
    with h5py.File(os.path.join(healthy, "run.h5"), "r") as f:
        energy = f["observables/energy/value"][()]
        stress = f["observables/stress_total/value"][()]
        if energy.shape != (stress.shape[0], 8):
            failures.append(f"run.h5: observables/energy has shape {energy.shape}")
        volume = s["box"]["lx"] * s["box"]["ly"] * s["box"]["lz"]
        if not np.allclose(energy[:, 0], 1e-2 * volume * stress[:, 1, 0], rtol=1e-12, atol=0):
            failures.append("run.h5: the power in is not gammadot V sigma_yx of the same records")
        if np.any(energy[:, 1:4] < 0) or not np.any(energy[:, 1:4] > 0):
            failures.append("run.h5: a dissipation is negative, or none is positive")
        if f["observables"].attrs["energy_residual"] != e["residual"]:
            failures.append(f"run.h5: energy_residual {f['observables'].attrs['energy_residual']} differs from "
                            f"summary.json's {e['residual']}")

    broken = os.path.join(work, "broken")
    r = run(rheodem, scene, broken, [f"run.dt={4 * s['dt']!r}"])
    if r.returncode != 3 or "energy balance" not in r.stderr:
        failures.append(f"4x step: exit {r.returncode}, expected 3 with the energy diagnosis\n{r.stderr[-2000:]}")
    else:
        b = json.load(open(os.path.join(broken, "summary.json")))["energy_balance"]
        if b["verdict"] != "unstable":
            failures.append(f"4x step: summary.json verdict {b['verdict']}, residual {b['residual']}")
    # Sampled every 2 steps it has 100 samples by step 200 of 484: the check of the last 100 stops it there.
    early = os.path.join(work, "early")
    r = run(rheodem, scene, early, [f"run.dt={4 * s['dt']!r}", "run.sample_every=2"])
    if (r.returncode != 3 or "unstable at step 200: the energy balance of the last 100 samples" not in r.stderr
            or not os.path.exists(os.path.join(early, "last_good_state.csv"))):
        failures.append(f"4x step, sampled every 2 steps: exit {r.returncode}, expected 3 at step 200 with the "
                        f"energy diagnosis and the last good state\n{r.stderr[-2000:]}")
    if failures:
        print("\n".join(failures))
        sys.exit(1)
    print(f"healthy residual {e['residual']:.3g}; 4x step stopped with exit 3, at its end and during the run")


if __name__ == "__main__":
    main()
