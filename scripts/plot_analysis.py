#!/usr/bin/python3
"""Figures from the output of `rheodem analyze RUN.h5 --out DIR`.

Usage:
    /usr/bin/python3 scripts/plot_analysis.py DIR

Reads, from DIR (each one optional; a missing file skips its figure with a note):
    radial.csv               theta,contact_force,lubrication_force,relative_velocity
    correlation.csv          r,c,pairs,fit
    fabric.csv               step,strain,contact_pairs,lubrication_pairs,contact_xx..zz,lubrication_xx..zz
    stress_contributions.csv step,strain,sigma_xy,sigma_xy_contact,sigma_xy_fluid,sigma_xy_kinetic,
                             contact_fraction,fluid_fraction
    analysis.json            scalars: phi, gammadot_hat, eta_hat, St, regime.name, correlation.{xi,k,fit_range},
                             fabric.{contact,lubrication}.A12 (any key may be missing)
and writes into DIR:
    radial_forces.png        polar plot of the mean contact (solid) and lubrication (dashed) force magnitude per
                             direction in the flow (x) - gradient (y) plane, each scaled by its maximum
                             (Ness & Sun, Fig. 8a-e); theta from +x towards +y, compressive axis at 135/315 deg
    relative_velocity.png    polar plot of the direction distribution of v'_i - v'_j of interacting pairs,
                             scaled by its maximum (Fig. 8f)
    correlation.png          velocity correlation c(r) with the fit k exp(-r/xi) (xi +- stderr in the legend),
                             linear and semilog-y panels
    fabric.png               A_xy of the contact and lubrication networks vs strain, mean +- stderr as a band,
                             pair counts below
    stress_contributions.png contact, fluid (and kinetic) fractions of sigma_xy vs strain

Columns other than the first of each file may be absent, and a column of only empty/nan values (e.g. no
lubrication without fluid) counts as absent: that curve is left out. A CSV whose header is wrong (an unknown or
repeated column, a required one missing) or with a non-numeric value, or an unreadable analysis.json, is an error:
a message naming the file on stderr and exit status 1, before any figure is written. Every PNG is written to a
temporary file in DIR and renamed over the target, so a figure is either the old one or the complete new one; a
figure that cannot be written is an error too (exit 1). DIR holding none of the CSVs is an error (exit 1).
Prints the figures written (one line each, with what it shows) and a note per figure skipped.
Needs only numpy and matplotlib.
"""
import argparse
import csv
import math
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from script_io import InputError, draw_figures, number_cell, read_json_object, save_figure_atomic  # noqa: E402

FABRIC_COMPONENTS = ("xx", "xy", "xz", "yy", "yz", "zz")
# name -> (required columns, all allowed columns in their documented order); the required columns other than c
# (empty for a bin without pairs) must hold a finite value in every row
LAYOUTS = {
    "radial.csv": (("theta",), ("theta", "contact_force", "lubrication_force", "relative_velocity")),
    "correlation.csv": (("r", "c"), ("r", "c", "pairs", "fit")),
    "fabric.csv": (("step", "strain"),
                   ("step", "strain", "contact_pairs", "lubrication_pairs")
                   + tuple("contact_" + c for c in FABRIC_COMPONENTS)
                   + tuple("lubrication_" + c for c in FABRIC_COMPONENTS)),
    "stress_contributions.csv": (("step", "strain"),
                                 ("step", "strain", "sigma_xy", "sigma_xy_contact", "sigma_xy_fluid",
                                  "sigma_xy_kinetic", "contact_fraction", "fluid_fraction")),
}
CONTACT_COLOUR = "tab:blue"
LUBRICATION_COLOUR = "tab:orange"
KINETIC_COLOUR = "tab:green"


