#!/usr/bin/python3
"""Refit Ness & Sun's constitutive model (docs/model.md CM1-CM7) to a flow-curve table.

Usage:
    /usr/bin/python3 scripts/fit_model.py FLOW_CURVE.csv --out DIR [--bootstrap N] [--seed S] [--min-points N]
        [--purity F] [--hard-rate R] [--divergence-phi-c X] [--plateau-rates N] [--plateau-slope S] [--mu-max-rate R] [--no-fluid] [--quiet]

FLOW_CURVE.csv is the table of `rheodem collect` (one row per state point; layout in scripts/regime_model.py).
Columns used: phi, gammadot_hat, eta_hat (required); pressure, pressure_err (the pressure fit); pressure_fluid,
pressure_fluid_err (its fluid part, unless --no-fluid); sigma_xy, sigma_xy_err (rate exponents, phi_c from the
plateau); mu, mu_err, I_V, I_I (mu(K); computed from sigma_xy and pressure where absent); xi, xi_err (phi_c from
the correlation length); steady_realisations (rows with 0 are left out and counted). Other columns are ignored.

What it fits, each with an uncertainty:
 1. the pressure model (CM2, CM3): weighted least squares of log P (and log P_fluid against the model's fluid part,
    CM6) over all steady state points, sigma = the data's relative errors. Free: the alpha and beta of each term
    whose regime (CM7, classified by the model itself, re-classified after each fit) has >= --min-points points at
    >= 2 volume fractions (hard contact: inertial; hard fluid: viscous; QS: quasistatic; soft contact and fluid:
    the soft branch), and phi_c when a hard or QS term is free. A term short of points keeps its Table 1 values and
    is reported "not fitted". phi_c is searched in every gap between the data's volume fractions (the side of each
    point must not jump inside one fit) and the best gap kept. Errors: the covariance (J^T J)^-1, scaled by the
    reduced chi^2 when it exceeds 1, and a bootstrap over state points (--bootstrap, default 100) as a check;
 2. mu(K) (Eq. 9): mu_1, mu_a, mu_b and alpha_k from mu against I_V and I_I (points with gammadot_hat <=
    --mu-max-rate, 0.1: the paper excludes higher rates), all four >= 0 so that mu(K) rises with K;
 3. the divergence exponents of P (Fig. 7), as the paper draws them, at fixed Stokes number, one branch per St:
    the rows at St = 0.1 (viscous, P/(eta_hat gammadot) below phi_c, P above: quasistatic) and at St = 10 (inertial,
    P/gammadot^2 below, P above), each with gammadot_hat <= --hard-rate (1e-3) and, per phi, only the smallest rate
    (the hardest particles), against |phi - phi_c| at its branch's phi_c of route (b) (where that is not fitted, the
    pressure fit's phi_c; --divergence-phi-c X: both at X), leaving out rows closer to phi_c than twice its error,
    and at that phi_c -+ its error (the exponent moves with phi_c). No model decides which rows enter. Beside them,
    the same slopes over the points the refit model classifies in each regime with that term carrying >= --purity
    (0.9) of P ("model-classified": they move with each refit and are no route to phi_c any more);
 4. phi_c by the paper's routes: (a) the plateau: the lowest phi from which on sigma_xy at the smallest
    --plateau-rates (3) rates of each series scales with gammadot_hat with a slope below --plateau-slope (0.5),
    phi_c = the middle of the gap below it +- gap/sqrt(12); (b) the pressure divergence, per branch: the two
    fixed-St sets of one St in 3. fitted together with one free phi_c of their own, which lies in the gap where
    that series' scaled pressure jumps the most (there the rate-independent pressure appears; the gap of least
    chi^2 is not used, since a free phi_c beside a diverging row absorbs its residual); the model-classified sets'
    joint fit (one phi_c) is reported beside them;
    (c) xi, when present: the largest jump of log xi between neighbouring phi within one hard
    (gammadot_hat <= --hard-rate) series of one eta_hat and St, the series with the largest jump chosen;
 5. the shear-rate exponent of sigma_xy in each regime: one common log-log slope over that regime's points, one
    intercept per (phi, eta_hat) series, beside the exponents the paper names (1, 2, 0, 1/2, 1).

Writes, atomically, DIR/model_fit.json (its "parameters" object is read by `rheodem model --params`),
DIR/model_fit.md and DIR/model_fit.csv, and prints the tables. A malformed table is one line
'fit_model.py: error: ...' on stderr and exit status 2; nothing is written then.
"""
import argparse
import json
import math
import os
import sys

import numpy as np
from scipy.optimize import least_squares

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import regime_model as rm  # noqa: E402
from script_io import write_text_atomic  # noqa: E402

TERMS = {  # term -> (its parameters, the regimes whose points constrain it)
    "hard_contact": (("alpha_c_hard", "beta_c_hard"), ("inertial",)),
    "hard_fluid": (("alpha_f_hard", "beta_f_hard"), ("viscous",)),
    "quasistatic": (("alpha_qs", "beta_qs"), ("quasistatic",)),
    "soft_contact": (("alpha_c_soft", "beta_c_soft"), ("intermediate", "soft viscous")),
    "soft_fluid": (("alpha_f_soft", "beta_f_soft"), ("intermediate", "soft viscous")),
}
EXPECTED_RATE_EXPONENT = {"viscous": 1.0, "inertial": 2.0, "quasistatic": 0.0, "intermediate": 0.5,
                          "soft viscous": 1.0}
REL_ERR_FLOOR = 1e-4
HIGH_RATE_RANGE = (0.03, 0.3)  # the rates of the model-free exponent above phi_c (intermediate / soft viscous)


class Data:
    """The steady state points with positive pressure, as arrays, with relative errors for the log fits."""

    def __init__(self, table, use_fluid, notes):
        self.table = table
        P, P_err = rm.column(table, "pressure"), rm.column(table, "pressure_err")
        self.P_rows = np.isfinite(P) & (P > 0)
        self.phi, self.rate, self.eta = table["phi"], table["gammadot_hat"], table["eta_hat"]
        self.P, self.P_rel = P, relative_errors(P, P_err, self.P_rows, "pressure", notes)
        Pf = rm.column(table, "pressure_fluid")
        self.Pf_rows = (np.isfinite(Pf) & (Pf > 0) & self.P_rows) if use_fluid else np.zeros_like(self.P_rows)
        self.Pf = Pf
        self.Pf_rel = relative_errors(Pf, rm.column(table, "pressure_fluid_err"), self.Pf_rows, "pressure_fluid",
                                      notes) if np.any(self.Pf_rows) else np.ones_like(Pf)

    def resampled(self, rows):
        out = object.__new__(Data)
        out.__dict__ = {k: (v[rows] if isinstance(v, np.ndarray) else v) for k, v in self.__dict__.items()}
        return out


