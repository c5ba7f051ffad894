#!/usr/bin/python3
"""scripts/plot_regimes.py against synthetic flow curves (made by `rheodem model`, see synthetic_flow_curve.py).

  /usr/bin/python3 tests/analysis/test_plot_regimes.py RHEODEM PLOT_REGIMES_PY FIT_MODEL_PY WORKDIR

  1. everything present, with --fit (a fit_model.py result): exit 0, the nine PNGs valid and non-blank
     (tests/analysis/test_plot_analysis.py's checks), each listed with what it shows, nothing skipped, no
     temporary file left, Fig. 7 with two lines per fitted fixed-St route; without --fit, fig2a differs (no refit
     lines) and Fig. 7 has no fit lines;
  2. A12 and xi only in analysis.json files under --analysis-dir (two realisations of some state points): fig5 and
     fig6 drawn from them, the files counted; with a radial.csv beside each, fig9 shows one point per regime
     (without --analysis-dir it is the one figure skipped);
  3. missing columns: without sigma_xy_fluid, A12, xi the Fig. 3, 5 and 6 figures are skipped with a note naming
     each, the rest drawn; without sigma_xy, eta_s and mu the figures that need them are skipped;
  4. malformed input (no phi column, text in a number column, a broken --fit file, a broken analysis.json):
     exit 2, one line 'plot_regimes.py: error: ...' naming the file, no traceback, no PNG written.
Exit status 1 with a list of failures otherwise.
"""
import csv
import json
import os
import re
import shutil
import subprocess
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.join(HERE, "..", "..", "scripts"))
import regime_model as rm  # noqa: E402
import synthetic_flow_curve as syn  # noqa: E402
from test_plot_analysis import png_problem, pixels  # noqa: E402  (the same PNG checks as the analysis figures)

PYTHON = "/usr/bin/python3"
FIGURES = ("fig2a_stress_vs_rate.png", "fig2b_viscosity_vs_stokes.png", "fig3a_fluid_share_vs_stokes.png",
           "fig3b_fluid_share_vs_rate_below.png", "fig3c_fluid_share_vs_rate_above.png", "fig5_fabric.png",
           "fig6_correlation_length.png", "fig7_pressure_divergence.png", "fig8_stress_ratio.png")
SHARE_FIGURES = FIGURES[2:5]
RADIAL_FIGURE = "fig9_radial_by_regime.png"  # drawn from the radial.csv files beside analysis.json only
MICRO_COLUMNS = ("A12_contact", "A12_contact_err", "A12_lubrication", "A12_lubrication_err", "xi", "xi_err")

failures = []


def fail(msg):
    failures.append(msg)
    print("FAIL: " + msg)


def plot(table, out, *extra):
    return subprocess.run([PYTHON, SCRIPT, table, "--out", out, *extra], capture_output=True, text=True, timeout=600)


def written(stdout, figure):
    for line in stdout.splitlines():
        m = re.search(r"(^|/)" + re.escape(figure) + r":(.*)$", line.strip())
        if m:
            return m.group(2).strip()
    return None


def check_figures(r, out, expect, what):
    if r.returncode != 0:
        fail(f"{what}: exit {r.returncode}\nstdout:\n{r.stdout}\nstderr:\n{r.stderr}")
        return
    for fig in expect:
        p = png_problem(os.path.join(out, fig))
        if p:
            fail(f"{what}: {fig}: {p}")
        if written(r.stdout, fig) is None:
            fail(f"{what}: {fig} not listed as written:\n{r.stdout}")
    stray = sorted(set(os.listdir(out)) - set(expect))
    if stray:
        fail(f"{what}: {out} also holds {stray}")


def drop_columns(src, dst, columns):
    with open(src, newline="") as f:
        rows = list(csv.reader(f))
    keep = [k for k, h in enumerate(rows[0]) if h not in columns]
    with open(dst, "w", newline="") as f:
        csv.writer(f).writerows([[row[k] for k in keep] for row in rows])


