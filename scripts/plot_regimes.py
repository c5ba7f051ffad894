#!/usr/bin/python3
"""The figures of Ness & Sun from a flow-curve table, with the constitutive model's lines over the data.

Usage:
    /usr/bin/python3 scripts/plot_regimes.py FLOW_CURVE.csv [--fit DIR/model_fit.json] [--analysis-dir RUNS]
        --out FIGDIR [--eta-hat X] [--inset-phi 0.47] [--xi-phi 0.5] [--st-window 0.25] [--critical-fraction 0.1]

FLOW_CURVE.csv: the table of `rheodem collect` (layout in scripts/regime_model.py). Solid lines are the model with
Table 1's parameters (docs/model.md CM1), dashed lines the refit of --fit (the model_fit.json of
scripts/fit_model.py). --analysis-dir: a directory searched for analysis.json files of `rheodem analyze`; their
A_12 and xi fill state points the table has no microstructure for (realisations averaged).

Figures (FIGDIR/…; a figure whose columns are absent is skipped with a one-line note):
  fig2a_stress_vs_rate.png        sigma_xy vs gammadot_hat per phi at one eta_hat (--eta-hat, default the value
                                  nearest 2.15e-3), log-log; dotted: the model at phi = phi_c    [sigma_xy]
  fig2b_viscosity_vs_stokes.png   eta_s vs St per phi at that eta_hat; inset: eta_s vs St at phi = --inset-phi
                                  (0.47; else the lowest phi with >= 2 eta_hat) per eta_hat    [eta_s or sigma_xy]
  fig3a_fluid_share_vs_stokes.png sigma^F_xy/sigma_xy vs St below phi_c per (phi, eta_hat); inset vs I_V
                                  [sigma_xy_fluid, sigma_xy]; model line: P_fluid/P (CM6)
  fig3b_fluid_share_vs_rate_below.png  the same vs gammadot_hat below phi_c, coloured by eta_hat
  fig3c_fluid_share_vs_rate_above.png  vs gammadot_hat above phi_c; inset: the critical rate vs eta_hat (where a
                                  series' share has risen by --critical-fraction (0.1) of its rise above its value
                                  at the two lowest rates; series rising by less than 3 errors have none)
  fig5_fabric.png                 A_12 of the contact (circles) and lubrication (stars) networks vs phi at St = 10
                                  and St = 0.1 (|log10 St/St0| <= --st-window)    [A12_contact, A12_lubrication]
  fig6_correlation_length.png     xi vs phi at St = 10 and 0.1, and vs St at phi = --xi-phi (0.5)    [xi]
  fig7_pressure_divergence.png    P/(eta_hat gammadot) at St = 0.1 and P/gammadot^2 at St = 10 vs phi_c - phi, and
                                  P above phi_c (quasistatic), each St at its own phi_c (--fit: the fit's routes
                                  (b)); filled the hardest row of each phi (gammadot_hat <= 1e-3), open the softer
                                  ones (<= 0.01); with Boyer et al.'s experimental viscous branch  [pressure]
  fig8_stress_ratio.png           mu vs K = I_V + 0.3 I_I^2 with the paper's mu(K), Trulsson et al.'s and Boyer's
                                  (scripts/regime_model.py TRULSSON: form of PRL 109, 118305 (2012), constants
                                  assumed; BOYER: PRL 107, 188301 (2011)); with --fit, a panel against the refit
                                  K and mu(K)    [mu or sigma_xy]
  fig9_radial_by_regime.png       the radial distributions of the contact and lubrication force magnitudes around
                                  a sphere, one analysed point per regime (radial.csv beside analysis.json)
Error bars are the table's q_err (q_stderr); for sigma^F/sigma the two errors are combined as if independent.

A malformed table, --fit file or analysis.json is one line 'plot_regimes.py: error: ...' on stderr and exit 2,
before any figure is written; a figure that cannot be written is exit 1. Each PNG is written to a temporary file
and renamed (a figure is the old one or the complete new one). Prints each figure written with what it shows.
"""
import argparse
import csv
import math
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import matplotlib.ticker  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import regime_model as rm  # noqa: E402
from script_io import draw_figures, load_json, save_figure_atomic  # noqa: E402

FIG_ETA = 2.15e-3  # the paper's Fig. 2
BOYER_MAX_J = 0.3  # Fig. 8 draws Boyer et al.'s mu(J) up to here: their experiments reach J of a few 0.1
SLOW_RATE = 1e-2  # "gammadot_hat << 1" of Fig. 7: points above it are left out of the divergence plot
HARD_RATE = 1e-3  # fit_model.py's --hard-rate default: Fig. 7's filled rows are the ones its fixed-St routes take
MARKERS = "osD^v<>phX*"


class Context:
    """What every figure needs: the table, the two parameter sets and the options."""

    def __init__(self, table, fit_params, micro, args):
        self.t, self.fit, self.micro, self.args = table, fit_params, micro, args
        self.table1 = dict(rm.TABLE1)
        self.phi_c = (fit_params or self.table1)["phi_c"]

    def models(self):
        """(label, params, line style) of the model lines to draw."""
        out = [("model, Table 1", self.table1, "-")]
        if self.fit:
            out.append(("model, refit", self.fit, "--"))
        return out


# ------------------------------------------------------------------------------------------------ helpers
def close(a, b, rtol=1e-6):
    return np.abs(a - b) <= rtol * np.maximum(np.abs(a), np.abs(b))


def fmt(x):
    return f"{x:.3g}"


def phi_colours(phis):
    cmap = plt.get_cmap("viridis")
    lo, hi = (min(phis), max(phis)) if len(phis) else (0, 1)
    return {p: cmap(0.05 + 0.85 * ((p - lo) / (hi - lo) if hi > lo else 0.5)) for p in phis}


