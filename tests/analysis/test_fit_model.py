#!/usr/bin/python3
"""scripts/fit_model.py against synthetic flow curves made by `rheodem model` from known parameters.

  /usr/bin/python3 tests/analysis/test_fit_model.py RHEODEM FIT_MODEL_PY WORKDIR

  0. C++ and Python agree: `rheodem model` and scripts/regime_model.py give the same P, P_fluid, sigma, mu, K,
     eta_s (relative 1e-12) and regimes on the whole grid;
  1. recovery: 546 state points (13 phi x 3 eta_hat x 14 rates) from parameters unlike Table 1, 2% multiplicative
     noise: every pressure parameter, phi_c and mu(K) parameter within 3 sigma (covariance) of the truth, the
     bootstrap error within a factor 3 of the covariance one, Table 1 itself rejected by the same 3-sigma check;
     phi_c by the plateau, the pressure divergence over the model-classified sets and xi within 3 sigma; the divergence exponents within
     max(3 sigma, 0.05) of the true betas; the rate exponents of the viscous, inertial and quasistatic regimes near
     1, 2 and 0; model_fit.json read back by `rheodem model --params` gives the refit model;
  2. phi_c in another gap (0.575, between 0.57 and 0.58 while Table 1 starts in (0.58, 0.59)): found within 3 sigma;
  3. unsteady rows (steady_realisations = 0, pressures x 10) are left out and counted: same fit as without them;
  4. the fixed-St divergence slopes (Fig. 7) on pure power laws, each branch (St = 0.1, St = 10) with its own
     phi_c: recovered within 3 sigma from the hardest row of each phi alone, softer rows at the same St (inside the
     hard-rate cut) and rows on the other side of phi_c left out, tied hardest rows both kept, a phi with only a
     soft row kept out by the cut; each branch's phi_c from the pressure divergence (route b: the gap from the jump
     of its scaled pressure, one joint fit) within 3 sigma with its two exponents; without one branch's rows above
     phi_c that route is not fitted and its slope says where its phi_c came from; rows within twice a given phi_c
     error of phi_c left out of the standalone slopes; phi_c from xi taken from the hard series' jump, not the soft
     decoys' larger one;
  5. too few points: a regime short of points is reported 'not fitted' and keeps Table 1; a 3-row table fits nothing
     and still exits 0 with a readable model_fit.json;
  6. the viscous branch beside Boyer et al.'s experiments: the right rows, values computed by hand;
  7. the model-free shear-rate exponent above phi_c per eta_hat: known slopes recovered, decoys left out;
  8. malformed tables (missing column, text in a number column, extra field, empty file, repeated column, only
     unsteady rows): exit 2, one line 'fit_model.py: error: ...' naming the file, no traceback, nothing written.
Prints the recovered-vs-true table. Exit status 1 with a list of failures otherwise.
"""
import csv
import importlib.util
import json
import math
import os
import shutil
import subprocess
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.join(HERE, "..", "..", "scripts"))
import regime_model as rm  # noqa: E402
import synthetic_flow_curve as syn  # noqa: E402

PYTHON = "/usr/bin/python3"
TRUE = dict(rm.TABLE1)
TRUE.update(phi_c=0.5835, alpha_c_hard=0.03, beta_c_hard=-1.8, alpha_f_hard=0.05, beta_f_hard=-2.2, alpha_qs=0.3,
            beta_qs=0.7, alpha_c_soft=0.12, beta_c_soft=0.05, alpha_f_soft=0.4, beta_f_soft=0.1,
            mu_1=0.35, mu_a=1.0, mu_b=0.7, alpha_k=0.4)
NOISE = 0.02

failures = []


def fail(msg):
    failures.append(msg)
    print("FAIL: " + msg)


def fit(table, out, *extra, bootstrap=30):
    return subprocess.run([PYTHON, SCRIPT, table, "--out", out, "--bootstrap", str(bootstrap), "--quiet", *extra],
                          capture_output=True, text=True, timeout=600)


def load_fit(out):
    with open(os.path.join(out, "model_fit.json")) as f:
        return json.load(f)


def check_ok(r, what):
    if r.returncode != 0:
        fail(f"{what}: exit {r.returncode}\nstdout:\n{r.stdout}\nstderr:\n{r.stderr}")
        return False
    return True


def within(value, truth, err, k=3.0):
    return value is not None and err is not None and err > 0 and abs(value - truth) <= k * err