# ------------------------------------------------------------------------------------------------- reading
def read_csv(path, name):
    """Columns of a CSV as float arrays (empty or 'nan' -> nan); columns of only nan are dropped."""
    required, allowed = LAYOUTS[name]
    expected = ",".join(allowed)
    try:
        with open(path, newline="") as f:
            rows = list(csv.reader(f))
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(f"{path}: cannot read: {e}")
    if not rows:
        raise InputError(f"{path}: empty file, expected the header '{expected}'")
    header = [h.strip() for h in rows[0]]
    unknown = [h for h in header if h not in allowed]
    repeated = sorted({h for h in header if header.count(h) > 1})
    missing = [h for h in required if h not in header]
    if unknown or repeated or missing:
        what = []
        if unknown:
            what.append("unknown column(s) " + ", ".join(repr(h) for h in unknown))
        if repeated:
            what.append("repeated column(s) " + ", ".join(repr(h) for h in repeated))
        if missing:
            what.append("missing column(s) " + ", ".join(repr(h) for h in missing))
        raise InputError(f"{path}: wrong header '{','.join(header)}': {'; '.join(what)}; expected '{expected}'")
    data = {h: [] for h in header}
    for lineno, row in enumerate(rows[1:], start=2):
        if not row or all(not cell.strip() for cell in row):
            continue
        if len(row) != len(header):
            raise InputError(f"{path}:{lineno}: {len(row)} fields, the header has {len(header)}")
        for h, cell in zip(header, row):
            data[h].append(number_cell(path, lineno, h, cell))
    columns = {h: np.array(v, dtype=float) for h, v in data.items()}
    for h in required:
        if h != "c" and columns[h].size and not np.all(np.isfinite(columns[h])):
            raise InputError(f"{path}: column '{h}' has empty or non-finite values")
    return {h: v for h, v in columns.items() if h in required or np.any(np.isfinite(v))}


def read_json(path):
    return read_json_object(path)


def lookup(tree, *keys):
    for k in keys:
        if not isinstance(tree, dict) or k not in tree:
            return None
        tree = tree[k]
    return tree


def number(tree, *keys):
    """A finite number at tree[k0][k1].., else None (missing keys, null, strings, nan all mean 'not known')."""
    v = lookup(tree, *keys)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        return None
    return float(v)


def mean_err(tree, *keys):
    """(mean, stderr) from {"mean": .., "stderr": ..} or a bare number; stderr may be None."""
    v = lookup(tree, *keys)
    if isinstance(v, dict):
        return number(v, "mean"), number(v, "stderr")
    return number(tree, *keys), None


# ---------------------------------------------------------------------------------------------- formatting
def fmt(x):
    return f"{x:.3g}"


def fmt_pm(mean, err):
    if err is None or err <= 0:
        return fmt(mean)
    decimals = 1 - int(math.floor(math.log10(err)))
    if 0 <= decimals <= 8 and abs(mean) < 1e6:
        return f"{mean:.{decimals}f} ± {err:.{decimals}f}"
    return f"{mean:.3g} ± {err:.2g}"


def run_title(meta):
    parts = []
    for key, label in (("phi", r"$\phi$"), ("gammadot_hat", r"$\hat{\dot{\gamma}}$"),
                       ("eta_hat", r"$\hat{\eta}_f$"), ("St", "St")):
        v = number(meta, key)
        if v is not None:
            parts.append(f"{label} = {fmt(v)}")
    regime = lookup(meta, "regime", "name")
    if isinstance(regime, str) and regime:
        parts.append(f"{regime} regime")
    return ", ".join(parts)


def set_title(fig, heading, meta):
    sub = run_title(meta)
    fig.suptitle(heading + ("\n" + sub if sub else ""), fontsize=11)


# ------------------------------------------------------------------------------------------------- writing
def save_atomic(fig, path):
    """The figure as PNG at `path`, atomically (script_io.save_figure_atomic); closed either way."""
    save_figure_atomic(fig, path)


# ------------------------------------------------------------------------------------------------- figures
def closed(theta, values):
    order = np.argsort(theta)
    t, v = theta[order], values[order]
    return np.append(t, t[0] + 2 * np.pi), np.append(v, v[0])


def scaled(values):
    """Values over their largest finite value, or None when there is nothing positive to show."""
    finite = values[np.isfinite(values)]
    if finite.size == 0 or finite.max() <= 0:
        return None
    return values / finite.max()


def peak_deg(theta, values):
    v = np.where(np.isfinite(values), values, -np.inf)
    return math.degrees(theta[int(np.argmax(v))]) % 360.0