def eta_colours(etas):
    cmap = plt.get_cmap("plasma")
    logs = np.log10(etas) if len(etas) else np.array([0.0])
    lo, hi = logs.min(), logs.max()
    return {e: cmap(0.05 + 0.8 * ((math.log10(e) - lo) / (hi - lo) if hi > lo else 0.5)) for e in etas}


def values(t, name, err_name=None):
    v = rm.column(t, name)
    e = rm.column(t, err_name or name + "_err")
    return v, np.where(np.isfinite(e), e, 0.0)


def errorbar(ax, x, y, yerr, **kw):
    ok = np.isfinite(x) & np.isfinite(y)
    if not np.any(ok):
        return
    kw.setdefault("ms", 5)
    ax.errorbar(x[ok], y[ok], yerr=np.where(np.isfinite(yerr[ok]), yerr[ok], 0.0), ls="none", capsize=2, **kw)


def rate_grid(rates, n=200, pad=0.3):
    """n points evenly spaced in log between the values' extremes, widened by pad decades at each end."""
    lo, hi = np.nanmin(rates), np.nanmax(rates)
    return np.logspace(math.log10(lo) - pad, math.log10(hi) + pad, n)


def chosen_eta(ctx):
    etas = np.unique(ctx.t["eta_hat"])
    target = ctx.args.eta_hat if ctx.args.eta_hat is not None else FIG_ETA
    return float(etas[np.argmin(np.abs(np.log(np.maximum(etas, 1e-300)) - math.log(target)))])


def legend_outside(ax, fig, **kw):
    ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.02, 0.5), frameon=False, **kw)
    fig.tight_layout()


def finish(fig, out, heading):
    fig.suptitle(heading, fontsize=11)
    fig.tight_layout()
    save_figure_atomic(fig, out)


def viscosity(t):
    """eta_s and its error: the column, else sigma_xy/(eta_hat gammadot_hat)."""
    es, ee = values(t, "eta_s")
    s, se = values(t, "sigma_xy")
    scale = t["eta_hat"] * t["gammadot_hat"]
    with np.errstate(divide="ignore", invalid="ignore"):
        derived, derived_err = s / scale, se / scale
    use = np.isfinite(es)
    return np.where(use, es, derived), np.where(use, ee, derived_err)


def fluid_share(t):
    f, fe = values(t, "sigma_xy_fluid")
    s, se = values(t, "sigma_xy")
    with np.errstate(divide="ignore", invalid="ignore"):
        r = f / s
        err = np.abs(r) * np.hypot(fe / f, se / s)
    return r, np.where(np.isfinite(err), err, 0.0)


def st_window(t, st0, width):
    st = t["gammadot_hat"] / t["eta_hat"]
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.abs(np.log10(st / st0)) <= width


# ----------------------------------------------------------------------------------------------- figure 2
def fig2a(ctx, out):
    t = ctx.t
    if not rm.has_values(t, "sigma_xy"):
        return None, "no sigma_xy column with values"
    eta = chosen_eta(ctx)
    sel = close(t["eta_hat"], eta) & np.isfinite(rm.column(t, "sigma_xy"))
    phis = sorted(set(t["phi"][sel]))
    colours = phi_colours(phis)
    sigma, serr = values(t, "sigma_xy")
    fig, ax = plt.subplots(figsize=(8.4, 5.6))
    grid = rate_grid(t["gammadot_hat"][sel])
    for k, phi in enumerate(phis):
        s = sel & (t["phi"] == phi)
        errorbar(ax, t["gammadot_hat"][s], sigma[s], serr[s], marker=MARKERS[k % len(MARKERS)], color=colours[phi],
                 label=f"φ = {fmt(phi)}")
        for label, p, style in ctx.models():
            ax.plot(grid, rm.predict(phi, grid, eta, p)["sigma_xy"], style, color=colours[phi], lw=1)
    # The critical line: Table 1 at its phi_c, where P = P_soft (a refit beta_soft != 0 makes |phi - phi_c|^beta
    # singular exactly at phi_c).
    ax.plot(grid, rm.predict(ctx.table1["phi_c"], grid, eta, ctx.table1)["sigma_xy"], ":", color="k", lw=1.8,
            label=f"critical: Table 1 at φ_c = {fmt(ctx.table1['phi_c'])}")
    for label, _, style in ctx.models():
        ax.plot([], [], style, color="0.3", label=label)
    ax.set(xscale="log", yscale="log", xlabel=r"$\hat{\dot\gamma}$", ylabel=r"$\hat\sigma_{xy}$")
    ax.grid(alpha=0.3, which="both", lw=0.4)
    legend_outside(ax, fig)
    finish(fig, out, rf"Fig. 2a: shear stress vs shear rate, $\hat\eta_f$ = {fmt(eta)}")
    return f"{len(phis)} volume fractions at eta_hat = {fmt(eta)}, {np.count_nonzero(sel)} points", None


def fig2b(ctx, out):
    t = ctx.t
    es, ee = viscosity(t)
    if not np.any(np.isfinite(es)):
        return None, "no eta_s or sigma_xy column with values"
    eta = chosen_eta(ctx)
    sel = close(t["eta_hat"], eta) & np.isfinite(es)
    phis = sorted(set(t["phi"][sel]))
    colours = phi_colours(phis)
    # The paper's inset gets a panel of its own beside the main one, below the legend: drawn inside, it covered the
    # high-St points.
    fig = plt.figure(figsize=(10.4, 5.8))
    grid = fig.add_gridspec(2, 2, width_ratios=(3.0, 1.25), height_ratios=(1.15, 1.0))
    ax, key, side = fig.add_subplot(grid[:, 0]), fig.add_subplot(grid[0, 1]), fig.add_subplot(grid[1, 1])
    st_grid = rate_grid(t["gammadot_hat"][sel]) / eta
    for k, phi in enumerate(phis):
        s = sel & (t["phi"] == phi)
        errorbar(ax, t["gammadot_hat"][s] / eta, es[s], ee[s], marker=MARKERS[k % len(MARKERS)], color=colours[phi],
                 label=f"φ = {fmt(phi)}")
        for _, p, style in ctx.models():
            ax.plot(st_grid, rm.predict(phi, st_grid * eta, eta, p)["eta_s"], style, color=colours[phi], lw=1)
    for label, _, style in ctx.models():
        ax.plot([], [], style, color="0.3", label=label)
    ax.set(xscale="log", yscale="log", xlabel="St", ylabel=r"$\eta_s$")
    ax.grid(alpha=0.3, which="both", lw=0.4)
    inset_note = fig2b_inset(ctx, side, es, ee)
    key.axis("off")
    key.legend(*ax.get_legend_handles_labels(), fontsize=7, loc="upper left", ncol=2, frameon=False)
    finish(fig, out, rf"Fig. 2b: relative viscosity vs Stokes number, $\hat\eta_f$ = {fmt(eta)}")
    return f"{len(phis)} volume fractions at eta_hat = {fmt(eta)}; inset: {inset_note}", None


