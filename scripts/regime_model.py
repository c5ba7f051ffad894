#!/usr/bin/python3
"""The constitutive model of Ness & Sun (Section V) in numpy, and the reader of flow-curve tables.

Shared by scripts/fit_model.py and scripts/plot_regimes.py. The model is the one of src/analysis/
ConstitutiveModel.hpp, section by section (docs/model.md CM1-CM7); tests/analysis/test_fit_model.py checks that
both give the same numbers (to round-off) through `rheodem model`.

Flow-curve table (the flow_curve.csv of `rheodem collect DIR`): a CSV with a header, one row per state point.
Columns read (any order; every other column is ignored, so extra columns, text ones included, are fine):
    phi, gammadot_hat, eta_hat                  required, finite in every row
    St, N, realisations, steady_realisations    optional; rows with steady_realisations == 0 are left out
                                                (`steady`, as `rheodem collect` writes it, is read as it)
    q and q_err for q in QUANTITIES             optional; q_stderr is read as q_err when q_err is absent
    A12_contact, A12_lubrication, xi (+ _err)   optional (microstructure; empty where not analysed)
An empty cell or 'nan' is a missing value. Blank lines and lines starting with '#' are skipped. A repeated or
missing required column, a row with a different number of fields than the header, or a cell of a read column that
is not a number is an InputError whose message names the file and line.
"""
import csv
import math

import numpy as np

import script_io

# CM1: Table 1, phi_c = 0.585 and mu(K) of Eq. 9 with alpha = 0.3 (names as in ModelParams / `rheodem model`).
TABLE1 = {
    "phi_c": 0.585,
    "alpha_c_hard": 0.021, "beta_c_hard": -2.0,
    "alpha_f_hard": 0.02, "beta_f_hard": -2.0,
    "alpha_qs": 0.25, "beta_qs": 2.0 / 3.0,
    "alpha_c_soft": 0.099, "beta_c_soft": 0.0,
    "alpha_f_soft": 0.55, "beta_f_soft": 0.0,
    "mu_1": 0.38, "mu_a": 1.2, "mu_b": 0.5,
    "alpha_k": 0.3,
    "eta_hat_fc": 1e-4,
}
PRESSURE_PARAMETERS = ("phi_c", "alpha_c_hard", "beta_c_hard", "alpha_f_hard", "beta_f_hard", "alpha_qs",
                       "beta_qs", "alpha_c_soft", "beta_c_soft", "alpha_f_soft", "beta_f_soft")
MU_PARAMETERS = ("mu_1", "mu_a", "mu_b", "alpha_k")
# Trulsson, Andreotti & Claudin, PRL 109, 118305 (2012): mu(K) = mu1 + (mu2 - mu1)/(1 + K0/K), K = I_V + 0.635 I_I^2,
# the law Ness & Sun's Fig. 8 draws dashed ("predicts a maximum in mu", i.e. saturates at mu2). Its fitted
# constants are not in the reference copy of the paper; these are the frictional mu(I) constants of Jop, Forterre
# & Pouliquen, Nature 441, 727 (2006) (mu1 = tan 20.9 deg = 0.38, the paper's own mu1, mu2 = tan 32.76 deg = 0.64,
# K0 = I0 = 0.279), an assumption the figure's legend states. Replace with Trulsson et al.'s when at hand.
TRULSSON = {"mu_1": 0.38, "mu_2": 0.64, "K_0": 0.279, "alpha": 0.635}
# Boyer, Guazzelli & Pouliquen, PRL 107, 188301 (2011), the experiments the paper cites for the viscous regime
# (pressure-imposed rheometry of frictional spheres): with the viscous number J = I_V,
#   mu(J) = mu1 + (mu2 - mu1)/(1 + J0/J) + J + (5/2) phi_m J^1/2,   phi(J) = phi_m/(1 + J^1/2),
# so at a given phi < phi_m, J = ((phi_m - phi)/phi)^2 and P/(eta_f gammadot) = 1/J. The constants are those of
# their fit as published, not in the reference copy of the paper.
BOYER = {"mu_1": 0.32, "mu_2": 0.7, "J_0": 0.005, "phi_m": 0.585}