def polar_axes(fig):
    ax = fig.add_subplot(projection="polar")
    ax.set_ylim(0, 1.1)
    ax.set_rticks([0.25, 0.5, 0.75, 1.0])
    ax.tick_params(axis="y", labelsize=8)
    for angle, label in ((3 * np.pi / 4, "compression"), (np.pi / 4, "extension")):
        for a in (angle, angle + np.pi):
            ax.plot([a, a], [0, 1.1], color="0.6", lw=0.8, ls=":", zorder=1)
        ax.text(angle, 1.2, label, color="0.4", fontsize=8, ha="center", va="center",
                rotation=math.degrees(angle) - 90, rotation_mode="anchor")
    labels = [f"{a}°" for a in range(0, 360, 45)]
    labels[0] = "0°\n+x (flow)"
    labels[2] = "+y (gradient)\n90°"
    ax.set_thetagrids(range(0, 360, 45), labels)
    return ax


def radial_forces(radial, meta, out):
    theta = np.mod(radial["theta"], 2 * np.pi)
    curves = []
    for column, label, style, colour in (("contact_force", "contact", "-", CONTACT_COLOUR),
                                         ("lubrication_force", "lubrication", "--", LUBRICATION_COLOUR)):
        values = scaled(radial[column]) if column in radial else None
        if values is not None:
            curves.append((label, values, style, colour))
    if not curves:
        return None, "no contact or lubrication force columns with values in radial.csv"
    fig = plt.figure(figsize=(6.4, 6.4))
    ax = polar_axes(fig)
    described = []
    for label, values, style, colour in curves:
        t, v = closed(theta, values)
        ax.plot(t, v, ls=style, color=colour, lw=2, label=f"{label} force", zorder=3)
        described.append(f"{label} (max at {peak_deg(theta, values):.0f}°)")
    ax.legend(loc="lower left", bbox_to_anchor=(-0.12, -0.12), fontsize=9, frameon=False)
    set_title(fig, "Radial force distribution (|F| scaled by its maximum)", meta)
    fig.subplots_adjust(top=0.82, bottom=0.1)
    save_atomic(fig, out)
    return ", ".join(described), None


def relative_velocity(radial, meta, out):
    values = scaled(radial["relative_velocity"]) if "relative_velocity" in radial else None
    if values is None:
        return None, "no relative_velocity column with values in radial.csv"
    theta = np.mod(radial["theta"], 2 * np.pi)
    fig = plt.figure(figsize=(6.4, 6.4))
    ax = polar_axes(fig)
    t, v = closed(theta, values)
    total = np.nansum(radial["relative_velocity"])
    ax.plot(t, v, color="tab:purple", lw=2, zorder=3,
            label=f"fraction of pairs, scaled by its max ({fmt(np.nanmax(radial['relative_velocity']))})")
    ax.fill(t, v, color="tab:purple", alpha=0.15, zorder=2)
    ax.legend(loc="lower left", bbox_to_anchor=(-0.12, -0.12), fontsize=9, frameon=False)
    set_title(fig, r"Direction of the relative velocity $\mathbf{v}'_i - \mathbf{v}'_j$ of interacting pairs", meta)
    fig.subplots_adjust(top=0.82, bottom=0.1)
    save_atomic(fig, out)
    note = "" if abs(total - 1) < 1e-3 else f", fractions sum to {fmt(total)}"
    return f"relative velocity (max at {peak_deg(theta, values):.0f}°{note})", None