def fig2b_inset(ctx, inset, es, ee):
    """eta_s vs St at one phi for each eta_hat (the paper's inset at phi = 0.47), on the axes given."""
    t = ctx.t
    ok = np.isfinite(es)
    phi = ctx.args.inset_phi
    if len(np.unique(t["eta_hat"][ok & close(t["phi"], phi)])) < 2:
        candidates = [p for p in np.unique(t["phi"][ok]) if len(np.unique(t["eta_hat"][ok & (t["phi"] == p)])) >= 2]
        if not candidates:
            inset.axis("off")
            return f"none (no phi with two or more eta_hat)"
        phi = float(min(candidates))
    sel = ok & close(t["phi"], phi)
    etas = sorted(set(t["eta_hat"][sel]))
    colours = eta_colours(etas)
    for eta in etas:
        s = sel & (t["eta_hat"] == eta)
        errorbar(inset, t["gammadot_hat"][s] / eta, es[s], ee[s], marker="o", color=colours[eta], ms=3)
        grid = rate_grid(t["gammadot_hat"][s])
        inset.plot(grid / eta, rm.predict(phi, grid, eta, ctx.fit or ctx.table1)["eta_s"], "-",
                   color=colours[eta], lw=0.8, label=rf"$\hat\eta_f$={fmt(eta)}")
    inset.set(xscale="log", yscale="log", xlabel="St", ylabel=r"$\eta_s$")
    inset.set_title(f"(inset) φ = {fmt(phi)}, by " + r"$\hat\eta_f$", fontsize=8)
    inset.tick_params(labelsize=7)
    inset.grid(alpha=0.3, which="both", lw=0.4)
    inset.legend(fontsize=6, frameon=False)
    return f"phi = {fmt(phi)}, {len(etas)} eta_hat"


# ----------------------------------------------------------------------------------------------- figure 3
def share_rows(ctx, side):
    t = ctx.t
    r, re = fluid_share(t)
    side_rows = (t["phi"] < ctx.phi_c) if side == "below" else (t["phi"] >= ctx.phi_c)
    return r, re, np.isfinite(r) & side_rows


def share_skip(ctx):
    if not (rm.has_values(ctx.t, "sigma_xy_fluid") and rm.has_values(ctx.t, "sigma_xy")):
        return "no sigma_xy_fluid and sigma_xy columns with values"
    return None


def share_model(phi, rates, eta, p):
    m = rm.predict(phi, rates, eta, p)
    return m["P_fluid"] / m["P"]


def fig3a(ctx, out):
    why = share_skip(ctx)
    r, re, sel = share_rows(ctx, "below") if not why else (None, None, None)
    if why or not np.any(sel):
        return None, why or f"no points with a fluid share below phi_c = {fmt(ctx.phi_c)}"
    t = ctx.t
    phis, etas = sorted(set(t["phi"][sel])), sorted(set(t["eta_hat"][sel]))
    colours = phi_colours(phis)
    fig, ax = plt.subplots(figsize=(8.4, 5.6))
    for phi in phis:
        for k, eta in enumerate(etas):
            s = sel & (t["phi"] == phi) & (t["eta_hat"] == eta)
            if not np.any(s):
                continue
            errorbar(ax, t["gammadot_hat"][s] / eta, r[s], re[s], marker=MARKERS[k % len(MARKERS)],
                     color=colours[phi], label=rf"φ = {fmt(phi)}, $\hat\eta_f$ = {fmt(eta)}")
            grid = rate_grid(t["gammadot_hat"][s])
            for _, p, style in ctx.models():
                ax.plot(grid / eta, share_model(phi, grid, eta, p), style, color=colours[phi], lw=0.8)
    for label, _, style in ctx.models():
        ax.plot([], [], style, color="0.3", label=label + r" ($\hat P_{fluid}/\hat P$, CM6)")
    ax.set(xscale="log", xlabel="St", ylabel=r"$\sigma^F_{xy}/\sigma_{xy}$", ylim=(-0.05, 1.05))
    ax.grid(alpha=0.3, lw=0.4)
    inset = ax.inset_axes([0.08, 0.1, 0.34, 0.34])
    iv, _ = values(t, "I_V")
    with np.errstate(divide="ignore", invalid="ignore"):
        iv = np.where(np.isfinite(iv), iv, t["eta_hat"] * t["gammadot_hat"] / rm.column(t, "pressure"))
    ok = sel & np.isfinite(iv) & (iv > 0)
    inset.scatter(iv[ok], r[ok], s=6, c=[colours[p] for p in t["phi"][ok]])
    inset.set(xscale="log")
    inset.set_xlabel(r"$I_V$", fontsize=7)
    inset.tick_params(labelsize=6)
    legend_outside(ax, fig)
    finish(fig, out, rf"Fig. 3a: fluid share of the shear stress vs St, φ < φ_c = {fmt(ctx.phi_c)}")
    return f"{np.count_nonzero(sel)} points, {len(phis)} phi x {len(etas)} eta_hat; inset vs I_V", None