# ------------------------------------------------------------------------------------------------------ cases
def case_cpp_python_agree():
    rows = syn.model_rows(RHEODEM, WORK, "agree", TRUE)
    col = lambda c: np.array([float(r[c]) for r in rows])  # noqa: E731
    m = rm.predict(col("phi"), col("gammadot_hat"), col("eta_hat"), TRUE)
    for cpp, py in (("P_hat", "P"), ("P_hat_fluid", "P_fluid"), ("sigma_xy_hat", "sigma_xy"), ("mu", "mu"),
                    ("K", "K"), ("eta_s", "eta_s"), ("I_V", "I_V"), ("I_I", "I_I"), ("P_QS", "quasistatic"),
                    ("P_hard_fluid", "hard_fluid"), ("P_soft_contact", "soft_contact")):
        a, b = col(cpp), m[py]
        diff = np.max(np.abs(a - b) / np.maximum(np.abs(a), 1e-300))
        if not diff < 1e-12:
            fail(f"C++ and Python differ in {cpp}: max relative difference {diff:.3g}")
    regimes = [r["regime"] for r in rows]
    if regimes != list(m["regime"]):
        bad = sum(a != b for a, b in zip(regimes, m["regime"]))
        fail(f"C++ and Python regimes differ at {bad} points")
    if set(regimes) != set(rm.REGIMES):
        fail(f"the synthetic grid should visit all five regimes, has {sorted(set(regimes))}")
    return rows


def write_table(name, params, noise=NOISE, seed=1):
    rows = syn.model_rows(RHEODEM, WORK, name, params)
    path = os.path.join(WORK, name + "_flow_curve.csv")
    syn.flow_curve(rows, path, noise, seed, params["phi_c"])
    return path


def check_recovery(doc, truth, what):
    """Every fitted parameter within 3 sigma; returns the table rows for printing."""
    table = []
    for name, entry in doc["fit"].items():
        if name == "eta_hat_fc":
            continue
        v, e, b = entry["value"], entry["stderr"], entry["bootstrap_stderr"]
        table.append((name, truth[name], rm.TABLE1[name], v, e, b, entry["status"]))
        if entry["status"] != "fitted":
            fail(f"{what}: {name} not fitted: {entry['status']}")
            continue
        if not within(v, truth[name], e):
            fail(f"{what}: {name} = {v} ± {e}, truth {truth[name]} ({abs(v - truth[name]) / e:.1f} sigma)")
        if b is None or not (e / 3 <= b <= 3 * e):
            fail(f"{what}: {name}: bootstrap error {b} and covariance error {e} disagree by more than 3x")
    return table


def case_recovery():
    table = write_table("recovery", TRUE)
    out = os.path.join(WORK, "recovery_fit")
    # The synthetic grid's inertial points that are >= 90% hard contact all lie above gammadot_hat = 1e-3 (at St = 10,
    # alpha_f/(alpha_c St) = 17% of P is fluid), so the default hard-rate cut of the divergence sets is lifted here:
    # this case checks the purity rule and the route through its model-classified sets; case_fixed_st checks the cut
    # and the fixed-St route (b), whose power laws the blended model only approximates at fixed St.
    r = fit(table, out, "--hard-rate", "1")
    if not check_ok(r, "recovery"):
        return
    doc = load_fit(out)
    rows = check_recovery(doc, TRUE, "recovery")
    # The check discriminates: Table 1 is many sigma from the truth for most parameters.
    rejected = sum(not within(rm.TABLE1[n], TRUE[n], doc["fit"][n]["stderr"]) for n, *_ in rows
                   if TRUE[n] != rm.TABLE1[n])
    if rejected < 10:
        fail(f"recovery: only {rejected} Table 1 values rejected by the 3-sigma check; it does not discriminate")
    routes = doc["phi_c_routes"]
    for route in ("plateau", "pressure_divergence_model_classes", "xi"):
        e = routes[route]
        if e["status"] != "fitted" or not within(e["value"], TRUE["phi_c"], e["stderr"]):
            fail(f"recovery: phi_c from {route}: {e}")
    for name, e in doc["divergence"].items():
        beta = TRUE[e["estimates"]]
        tol = max(3 * (e.get("stderr") or 0), 0.05)
        if e["status"] != "fitted" or abs(e["exponent"] - beta) > tol:
            fail(f"recovery: divergence exponent {name}: {e.get('exponent')} ± {e.get('stderr')}, true {beta}")
    # Within a regime the model itself bends sigma away from the pure power (mu(K) varies, neighbouring branches
    # leak in), so these are checked loosely: the exponents the paper names, to 0.2.
    for name, expected in (("viscous", 1.0), ("inertial", 2.0), ("quasistatic", 0.0)):
        e = doc["rate_exponents"][name]
        if e["status"] != "fitted" or abs(e["exponent"] - expected) > 0.2:
            fail(f"recovery: rate exponent {name}: {e}")
    if doc["excluded_unsteady"] != 0 or doc["rows"] != 546:
        fail(f"recovery: rows {doc['rows']}, unsteady {doc['excluded_unsteady']}: expected 546 and 0")
    check_params_readable(out, doc, "recovery")
    print_table(rows, doc)