def correlation(corr, meta, out):
    r, c = corr["r"], corr["c"]
    have = np.isfinite(c)
    if "pairs" in corr:
        have &= np.nan_to_num(corr["pairs"]) > 0
    if not np.any(have):
        return None, "no bins with pairs and a value in correlation.csv"
    k = number(meta, "correlation", "k")
    xi, xi_err = mean_err(meta, "correlation", "xi")
    fit_range = lookup(meta, "correlation", "fit_range")
    if not (isinstance(fit_range, list) and len(fit_range) == 2
            and all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in fit_range)):
        fit_range = None
    fit_r = fit_c = None
    if "fit" in corr:
        ok = np.isfinite(corr["fit"])
        fit_r, fit_c = r[ok], corr["fit"][ok]
    elif k is not None and xi is not None and xi > 0:
        fit_r = np.linspace(max(0.0, r.min()), r.max(), 200)
        fit_c = k * np.exp(-fit_r / xi)
    if fit_r is not None:
        order = np.argsort(fit_r)
        fit_r, fit_c = fit_r[order], fit_c[order]
    label = r"fit $k\,e^{-r/\xi}$"
    values = []
    if xi is not None:
        values.append(r"$\xi$ = " + fmt_pm(xi, xi_err))
    if k is not None:
        values.append(f"$k$ = {fmt(k)}")
    if values:
        label += ": " + ", ".join(values)

    fig, (lin, log) = plt.subplots(1, 2, figsize=(11, 4.6))
    positive = have & (c > 0)
    for ax in (lin, log):
        if fit_range is not None:
            ax.axvspan(min(fit_range), max(fit_range), color="0.9", zorder=0, label="fit range")
        mask = have if ax is lin else positive
        ax.plot(r[mask], c[mask], "o", ms=4, color=CONTACT_COLOUR, label="c(r)", zorder=3)
        if fit_r is not None:
            fm = fit_c > 0 if ax is log else np.ones_like(fit_c, dtype=bool)
            ax.plot(fit_r[fm], fit_c[fm], "-", color="tab:red", lw=1.8, label=label, zorder=4)
        ax.set_xlabel("r / d")
        ax.grid(alpha=0.3)
    lin.axhline(0, color="0.5", lw=0.8)
    lin.set_ylabel("velocity correlation c(r)")
    lin.legend(fontsize=9)
    log.set_title("positive c(r), log scale", fontsize=10)
    if np.any(positive):
        log.set_yscale("log")
        log.legend(fontsize=9)
    else:
        log.text(0.5, 0.5, "no positive c(r)", transform=log.transAxes, ha="center", va="center")
    set_title(fig, "Velocity correlation", meta)
    fig.tight_layout()
    save_atomic(fig, out)
    desc = f"{int(np.count_nonzero(have))} points"
    if fit_r is not None:
        desc += ", fit"
    if xi is not None:
        desc += f", xi = {fmt_pm(xi, xi_err)}"
    return desc, None


def fabric(fab, meta, out):
    strain = fab["strain"]
    nets = []
    for net, colour in (("contact", CONTACT_COLOUR), ("lubrication", LUBRICATION_COLOUR)):
        if net + "_xy" in fab:
            nets.append((net, colour))
    if not nets or strain.size == 0:
        return None, "no contact_xy or lubrication_xy values in fabric.csv"
    counts = [(net, colour) for net, colour in (("contact", CONTACT_COLOUR), ("lubrication", LUBRICATION_COLOUR))
              if net + "_pairs" in fab]
    if counts:
        fig, (ax, axn) = plt.subplots(2, 1, figsize=(8, 6.4), sharex=True, gridspec_kw={"height_ratios": [3, 1.3]})
    else:
        fig, ax = plt.subplots(figsize=(8, 4.8))
        axn = None
    order = np.argsort(strain)
    described = []
    for net, colour in nets:
        style = "-" if net == "contact" else "--"
        a12 = fab[net + "_xy"]
        ax.plot(strain[order], a12[order], style, color=colour, lw=1.4, label=f"{net} network")
        mean, err = mean_err(meta, "fabric", net, "A12")
        what = net
        if mean is not None:
            ax.axhline(mean, color=colour, lw=1, ls=":")
            if err is not None and err > 0:
                ax.axhspan(mean - err, mean + err, color=colour, alpha=0.2, lw=0,
                           label=r"$\langle A_{xy}\rangle$ = " + fmt_pm(mean, err))
            else:
                ax.plot([], [], ":", color=colour, label=r"$\langle A_{xy}\rangle$ = " + fmt(mean))
            what += f" (mean {fmt_pm(mean, err)})"
        described.append(what)
    ax.axhline(0, color="0.5", lw=0.8)
    ax.set_ylabel(r"$A_{xy}$ of $\langle\mathbf{nn}\rangle - \mathbf{I}/3$")
    ax.legend(fontsize=9, ncol=2)
    ax.grid(alpha=0.3)
    if axn is not None:
        for net, colour in counts:
            axn.plot(strain[order], fab[net + "_pairs"][order], "-" if net == "contact" else "--",
                     color=colour, lw=1.2, label=f"{net} pairs")
        axn.set_ylabel("pairs")
        axn.legend(fontsize=8)
        axn.grid(alpha=0.3)
        axn.set_xlabel("strain")
    else:
        ax.set_xlabel("strain")
    set_title(fig, "Fabric anisotropy of the contact and lubrication networks", meta)
    fig.tight_layout()
    save_atomic(fig, out)
    return ", ".join(described), None