def fig3b(ctx, out):
    return share_vs_rate(ctx, out, "below")


def share_vs_rate(ctx, out, side):
    why = share_skip(ctx)
    r, re, sel = share_rows(ctx, side) if not why else (None, None, None)
    if why or not np.any(sel):
        return None, why or f"no points with a fluid share {side} phi_c = {fmt(ctx.phi_c)}"
    t = ctx.t
    phis, etas = sorted(set(t["phi"][sel])), sorted(set(t["eta_hat"][sel]))
    colours = eta_colours(etas)
    fig, ax = plt.subplots(figsize=(8.4, 5.6))
    for eta in etas:
        for k, phi in enumerate(phis):
            s = sel & (t["phi"] == phi) & (t["eta_hat"] == eta)
            if not np.any(s):
                continue
            errorbar(ax, t["gammadot_hat"][s], r[s], re[s], marker=MARKERS[k % len(MARKERS)], color=colours[eta],
                     label=rf"$\hat\eta_f$ = {fmt(eta)}, φ = {fmt(phi)}")
            grid = rate_grid(t["gammadot_hat"][s])
            for _, p, style in ctx.models():
                ax.plot(grid, share_model(phi, grid, eta, p), style, color=colours[eta], lw=0.8)
    for label, _, style in ctx.models():
        ax.plot([], [], style, color="0.3", label=label + r" ($\hat P_{fluid}/\hat P$)")
    top = min(1.05, max(0.1, 1.2 * float(np.nanmax(r[sel] + re[sel]))))  # small shares stay visible
    ax.set(xscale="log", xlabel=r"$\hat{\dot\gamma}$", ylabel=r"$\sigma^F_{xy}/\sigma_{xy}$", ylim=(-0.05 * top, top))
    ax.grid(alpha=0.3, lw=0.4)
    desc = f"{np.count_nonzero(sel)} points, {len(phis)} phi x {len(etas)} eta_hat"
    if side == "above":
        desc += "; inset: " + critical_rate_inset(ctx, ax, r, re, sel)
    legend_outside(ax, fig)
    label = "b" if side == "below" else "c"
    sign = "<" if side == "below" else "≥"
    finish(fig, out, rf"Fig. 3{label}: fluid share of the shear stress vs $\hat{{\dot\gamma}}$, φ {sign} φ_c = "
                     f"{fmt(ctx.phi_c)}")
    return desc, None


def critical_rates(t, r, re, sel, fraction):
    """Per (phi, eta_hat) series: the rate where the share first exceeds its value at the two lowest rates by
    fraction of its whole rise (log-interpolated), where that rise exceeds 3 times the shares' typical error;
    as {eta: [rates]}."""
    found = {}
    for phi in np.unique(t["phi"][sel]):
        for eta in np.unique(t["eta_hat"][sel & (t["phi"] == phi)]):
            s = np.flatnonzero(sel & (t["phi"] == phi) & (t["eta_hat"] == eta))
            s = s[np.argsort(t["gammadot_hat"][s])]
            if s.size < 3:
                continue
            base = np.mean(r[s[:2]])
            rise = np.max(r[s]) - base
            if not rise > 3.0 * np.median(re[s]):
                continue
            level = base + fraction * rise
            k = int(np.flatnonzero(r[s] > level)[0])
            if k == 0:
                continue
            x0, x1 = np.log(t["gammadot_hat"][s[k - 1]]), np.log(t["gammadot_hat"][s[k]])
            y0, y1 = r[s[k - 1]], r[s[k]]
            f = (level - y0) / (y1 - y0) if y1 != y0 else 1.0
            found.setdefault(float(eta), []).append(math.exp(x0 + f * (x1 - x0)))
    return found


def critical_rate_inset(ctx, ax, r, re, sel):
    found = critical_rates(ctx.t, r, re, sel, ctx.args.critical_fraction)
    if not found:
        return "no critical rate (no series whose share rises by more than 3 errors)"
    etas = sorted(found)
    rates = [math.exp(np.mean(np.log(found[e]))) for e in etas]
    inset = ax.inset_axes([0.08, 0.55, 0.32, 0.36])
    inset.plot(etas, rates, "o-", color="k", ms=3, lw=0.8)
    inset.set(xscale="log", yscale="log")
    inset.yaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())  # a narrow range: minor labels would pile up
    inset.set_xlabel(r"$\hat\eta_f$", fontsize=7)
    inset.set_ylabel(r"$\hat{\dot\gamma}_c$", fontsize=7)
    inset.tick_params(labelsize=6)
    return f"critical rate at {len(etas)} eta_hat"


def fig3c(ctx, out):
    return share_vs_rate(ctx, out, "above")


# ---------------------------------------------------------------------------------- figures 5 and 6 (micro)
ETA_STYLES = (("k", "o"), ("tab:blue", "s"), ("tab:red", "^"), ("tab:green", "D"))


def by_eta(m, sel):
    """The selected points split by eta_hat (the hard and soft sets at one St differ): (label, mask, colour, marker)."""
    etas = sorted(set(np.round(m["eta_hat"][sel], 12)))
    for k, eta in enumerate(etas):
        colour, marker = ETA_STYLES[k % len(ETA_STYLES)]
        yield f"η̂_f = {fmt(eta)}", sel & close(m["eta_hat"], eta), colour, marker