def relative_errors(value, err, rows, name, notes):
    """err/value where valid; missing or non-positive errors take the median of the others (5% if none)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        rel = np.abs(err / value)
    good = rows & np.isfinite(rel) & (rel > 0)
    fill = float(np.median(rel[good])) if np.any(good) else 0.05
    if np.any(rows & ~good):
        notes.append(f"{np.count_nonzero(rows & ~good)} {name} value(s) without an error: given the "
                     f"{'median relative error' if np.any(good) else 'assumed relative error'} {fill:.3g}")
    return np.maximum(np.where(good, rel, fill), REL_ERR_FLOOR)


# ---------------------------------------------------------------------------------------------- pressure fit
def free_parameters(data, params, min_points):
    """Which terms have enough points in their regimes (CM7 with params): (free names, status per term)."""
    regime = rm.classify(data.phi, data.rate, data.eta, params)
    status, free = {}, []
    for term, (names, regimes) in TERMS.items():
        rows = data.P_rows & np.isin(regime, regimes)
        if term == "soft_fluid" and np.any(data.Pf_rows):
            rows &= data.Pf_rows
        n, n_phi = int(np.count_nonzero(rows)), len(np.unique(data.phi[rows]))
        if n >= min_points and n_phi >= 2:
            free += list(names)
            status[term] = {"status": "fitted", "points": n, "phi_values": n_phi}
        else:
            status[term] = {"status": f"not fitted: {n} point(s) at {n_phi} phi in {' / '.join(regimes)} "
                                      f"(need >= {min_points} at >= 2 phi)", "points": n, "phi_values": n_phi}
    if any(t in free for t in ("alpha_c_hard", "alpha_f_hard", "alpha_qs")):
        free.insert(0, "phi_c")
    return free, status, regime


def unpack(theta, free, base):
    p = dict(base)
    for name, x in zip(free, theta):
        p[name] = math.exp(x) if name.startswith("alpha") else x
    return p


def pack(params, free):
    return np.array([math.log(max(params[n], 1e-300)) if n.startswith("alpha") else params[n] for n in free])


def residuals(theta, free, base, data):
    p = unpack(theta, free, base)
    t = rm.pressure_terms(data.phi, data.rate, data.eta, p)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = (np.log(t["P"][data.P_rows]) - np.log(data.P[data.P_rows])) / data.P_rel[data.P_rows]
        rf = (np.log(t["P_fluid"][data.Pf_rows]) - np.log(data.Pf[data.Pf_rows])) / data.Pf_rel[data.Pf_rows]
    out = np.concatenate([r, rf])
    return np.where(np.isfinite(out), out, 1e6)


def phi_brackets(data):
    """The gaps between neighbouring volume fractions, where phi_c may lie without moving a point across it."""
    u = np.unique(data.phi[data.P_rows])
    return [(float(a), float(b)) for a, b in zip(u[:-1], u[1:])]


def fit_in_bracket(data, free, start, bracket):
    lo = [-40.0 if n.startswith("alpha") else -8.0 for n in free]
    hi = [10.0 if n.startswith("alpha") else 8.0 for n in free]
    x0 = pack(start, free)
    if "phi_c" in free:
        k = free.index("phi_c")
        eps = 1e-6 * (bracket[1] - bracket[0])
        lo[k], hi[k] = bracket[0] + eps, bracket[1] - eps
        x0[k] = min(max(x0[k], lo[k]), hi[k]) if bracket[0] < start["phi_c"] < bracket[1] else 0.5 * sum(bracket)
    x0 = np.clip(x0, np.array(lo) + 1e-12, np.array(hi) - 1e-12)
    return least_squares(residuals, x0, args=(free, start, data), bounds=(lo, hi), method="trf", x_scale="jac",
                         max_nfev=200 * (len(free) + 1))


def best_fit(data, free, start, brackets, gap_chi2=None):
    """The least-squares fit over the candidate brackets of phi_c (one fit when phi_c is fixed). gap_chi2, a list,
    receives [lo, hi, chi²] of each bracket's best fit: how sharply the data choose phi_c's gap."""
    if "phi_c" not in free:
        return fit_in_bracket(data, free, start, None), None
    best = None
    for bracket in brackets:
        res = fit_in_bracket(data, free, start, bracket)
        if gap_chi2 is not None:
            gap_chi2.append([bracket[0], bracket[1], 2.0 * res.cost])
        if best is None or res.cost < best[0].cost:
            best = (res, bracket)
    return best


def covariance(res, dof):
    J = res.jac
    cov = np.linalg.pinv(J.T @ J)
    chi2 = 2.0 * res.cost
    red = chi2 / dof if dof > 0 else math.nan
    scale = max(1.0, red) if math.isfinite(red) else 1.0
    return cov * scale, chi2, red, scale


def fit_pressure(data, start, min_points, notes):
    """The pressure model: free terms by regime, phi_c bracket search, re-classified until the free set holds."""
    params = dict(start)
    brackets = phi_brackets(data)
    free, res, bracket = None, None, None
    for _ in range(4):
        free_now, status, regime = free_parameters(data, params, min_points)
        if free_now == free:
            break
        free = free_now
        if not free:
            return {"free": [], "status": status, "params": dict(start), "regime": regime, "res": None,
                    "bracket": None, "gap_chi2": [], "next_best_gap": None, "stderr": {}, "chi2": None, "dof": None,
                    "chi2_reduced": None, "error_scale": None, "residual_counts": residual_counts(data)}
        gap_chi2 = []
        res, bracket = best_fit(data, free, start, brackets, gap_chi2)
        params = unpack(res.x, free, start)
    else:
        notes.append("the regimes of the points did not settle in 4 refits; the last fit is kept")
    for term, (names, _) in TERMS.items():  # the fitted set decides, whatever the last classification says
        if names[0] not in free and status[term]["status"] == "fitted":
            status[term]["status"] = "not fitted: its regime gained points only in the last classification"
    m = res.fun.size
    cov, chi2, red, scale = covariance(res, m - len(free))
    out = {"free": free, "status": status, "params": params, "regime": regime, "res": res, "bracket": bracket,
           "gap_chi2": gap_chi2, "cov": cov, "chi2": chi2, "dof": m - len(free), "chi2_reduced": red,
           "error_scale": scale, "residual_counts": residual_counts(data), "next_best_gap": next_best_gap(gap_chi2)}
    out["stderr"] = parameter_errors(params, free, cov)
    if bracket is not None:
        width = bracket[1] - bracket[0]
        if min(params["phi_c"] - bracket[0], bracket[1] - params["phi_c"]) < 1e-3 * width:
            notes.append(f"phi_c = {params['phi_c']:.5g} sits at the edge of the gap {bracket} between the data's "
                         "volume fractions: its error is a lower bound")
    return out


def residual_counts(data):
    return {"pressure": int(np.count_nonzero(data.P_rows)), "pressure_fluid": int(np.count_nonzero(data.Pf_rows))}


def parameter_errors(params, free, cov):
    errs = {}
    for k, name in enumerate(free):
        s = math.sqrt(max(cov[k, k], 0.0))
        errs[name] = params[name] * s if name.startswith("alpha") else s  # d alpha = alpha d(log alpha)
    return errs


def bootstrap_pressure(data, fit, samples, rng):
    """Refits over state points drawn with replacement: the spread of each free parameter."""
    if not fit["free"] or samples <= 0:
        return {}, 0, 0
    brackets = phi_brackets(data)
    if fit["bracket"] is not None:
        k = brackets.index(fit["bracket"])
        brackets = brackets[max(0, k - 1):k + 2]
    n = data.phi.size
    draws, failed = {name: [] for name in fit["free"]}, 0
    for _ in range(samples):
        sample = data.resampled(rng.integers(0, n, n))
        try:
            res, _ = best_fit(sample, fit["free"], fit["params"], brackets)
        except (ValueError, np.linalg.LinAlgError):
            failed += 1
            continue
        p = unpack(res.x, fit["free"], fit["params"])
        for name in fit["free"]:
            draws[name].append(p[name])
    spread = {name: float(np.std(v, ddof=1)) for name, v in draws.items() if len(v) > 1}
    return spread, samples - failed, failed


def next_best_gap(gap_chi2):
    """Of best_fit's [lo, hi, chi²] per gap, the gap with the second-lowest chi² and how much higher it is
    (chi²_next / chi²_best - 1); None when phi_c was not fitted or had one gap."""
    gaps = sorted(gap_chi2, key=lambda g: g[2])
    if len(gaps) < 2 or not gaps[0][2] > 0:
        return None
    return {"gap": gaps[1][:2], "chi2_excess": gaps[1][2] / gaps[0][2] - 1.0}


# ------------------------------------------------------------------------------------------------------ mu(K)
def mu_data(table, max_rate, notes):
    """(mu, mu_err, I_V, I_I) of the points with gammadot_hat <= max_rate, from the table or sigma/P."""
    sigma, P = rm.column(table, "sigma_xy"), rm.column(table, "pressure")
    eta, rate = table["eta_hat"], table["gammadot_hat"]
    with np.errstate(divide="ignore", invalid="ignore"):
        mu = np.where(np.isfinite(rm.column(table, "mu")), rm.column(table, "mu"), sigma / P)
        iv = np.where(np.isfinite(rm.column(table, "I_V")), rm.column(table, "I_V"), eta * rate / P)
        ii = np.where(np.isfinite(rm.column(table, "I_I")), rm.column(table, "I_I"), rate / np.sqrt(P))
        derived = np.hypot(rm.column(table, "sigma_xy_err") / sigma, rm.column(table, "pressure_err") / P) * mu
    err = np.where(np.isfinite(rm.column(table, "mu_err")), rm.column(table, "mu_err"), derived)
    rows = np.isfinite(mu) & (mu > 0) & np.isfinite(iv) & (iv >= 0) & np.isfinite(ii) & (rate <= max_rate)
    good = rows & np.isfinite(err) & (err > 0)
    if np.any(rows & ~good):
        fill = float(np.median(err[good] / mu[good])) if np.any(good) else 0.05
        notes.append(f"{np.count_nonzero(rows & ~good)} mu value(s) without an error: given {fill:.3g} relative")
        err = np.where(good, err, fill * mu)
    return mu[rows], np.maximum(err[rows], REL_ERR_FLOOR * mu[rows]), iv[rows], ii[rows]


def mu_residuals(theta, mu, err, iv, ii):
    p = {"mu_1": theta[0], "mu_a": theta[1], "mu_b": theta[2], "alpha_k": theta[3]}
    return (rm.stress_ratio(rm.combined_number(iv, ii, p["alpha_k"]), p) - mu) / err


def fit_mu(table, max_rate, min_points, samples, rng, notes):
    mu, err, iv, ii = mu_data(table, max_rate, notes)
    if mu.size < max(min_points, 6):
        return {"status": f"not fitted: {mu.size} point(s) with mu, I_V, I_I at gammadot_hat <= {max_rate:g} "
                          f"(need >= {max(min_points, 6)})", "points": int(mu.size)}
    x0 = np.array([rm.TABLE1[n] for n in rm.MU_PARAMETERS])
    # mu(K) must rise with K (a friction law: more agitation, more friction, docs/model.md CM5), so the coefficients of
    # K^1/2 and K are kept non-negative; unbounded, sparse data at low K let a negative mu_b pull mu(K) below zero at
    # the high rates the fit leaves out, and the model's sigma_xy = mu P with it.
    bounds = ([0.0, 0.0, 0.0, 0.0], [5.0, 20.0, 20.0, 50.0])
    res = least_squares(mu_residuals, x0, args=(mu, err, iv, ii), bounds=bounds, x_scale="jac")
    cov, chi2, red, scale = covariance(res, mu.size - 4)
    values = dict(zip(rm.MU_PARAMETERS, map(float, res.x)))
    stderr = {n: math.sqrt(max(cov[k, k], 0.0)) for k, n in enumerate(rm.MU_PARAMETERS)}
    draws = []
    for _ in range(samples):
        s = rng.integers(0, mu.size, mu.size)
        try:
            draws.append(least_squares(mu_residuals, res.x, args=(mu[s], err[s], iv[s], ii[s]), bounds=bounds,
                                       x_scale="jac").x)
        except ValueError:
            pass
    boot = {n: float(np.std([d[k] for d in draws], ddof=1)) for k, n in enumerate(rm.MU_PARAMETERS)} \
        if len(draws) > 1 else {}
    return {"status": "fitted", "points": int(mu.size), "values": values, "stderr": stderr,
            "bootstrap_stderr": boot, "chi2": chi2, "dof": int(mu.size - 4), "chi2_reduced": red,
            "error_scale": scale}


# ------------------------------------------------------------------------------ exponents and phi_c routes
def weighted_line(x, y, sy):
    """y = a + b x by weighted least squares: (b, stderr b, a, stderr a, chi2_red), errors scaled when > 1."""
    w = 1.0 / sy ** 2
    A = np.vstack([np.ones_like(x), x]).T
    cov = np.linalg.inv(A.T @ (A * w[:, None]))
    coef = cov @ (A.T @ (w * y))
    dof = x.size - 2
    red = float(np.sum(w * (y - A @ coef) ** 2) / dof) if dof > 0 else math.nan
    cov = cov * (max(1.0, red) if math.isfinite(red) else 1.0)
    return float(coef[1]), math.sqrt(cov[1, 1]), float(coef[0]), math.sqrt(cov[0, 0]), red


DIVERGENCE_SETS = {  # name -> (term that must carry P, scaled pressure, side, parameter it estimates)
    "viscous": ("hard_fluid", "P/(eta_hat gammadot_hat)", "below", "beta_f_hard"),
    "inertial": ("hard_contact", "P/gammadot_hat^2", "below", "beta_c_hard"),
    "quasistatic": ("quasistatic", "P", "above", "beta_qs"),
}


def scaled_pressures(data):
    """The pressure of each set of Fig. 7 scaled by its regime's rate law: viscous P/(eta_hat gammadot_hat),
    inertial P/gammadot_hat^2, quasistatic P."""
    return {"viscous": data.P / (data.eta * data.rate), "inertial": data.P / data.rate ** 2, "quasistatic": data.P}


def divergence_sets(data, params, purity, hard_rate):
    """The points of each set of Fig. 7 (see DIVERGENCE_SETS) as (phi, scaled P, relative error): hard particles
    (gammadot_hat <= hard_rate) only, since a soft point's P carries the soft terms' share whatever the purity."""
    terms = rm.pressure_terms(data.phi, data.rate, data.eta, params)
    shares = rm.term_shares(terms)
    regime = rm.classify(data.phi, data.rate, data.eta, params, terms)
    scaled = scaled_pressures(data)
    sets = {}
    for name, (term, _, _, _) in DIVERGENCE_SETS.items():
        with np.errstate(invalid="ignore"):
            rows = (data.P_rows & (regime == name) & (shares[term] >= purity) & (data.rate <= hard_rate)
                    & np.isfinite(scaled[name]))
        sets[name] = (data.phi[rows], scaled[name][rows], data.P_rel[rows])
    return sets


def divergence_exponents(sets, phi_c, min_points):
    out = {}
    for name, (phi, y, rel) in sets.items():
        term, label, side, parameter = DIVERGENCE_SETS[name]
        d = (phi_c - phi) if side == "below" else (phi - phi_c)
        ok = d > 0
        entry = {"scaled_pressure": label, "against": "phi_c - phi" if side == "below" else "phi - phi_c",
                 "estimates": parameter, "points": int(np.count_nonzero(ok)),
                 "phi_values": len(np.unique(phi[ok]))}
        if entry["points"] >= max(3, min_points - 1) and entry["phi_values"] >= 2:
            b, sb, a, sa, red = weighted_line(np.log(d[ok]), np.log(y[ok]), rel[ok])
            entry.update({"status": "fitted", "exponent": b, "stderr": sb, "prefactor": math.exp(a),
                          "prefactor_stderr": math.exp(a) * sa, "chi2_reduced": red})
        else:
            entry["status"] = (f"not fitted: {entry['points']} point(s) at {entry['phi_values']} phi with "
                               f"{term} >= the purity share of P (need >= {max(3, min_points - 1)} at >= 2 phi)")
        out[name] = entry
    return out


def joint_divergence(used, sides, bounds, phi_c0):
    """The sets of Fig. 7 fitted together, log y = log A_s + beta_s log|phi - phi_c|, phi_c shared and bounded by
    bounds; used maps a set name to (phi, y, rel), sides a name to "below" or "above"."""
    names = list(used)
    lo, hi = bounds

    def distance(x, n, phi):
        return (x - phi) if sides[n] == "below" else (phi - x)

    def resid(x):
        return np.concatenate([(x[1 + 2 * k] + x[2 + 2 * k] * np.log(distance(x[0], n, used[n][0])) - np.log(used[n][1]))
                               / used[n][2] for k, n in enumerate(names)])

    x0 = [min(max(phi_c0, lo + 1e-4 * (hi - lo)), hi - 1e-4 * (hi - lo))]
    for n in names:  # a line at the start phi_c for each set
        phi, y, rel = used[n]
        b, _, a, _, _ = weighted_line(np.log(distance(x0[0], n, phi)), np.log(y), rel)
        x0 += [a, b]
    res = least_squares(resid, x0, bounds=([lo] + [-np.inf] * (2 * len(names)), [hi] + [np.inf] * (2 * len(names))),
                        x_scale="jac")
    cov, chi2, red, _ = covariance(res, res.fun.size - res.x.size)
    entry = {"status": "fitted", "value": float(res.x[0]), "stderr": math.sqrt(max(cov[0, 0], 0.0)),
             "sets": names, "bounds": [lo, hi], "chi2": chi2, "chi2_reduced": red,
             "points": {n: int(used[n][0].size) for n in names},
             "exponents": {n: float(res.x[2 + 2 * k]) for k, n in enumerate(names)},
             "prefactors": {n: float(math.exp(res.x[1 + 2 * k])) for k, n in enumerate(names)},
             "exponent_stderr": {n: math.sqrt(max(cov[2 + 2 * k, 2 + 2 * k], 0.0)) for k, n in enumerate(names)}}
    if min(res.x[0] - lo, hi - res.x[0]) < 1e-3 * (hi - lo):
        entry["note"] = "at the edge of the allowed range: the error is a lower bound"
    return entry


def usable_sets(sets, min_points):
    return {n: s for n, s in sets.items() if s[0].size >= max(3, min_points - 1) and len(np.unique(s[0])) >= 2}


def phi_c_from_model_classes(sets, phi_c0, min_points):
    """The model-classified sets of divergence_sets fitted together (the purity rule picks their points, so this
    route moves with the refit model; route (b) below does not)."""
    used = usable_sets(sets, min_points)
    sides = {n: DIVERGENCE_SETS[n][2] for n in used}
    if len(used) < 2 or "below" not in sides.values():
        return {"status": f"not fitted: {len(used)} usable set(s) of Fig. 7 (need 2, one below phi_c)"}
    below = [s[0].max() for n, s in used.items() if sides[n] == "below"]
    above = [s[0].min() for n, s in used.items() if sides[n] == "above"]
    lo = max(below) + 1e-6
    hi = (min(above) - 1e-6) if above else lo + 0.1
    if not lo < hi:
        return {"status": f"not fitted: the sets overlap in phi ({max(below)} >= {min(above)})"}
    return joint_divergence(used, sides, (lo, hi), phi_c0)


FIXED_ST_BRANCHES = {  # branch -> (its St, its set below phi_c, its set above)
    "viscous": (0.1, "viscous", "quasistatic_St_0.1"),
    "inertial": (10.0, "inertial", "quasistatic_St_10"),
}
FIXED_ST_SETS = {  # name -> (branch; scaled pressure; side of phi_c; parameter it estimates)
    "viscous": ("viscous", "P/(eta_hat gammadot_hat)", "below", "beta_f_hard"),
    "quasistatic_St_0.1": ("viscous", "P", "above", "beta_qs"),
    "inertial": ("inertial", "P/gammadot_hat^2", "below", "beta_c_hard"),
    "quasistatic_St_10": ("inertial", "P", "above", "beta_qs"),
}


def fixed_st_rows(data, hard_rate):
    """Per branch of FIXED_ST_BRANCHES: its hardest rows (regime_model.hardest_at_st: at its St, gammadot_hat <=
    hard_rate, the smallest rate of each phi) with a positive pressure."""
    valid = data.P_rows & np.isfinite(data.P)
    return {branch: rm.hardest_at_st(data.phi, data.rate, data.eta, st0, hard_rate, valid)
            for branch, (st0, _, _) in FIXED_ST_BRANCHES.items()}


def fixed_st_scaled(data, name):
    """The scaled pressure of a set of FIXED_ST_SETS (scaled_pressures: below phi_c by its regime's rate law,
    above it P itself)."""
    branch, _, side, _ = FIXED_ST_SETS[name]
    return scaled_pressures(data)[branch if side == "below" else "quasistatic"]


def fixed_st_jump(data, mask, y):
    """The gap between neighbouring volume fractions of one fixed-St series where its scaled pressure (the geometric
    mean per phi) jumps the most: there the rate-independent (quasistatic) pressure appears. Above phi_c the scaled
    pressure of a rate-independent P goes as 1/gammadot_hat^2 (St fixed), so a harder row at the larger phi of a gap
    inflates that gap's ratio by the square of the rate ratio: 4x for the 2x between sets in the study, against the
    400x of the jam at phi_c. Returns (lo, hi, ratio) or None."""
    phis = np.unique(data.phi[mask])
    means = [np.mean(np.log(y[mask & (data.phi == p)])) for p in phis]
    best = None
    for k in range(len(phis) - 1):
        ratio = math.exp(means[k + 1] - means[k])
        if best is None or ratio > best[2]:
            best = (float(phis[k]), float(phis[k + 1]), ratio)
    return best


def phi_c_from_fixed_st(data, branch, hard_rate, min_points, phi_c0):
    """Route (b), the paper's Fig. 7, for one branch (viscous: St = 0.1; inertial: St = 10): its hardest rows below
    phi_c (scaled pressure) and above it (P, quasistatic) fitted together as power laws of |phi - phi_c| with one
    phi_c of its own, no model deciding which rows enter. Each branch has its own phi_c: in rheodem the viscous flow
    jams about 0.01 below the inertial one (docs/validation.md), so one phi_c for both would put one branch's
    flowing rows among the other's quasistatic ones. Which side a row is on is taken from the data: phi_c lies in
    the gap where the series' scaled pressure jumps the most (fixed_st_jump). The least chi^2 over all gaps is not
    used: a free phi_c next to a row on the diverging side absorbs that row's residual, so the gap just above phi_c
    always wins."""
    st0, below, above = FIXED_ST_BRANCHES[branch]
    mask = fixed_st_rows(data, hard_rate)[branch]
    y_below = fixed_st_scaled(data, below)
    jump = fixed_st_jump(data, mask, y_below)
    if jump is None:
        return {"status": f"not fitted: the St = {st0:g} series has no hard rows (gammadot_hat <= {hard_rate:g}) at "
                          f">= 2 phi", "St": st0}
    lo, hi, ratio = jump
    sets = {}
    for name in (below, above):
        m = mask & ((data.phi <= lo) if FIXED_ST_SETS[name][2] == "below" else (data.phi >= hi))
        sets[name] = (data.phi[m], fixed_st_scaled(data, name)[m], data.P_rel[m])
    used = usable_sets(sets, min_points)
    if len(used) < 2:
        return {"status": f"not fitted: the St = {st0:g} series, with phi_c in ({lo:g}, {hi:g}), has hard rows for "
                          f"{len(used)} side(s) (need both, each >= {max(3, min_points - 1)} rows at >= 2 phi)",
                "St": st0, "gap": [lo, hi]}
    eps = 1e-6 * (hi - lo)
    entry = joint_divergence(used, {n: FIXED_ST_SETS[n][2] for n in used}, (lo + eps, hi - eps), phi_c0)
    entry.update({"St": st0, "hard_rate": hard_rate, "gap": [lo, hi], "jump_ratio": ratio,
                  "rows": {n: [{"phi": float(p), "scaled_pressure": float(v)} for p, v in zip(used[n][0], used[n][1])]
                           for n in used}})
    return entry


def fixed_st_divergence(data, phi_cs, hard_rate, min_points):
    """The Fig. 7 slopes at fixed St (see FIXED_ST_SETS): log-log slope of the scaled pressure against |phi - phi_c|
    over each set's hardest rows on its side of its branch's phi_c (phi_cs: branch -> (phi_c, error or None, where
    it comes from)), at phi_c and at phi_c -+ its error. Rows closer to phi_c than twice its error are left out:
    their distance from phi_c, the abscissa, is not known to a factor 2."""
    rows_of = fixed_st_rows(data, hard_rate)
    out = {}
    for name, (branch, label, side, parameter) in FIXED_ST_SETS.items():
        st0 = FIXED_ST_BRANCHES[branch][0]
        phi_c, phi_c_err, phi_c_from = phi_cs[branch]
        margin = 2.0 * phi_c_err if phi_c_err and math.isfinite(phi_c_err) else 0.0
        sign = 1.0 if side == "below" else -1.0  # distance = sign (phi_c - phi)
        rows = rows_of[branch] & (sign * (phi_c - data.phi) > margin)
        scaled = fixed_st_scaled(data, name)
        entry = {"St": st0, "branch": branch, "scaled_pressure": label,
                 "against": "phi_c - phi" if side == "below" else "phi - phi_c", "estimates": parameter,
                 "phi_c": phi_c, "phi_c_from": phi_c_from, "phi_c_margin": margin,
                 "points": int(np.count_nonzero(rows)),
                 "phi_values": len(np.unique(data.phi[rows]))}
        if entry["points"] < max(3, min_points - 1) or entry["phi_values"] < 2:
            entry["status"] = (f"not fitted: {entry['points']} hard point(s) at St = {st0:g} at {entry['phi_values']} "
                               f"phi {side} phi_c (need >= {max(3, min_points - 1)} at >= 2 phi)")
            out[name] = entry
            continue
        x, y, rel = data.phi[rows], scaled[rows], data.P_rel[rows]
        b, sb, a, sa, red = weighted_line(np.log(sign * (phi_c - x)), np.log(y), rel)
        entry.update({"status": "fitted", "exponent": b, "stderr": sb, "prefactor": math.exp(a),
                      "prefactor_stderr": math.exp(a) * sa, "chi2_reduced": red,
                      "phi_range": [float(x.min()), float(x.max())]})
        if margin > 0:
            for key, shift in (("exponent_at_phi_c_minus_err", -phi_c_err), ("exponent_at_phi_c_plus_err", phi_c_err)):
                entry[key] = weighted_line(np.log(sign * (phi_c + shift - x)), np.log(y), rel)[0]
        out[name] = entry
    return out


def series_keys(table, rows):
    return [(float(a), float(b)) for a, b in zip(table["phi"][rows], table["eta_hat"][rows])]


def common_slope(x, y, sy, groups):
    """One slope, one intercept per group, by weighted least squares: (slope, stderr, points, groups)."""
    keys = sorted(set(groups))
    A = np.zeros((x.size, 1 + len(keys)))
    A[:, 0] = x
    for i, g in enumerate(groups):
        A[i, 1 + keys.index(g)] = 1.0
    w = 1.0 / sy ** 2
    cov = np.linalg.pinv(A.T @ (A * w[:, None]))
    coef = cov @ (A.T @ (w * y))
    dof = x.size - A.shape[1]
    red = float(np.sum(w * (y - A @ coef) ** 2) / dof) if dof > 0 else math.nan
    scale = max(1.0, red) if math.isfinite(red) else 1.0
    return float(coef[0]), math.sqrt(cov[0, 0] * scale), dof, red


def sigma_arrays(table, notes):
    sigma = rm.column(table, "sigma_xy")
    rows = np.isfinite(sigma) & (sigma > 0)
    rel = relative_errors(sigma, rm.column(table, "sigma_xy_err"), rows, "sigma_xy", notes) if np.any(rows) \
        else np.ones_like(sigma)
    return sigma, rows, rel


def groups_of_two_or_more(idx, groups):
    """The rows (idx) and their group keys, keeping only groups of >= 2 rows: a lone row carries no slope."""
    counts = {g: groups.count(g) for g in set(groups)}
    keep = [counts[g] >= 2 for g in groups]
    return (np.asarray(idx, dtype=int)[np.array(keep, dtype=bool)] if keep else np.array([], dtype=int),
            [g for g, k in zip(groups, keep) if k])


def rate_exponents(table, regime, sigma, rows, rel):
    """Route 5: the log-log slope of sigma_xy against gammadot_hat over each regime's points."""
    out = {}
    for name in rm.REGIMES:
        sel = rows & (regime == name)
        idx, groups = groups_of_two_or_more(np.flatnonzero(sel), series_keys(table, sel))
        entry = {"expected": EXPECTED_RATE_EXPONENT[name], "points": int(idx.size), "series": len(set(groups))}
        if idx.size - entry["series"] >= 2:
            s, ss, dof, red = common_slope(np.log(table["gammadot_hat"][idx]), np.log(sigma[idx]), rel[idx], groups)
            entry.update({"status": "fitted", "exponent": s, "stderr": ss, "chi2_reduced": red})
        else:
            entry["status"] = f"not fitted: {idx.size} point(s) in series of >= 2 rates in this regime"
        out[name] = entry
    return out