def case_full(table, fit_json):
    out = os.path.join(WORK, "full")
    r = plot(table, out, "--fit", fit_json)
    check_figures(r, out, FIGURES, "full")
    skipped = re.findall(r"note: skipped (\S+):", r.stdout)
    if skipped != [RADIAL_FIGURE]:
        fail(f"full: only {RADIAL_FIGURE} (no --analysis-dir) may be skipped, not {skipped}:\n{r.stdout}")
    inset = written(r.stdout, "fig2b_viscosity_vs_stokes.png") or ""
    if "phi = 0.47" not in inset:
        fail(f"full: Fig. 2b's inset should be at phi = 0.47: {inset!r}")
    if "critical rate at" not in (written(r.stdout, "fig3c_fluid_share_vs_rate_above.png") or ""):
        fail(f"full: Fig. 3c should have its critical-rate inset:\n{r.stdout}")
    # Fig. 7 draws each fitted fixed-St route's two power laws (below and above its phi_c).
    with open(fit_json) as f:
        routes = json.load(f)["phi_c_routes"]
    fitted = [b for b in ("viscous", "inertial") if routes["pressure_divergence_" + b]["status"] == "fitted"]
    fig7 = written(r.stdout, "fig7_pressure_divergence.png") or ""
    if not fitted or f"; {2 * len(fitted)} fixed-St fit lines" not in fig7:
        fail(f"full: Fig. 7 should draw 2 lines for each fitted fixed-St route ({fitted}): {fig7!r}")
    bare = os.path.join(WORK, "no-fit")
    r = plot(table, bare)
    check_figures(r, bare, FIGURES, "without --fit")
    if "; 0 fixed-St fit lines" not in (written(r.stdout, "fig7_pressure_divergence.png") or ""):
        fail(f"without --fit: Fig. 7 has no fixed-St fit lines to draw:\n{r.stdout}")
    a, b = os.path.join(out, FIGURES[0]), os.path.join(bare, FIGURES[0])
    if os.path.exists(a) and os.path.exists(b):
        pa, pb = pixels(a), pixels(b)
        if pa.shape == pb.shape and np.array_equal(pa, pb):
            fail("without --fit: fig2a is identical to the one with the refit lines")


def case_analysis_dir(table):
    stripped = os.path.join(WORK, "no-micro.csv")
    drop_columns(table, stripped, MICRO_COLUMNS)
    runs = os.path.join(WORK, "runs")
    shutil.rmtree(runs, ignore_errors=True)
    count = 0
    for phi in (0.5, 0.55, 0.58, 0.6, 0.64):
        for rate in (2.15e-4, 2.15e-2):
            for realisation in (0, 1):
                a12c, a12l, xi = syn.micro_values(phi, rate / 2.15e-3, 0.585)
                d = os.path.join(runs, f"p{phi}_g{rate}_r{realisation}")
                os.makedirs(d)
                doc = {"phi": phi, "gammadot_hat": rate, "eta_hat": 2.15e-3, "St": rate / 2.15e-3,
                       "fabric": {"contact": {"A12": {"mean": a12c + 0.002 * realisation, "stderr": 0.003}},
                                  "lubrication": {"A12": {"mean": a12l, "stderr": 0.003}}},
                       "correlation": {"xi": {"mean": xi * (1 + 0.02 * realisation), "stderr": 0.05}}}
                doc["regime"] = {"name": "quasistatic" if phi > 0.585 else "viscous" if rate < 1e-3 else "inertial"}
                with open(os.path.join(d, "analysis.json"), "w") as f:
                    json.dump(doc, f)
                theta = (np.arange(72) + 0.5) * 2 * np.pi / 72
                with open(os.path.join(d, "radial.csv"), "w") as f:
                    f.write("theta,contact_force,lubrication_force,relative_velocity\n")
                    for t in theta:
                        f.write(f"{t},{1 - 0.5 * np.sin(2 * t)},{1 + 0.3 * np.sin(2 * t)},{1 - 0.2 * np.sin(2 * t)}\n")
                count += 1
    out = os.path.join(WORK, "analysis-dir")
    r = plot(stripped, out, "--analysis-dir", runs)
    check_figures(r, out, FIGURES + (RADIAL_FIGURE,), "--analysis-dir")
    radial = written(r.stdout, RADIAL_FIGURE) or ""
    if not all(f"{g} (phi = " in radial for g in ("viscous", "inertial", "quasistatic")):
        fail(f"--analysis-dir: {RADIAL_FIGURE} should show one point of each of the three regimes: {radial!r}")
    if f"{count} analysis.json file(s) read" not in r.stdout:
        fail(f"--analysis-dir: the {count} files read should be reported:\n{r.stdout}")
    fab = written(r.stdout, "fig5_fabric.png") or ""
    if "St=10 contact η̂_f = 0.00215: 5" not in fab or "St=0.1 contact η̂_f = 0.00215: 5" not in fab:
        fail(f"--analysis-dir: Fig. 5 should show 5 state points at each St (realisations averaged): {fab!r}")