def fig5(ctx, out):
    m = ctx.micro
    if not (np.any(np.isfinite(m["A12_contact"])) or np.any(np.isfinite(m["A12_lubrication"]))):
        return None, "no A12_contact or A12_lubrication values (table columns or --analysis-dir)"
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.4), sharey=True)
    shown = []
    for ax, st0 in zip(axes, (10.0, 0.1)):
        sel = st_window(m, st0, ctx.args.st_window)
        has_fabric = np.isfinite(m["A12_contact"]) | np.isfinite(m["A12_lubrication"])
        for eta_label, sel_eta, colour, _ in by_eta(m, sel & has_fabric):
            for name, marker, fill in (("A12_contact", "o", "none"), ("A12_lubrication", "*", None)):
                v, e = m[name], m[name + "_err"]
                s = sel_eta & np.isfinite(v)
                order = np.argsort(m["phi"][s])
                kw = {"mfc": fill} if fill else {}
                errorbar(ax, m["phi"][s][order], v[s][order], e[s][order], marker=marker, color=colour,
                         label=("contact" if name == "A12_contact" else "lubrication") + ", " + eta_label, **kw)
                shown.append(f"St={fmt(st0)} {name.split('_')[1]} {eta_label}: {np.count_nonzero(s)}")
        ax.axhline(0, color="0.6", lw=0.8)
        ax.axvline(ctx.phi_c, color="0.6", lw=0.8, ls=":")
        ax.set(xlabel="φ", title=f"({'a' if st0 > 1 else 'b'}) St = {fmt(st0)}")
        if not np.any(sel):
            ax.text(0.5, 0.5, "no data at this St", transform=ax.transAxes, ha="center")
        ax.grid(alpha=0.3, lw=0.4)
        ax.legend(fontsize=8)
    axes[0].set_ylabel(r"$A_{12}$")
    finish(fig, out, "Fig. 5: fabric anisotropy of the contact and lubrication networks")
    return ", ".join(shown), None


def fig6(ctx, out):
    m = ctx.micro
    if not np.any(np.isfinite(m["xi"])):
        return None, "no xi values (table column or --analysis-dir)"
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4.4))
    sel = st_window(m, 10.0, ctx.args.st_window) & np.isfinite(m["xi"])
    viscous = st_window(m, 0.1, ctx.args.st_window) & np.isfinite(m["xi"])  # the paper's jump is claimed there too
    for sel_st, st_label, fill in ((sel, "St = 10", None), (viscous, "St = 0.1", "none")):
        for label, s, colour, marker in by_eta(m, sel_st):
            order = np.argsort(m["phi"][s])
            errorbar(a, m["phi"][s][order], m["xi"][s][order], m["xi_err"][s][order], marker=marker, color=colour,
                     label=f"{st_label}, {label}", **({"mfc": fill} if fill else {}))
            a.plot(m["phi"][s][order], m["xi"][s][order], "-" if fill is None else "--", color=colour, lw=0.8,
                   alpha=0.5)
    a.axvline(ctx.phi_c, color="0.6", lw=0.8, ls=":")
    a.set(xlabel="φ", ylabel=r"$\xi$ / d", title="(a) St = 10 (filled) and 0.1 (open)")
    sel_b = close(m["phi"], ctx.args.xi_phi) & np.isfinite(m["xi"])
    st = m["gammadot_hat"] / m["eta_hat"]
    for label, s, colour, marker in by_eta(m, sel_b):
        order_b = np.argsort(st[s])
        errorbar(b, st[s][order_b], m["xi"][s][order_b], m["xi_err"][s][order_b], marker=marker, color=colour,
                 label=label)
    b.set(xscale="log", xlabel="St", ylabel=r"$\xi$ / d", title=f"(b) φ = {fmt(ctx.args.xi_phi)}")
    for ax, n in ((a, np.count_nonzero(sel)), (b, np.count_nonzero(sel_b))):
        ax.grid(alpha=0.3, lw=0.4)
        if n:
            ax.legend(fontsize=8)
        if n == 0:
            ax.text(0.5, 0.5, "no data", transform=ax.transAxes, ha="center")
    finish(fig, out, "Fig. 6: velocity correlation length")
    return (f"{np.count_nonzero(sel)} points at St = 10, {np.count_nonzero(viscous)} at St = 0.1, "
            f"{np.count_nonzero(sel_b)} at phi = {fmt(ctx.args.xi_phi)}"), None


# ----------------------------------------------------------------------------------------------- figure 7
FIXED_ST_BRANCHES = (  # fit_model's branches: St, name, its quasistatic set, marker, colour
    (0.1, "viscous", "quasistatic_St_0.1", "o", "tab:blue"),
    (10.0, "inertial", "quasistatic_St_10", "s", "tab:red"),
)


def divergence_fit(fit_doc):
    """The fit's pressure-divergence routes (b), one per fixed-St branch (viscous: St = 0.1, inertial: St = 10),
    those fitted: branch -> the route's joint power laws and phi_c."""
    routes = (fit_doc or {}).get("phi_c_routes") or {}
    out = {}
    for _, branch, _, _, _ in FIXED_ST_BRANCHES:
        route = routes.get("pressure_divergence_" + branch) or {}
        if route.get("status") == "fitted" and route.get("prefactors"):
            out[branch] = route
    return out