def high_rate_exponents(table, sigma, rows, rel, phi_c, rate_range):
    """Model-free: above phi_c, one common log-log slope of sigma_xy against gammadot_hat per eta_hat over the rates
    in rate_range (one intercept per phi): the paper's intermediate regime (0.5) at small eta_hat, soft viscous (1)
    at large; the model's classes do not enter."""
    lo, hi = rate_range
    sel = rows & (table["phi"] > phi_c) & (table["gammadot_hat"] >= lo * (1 - 1e-9)) & \
        (table["gammadot_hat"] <= hi * (1 + 1e-9))
    out = []
    for eta in sorted({float(e) for e in table["eta_hat"][sel]}):
        idx = np.flatnonzero(sel & (table["eta_hat"] == eta))
        idx, groups = groups_of_two_or_more(idx, [float(p) for p in table["phi"][idx]])
        entry = {"eta_hat": eta, "phi": sorted(set(groups)), "points": int(idx.size),
                 "rates": sorted({float(r) for r in table["gammadot_hat"][idx]})}
        if idx.size - len(set(groups)) >= 1:
            slope, err, dof, red = common_slope(np.log(table["gammadot_hat"][idx]), np.log(sigma[idx]), rel[idx],
                                                groups)
            entry.update({"status": "fitted", "exponent": slope, "stderr": err, "chi2_reduced": red})
        else:
            entry["status"] = "not fitted: no phi above phi_c with two rates in the range"
        out.append(entry)
    return {"phi_c": phi_c, "rate_range": [lo, hi], "series": out}