def check_params_readable(out, doc, what):
    """`rheodem model --params model_fit.json` evaluates the refit model."""
    csv_out = os.path.join(out, "check.csv")
    r = subprocess.run([RHEODEM, "model", "--params", os.path.join(out, "model_fit.json"), "--phi", "0.5,0.62",
                        "--gammadot-hat", "5e-4", "--out", csv_out, "--quiet"], capture_output=True, text=True)
    if r.returncode != 0:
        fail(f"{what}: rheodem model --params model_fit.json: exit {r.returncode}: {r.stderr}")
        return
    with open(csv_out, newline="") as f:
        rows = list(csv.DictReader(f))
    params = rm.params_with(doc["parameters"])
    m = rm.predict(np.array([0.5, 0.62]), 5e-4, 2.15e-3, params)
    for row, P in zip(rows, m["P"]):
        if abs(float(row["P_hat"]) - P) > 1e-12 * P:
            fail(f"{what}: rheodem model with the fit's parameters gives P = {row['P_hat']}, Python {P}")
    os.unlink(csv_out)


def print_table(rows, doc):
    print(f"\nrecovered vs true ({doc['rows']} points, {NOISE:.0%} noise; error = covariance, bootstrap):")
    print(f"| parameter | true | Table 1 (start) | fit | ± cov | ± boot | |fit−true|/σ |")
    print("|---|---|---|---|---|---|---|")
    for name, truth, t1, v, e, b, _ in rows:
        print(f"| {name} | {truth:.4g} | {t1:.4g} | {v:.5g} | {e:.2g} | {b:.2g} | {abs(v - truth) / e:.2f} |")
    for route, e in doc["phi_c_routes"].items():
        if e.get("value") is not None:
            print(f"| phi_c ({route}) | {TRUE['phi_c']} | | {e['value']:.5g} | {e['stderr']:.2g} | | "
                  f"{abs(e['value'] - TRUE['phi_c']) / e['stderr']:.2f} |")
    for name, e in doc["divergence"].items():
        print(f"| divergence exponent {name} | {TRUE[e['estimates']]} | | {e['exponent']:.4g} | {e['stderr']:.2g} "
              f"| | |")
    for name, e in doc["rate_exponents"].items():
        if e["status"] == "fitted":
            print(f"| sigma_xy rate exponent {name} | (paper {e['expected']}) | | {e['exponent']:.4g} | "
                  f"{e['stderr']:.2g} | | |")
    print()


def case_other_gap():
    truth = dict(TRUE, phi_c=0.575)
    table = write_table("gap", truth, seed=2)
    out = os.path.join(WORK, "gap_fit")
    r = fit(table, out, bootstrap=5)
    if not check_ok(r, "other gap"):
        return
    doc = load_fit(out)
    e = doc["fit"]["phi_c"]
    if not within(e["value"], 0.575, e["stderr"]):
        fail(f"other gap: phi_c = {e['value']} ± {e['stderr']}, truth 0.575")
    if doc["pressure_fit"]["bracket"] != [0.57, 0.58]:
        fail(f"other gap: phi_c searched in {doc['pressure_fit']['bracket']}, expected [0.57, 0.58]")
    # The margin of the chosen gap: every other gap's best fit has a larger chi² (exact model, 2% noise: by far).
    gaps = doc["pressure_fit"]["gap_chi2"]
    chosen = [g for g in gaps if g[:2] == [0.57, 0.58]]
    others = sorted(g[2] for g in gaps if g[:2] != [0.57, 0.58])
    nxt = doc["pressure_fit"]["next_best_gap"]
    if len(chosen) != 1 or len(gaps) != 12 or not others or not others[0] > 2 * chosen[0][2]:
        fail(f"other gap: the chi² of the gaps {gaps}: expected 12 gaps, the chosen one the lowest by 2x")
    elif nxt is None or nxt["gap"] == [0.57, 0.58] or abs(nxt["chi2_excess"] - (others[0] / chosen[0][2] - 1)) > 1e-9:
        fail(f"other gap: next best gap {nxt}, expected the second-lowest chi² of {gaps}")