def fig7(ctx, out):
    """Each fixed-St branch against |phi - phi_c| at its own phi_c (the branch's route (b), its joint power laws
    drawn dotted; without a fit, the model's phi_c): filled, the rows the fit takes (regime_model.hardest_at_st, at
    the route's hard_rate, HARD_RATE without one), open grey, the softer rows at the same St (within 1%) up to
    SLOW_RATE; each model line against the distance from its own phi_c."""
    t = ctx.t
    joint = getattr(ctx, "divergence_fit", None) or {}
    if not rm.has_values(t, "pressure"):
        return None, "no pressure column with values"
    P, Pe = values(t, "pressure")
    fig, (a, b) = plt.subplots(1, 2, figsize=(10.5, 4.8))
    drawn, qs_distances, fit_lines = [], [], 0
    for st0, branch, qs_set, marker, colour in FIXED_ST_BRANCHES:
        route = joint.get(branch)
        phi_c = route["value"] if route else ctx.phi_c
        hard = rm.hardest_at_st(t["phi"], t["gammadot_hat"], t["eta_hat"], st0,
                                route.get("hard_rate", HARD_RATE) if route else HARD_RATE, np.isfinite(P) & (P > 0))
        softer = (rm.at_st(t["gammadot_hat"], t["eta_hat"], st0) & np.isfinite(P) & (P > 0)
                  & (t["gammadot_hat"] <= SLOW_RATE) & ~hard)
        scale = t["eta_hat"] * t["gammadot_hat"] if st0 < 1 else t["gammadot_hat"] ** 2
        below, above = t["phi"] < phi_c, t["phi"] > phi_c
        where = f"St = {fmt(st0)}"
        for ax, rows, y, ye, d in ((a, below, P / scale, Pe / scale, phi_c - t["phi"]),
                                   (b, above, P, Pe, t["phi"] - phi_c)):
            for sel, style in ((hard & rows, dict(color=colour, label=f"{where}, hardest (φ_c = {phi_c:.4f})")),
                               (softer & rows, dict(color="0.6", mfc="none", label=f"{where}, softer rows"))):
                if np.any(sel):
                    errorbar(ax, d[sel], y[sel], ye[sel], marker=marker, **style)
        drawn.append(f"St={fmt(st0)}: {np.count_nonzero(hard & below)} hardest below phi_c {phi_c:.4g} "
                     f"(+{np.count_nonzero(softer & below)} softer), {np.count_nonzero(hard & above)} above "
                     f"(+{np.count_nonzero(softer & above)} softer)")
        sel = hard & below
        if np.any(sel):
            d = phi_c - t["phi"][sel]
            dd = rate_grid(d, 100, 0.2)
            for label, p, style in ctx.models():
                terms = rm.pressure_terms(p["phi_c"] - dd, st0, 1.0, p)  # eta = 1, rate = St: P_hard/(eta gammadot)
                y = (terms["hard_contact"] + terms["hard_fluid"]) / (st0 if st0 < 1 else st0 ** 2)
                a.plot(dd, y, style, color=colour, lw=0.8, alpha=0.6, label=f"{label}, {where}")
            # The experiments' viscous branch, 1/J(phi) (regime_model.BOYER), at the data's phi (phi_c - dd): unlike
            # the model lines it is not shifted to its own phi_m, so it diverges at phi_c - phi = phi_c - phi_m.
            if st0 < 1:
                a.plot(dd, 1.0 / rm.boyer_viscous_number(phi_c - dd), "-.", color="0.45", lw=1,
                       label=rf"Boyer et al. 2011 (experiments), $\phi_m$ = {fmt(rm.BOYER['phi_m'])}")
        qs = hard & above
        if np.any(qs):
            qs_distances.append(t["phi"][qs] - phi_c)
        # The route's own power laws, over the distances of the rows it took (its "rows").
        for ax, set_name, side in ((a, branch, "below"), (b, qs_set, "above")):
            if route and set_name in route["exponents"]:
                phis = np.array([r["phi"] for r in route["rows"][set_name]])
                d = phi_c - phis if side == "below" else phis - phi_c
                dd = rate_grid(d, 100, 0.2)
                A, beta = route["prefactors"][set_name], route["exponents"][set_name]
                ax.plot(dd, A * dd ** beta, ":", color=colour, lw=1.6, label=f"fixed-St fit, {where}: slope {beta:.2f}")
                fit_lines += 1
    if qs_distances:
        x = np.concatenate(qs_distances)
        dd = rate_grid(x, 100, 0.2)
        for label, p, style in ctx.models():
            b.plot(dd, p["alpha_qs"] * dd ** p["beta_qs"], style, color="tab:green", lw=1,
                   label=f"{label}: {fmt(p['alpha_qs'])} Δφ^{fmt(p['beta_qs'])}")
    a.set(xscale="log", yscale="log", xlabel=r"$\phi_c - \phi$ (each St at its own $\phi_c$)",
          ylabel="scaled pressure", title="(a) φ < φ_c")
    b.set(xscale="log", yscale="log", xlabel=r"$\phi - \phi_c$ (each St at its own $\phi_c$)", ylabel=r"$\hat P$",
          title="(b) φ > φ_c")
    for ax in (a, b):
        ax.grid(alpha=0.3, which="both", lw=0.4)
        ax.legend(fontsize=6.5)
    finish(fig, out, r"Fig. 7: divergence of the pressure at $\phi_c$ (fixed St, $\hat{\dot\gamma} \ll 1$)")
    return ", ".join(drawn) + f"; {fit_lines} fixed-St fit lines", None


# ----------------------------------------------------------------------------------------------- figure 8
def mu_arrays(t):
    mu, mu_err = values(t, "mu")
    s, P = rm.column(t, "sigma_xy"), rm.column(t, "pressure")
    with np.errstate(divide="ignore", invalid="ignore"):
        mu = np.where(np.isfinite(mu), mu, s / P)
        iv = np.where(np.isfinite(rm.column(t, "I_V")), rm.column(t, "I_V"), t["eta_hat"] * t["gammadot_hat"] / P)
        ii = np.where(np.isfinite(rm.column(t, "I_I")), rm.column(t, "I_I"), t["gammadot_hat"] / np.sqrt(P))
    return mu, mu_err, iv, ii


