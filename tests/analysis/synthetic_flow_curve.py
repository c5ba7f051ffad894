#!/usr/bin/python3
"""Synthetic flow-curve tables for the model tests: the state points go through `rheodem model --table`, so the
numbers are the C++ model's, then get multiplicative noise and the layout of `rheodem collect`'s flow_curve.csv.

Used by tests/analysis/test_fit_model.py and test_plot_regimes.py; not a test itself.
"""
import csv
import math
import os
import subprocess

import numpy as np

PHIS = (0.47, 0.50, 0.52, 0.54, 0.56, 0.57, 0.58, 0.59, 0.60, 0.62, 0.64, 0.66, 0.68)
ETAS = (5e-5, 2.15e-3, 1e-2)
# 12 rates from 1e-5 to 0.5 plus St = 0.1 and St = 10 at eta_hat = 2.15e-3 (the paper's Fig. 5 and 7 sets).
RATES = tuple(float(x) for x in np.logspace(-5, math.log10(0.5), 12)) + (2.15e-4, 2.15e-2)
QUANTITIES = ("sigma_xy", "pressure", "sigma_xy_contact", "sigma_xy_fluid", "sigma_xy_kinetic", "pressure_contact",
              "pressure_fluid", "pressure_kinetic", "eta_s", "mu", "I_V", "I_I")
HEADER = (["run", "phi", "gammadot_hat", "eta_hat", "St", "N", "realisations", "steady_realisations"]
          + [c for q in QUANTITIES for c in (q, q + "_err")]
          + ["A12_contact", "A12_contact_err", "A12_lubrication", "A12_lubrication_err", "xi", "xi_err", "regime"])
KINETIC_SHARE = 0.02  # of the contact part, so that the kinetic columns are not empty


def write_params_toml(path, params):
    with open(path, "w") as f:
        f.write("[parameters]\n" + "".join(f"{k} = {float(v)!r}\n" for k, v in params.items()))


def model_rows(rheodem, workdir, name, params, phis=PHIS, rates=RATES, etas=ETAS):
    """The rows of `rheodem model --out` at the grid phis x etas x rates with params (a dict)."""
    grid = os.path.join(workdir, name + "_grid.csv")
    with open(grid, "w") as f:
        f.write("phi,gammadot_hat,eta_hat\n")
        for p in phis:
            for e in etas:
                for g in rates:
                    f.write(f"{p!r},{g!r},{e!r}\n")
    params_file = os.path.join(workdir, name + "_true.toml")
    write_params_toml(params_file, params)
    out = os.path.join(workdir, name + "_model.csv")
    subprocess.run([rheodem, "model", "--table", grid, "--params", params_file, "--out", out, "--quiet"],
                   check=True, timeout=120)
    with open(out, newline="") as f:
        return list(csv.DictReader(f))


def micro_values(phi, st, phi_c):
    """Synthetic A12 and xi with the paper's shapes (Figs. 5, 6): a jump of xi at phi_c, lubrication fabric that
    flips sign above phi_c."""
    above = 1.0 / (1.0 + math.exp(-(phi - phi_c) / 0.003))
    a12c = -0.12 * (1 - above) - 0.04 * above
    a12l = (-0.06 if st > 1 else -0.005) * (1 - above) + 0.05 * above
    xi = (1.2 + 0.4 / (1.0 + st)) * (1 - above) + 8.0 * above
    return a12c, a12l, xi


def flow_curve(rows, path, noise, seed, phi_c, micro=True):
    """Writes the flow-curve table of the model rows with relative noise on each measured quantity."""
    rng = np.random.default_rng(seed)
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(HEADER)
        for k, r in enumerate(rows):
            w.writerow(flow_curve_row(k, r, noise, rng, phi_c, micro))


def flow_curve_row(k, r, noise, rng, phi_c, micro):
    phi, rate, eta = float(r["phi"]), float(r["gammadot_hat"]), float(r["eta_hat"])
    jitter = lambda: math.exp(noise * rng.normal())  # noqa: E731
    P, Pf = float(r["P_hat"]) * jitter(), float(r["P_hat_fluid"]) * jitter()
    P_kin = KINETIC_SHARE * float(r["P_hat_contact"])
    mu_model = float(r["mu"])
    s, sf = mu_model * float(r["P_hat"]) * jitter(), mu_model * float(r["P_hat_fluid"]) * jitter()
    s_kin = KINETIC_SHARE * (s - sf)
    q = {"sigma_xy": s, "pressure": P, "sigma_xy_fluid": sf, "sigma_xy_kinetic": s_kin,
         "sigma_xy_contact": s - sf - s_kin, "pressure_fluid": Pf, "pressure_kinetic": P_kin,
         "pressure_contact": P - Pf - P_kin, "eta_s": s / (eta * rate), "mu": s / P, "I_V": eta * rate / P,
         "I_I": rate / math.sqrt(P)}
    err = {name: abs(v) * noise for name, v in q.items()}
    err["mu"] = q["mu"] * noise * math.sqrt(2.0)
    st = rate / eta
    cells = [f"run{k:04d}", phi, rate, eta, st, 2000, 20, 20]
    for name in QUANTITIES:
        cells += [q[name], err[name]]
    show_micro = micro and (any(abs(math.log10(st / s0)) < 1e-6 for s0 in (0.1, 10.0)) or abs(phi - 0.5) < 1e-9)
    if show_micro:
        a12c, a12l, xi = micro_values(phi, st, phi_c)
        cells += [a12c + 0.003 * rng.normal(), 0.003, a12l + 0.003 * rng.normal(), 0.003, xi * jitter(), xi * noise]
    else:
        cells += [""] * 6
    return cells + [r["regime"]]