def case_unsteady():
    table = os.path.join(WORK, "recovery_flow_curve.csv")
    with open(table, newline="") as f:
        rows = list(csv.reader(f))
    header = rows[0]
    k_p, k_s = header.index("pressure"), header.index("steady_realisations")
    bad = []
    for row in rows[1:31]:
        b = list(row)
        b[k_p] = repr(10 * float(b[k_p]))
        b[k_s] = "0"
        bad.append(b)
    path = os.path.join(WORK, "unsteady_flow_curve.csv")
    with open(path, "w", newline="") as f:
        csv.writer(f).writerows([header] + rows[1:] + bad)
    out_a, out_b = os.path.join(WORK, "unsteady_fit"), os.path.join(WORK, "steady_fit")
    ra, rb = fit(path, out_a, bootstrap=0), fit(table, out_b, bootstrap=0)
    if not (check_ok(ra, "unsteady") and check_ok(rb, "unsteady (reference)")):
        return
    a, b = load_fit(out_a), load_fit(out_b)
    if a["excluded_unsteady"] != 30 or a["rows"] != 576:
        fail(f"unsteady: rows {a['rows']}, excluded {a['excluded_unsteady']}; expected 576 and 30")
    for name, v in b["parameters"].items():
        if abs(a["parameters"][name] - v) > 1e-9 * max(1.0, abs(v)):
            fail(f"unsteady: {name} = {a['parameters'][name]} with the unsteady rows, {v} without")


def case_too_few():
    rows = [r for r in csv.DictReader(open(os.path.join(WORK, "recovery_flow_curve.csv"), newline=""))]
    keep = [r for r in rows if r["regime"] == "viscous"] + [r for r in rows if r["regime"] == "inertial"][:2]
    path = os.path.join(WORK, "few_flow_curve.csv")
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(keep)
    out = os.path.join(WORK, "few_fit")
    r = fit(path, out, bootstrap=5)
    if check_ok(r, "too few"):
        doc = load_fit(out)
        for name in ("alpha_c_hard", "beta_c_hard", "alpha_qs", "beta_qs"):
            e = doc["fit"][name]
            if not e["status"].startswith("not fitted") or doc["parameters"][name] != rm.TABLE1[name]:
                fail(f"too few: {name} should be 'not fitted' at its Table 1 value: {e}")
        if doc["fit"]["alpha_f_hard"]["status"] != "fitted":
            fail(f"too few: the viscous term should still be fitted: {doc['fit']['alpha_f_hard']}")
        check_params_readable(out, doc, "too few")
    tiny = os.path.join(WORK, "tiny_flow_curve.csv")
    with open(tiny, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows[:3])
    out = os.path.join(WORK, "tiny_fit")
    r = fit(tiny, out, bootstrap=5)
    if check_ok(r, "3 rows"):
        doc = load_fit(out)
        fitted = [n for n, e in doc["fit"].items() if e["status"] == "fitted"]
        if fitted:
            fail(f"3 rows: nothing should be fitted, got {fitted}")
        if doc["parameters"] != rm.TABLE1:
            fail("3 rows: the parameters should be Table 1's")


def write_state_points(name, points):
    """WORK/NAME: a flow-curve table with the recovery table's header, one row per dict of points (phi, gammadot_hat,
    eta_hat and the quantities given), each a steady N = 2000 point of 3 realisations; the other columns empty."""
    header = next(csv.reader(open(os.path.join(WORK, "recovery_flow_curve.csv"), newline="")))
    path = os.path.join(WORK, name)
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=header)
        w.writeheader()
        for k, point in enumerate(points):
            w.writerow({**{c: "" for c in header}, "run": f"r{k}", "St": point["gammadot_hat"] / point["eta_hat"],
                        "N": 2000, "realisations": 3, "steady_realisations": 3, **point})
    return path