def fig8(ctx, out):
    t = ctx.t
    mu, mu_err, iv, ii = mu_arrays(t)
    ok = np.isfinite(mu) & np.isfinite(iv) & np.isfinite(ii)
    if not np.any(ok):
        return None, "no mu (or sigma_xy and pressure) values"
    panels = [("Ness & Sun K (α = 0.3)", ctx.table1)]
    if ctx.fit:
        panels.append((f"refit K (α = {fmt(ctx.fit['alpha_k'])})", ctx.fit))
    fig, axes = plt.subplots(1, len(panels), figsize=(6 * len(panels) + 1.2, 4.8), squeeze=False)
    rate_norm = matplotlib.colors.LogNorm(vmin=np.nanmin(t["gammadot_hat"]), vmax=np.nanmax(t["gammadot_hat"]))
    for ax, (title, p) in zip(axes[0], panels):
        k = rm.combined_number(iv, ii, p["alpha_k"])
        good = ok & (k > 0)
        fast = good & (t["gammadot_hat"] > 0.1)
        ax.errorbar(k[good], mu[good], yerr=mu_err[good], ls="none", color="0.75", lw=0.6, zorder=1)
        sc = ax.scatter(k[good & ~fast], mu[good & ~fast], c=t["gammadot_hat"][good & ~fast], cmap="viridis",
                        norm=rate_norm, s=12, zorder=2, label=r"data, $\hat{\dot\gamma} \leq 0.1$")
        ax.scatter(k[fast], mu[fast], facecolors="none", edgecolors="0.5", s=14, zorder=2,
                   label=r"$\hat{\dot\gamma} > 0.1$ (outside μ(K), the paper says)")
        kk = np.logspace(math.log10(k[good].min()) - 0.3, math.log10(k[good].max()) + 0.3, 200)
        style = "-" if p is ctx.table1 else "--"
        ax.plot(kk, rm.stress_ratio(kk, p), style, color="k", lw=1.5,
                label=f"μ(K) = {fmt(p['mu_1'])} + {fmt(p['mu_a'])} K^½ + {fmt(p['mu_b'])} K")
        if p is ctx.table1:
            tr = rm.TRULSSON
            ax.plot(kk, rm.trulsson_mu(kk), ":", color="tab:red", lw=1.5,
                    label=f"Trulsson et al. form, μ1={tr['mu_1']}, μ2={tr['mu_2']}, K0={tr['K_0']} (assumed)")
            jj = kk[kk <= BOYER_MAX_J]  # not beyond the experiments' viscous numbers
            ax.plot(jj, rm.boyer_mu(jj), "-.", color="0.45", lw=1.2,
                    label=f"Boyer et al. 2011 μ(J), experiments (K = J at $I_I$ = 0, J ≤ {fmt(BOYER_MAX_J)})")
        ax.set(xscale="log", xlabel="K", ylabel="μ", title=title)
        ax.grid(alpha=0.3, which="both", lw=0.4)
        ax.legend(fontsize=7)
    fig.colorbar(sc, ax=axes[0][-1], label=r"$\hat{\dot\gamma}$")
    finish(fig, out, r"Fig. 8: stress ratio μ vs K = $I_V$ + α $I_I^2$")
    return f"{np.count_nonzero(ok)} points, {len(panels)} panel(s)", None


def read_radial(path):
    """theta, contact and lubrication force columns of an analysis radial.csv."""
    try:
        with open(path) as f:
            rows = list(csv.DictReader(f))
        cols = {k: np.array([float(r[k]) for r in rows]) for k in ("theta", "contact_force", "lubrication_force")}
    except (OSError, KeyError, ValueError, TypeError) as e:
        raise rm.InputError(f"{path}: not a radial.csv of rheodem analyze: {e}")
    if not rows:
        raise rm.InputError(f"{path}: no rows")
    return cols


def fig9(ctx, out):
    """Radial distributions of the contact and lubrication force magnitudes, one state point per regime (the
    analysed point of that regime with the lowest St, then phi), each curve scaled by its maximum."""
    chosen = {}
    for r in sorted(getattr(ctx, "records", []), key=lambda r: (r["gammadot_hat"] / r["eta_hat"], r["phi"])):
        if r["radial"] and r["regime"] in rm.REGIMES and r["regime"] not in chosen:
            chosen[r["regime"]] = r
    if not chosen:
        return None, "no analysis.json with a radial.csv beside it (--analysis-dir)"
    regimes = [g for g in rm.REGIMES if g in chosen]
    fig, axes = plt.subplots(1, len(regimes), subplot_kw={"projection": "polar"},
                             figsize=(3.6 * len(regimes), 4.2), squeeze=False)
    described = []
    for ax, regime in zip(axes[0], regimes):
        r = chosen[regime]
        radial = read_radial(r["radial"])
        theta = np.mod(radial["theta"], 2 * np.pi)
        order = np.argsort(theta)
        for column, label, style in (("contact_force", "contact", "-"), ("lubrication_force", "lubrication", "--")):
            v = radial[column][order]
            if np.nanmax(np.abs(v)) > 0:
                v = v / np.nanmax(np.abs(v))
            ax.plot(np.append(theta[order], theta[order][0] + 2 * np.pi), np.append(v, v[0]), ls=style, lw=1.6,
                    label=label)
        ax.set_yticklabels([])
        ax.set_title(f"{regime}\nphi = {fmt(r['phi'])}, St = {fmt(r['gammadot_hat'] / r['eta_hat'])}", fontsize=9)
        described.append(f"{regime} (phi = {fmt(r['phi'])})")
    axes[0][0].legend(loc="lower left", bbox_to_anchor=(-0.3, -0.25), fontsize=8, frameon=False)
    finish(fig, out, "Radial distributions of the pair forces, one point per regime (|F| / max)")
    return ", ".join(described), None


# ----------------------------------------------------------------------------------------------- inputs
MICRO = ("A12_contact", "A12_lubrication", "xi")


def analysis_records(directory):
    """A12 and xi from every analysis.json under directory: list of dicts (phi, gammadot_hat, eta_hat, q, q_err)."""
    records = []
    for root, _, files in sorted(os.walk(directory)):
        if "analysis.json" not in files:
            continue
        path = os.path.join(root, "analysis.json")
        doc = load_json(path)
        if not isinstance(doc, dict) or not all(isinstance(doc.get(k), (int, float)) for k in
                                                ("phi", "gammadot_hat", "eta_hat")):
            raise rm.InputError(f"{path}: no numeric phi, gammadot_hat and eta_hat")
        rec = {k: float(doc[k]) for k in ("phi", "gammadot_hat", "eta_hat")}
        regime = doc.get("regime")
        rec["regime"] = regime.get("name") if isinstance(regime, dict) else None
        rec["radial"] = os.path.join(root, "radial.csv") if "radial.csv" in files else None
        for name, keys in (("A12_contact", ("fabric", "contact", "A12")),
                           ("A12_lubrication", ("fabric", "lubrication", "A12")), ("xi", ("correlation", "xi"))):
            node = doc
            for k in keys:
                node = node.get(k) if isinstance(node, dict) else None
            mean = node.get("mean") if isinstance(node, dict) else None
            err = node.get("stderr") if isinstance(node, dict) else None
            rec[name] = float(mean) if isinstance(mean, (int, float)) and mean is not None else math.nan
            rec[name + "_err"] = float(err) if isinstance(err, (int, float)) and err is not None else math.nan
        records.append(rec)
    return records