REGIMES = ("viscous", "inertial", "quasistatic", "intermediate", "soft viscous")
BRANCH_OF = {"viscous": "hard", "inertial": "hard", "quasistatic": "qs", "intermediate": "soft",
             "soft viscous": "soft"}

QUANTITIES = ("sigma_xy", "pressure", "sigma_xy_contact", "sigma_xy_fluid", "sigma_xy_kinetic", "pressure_contact",
              "pressure_fluid", "pressure_kinetic", "eta_s", "mu", "I_V", "I_I", "N1", "N2",
              "A12_contact", "A12_lubrication", "xi")
REQUIRED = ("phi", "gammadot_hat", "eta_hat")
SCALARS = ("St", "N", "realisations", "steady_realisations")


InputError = script_io.InputError


def params_with(overrides=None):
    p = dict(TABLE1)
    if overrides:
        p.update({k: float(v) for k, v in overrides.items() if k in TABLE1})
    return p


# ------------------------------------------------------------------------------------------------------- model
def pressure_terms(phi, rate, eta, p):
    """CM2, CM3, CM6 on arrays: dict of the five terms, P (total), P_fluid, the Euler weights and 'below'."""
    phi, rate, eta = (np.asarray(x, dtype=float) for x in np.broadcast_arrays(phi, rate, eta))
    d = np.abs(phi - p["phi_c"])
    below = phi < p["phi_c"]
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        soft_c = p["alpha_c_soft"] * d ** p["beta_c_soft"] * np.sqrt(rate)
        soft_f = p["alpha_f_soft"] * eta * d ** p["beta_f_soft"] * rate
        hard_c = np.where(below, p["alpha_c_hard"] * d ** p["beta_c_hard"] * rate ** 2, 0.0)
        hard_f = np.where(below, p["alpha_f_hard"] * eta * d ** p["beta_f_hard"] * rate, 0.0)
        qs = np.where(below, 0.0, p["alpha_qs"] * d ** p["beta_qs"])
        hard, soft = hard_c + hard_f, soft_c + soft_f
        total_sum = hard + soft
        u_hard = np.where(below, (soft / total_sum) ** 2, 0.0)  # CM6: Euler weights of the harmonic blend
        u_soft = np.where(below, (hard / total_sum) ** 2, 1.0)
        total = np.where(below, hard * soft / total_sum, qs + soft)
        fluid = u_hard * hard_f + u_soft * soft_f
    return {"hard_contact": hard_c, "hard_fluid": hard_f, "quasistatic": qs, "soft_contact": soft_c,
            "soft_fluid": soft_f, "P": total, "P_fluid": fluid, "u_hard": u_hard, "u_soft": u_soft, "below": below}


def combined_number(i_v, i_i, alpha):
    return np.asarray(i_v) + alpha * np.asarray(i_i) ** 2


def stress_ratio(k, p):
    """Eq. 9: mu(K) = mu1 + a K^1/2 + b K."""
    k = np.asarray(k, dtype=float)
    return p["mu_1"] + p["mu_a"] * np.sqrt(k) + p["mu_b"] * k


def trulsson_mu(k, t=TRULSSON):
    k = np.asarray(k, dtype=float)
    return t["mu_1"] + (t["mu_2"] - t["mu_1"]) / (1.0 + t["K_0"] / k)


def boyer_mu(j, b=BOYER):
    """Boyer et al.'s mu(J) at viscous number J (the comment at BOYER)."""
    j = np.asarray(j, dtype=float)
    return b["mu_1"] + (b["mu_2"] - b["mu_1"]) / (1.0 + b["J_0"] / j) + j + 2.5 * b["phi_m"] * np.sqrt(j)