def stress_contributions(st, meta, out):
    strain = st["strain"]
    curves = []
    for column, label, style, colour in (("contact_fraction", "contact", "-", CONTACT_COLOUR),
                                         ("fluid_fraction", "fluid", "--", LUBRICATION_COLOUR)):
        if column in st:
            curves.append((st[column], label, style, colour))
    if "sigma_xy_kinetic" in st and "sigma_xy" in st:
        with np.errstate(divide="ignore", invalid="ignore"):
            kinetic = st["sigma_xy_kinetic"] / st["sigma_xy"]
        if np.any(np.isfinite(kinetic)):
            curves.append((kinetic, "kinetic", ":", KINETIC_COLOUR))
    if not curves or strain.size == 0:
        return None, "no contact_fraction or fluid_fraction values in stress_contributions.csv"
    order = np.argsort(strain)
    fig, ax = plt.subplots(figsize=(8, 4.8))
    for values, label, style, colour in curves:
        ax.plot(strain[order], values[order], style, color=colour, lw=1.5,
                label=rf"{label}: $\sigma^{{{label[0]}}}_{{xy}}/\sigma_{{xy}}$")
    ax.axhline(0, color="0.5", lw=0.8)
    ax.axhline(1, color="0.5", lw=0.8)
    ax.set_xlabel("strain")
    ax.set_ylabel(r"fraction of $\sigma_{xy}$")
    ax.legend(fontsize=9)
    ax.grid(alpha=0.3)
    set_title(fig, "Contributions to the shear stress", meta)
    fig.tight_layout()
    save_atomic(fig, out)
    return ", ".join(label for _, label, _, _ in curves), None


# ---------------------------------------------------------------------------------------------------- main
FIGURES = (  # output, input, drawing function
    ("radial_forces.png", "radial.csv", radial_forces),
    ("relative_velocity.png", "radial.csv", relative_velocity),
    ("correlation.png", "correlation.csv", correlation),
    ("fabric.png", "fabric.csv", fabric),
    ("stress_contributions.png", "stress_contributions.csv", stress_contributions),
)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                     epilog="See the module docstring for the files read and written.")
    parser.add_argument("dir", metavar="DIR", help="the --out directory of `rheodem analyze`")
    args = parser.parse_args(argv)
    directory = args.dir
    if not os.path.isdir(directory):
        print(f"error: {directory}: not a directory", file=sys.stderr)
        return 1
    # Read and check every input before writing anything.
    try:
        tables = {}
        for name in LAYOUTS:
            path = os.path.join(directory, name)
            if os.path.exists(path):
                tables[name] = read_csv(path, name)
        json_path = os.path.join(directory, "analysis.json")
        meta = read_json(json_path) if os.path.exists(json_path) else {}
    except InputError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    if not tables:
        print(f"error: {directory}: none of {', '.join(LAYOUTS)} found (is it the --out directory of "
              "`rheodem analyze`?)", file=sys.stderr)
        return 1
    if not meta:
        print(f"note: no {json_path}: figures without the run parameters and fitted values")
    def job(figure, source, draw):
        out = os.path.join(directory, figure)
        if source not in tables:
            return figure, out, lambda: (None, f"{os.path.join(directory, source)} not found")
        return figure, out, lambda: draw(tables[source], meta, out)

    return draw_figures([job(*figure) for figure in FIGURES])


if __name__ == "__main__":
    sys.exit(main())