def case_fixed_st():
    """The Fig. 7 slopes at fixed St on pure power laws, each branch with its own phi_c (viscous at St = 0.1 jams at
    0.575, inertial at St = 10 at 0.585, so phi = 0.58 flows at St = 10 and is quasistatic at St = 0.1), with
    decoys the routes must leave out: at St = 0.1 softer rows (gammadot_hat = 2.15e-4, inside the hard-rate cut,
    beside the hardest at 5e-5) whose P rises above the law towards phi_c, as set C's did; at St = 10 soft rows
    (gammadot_hat = 0.0215) whose P is 10x the law, and at phi = 0.47 only such a soft row, which the hard-rate cut
    must keep out. Only the hardest row of each phi may enter (two tied rows at the hardest rate both), so the
    slopes hold beside the softer rows; one phi_c for both branches cannot fit them. Then without the St = 0.1 rows
    above phi_c: the viscous route is not fitted and its slope says it took the pressure fit's phi_c."""
    path, points = fixed_st_table()
    fixed_st_fits(path)
    fixed_st_margin(path)
    fixed_st_one_sided(points)


# Per branch: phi_c, prefactor, exponent, eta_hat and gammadot_hat of its hardest rows (St = 0.1 and 10).
FIXED_ST_LAWS = {"viscous": (0.575, 0.05, -2.2, 5e-4, 5e-5), "inertial": (0.585, 0.02, -1.8, 5e-5, 5e-4)}
FIXED_ST_QS = (0.3, 0.7)  # above its phi_c each St set is quasistatic: P = alpha_qs (phi - phi_c)^beta_qs


def fixed_st_table():
    """case_fixed_st's table (its docstring): WORK/fixed_st_flow_curve.csv and its rows as dicts."""
    rng = np.random.default_rng(7)
    laws = FIXED_ST_LAWS
    alpha_qs, beta_qs = FIXED_ST_QS
    phis = (0.48, 0.50, 0.52, 0.54, 0.56, 0.57, 0.58, 0.60, 0.62, 0.64)

    def law(name, phi, eta, rate):
        phi_c, a, beta = laws[name][:3]
        scale = eta * rate if name == "viscous" else rate ** 2
        return a * scale * (phi_c - phi) ** beta if phi < phi_c else alpha_qs * (phi - phi_c) ** beta_qs

    rows = []
    for name, (phi_c, a, beta, eta, rate) in laws.items():
        for phi in phis:
            p = law(name, phi, eta, rate) * (1 + NOISE * rng.standard_normal())
            xi = (1.2 if phi < phi_c else 8.0) if name == "inertial" else ""  # the jump of xi at phi_c
            rows.append((phi, rate, eta, p, xi))
            if name == "viscous":  # softer, same St: P up by 1 + 0.01/(phi_c - phi) below phi_c (x3 at 0.57)
                soft = 1.0 + (0.01 / (phi_c - phi) if phi < phi_c else 0.5)
                rows.append((phi, 2.15e-4, 2.15e-3, soft * law(name, phi, 2.15e-3, 2.15e-4), ""))
            elif phi < phi_c:  # the soft decoy at the same St, with a larger jump of xi
                rows.append((phi, 0.0215, 2.15e-3, 10 * law(name, phi, 2.15e-3, 0.0215), 1.0 if phi < 0.55 else 10.0))
    rows.append((0.54, 5e-5, 5e-4, law("viscous", 0.54, 5e-4, 5e-5) * (1 + NOISE * rng.standard_normal()), ""))
    rows.append((0.47, 0.0215, 2.15e-3, 10 * law("inertial", 0.47, 2.15e-3, 0.0215), ""))  # soft only
    points = [{"phi": phi, "gammadot_hat": rate, "eta_hat": eta, "pressure": p, "pressure_err": NOISE * p, "xi": xi,
               "xi_err": 0.05 * xi if xi else ""} for phi, rate, eta, p, xi in rows]
    return write_state_points("fixed_st_flow_curve.csv", points), points