def phi_c_from_plateau(table, sigma, rows, rel, n_rates, threshold):
    """Route (a): per phi, the slope of sigma_xy over the smallest n_rates rates of each series; phi_c lies below
    the lowest phi from which on every slope is under threshold."""
    slopes = []
    for phi in np.unique(table["phi"][rows]):
        sel_all = rows & (table["phi"] == phi)
        pick = np.zeros_like(sel_all)
        for eta in np.unique(table["eta_hat"][sel_all]):
            s = np.flatnonzero(sel_all & (table["eta_hat"] == eta))
            rates = np.unique(table["gammadot_hat"][s])[:n_rates]
            pick[s[np.isin(table["gammadot_hat"][s], rates)]] = True
        groups = series_keys(table, pick)
        if np.count_nonzero(pick) - len(set(groups)) < 1:
            continue
        s, ss, _, _ = common_slope(np.log(table["gammadot_hat"][pick]), np.log(sigma[pick]), rel[pick], groups)
        slopes.append((float(phi), s, ss))
    entry = {"slopes": [{"phi": p, "slope": s, "stderr": e} for p, s, e in slopes], "threshold": threshold,
             "rates_per_series": n_rates}
    if len(slopes) < 2:
        entry["status"] = f"not fitted: low-rate slopes at {len(slopes)} phi (need >= 2)"
        return entry
    flat = [s < threshold for _, s, _ in slopes]
    first = next((k for k in range(len(flat)) if all(flat[k:])), None)
    if first is None:
        entry["status"] = "not fitted: sigma_xy scales with the rate at every phi (no plateau: phi_c above the data)"
    elif first == 0:
        entry["status"] = "not fitted: sigma_xy is rate independent already at the lowest phi (phi_c below the data)"
    else:
        a, b = slopes[first - 1][0], slopes[first][0]
        entry.update({"status": "fitted", "value": 0.5 * (a + b), "stderr": (b - a) / math.sqrt(12.0),
                      "bracket": [a, b]})
    return entry