def case_missing(table):
    no_share = os.path.join(WORK, "no-share.csv")
    drop_columns(table, no_share, ("sigma_xy_fluid", "sigma_xy_fluid_err") + MICRO_COLUMNS)
    out = os.path.join(WORK, "missing-share")
    r = plot(no_share, out)
    skipped = SHARE_FIGURES + ("fig5_fabric.png", "fig6_correlation_length.png")
    check_figures(r, out, tuple(f for f in FIGURES if f not in skipped), "no fluid share, no micro")
    for fig in skipped:
        if not re.search(r"note: skipped " + re.escape(fig) + r": .+", r.stdout):
            fail(f"no fluid share: no note that {fig} is skipped:\n{r.stdout}")
    no_stress = os.path.join(WORK, "no-stress.csv")
    drop_columns(table, no_stress, ("sigma_xy", "sigma_xy_err", "eta_s", "eta_s_err", "mu", "mu_err"))
    out = os.path.join(WORK, "missing-stress")
    r = plot(no_stress, out)
    skipped = ("fig2a_stress_vs_rate.png", "fig2b_viscosity_vs_stokes.png", "fig8_stress_ratio.png") + SHARE_FIGURES
    check_figures(r, out, tuple(f for f in FIGURES if f not in skipped), "no shear stress")
    for fig in skipped:
        if f"note: skipped {fig}" not in r.stdout:
            fail(f"no shear stress: no note that {fig} is skipped:\n{r.stdout}")


def case_malformed(table, fit_json):
    with open(table) as f:
        lines = f.read().splitlines()
    header = lines[0].split(",")
    k = header.index("pressure")
    row = lines[1].split(",")
    row[k] = "high"
    bad_fit = os.path.join(WORK, "bad_fit.json")
    with open(bad_fit, "w") as f:
        f.write('{"parameters": {"phi_c": 0.58,')
    bad_runs = os.path.join(WORK, "bad-runs", "r0")
    os.makedirs(bad_runs, exist_ok=True)
    with open(os.path.join(bad_runs, "analysis.json"), "w") as f:
        f.write("{not json")
    cases = (
        ("no-phi", "\n".join([lines[0].replace("phi", "volume", 1)] + lines[1:]), (), None),
        ("text", "\n".join([lines[0], ",".join(row)] + lines[2:]), (), None),
        ("bad-fit", "\n".join(lines), ("--fit", bad_fit), bad_fit),
        ("bad-analysis", "\n".join(lines), ("--analysis-dir", os.path.dirname(bad_runs)),
         os.path.join(bad_runs, "analysis.json")),
    )
    for name, text, extra, named in cases:
        path = os.path.join(WORK, f"malformed-{name}.csv")
        with open(path, "w") as f:
            f.write(text + "\n")
        out = os.path.join(WORK, f"malformed-{name}-out")
        shutil.rmtree(out, ignore_errors=True)
        r = plot(path, out, *extra)
        err = [x for x in r.stderr.splitlines() if x.strip()]
        if r.returncode != 2:
            fail(f"malformed {name}: exit {r.returncode}, expected 2\n{r.stderr}")
        if len(err) != 1 or not err[0].startswith("plot_regimes.py: error: ") or (named or path) not in err[0]:
            fail(f"malformed {name}: expected one line 'plot_regimes.py: error: {named or path}...': {r.stderr!r}")
        if os.path.exists(out) and os.listdir(out):
            fail(f"malformed {name}: {out} holds {os.listdir(out)}")


if __name__ == "__main__":
    if len(sys.argv) != 5:
        sys.exit(__doc__)
    RHEODEM, SCRIPT, FIT, WORK = (os.path.abspath(a) for a in sys.argv[1:])
    shutil.rmtree(WORK, ignore_errors=True)
    os.makedirs(WORK)
    rows = syn.model_rows(RHEODEM, WORK, "plots", rm.TABLE1)
    flow_curve = os.path.join(WORK, "flow_curve.csv")
    syn.flow_curve(rows, flow_curve, 0.03, 3, rm.TABLE1["phi_c"])
    fit_dir = os.path.join(WORK, "fit")
    r = subprocess.run([PYTHON, FIT, flow_curve, "--out", fit_dir, "--bootstrap", "0", "--quiet"],
                       capture_output=True, text=True, timeout=600)
    if r.returncode != 0:
        fail(f"fit_model.py on the synthetic table: exit {r.returncode}: {r.stderr}")
    fit_json = os.path.join(fit_dir, "model_fit.json")
    case_full(flow_curve, fit_json)
    case_analysis_dir(flow_curve)
    case_missing(flow_curve)
    case_malformed(flow_curve, fit_json)
    if failures:
        print(f"\n{len(failures)} failure(s):")
        for f in failures:
            print("  - " + f.split("\n")[0])
        sys.exit(1)
    print("all plot_regimes.py checks passed")