def boyer_viscous_number(phi, b=BOYER):
    """Boyer et al.'s J at volume fraction phi (inverse of phi(J)); nan at and above phi_m."""
    phi = np.asarray(phi, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(phi < b["phi_m"], ((b["phi_m"] - phi) / phi) ** 2, np.nan)


def boyer_phi(j, b=BOYER):
    """Boyer et al.'s phi(J) = phi_m/(1 + J^1/2)."""
    return b["phi_m"] / (1.0 + np.sqrt(np.asarray(j, dtype=float)))


def classify(phi, rate, eta, p, terms=None):
    """CM7 on arrays: the regime names."""
    t = terms if terms is not None else pressure_terms(phi, rate, eta, p)
    eta = np.broadcast_to(np.asarray(eta, dtype=float), t["P"].shape)
    hard, soft = t["hard_contact"] + t["hard_fluid"], t["soft_contact"] + t["soft_fluid"]
    soft_wins = np.where(t["below"], soft < hard, soft > t["quasistatic"])
    names = np.where(t["below"], np.where(t["hard_fluid"] > t["hard_contact"], "viscous", "inertial"), "quasistatic")
    names = np.where(soft_wins, np.where(eta < p["eta_hat_fc"], "intermediate", "soft viscous"), names)
    return names.astype(object)


def term_shares(terms):
    """The share of P carried by each term (CM6 weights), e.g. for picking points deep in one regime."""
    P = terms["P"]
    with np.errstate(divide="ignore", invalid="ignore"):
        return {"hard_contact": terms["u_hard"] * terms["hard_contact"] / P,
                "hard_fluid": terms["u_hard"] * terms["hard_fluid"] / P,
                "quasistatic": terms["quasistatic"] / P,
                "soft_contact": terms["u_soft"] * terms["soft_contact"] / P,
                "soft_fluid": terms["u_soft"] * terms["soft_fluid"] / P}


def at_st(rate, eta, st0):
    """Rows at Stokes number St = gammadot_hat/eta_hat = st0, within 1%."""
    rate, eta = np.asarray(rate, dtype=float), np.asarray(eta, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.abs(rate / eta / st0 - 1.0) < 0.01


def hardest_at_st(phi, rate, eta, st0, hard_rate, valid):
    """The rows of a fixed-St series (Fig. 7): per phi, the rows at St = st0 (at_st) with the smallest gammadot_hat
    <= hard_rate, kept where valid. At fixed St, gammadot_hat = St eta_hat is the particles' softness
    (docs/model.md M2), and near phi_c a softer row's P lies well above the hard limit (6x at phi = 0.57, St = 0.1:
    docs/validation.md), so the hardest row of each phi is the one to fit. The smallest rate is taken over every row
    at that St, valid or not: where the hardest row has no valid value the phi is left out rather than filled by a
    softer row. Rows tied at that rate (two sets at one state point) are all kept."""
    phi, rate = np.asarray(phi, dtype=float), np.asarray(rate, dtype=float)
    rows = at_st(rate, eta, st0) & (rate <= hard_rate)
    keep = np.zeros(rows.shape, dtype=bool)
    for p in np.unique(phi[rows]):
        at = rows & (phi == p)
        keep |= at & np.isclose(rate, rate[at].min(), rtol=1e-6, atol=0.0)
    return keep & np.asarray(valid, dtype=bool)


def predict(phi, rate, eta, p):
    """CM2-CM7 on arrays: dict with the terms, P, P_fluid, I_V, I_I, K, mu, sigma_xy, eta_s, St, regime."""
    t = pressure_terms(phi, rate, eta, p)
    rate = np.broadcast_to(np.asarray(rate, dtype=float), t["P"].shape)
    eta = np.broadcast_to(np.asarray(eta, dtype=float), t["P"].shape)
    with np.errstate(divide="ignore", invalid="ignore"):
        i_v = eta * rate / t["P"]
        i_i = rate / np.sqrt(t["P"])
        k = combined_number(i_v, i_i, p["alpha_k"])
        mu = stress_ratio(k, p)
        sigma = mu * t["P"]
        eta_s = np.where(eta > 0, sigma / (eta * rate), np.inf)
        st = np.where(eta > 0, rate / eta, np.inf)
    out = dict(t)
    out.update({"I_V": i_v, "I_I": i_i, "K": k, "mu": mu, "sigma_xy": sigma, "eta_s": eta_s, "St": st,
                "regime": classify(None, rate, eta, p, t)})
    return out


# ------------------------------------------------------------------------------------------------------ reading
def known_columns():
    cols = list(REQUIRED) + list(SCALARS)
    for q in QUANTITIES:
        cols += [q, q + "_err", q + "_stderr"]
    return set(cols)


def read_flow_curve(path):
    """The read columns of a flow-curve table as float arrays (see the module docstring), plus '_rows' (count)
    and '_lines' (the file line of each row)."""
    try:
        with open(path, newline="") as f:
            lines = [(n, row) for n, row in enumerate(csv.reader(f), start=1)]
    except (OSError, UnicodeDecodeError, csv.Error) as e:
        raise InputError(f"{path}: cannot read: {e}")
    lines = [(n, row) for n, row in lines
             if row and any(c.strip() for c in row) and not row[0].lstrip().startswith("#")]
    if not lines:
        raise InputError(f"{path}: empty file, expected a header with {', '.join(REQUIRED)}")
    header_line, header = lines[0]
    header = [h.strip() for h in header]
    # `rheodem collect` calls the count of steady realisations `steady`.
    if "steady" in header and "steady_realisations" not in header:
        header = ["steady_realisations" if h == "steady" else h for h in header]
    repeated = sorted({h for h in header if h and header.count(h) > 1})
    if repeated:
        raise InputError(f"{path}:{header_line}: repeated column(s) {', '.join(map(repr, repeated))}")
    missing = [h for h in REQUIRED if h not in header]
    if missing:
        raise InputError(f"{path}:{header_line}: missing column(s) {', '.join(map(repr, missing))} in the header "
                         f"'{','.join(header)}'")
    read = [h for h in header if h in known_columns()]
    data = {h: [] for h in read}
    rows = lines[1:]
    for lineno, row in rows:
        if len(row) != len(header):
            raise InputError(f"{path}:{lineno}: {len(row)} fields, the header has {len(header)}")
        for h, cell in zip(header, row):
            if h not in data:
                continue
            data[h].append(script_io.number_cell(path, lineno, h, cell))
    if not rows:
        raise InputError(f"{path}: no rows below the header")
    table = {h: np.array(v, dtype=float) for h, v in data.items()}
    for h in REQUIRED:
        bad = np.flatnonzero(~np.isfinite(table[h]))
        if bad.size:
            raise InputError(f"{path}:{rows[bad[0]][0]}: column '{h}' is empty or not finite")
    for q in QUANTITIES:  # q_stderr (jobs/collect.py) stands in for q_err
        if q + "_err" not in table and q + "_stderr" in table:
            table[q + "_err"] = table[q + "_stderr"]
    if np.any(table["phi"] <= 0) or np.any(table["phi"] >= 1):
        bad = np.flatnonzero((table["phi"] <= 0) | (table["phi"] >= 1))[0]
        raise InputError(f"{path}:{rows[bad][0]}: phi = {table['phi'][bad]} outside (0, 1)")
    if np.any(table["gammadot_hat"] <= 0) or np.any(table["eta_hat"] < 0):
        bad = np.flatnonzero((table["gammadot_hat"] <= 0) | (table["eta_hat"] < 0))[0]
        raise InputError(f"{path}:{rows[bad][0]}: gammadot_hat must be > 0 and eta_hat >= 0")
    table["_rows"] = len(rows)
    table["_lines"] = np.array([n for n, _ in rows])
    return table


def column(table, name):
    """A column as floats, all nan when absent."""
    v = table.get(name)
    return v if v is not None else np.full(table["_rows"], math.nan)


def has_values(table, name):
    return name in table and np.any(np.isfinite(table[name]))


def steady_mask(table):
    """Rows to use: steady_realisations != 0 (missing counts as steady)."""
    s = column(table, "steady_realisations")
    return ~(s == 0)


def subset(table, mask):
    out = {k: (v[mask] if isinstance(v, np.ndarray) and v.shape == (table["_rows"],) else v)
           for k, v in table.items()}
    out["_rows"] = int(np.count_nonzero(mask))
    return out


def read_params_json(path):
    """The 'parameters' of a model_fit.json (numbers or {"value": ..}) over Table 1."""
    doc = script_io.load_json(path)
    params = doc.get("parameters") if isinstance(doc, dict) else None
    if not isinstance(params, dict):
        raise InputError(f"{path}: no \"parameters\" object")
    out = dict(TABLE1)
    for name, v in params.items():
        if isinstance(v, dict):
            v = v.get("value")
        if name not in TABLE1:
            raise InputError(f"{path}: unknown model parameter '{name}'")
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise InputError(f"{path}: parameters.{name} is not a finite number")
        out[name] = float(v)
    return out, doc