def phi_c_from_xi(table, hard_rate):
    """Route (c): the largest jump of the mean log xi between neighbouring volume fractions of one series (one
    eta_hat and St: a soft and a hard set at the same St must not be interleaved), over the hard series
    (gammadot_hat <= hard_rate: softness smears the jump, as the divergence sets) with xi at >= 2 phi; the error is
    that of a jump anywhere in the bracket, (b - a)/sqrt(12)."""
    xi = rm.column(table, "xi")
    rows = np.isfinite(xi) & (xi > 0) & (table["gammadot_hat"] <= hard_rate)
    st = np.round(table["gammadot_hat"] / table["eta_hat"], 9)
    eta = np.round(table["eta_hat"], 12)
    best, series = None, []
    for key in sorted({(float(e), float(s_)) for e, s_ in zip(eta[rows], st[rows])}):
        in_series = rows & (eta == key[0]) & (st == key[1])
        phis = np.unique(table["phi"][in_series])
        if phis.size < 2:
            continue
        means = np.array([np.mean(np.log(xi[in_series & (table["phi"] == p)])) for p in phis])
        k = int(np.argmax(np.diff(means)))
        jump = {"eta_hat": key[0], "St": key[1], "bracket": [float(phis[k]), float(phis[k + 1])],
                "jump_ratio": float(math.exp(means[k + 1] - means[k])),
                "xi_by_phi": [{"phi": float(p), "xi": float(math.exp(m))} for p, m in zip(phis, means)]}
        series.append(jump)
        if best is None or jump["jump_ratio"] > best["jump_ratio"]:
            best = jump
    if best is None:
        return {"status": f"not fitted: no hard series (eta_hat, St; gammadot_hat <= {hard_rate:g}) has xi at >= 2 phi"}
    a, b = best["bracket"]
    return {"status": "fitted", "value": 0.5 * (a + b), "stderr": (b - a) / math.sqrt(12.0), "bracket": [a, b],
            "jump_ratio": best["jump_ratio"], "series": {"eta_hat": best["eta_hat"], "St": best["St"]},
            "xi_by_series": series}