def fixed_st_fits(path):
    """The slopes and both routes (b) at the hard-rate cut, and the soft-only phi entering once it is lifted."""
    laws, beta_qs = FIXED_ST_LAWS, FIXED_ST_QS[1]
    truth = {"viscous": -2.2, "inertial": -1.8, "quasistatic_St_0.1": beta_qs, "quasistatic_St_10": beta_qs}
    counts = {"viscous": 7, "inertial": 7, "quasistatic_St_0.1": 4, "quasistatic_St_10": 3}  # 0.54 twice at St 0.1
    gaps = {"viscous": [0.57, 0.58], "inertial": [0.58, 0.6]}
    for extra in (["--hard-rate", "1e-3"], ["--hard-rate", "0.1"]):
        out = os.path.join(WORK, "fixed_st_fit" + extra[1])
        if not check_ok(fit(path, out, *extra, bootstrap=0), "fixed St"):
            return
        full = load_fit(out)
        doc = full["divergence_fixed_st"]
        lifted = extra[1] == "0.1"
        if not lifted and full["phi_c_routes"]["xi"].get("bracket") != [0.58, 0.6]:
            fail(f"fixed St: phi_c from xi should come from the hard series' jump (0.58, 0.60): "
                 f"{full['phi_c_routes']['xi']}")
        if lifted:  # phi = 0.47's soft row is the hardest there once the cut is lifted: it must enter, and only then
            route = full["phi_c_routes"]["pressure_divergence_inertial"]
            if route.get("points", {}).get("inertial") != counts["inertial"] + 1:
                fail(f"fixed St {extra}: the soft-only row at phi = 0.47 should enter without the cut: {route}")
            continue
        for name, beta in truth.items():
            e = doc[name]
            # Each slope at its branch's phi_c from route (b), rows nearer to it than twice its error left out.
            if (e["status"] != "fitted" or not within(e["exponent"], beta, e["stderr"])
                    or e["points"] != counts[name] or not e["phi_c_from"].startswith("pressure divergence")):
                fail(f"fixed St {extra}: {name} slope {e.get('exponent')} ± {e.get('stderr')} over {e['points']} "
                     f"points, true {beta} over {counts[name]}: {e}")
        for branch, (phi_c, _, beta, _, _) in laws.items():
            route = full["phi_c_routes"]["pressure_divergence_" + branch]
            # Route (b) per branch needs no model and no given phi_c: the gap from the jump of the branch's scaled
            # pressure, phi_c and its two exponents from one joint fit over the hardest rows alone.
            qs = "quasistatic_St_0.1" if branch == "viscous" else "quasistatic_St_10"
            if (route["status"] != "fitted" or route.get("gap") != gaps[branch]
                    or not within(route["value"], phi_c, route["stderr"])
                    or route["points"] != {branch: counts[branch], qs: counts[qs]}):
                fail(f"fixed St {extra}: phi_c of the {branch} branch from the pressure divergence: {route}")
                continue
            for name, true_beta in ((branch, beta), (qs, beta_qs)):
                if not within(route["exponents"][name], true_beta, route["exponent_stderr"][name]):
                    fail(f"fixed St {extra}: {branch} joint fit's {name} exponent {route['exponents'][name]} ± "
                         f"{route['exponent_stderr'][name]}, true {true_beta}")


def fixed_st_margin(path):
    """The margin of the standalone slopes, through the module itself: with a phi_c error of 0.003 (margin 0.006)
    the rows 0.005 from each phi_c (0.57 and 0.58 at St = 0.1, 0.58 at St = 10) must drop out."""
    spec = importlib.util.spec_from_file_location("fit_model_under_test", SCRIPT)
    fm = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(fm)
    data = fm.Data(rm.read_flow_curve(path), True, [])
    margins = fm.fixed_st_divergence(data, {"viscous": (0.575, 0.003, "given"), "inertial": (0.585, 0.003, "given")},
                                     1e-3, 4)
    expect = {"viscous": 6, "quasistatic_St_0.1": 3, "inertial": 6, "quasistatic_St_10": 3}
    got = {n: margins[n]["points"] for n in expect}
    if got != expect or not all("exponent_at_phi_c_plus_err" in margins[n] for n in expect):
        fail(f"fixed St: rows within twice the phi_c error of phi_c must be left out: {got}, expected {expect}")


def fixed_st_one_sided(points):
    """Without the St = 0.1 rows above phi_c the viscous route is not fitted, the inertial one still is."""
    one_sided = write_state_points("fixed_st_one_sided.csv", [
        r for r in points if not (abs(r["gammadot_hat"] / r["eta_hat"] / 0.1 - 1) < 0.01 and r["phi"] > 0.575)])
    out = os.path.join(WORK, "fixed_st_one_sided")
    if check_ok(fit(one_sided, out, bootstrap=0), "fixed St, one-sided"):
        full = load_fit(out)
        route, e = full["phi_c_routes"]["pressure_divergence_viscous"], full["divergence_fixed_st"]["viscous"]
        if route["status"] == "fitted" or not e["phi_c_from"].startswith("model fit"):
            fail(f"fixed St, no St = 0.1 rows above phi_c: the viscous route must not be fitted ({route}) and its "
                 f"slope must say it took the pressure fit's phi_c ({e.get('phi_c_from')})")
        if full["phi_c_routes"]["pressure_divergence_inertial"]["status"] != "fitted":
            fail("fixed St, one-sided: the inertial route does not need the St = 0.1 rows")