def micro_table(t, records):
    """The table's A12/xi, with the state points it lacks filled from analysis.json records (averaged)."""
    rows = {k: list(rm.column(t, k)) for k in MICRO + tuple(q + "_err" for q in MICRO)}
    for k in ("phi", "gammadot_hat", "eta_hat"):
        rows[k] = list(t[k])
    have = {(round(p, 9), round(g, 12), round(e, 12)) for p, g, e, *m in
            zip(t["phi"], t["gammadot_hat"], t["eta_hat"], *[rm.column(t, q) for q in MICRO]) if np.any(np.isfinite(m))}
    groups = {}
    for r in records:
        key = (round(r["phi"], 9), round(r["gammadot_hat"], 12), round(r["eta_hat"], 12))
        if key not in have:
            groups.setdefault(key, []).append(r)
    for key, recs in groups.items():
        for k in ("phi", "gammadot_hat", "eta_hat"):
            rows[k].append(recs[0][k])
        for q in MICRO:
            v = np.array([r[q] for r in recs])
            e = np.array([r[q + "_err"] for r in recs])
            ok = np.isfinite(v)
            rows[q].append(float(np.mean(v[ok])) if np.any(ok) else math.nan)
            if np.count_nonzero(ok) > 1:  # the spread of the realisations, or their errors combined
                rows[q + "_err"].append(float(np.std(v[ok], ddof=1) / math.sqrt(np.count_nonzero(ok))))
            else:
                rows[q + "_err"].append(float(e[ok][0]) if np.any(ok) and np.isfinite(e[ok][0]) else math.nan)
    micro = {k: np.array(v, dtype=float) for k, v in rows.items()}
    micro["_rows"] = len(rows["phi"])
    return micro


FIGURES = (
    ("fig2a_stress_vs_rate.png", fig2a),
    ("fig2b_viscosity_vs_stokes.png", fig2b),
    ("fig3a_fluid_share_vs_stokes.png", fig3a),
    ("fig3b_fluid_share_vs_rate_below.png", fig3b),
    ("fig3c_fluid_share_vs_rate_above.png", fig3c),
    ("fig5_fabric.png", fig5),
    ("fig6_correlation_length.png", fig6),
    ("fig7_pressure_divergence.png", fig7),
    ("fig8_stress_ratio.png", fig8),
    ("fig9_radial_by_regime.png", fig9),
)


def load(args):
    table = rm.read_flow_curve(args.table)
    steady = rm.steady_mask(table)
    t = rm.subset(table, steady)
    if t["_rows"] == 0:
        raise rm.InputError(f"{args.table}: every row is unsteady (steady_realisations == 0)")
    fit, fit_doc = rm.read_params_json(args.fit) if args.fit else (None, None)
    records = []
    if args.analysis_dir:
        if not os.path.isdir(args.analysis_dir):
            raise rm.InputError(f"{args.analysis_dir}: not a directory")
        records = analysis_records(args.analysis_dir)
    ctx = Context(t, fit, micro_table(t, records), args)
    ctx.records = records
    ctx.divergence_fit = divergence_fit(fit_doc)
    return ctx, int(np.count_nonzero(~steady)), len(records)


def main(argv=None):
    parser = argparse.ArgumentParser(prog="plot_regimes.py", description=__doc__.split("\n")[0],
                                     epilog="See the module docstring for the figures and the columns they need.")
    parser.add_argument("table", metavar="FLOW_CURVE.csv")
    parser.add_argument("--fit", metavar="MODEL_FIT.json", help="model_fit.json of fit_model.py: refit lines")
    parser.add_argument("--analysis-dir", metavar="RUNS", help="directory with analysis.json files (A12, xi)")
    parser.add_argument("--out", required=True, metavar="FIGDIR")
    parser.add_argument("--eta-hat", type=float, default=None, help="eta_hat of Fig. 2 (default: nearest 2.15e-3)")
    parser.add_argument("--inset-phi", type=float, default=0.47)
    parser.add_argument("--xi-phi", type=float, default=0.5)
    parser.add_argument("--st-window", type=float, default=0.25, help="|log10 St/St0| of the St = 10, 0.1 sets")
    parser.add_argument("--critical-fraction", type=float, default=0.1,
                        help="share of its rise at which a series leaves its low-rate value (Fig. 3c inset)")
    args = parser.parse_args(argv)
    try:
        ctx, unsteady, records = load(args)
    except rm.InputError as e:
        print(f"plot_regimes.py: error: {e}", file=sys.stderr)
        return 2
    try:
        os.makedirs(args.out, exist_ok=True)
    except OSError as e:
        print(f"plot_regimes.py: error: {args.out}: {e}", file=sys.stderr)
        return 1
    if unsteady:
        print(f"note: {unsteady} unsteady row(s) (steady_realisations == 0) left out")
    if records:
        print(f"note: {records} analysis.json file(s) read from {args.analysis_dir}")
    def job(name, draw):
        out = os.path.join(args.out, name)
        return name, out, lambda: draw(ctx, out)

    return draw_figures([job(*figure) for figure in FIGURES], error_prefix="plot_regimes.py: ")


if __name__ == "__main__":
    sys.exit(main())