def viscous_reference(table, hard_rate, st0=0.1):
    """The hard (gammadot_hat <= hard_rate) rows at St = st0 below Boyer et al.'s phi_m, beside their experimental
    fit (regime_model.BOYER): P/(eta_f gammadot) against 1/J(phi); mu against mu(J) at the same phi and at the
    measured I_V; phi against phi(J) at the measured I_V."""
    P, P_err = rm.column(table, "pressure"), rm.column(table, "pressure_err")
    mu, mu_err, iv = rm.column(table, "mu"), rm.column(table, "mu_err"), rm.column(table, "I_V")
    rate, eta, phi, n_spheres = table["gammadot_hat"], table["eta_hat"], table["phi"], rm.column(table, "N")
    rows = (np.isfinite(P) & (P > 0) & np.isfinite(mu) & np.isfinite(iv) & (iv > 0) & (rate <= hard_rate)
            & rm.at_st(rate, eta, st0) & (phi < rm.BOYER["phi_m"]))
    out = []
    for i in np.flatnonzero(rows)[np.lexsort((n_spheres[rows], phi[rows]))]:
        j = float(rm.boyer_viscous_number(phi[i]))
        scale = eta[i] * rate[i]
        out.append({"phi": phi[i], "eta_hat": eta[i], "gammadot_hat": rate[i], "N": n_spheres[i],
                    "pressure_scaled": P[i] / scale, "pressure_scaled_stderr": P_err[i] / scale,
                    "boyer_pressure_scaled": 1.0 / j, "pressure_ratio": P[i] / scale * j,
                    "mu": mu[i], "mu_stderr": mu_err[i], "boyer_mu_at_phi": float(rm.boyer_mu(j)),
                    "I_V": iv[i], "boyer_mu_at_I_V": float(rm.boyer_mu(iv[i])),
                    "boyer_phi_at_I_V": float(rm.boyer_phi(iv[i]))})
    return {"St": st0, "constants": dict(rm.BOYER), "rows": out}