def case_malformed():
    good = os.path.join(WORK, "recovery_flow_curve.csv")
    with open(good) as f:
        lines = f.read().splitlines()
    header = lines[0].split(",")

    def variant(name, text):
        path = os.path.join(WORK, name + ".csv")
        with open(path, "w") as f:
            f.write(text)
        return path

    k = header.index("pressure")
    text_row = lines[1].split(",")
    text_row[k] = "abc"
    unsteady = [lines[0]] + [line.replace(",20,20,", ",20,0,", 1) for line in lines[1:]]
    cases = {
        "no-eta": "\n".join([lines[0].replace("eta_hat", "viscosity", 1)] + lines[1:]) + "\n",
        "text-value": "\n".join([lines[0], ",".join(text_row)] + lines[2:]) + "\n",
        "extra-field": "\n".join(lines[:5] + [lines[5] + ",1"] + lines[6:]) + "\n",
        "empty": "",
        "repeated": "\n".join([lines[0].replace("St", "phi", 1)] + lines[1:]) + "\n",
        "all-unsteady": "\n".join(unsteady) + "\n",
    }
    for name, text in cases.items():
        path = variant("malformed-" + name, text)
        out = os.path.join(WORK, "malformed-" + name + "-out")
        shutil.rmtree(out, ignore_errors=True)
        r = fit(path, out, bootstrap=0)
        lines_err = [x for x in r.stderr.splitlines() if x.strip()]
        if r.returncode != 2:
            fail(f"malformed {name}: exit {r.returncode}, expected 2\n{r.stderr}")
        if len(lines_err) != 1 or not lines_err[0].startswith("fit_model.py: error: ") or path not in lines_err[0]:
            fail(f"malformed {name}: expected one line 'fit_model.py: error: {path}...', got {r.stderr!r}")
        if os.path.exists(out):
            fail(f"malformed {name}: {out} was created")


def case_boyer_reference():
    """The viscous branch beside Boyer et al.'s experiments (model_fit.json viscous_reference): only the hard St = 0.1
    rows below their phi_m, sorted by phi, with 1/J(phi), mu(J) and phi(J) against values computed by hand:
    phi = 0.50: J = (0.085/0.5)^2 = 0.0289, 1/J = 34.602, mu = 0.32 + 0.38/(1 + 0.005/0.0289) + 0.0289 + 2.5 x 0.585
    x 0.17 = 0.921478; at a measured I_V = 0.1: mu = 0.32 + 0.38/1.05 + 0.1 + 1.4625 x 0.316228 = 1.244388,
    phi(0.1) = 0.585/1.316228 = 0.444452."""
    rows = [(0.56, 2.15e-4, 2.15e-3, 1e-4, 0.5, 4.6e-3),   # kept (second, by phi)
            (0.50, 2.15e-4, 2.15e-3, 5e-6, 1.1, 0.1),      # kept (first)
            (0.52, 2.15e-2, 2.15e-3, 1e-3, 0.8, 0.05),     # St = 10: not this branch
            (0.52, 1e-2, 0.1, 1e-2, 0.8, 0.1),             # St = 0.1 but soft (gammadot_hat > 1e-3)
            (0.60, 2.15e-4, 2.15e-3, 1e-2, 0.4, 4.6e-5)]   # above phi_m = 0.585: Boyer's J is undefined
    path = write_state_points("boyer_flow_curve.csv", [
        {"phi": phi, "gammadot_hat": rate, "eta_hat": eta, "pressure": p, "pressure_err": 0.02 * p, "mu": mu,
         "mu_err": 0.01, "I_V": iv, "I_V_err": 0.01 * iv} for phi, rate, eta, p, mu, iv in rows])
    out = os.path.join(WORK, "boyer_fit")
    if not check_ok(fit(path, out, bootstrap=0), "Boyer reference"):
        return
    ref = load_fit(out)["viscous_reference"]["rows"]
    if [r["phi"] for r in ref] != [0.50, 0.56]:
        fail(f"Boyer reference: expected the rows at phi 0.50 and 0.56 only, got {[r['phi'] for r in ref]}")
        return
    r = ref[0]
    expected = {"pressure_scaled": 5e-6 / (2.15e-3 * 2.15e-4), "boyer_pressure_scaled": 1 / 0.0289,
                "pressure_ratio": 5e-6 / (2.15e-3 * 2.15e-4) * 0.0289, "boyer_mu_at_phi": 0.921478,
                "boyer_mu_at_I_V": 1.244388, "boyer_phi_at_I_V": 0.444452}
    for key, value in expected.items():
        if not math.isclose(r[key], value, rel_tol=2e-6):
            fail(f"Boyer reference at phi = 0.50: {key} = {r[key]}, by hand {value}")


def case_high_rate_exponents():
    """The model-free shear-rate exponent above phi_c (model_fit.json high_rate_exponents): sigma = A_phi
    gammadot^0.5 at eta_hat = 5e-5 and A_phi gammadot^1 at 1e-2 over gammadot_hat = 0.03-0.3 at two phi above phi_c
    (three rates and two, prefactors 3x apart), 2% noise, recovered within 3 sigma; the decoys (a phi below phi_c,
    rates below and above the range, all with a slope of 3) left out, and a series with one rate in range not
    fitted."""
    rng = np.random.default_rng(11)
    rows = []
    for eta, n in ((5e-5, 0.5), (1e-2, 1.0)):
        # Unequal rate sets per phi with prefactors 3x apart: a slope fitted without one intercept per phi misses.
        for phi, a, rates in ((0.60, 1e-2, (0.03, 0.1, 0.3)), (0.62, 3e-2, (0.1, 0.3))):
            for rate in rates:
                rows.append((phi, rate, eta, a * rate ** n * (1 + NOISE * rng.standard_normal())))
            rows.append((phi, 1e-3, eta, a * 0.03 ** n * (1e-3 / 0.03) ** 3))  # below the range
            rows.append((phi, 1.0, eta, a * 0.3 ** n * (1.0 / 0.3) ** 3))  # above the range
        for rate in (0.03, 0.1, 0.3):
            rows.append((0.56, rate, eta, 1e-3 * rate ** 3))  # below phi_c
    rows.append((0.64, 0.1, 1e-3, 1e-2))  # the only in-range rate of its series
    path = write_state_points("high_rate_flow_curve.csv", [
        {"phi": phi, "gammadot_hat": rate, "eta_hat": eta, "sigma_xy": sigma, "sigma_xy_err": NOISE * sigma,
         "pressure": 2 * sigma, "pressure_err": NOISE * 2 * sigma} for phi, rate, eta, sigma in rows])
    out = os.path.join(WORK, "high_rate_fit")
    if not check_ok(fit(path, out, "--divergence-phi-c", "0.585", bootstrap=0), "high-rate exponents"):
        return
    series = {e["eta_hat"]: e for e in load_fit(out)["high_rate_exponents"]["series"]}
    for eta, n in ((5e-5, 0.5), (1e-2, 1.0)):
        e = series.get(eta, {})
        if (e.get("status") != "fitted" or e.get("points") != 5 or e.get("phi") != [0.6, 0.62]
                or not within(e["exponent"], n, e["stderr"]) or not e["chi2_reduced"] < 5):
            # a misfit (one intercept for both phi) inflates its own error through chi²: the chi² check catches it
            fail(f"high-rate exponent at eta_hat = {eta:g}: expected {n} from 5 points at phi 0.60, 0.62, got {e}")
    if series.get(1e-3, {}).get("status", "").startswith("fitted"):
        fail(f"high-rate exponent: a series with one in-range rate was fitted: {series.get(1e-3)}")


if __name__ == "__main__":
    if len(sys.argv) != 4:
        sys.exit(__doc__)
    RHEODEM, SCRIPT, WORK = (os.path.abspath(a) for a in sys.argv[1:])
    shutil.rmtree(WORK, ignore_errors=True)
    os.makedirs(WORK)
    case_cpp_python_agree()
    case_recovery()
    case_other_gap()
    case_unsteady()
    case_too_few()
    case_fixed_st()
    case_boyer_reference()
    case_high_rate_exponents()
    case_malformed()
    if failures:
        print(f"\n{len(failures)} failure(s):")
        for f in failures:
            print("  - " + f.split("\n")[0])
        sys.exit(1)
    print("all fit_model.py checks passed")