# ------------------------------------------------------------------------------------------------- output
def clean(x):
    """JSON-safe: nan/inf -> None, numpy scalars -> float."""
    if isinstance(x, dict):
        return {k: clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [clean(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return float(x) if math.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    return x


def fmt(x, digits=4):
    return "" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.{digits}g}"


def parameter_rows(result):
    """One row per model parameter: name, Table 1, value, stderr, bootstrap stderr, status."""
    pf, mu = result["pressure"], result["mu"]
    rows = []
    for name in rm.PRESSURE_PARAMETERS:
        term = next((t for t, (names, _) in TERMS.items() if name in names), None)
        free = name in pf["free"]
        status = "fitted" if free else (pf["status"][term]["status"] if term else
                                        "not fitted: no free hard or QS term")
        rows.append((name, rm.TABLE1[name], pf["params"][name], pf.get("stderr", {}).get(name),
                     pf.get("bootstrap_stderr", {}).get(name), status))
    for name in rm.MU_PARAMETERS:
        fitted = mu["status"] == "fitted"
        rows.append((name, rm.TABLE1[name], mu["values"][name] if fitted else rm.TABLE1[name],
                     mu["stderr"][name] if fitted else None,
                     mu.get("bootstrap_stderr", {}).get(name) if fitted else None, mu["status"]))
    return rows


def derived_rows(result):
    """Exponents and phi_c routes: quantity, reference value, value, stderr, status."""
    rows = []
    for name, e in result["divergence"].items():
        rows.append((f"divergence exponent, {name}, model-classified points ({e['scaled_pressure']} vs {e['against']})",
                     rm.TABLE1[e["estimates"]], e.get("exponent"), e.get("stderr"), e["status"]))
    for name, e in result["divergence_fixed_st"].items():
        status = e["status"]
        if "exponent_at_phi_c_minus_err" in e:
            status += (f" at phi_c = {e['phi_c']:.4g} ({e['phi_c_from']}), {e['points']} points at "
                       f"{e['phi_values']} phi {e['phi_range'][0]:g}-{e['phi_range'][1]:g}; "
                       f"{e['exponent_at_phi_c_minus_err']:.3g} / "
                       f"{e['exponent_at_phi_c_plus_err']:.3g} at phi_c -/+ its error")
        elif status == "fitted":
            status += f" at phi_c = {e['phi_c']:.4g} ({e['phi_c_from']}), {e['points']} points at {e['phi_values']} phi"
        rows.append((f"divergence exponent at St = {e['St']:g}, {name.split('_St_')[0]} ({e['scaled_pressure']} vs "
                     f"{e['against']})",
                     rm.TABLE1[e["estimates"]], e.get("exponent"), e.get("stderr"), status))
    for name, e in result["rate_exponents"].items():
        rows.append((f"shear-rate exponent of sigma_xy, {name}", e["expected"], e.get("exponent"), e.get("stderr"),
                     e["status"]))
    for name, e in result["phi_c_routes"].items():
        status = e["status"]
        if status == "fitted" and "exponents" in e:
            status += (f" jointly with the exponents " + ", ".join(
                f"{n} {e['exponents'][n]:.3g} ± {e['exponent_stderr'][n]:.2g} ({e['points'][n]} points)"
                for n in e["sets"]) + f"; reduced chi² {e['chi2_reduced']:.3g}")
            if "gap" in e:
                status += (f"; phi_c in ({e['gap'][0]:g}, {e['gap'][1]:g}), where the scaled pressure at St = "
                           f"{e['St']:g} jumps x{e['jump_ratio']:.3g}")
        rows.append((f"phi_c from {name.replace('_', ' ')}", rm.TABLE1["phi_c"], e.get("value"), e.get("stderr"),
                     status))
    return rows


def high_rate_lines(high):
    """model_fit.md's table of the model-free shear-rate exponents above phi_c (none when there is no series)."""
    if not high["series"]:
        return []
    lo, hi = high["rate_range"]
    lines = ["", f"Shear-rate exponent above phi_c = {high['phi_c']:.4g} at gammadot_hat = {lo:g}-{hi:g}, "
                 "model-free (one slope per eta_hat, one intercept per phi; the paper: intermediate 0.5 at small "
                 "eta_hat, soft viscous 1 at large):", "",
             "| eta_hat | exponent | ± | reduced chi² | phi | points |", "|---|---|---|---|---|---|"]
    for e in high["series"]:
        lines.append(f"| {fmt(e['eta_hat'])} | {fmt(e.get('exponent'))} | {fmt(e.get('stderr'), 2)} | "
                     f"{fmt(e.get('chi2_reduced'), 3)} | {', '.join(fmt(p) for p in e['phi'])} | {e['points']} |"
                     if e["status"] == "fitted" else f"| {fmt(e['eta_hat'])} | | | | | {e['status']} |")
    return lines


def viscous_reference_lines(ref):
    """model_fit.md's table of the viscous branch beside Boyer et al.'s law (none when no row qualifies)."""
    if not ref["rows"]:
        return []
    b = ref["constants"]
    lines = ["", f"Viscous branch (hard rows at St = {ref['St']:g}) against the experiments of Boyer et al. (2011): "
                 f"J = ((phi_m - phi)/phi)^2, P/(eta_f gammadot) = 1/J, mu(J) = {b['mu_1']:g} + "
                 f"({b['mu_2']:g} - {b['mu_1']:g})/(1 + {b['J_0']:g}/J) + J + 2.5 phi_m J^1/2, "
                 f"phi(J) = phi_m/(1 + J^1/2), phi_m = {b['phi_m']:g}.", "",
             "| phi | eta_hat | N | P/(eta_f gammadot) | ± | Boyer 1/J(phi) | ratio | mu | ± | Boyer mu(J(phi)) | "
             "I_V | Boyer mu(I_V) | Boyer phi(I_V) |", "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in ref["rows"]:
        lines.append(f"| {fmt(r['phi'])} | {fmt(r['eta_hat'])} | {fmt(r['N'])} | {fmt(r['pressure_scaled'])} | "
                     f"{fmt(r['pressure_scaled_stderr'], 2)} | {fmt(r['boyer_pressure_scaled'])} | "
                     f"{fmt(r['pressure_ratio'], 3)} | {fmt(r['mu'])} | {fmt(r['mu_stderr'], 2)} | "
                     f"{fmt(r['boyer_mu_at_phi'])} | {fmt(r['I_V'])} | {fmt(r['boyer_mu_at_I_V'])} | "
                     f"{fmt(r['boyer_phi_at_I_V'])} |")
    return lines


def gap_margin_text(nxt):
    return "" if nxt is None else (f" (the next best gap, ({nxt['gap'][0]:g}, {nxt['gap'][1]:g}), has a chi² "
                                   f"{100 * nxt['chi2_excess']:.3g}% higher)")


def markdown(result):
    lines = [f"# Model fit of {result['source']}", "",
             f"{result['rows']} rows, {result['excluded_unsteady']} left out as unsteady "
             f"(steady_realisations == 0), {result['pressure']['residual_counts']['pressure']} with a pressure, "
             f"{result['pressure']['residual_counts']['pressure_fluid']} with a fluid pressure.", "",
             "| parameter | Table 1 | fit | ± (covariance) | ± (bootstrap) | status |", "|---|---|---|---|---|---|"]
    for name, t1, v, e, b, s in parameter_rows(result):
        lines.append(f"| {name} | {fmt(t1)} | {fmt(v)} | {fmt(e, 2)} | {fmt(b, 2)} | {s} |")
    pf = result["pressure"]
    if pf.get("chi2") is not None:
        lines += ["", f"Pressure fit: chi² = {fmt(pf['chi2'])} for {pf['dof']} degrees of freedom (reduced "
                      f"{fmt(pf['chi2_reduced'])}; covariance errors multiplied by "
                      f"{fmt(math.sqrt(pf['error_scale']))}, the square root of max(1, reduced chi²)); "
                      f"phi_c searched in the gap {pf.get('bracket')}{gap_margin_text(pf.get('next_best_gap'))}."]
    lines += ["", "| quantity | reference | value | ± | status |", "|---|---|---|---|---|"]
    for q, ref, v, e, s in derived_rows(result):
        lines.append(f"| {q} | {fmt(ref)} | {fmt(v)} | {fmt(e, 2)} | {s} |")
    lines += high_rate_lines(result["high_rate_exponents"]) + viscous_reference_lines(result["viscous_reference"])
    if result["notes"]:
        lines += ["", "Notes:"] + [f"- {n}" for n in result["notes"]]
    return "\n".join(lines) + "\n"


def csv_text(result):
    out = ["quantity,reference,value,stderr,bootstrap_stderr,status"]
    for name, t1, v, e, b, s in parameter_rows(result):
        out.append(",".join([name, repr(t1), repr(v), fmt(e, 6), fmt(b, 6), '"' + s + '"']))
    for q, ref, v, e, s in derived_rows(result):
        out.append(",".join(['"' + q + '"', repr(ref), fmt(v, 8), fmt(e, 6), "", '"' + s + '"']))
    return "\n".join(out) + "\n"


def json_document(result):
    pf, mu = result["pressure"], result["mu"]
    parameters = dict(pf["params"])
    if mu["status"] == "fitted":
        parameters.update(mu["values"])
    fit = {name: {"value": v, "stderr": e, "bootstrap_stderr": b, "table1": t1, "status": s}
           for name, t1, v, e, b, s in parameter_rows(result)}
    doc = {"source": result["source"], "rows": result["rows"], "excluded_unsteady": result["excluded_unsteady"],
           "parameters": parameters, "fit": fit,
           "pressure_fit": {k: pf.get(k) for k in ("chi2", "dof", "chi2_reduced", "error_scale", "bracket",
                                                   "next_best_gap", "gap_chi2", "residual_counts")},
           "terms": pf["status"], "regime_points": result["regime_points"],
           "bootstrap": result["bootstrap"], "mu_fit": {k: v for k, v in mu.items()},
           "divergence": result["divergence"], "divergence_fixed_st": result["divergence_fixed_st"],
           "rate_exponents": result["rate_exponents"],
           "phi_c_routes": result["phi_c_routes"], "viscous_reference": result["viscous_reference"],
           "high_rate_exponents": result["high_rate_exponents"],
           "notes": result["notes"]}
    return json.dumps(clean(doc), indent=1, allow_nan=False) + "\n"


# --------------------------------------------------------------------------------------------------- main
def run(args):
    notes = []
    table = rm.read_flow_curve(args.table)
    steady = rm.steady_mask(table)
    if not rm.has_values(table, "steady_realisations"):
        notes.append("no steady_realisations column: every row taken as steady")
    used = rm.subset(table, steady)
    if used["_rows"] == 0:
        raise rm.InputError(f"{args.table}: every row is unsteady (steady_realisations == 0)")
    if not rm.has_values(used, "pressure"):
        raise rm.InputError(f"{args.table}: no 'pressure' values: nothing to fit")
    rng = np.random.default_rng(args.seed)
    data = Data(used, not args.no_fluid, notes)
    pf = fit_pressure(data, rm.TABLE1, args.min_points, notes)
    spread, done, failed = bootstrap_pressure(data, pf, args.bootstrap, rng)
    pf["bootstrap_stderr"] = spread
    params = pf["params"]
    regime = rm.classify(used["phi"], used["gammadot_hat"], used["eta_hat"], params)
    sigma, srows, srel = sigma_arrays(used, notes)
    sets = divergence_sets(data, params, args.purity, args.hard_rate)
    routes = {"model_fit": ({"status": "fitted", "value": params["phi_c"], "stderr": pf["stderr"].get("phi_c")}
                            if "phi_c" in pf["free"] else {"status": "not fitted (no free hard or QS term)"}),
              "plateau": phi_c_from_plateau(used, sigma, srows, srel, args.plateau_rates, args.plateau_slope),
              "pressure_divergence_viscous": phi_c_from_fixed_st(data, "viscous", args.hard_rate, args.min_points,
                                                                 params["phi_c"]),
              "pressure_divergence_inertial": phi_c_from_fixed_st(data, "inertial", args.hard_rate, args.min_points,
                                                                  params["phi_c"]),
              "pressure_divergence_model_classes": phi_c_from_model_classes(sets, params["phi_c"], args.min_points),
              "xi": phi_c_from_xi(used, args.hard_rate) if rm.has_values(used, "xi") else {"status": "not fitted: no xi column"}}
    phi_cs = {}
    for branch in FIXED_ST_BRANCHES:
        route = routes["pressure_divergence_" + branch]
        if args.divergence_phi_c is not None:
            phi_cs[branch] = (args.divergence_phi_c, None, "--divergence-phi-c")
        elif route["status"] == "fitted":
            phi_cs[branch] = (route["value"], route["stderr"], "pressure divergence " + branch)
        else:
            phi_cs[branch] = (params["phi_c"], pf["stderr"].get("phi_c"),
                              "model fit (the pressure divergence " + branch + " is not fitted)")
    # Above phi_c at high rates the flow is inertial or soft: the inertial branch's phi_c, the larger one, bounds it.
    high_rate_phi_c = phi_cs["inertial"][0]
    return {"source": args.table, "rows": table["_rows"],
            "excluded_unsteady": int(np.count_nonzero(~steady)), "pressure": pf,
            "regime_points": {r: int(np.count_nonzero(regime == r)) for r in rm.REGIMES},
            "bootstrap": {"samples": done, "failed": failed, "seed": args.seed},
            "mu": fit_mu(used, args.mu_max_rate, args.min_points, args.bootstrap, rng, notes),
            "divergence": divergence_exponents(sets, params["phi_c"], args.min_points),
            "divergence_fixed_st": fixed_st_divergence(data, phi_cs, args.hard_rate, args.min_points),
            "rate_exponents": rate_exponents(used, regime, sigma, srows, srel),
            "phi_c_routes": routes, "viscous_reference": viscous_reference(used, args.hard_rate),
            "high_rate_exponents": high_rate_exponents(used, sigma, srows, srel, high_rate_phi_c, HIGH_RATE_RANGE),
            "notes": notes}


def print_summary(result, out):
    print(f"fit_model: {result['rows']} rows, {result['excluded_unsteady']} unsteady left out; regimes (refit "
          f"model): " + ", ".join(f"{k} {v}" for k, v in result["regime_points"].items()))
    print(f"{'parameter':<14}{'Table 1':>10}{'fit':>12}{'± cov':>11}{'± boot':>11}  status")
    for name, t1, v, e, b, s in parameter_rows(result):
        print(f"{name:<14}{fmt(t1):>10}{fmt(v):>12}{fmt(e, 2):>11}{fmt(b, 2):>11}  {s}")
    for q, ref, v, e, s in derived_rows(result):
        value = f"{fmt(v)} ± {fmt(e, 2)}" if v is not None else s
        print(f"  {q}: {value} (reference {fmt(ref)})")
    for n in result["notes"]:
        print("note: " + n)
    print(f"wrote {out}/model_fit.json, model_fit.md, model_fit.csv")


def main(argv=None):
    parser = argparse.ArgumentParser(prog="fit_model.py", description=__doc__.split("\n")[0],
                                     epilog="See the module docstring for what is fitted and written.")
    parser.add_argument("table", metavar="FLOW_CURVE.csv")
    parser.add_argument("--out", required=True, metavar="DIR")
    parser.add_argument("--bootstrap", type=int, default=100, help="bootstrap resamples (0: none; default 100)")
    parser.add_argument("--seed", type=int, default=12345)
    parser.add_argument("--min-points", type=int, default=4, help="points a term's regime needs (default 4)")
    parser.add_argument("--purity", type=float, default=0.9, help="share of P for the divergence sets (0.9)")
    parser.add_argument("--hard-rate", type=float, default=1e-3,
                        help="largest gammadot_hat of the divergence sets and the xi route (1e-3)")
    parser.add_argument("--divergence-phi-c", type=float, default=None, metavar="X",
                        help="phi_c of both fixed-St branches' divergence slopes (default: each branch's route (b))")
    parser.add_argument("--plateau-rates", type=int, default=3, help="smallest rates per series (3)")
    parser.add_argument("--plateau-slope", type=float, default=0.5, help="slope below which sigma is flat (0.5)")
    parser.add_argument("--mu-max-rate", type=float, default=0.1, help="largest gammadot_hat in the mu(K) fit")
    parser.add_argument("--no-fluid", action="store_true", help="fit the total pressure only")
    parser.add_argument("--quiet", action="store_true")
    args = parser.parse_args(argv)
    try:
        result = run(args)
    except rm.InputError as e:
        print(f"fit_model.py: error: {e}", file=sys.stderr)
        return 2
    try:
        os.makedirs(args.out, exist_ok=True)
        write_text_atomic(os.path.join(args.out, "model_fit.json"), json_document(result))
        write_text_atomic(os.path.join(args.out, "model_fit.md"), markdown(result))
        write_text_atomic(os.path.join(args.out, "model_fit.csv"), csv_text(result))
    except OSError as e:
        print(f"fit_model.py: error: {args.out}: cannot write: {e}", file=sys.stderr)
        return 1
    if not args.quiet:
        print_summary(result, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
