#!/usr/bin/python3
"""scripts/plot_analysis.py against synthetic `rheodem analyze` output: figures, missing parts, bad input.

  /usr/bin/python3 tests/analysis/test_plot_analysis.py PLOT_ANALYSIS_PY WORKDIR

Writes radial.csv (contact forces peaked along the compressive axis 3pi/4, 7pi/4, lubrication along the extensional
axis, relative velocities along the compressive axis), correlation.csv (k exp(-r/xi) with noise, empty bins at
large r), fabric.csv, stress_contributions.csv and analysis.json into directories under WORKDIR, runs the script
with /usr/bin/python3 and checks
  0. the checks themselves: a blank PNG, a text file and a truncated PNG are each rejected;
  1. everything present: exit 0, the five PNGs valid (magic bytes, size, readable, pixel variance > 0), each
     listed in the output with what it shows (peak directions of the radial curves, xi), no other file left;
  2. no lubrication column in radial.csv, no fabric.csv, no lubrication in analysis.json: exit 0, four figures,
     a note naming fabric.csv, radial_forces.png drawn without lubrication (and different from case 1's);
  3. a run without fluid (lubrication and fluid columns present but empty) and no analysis.json: exit 0, five
     figures, lubrication/fluid curves left out;
  4. a wrong header (in the last file read, and in the first), a non-numeric value: exit 1, the file named on
     stderr, no PNG written, an earlier PNG left as it was, no temporary file left;
  5. a figure that cannot be written (its name taken by a directory): exit 1, named on stderr, no temporary
     file left, the figures before it complete;
  6. a directory with none of the inputs: exit 1.
Exit status 1 with a list of failures otherwise.
"""
import json
import math
import os
import re
import shutil
import subprocess
import sys

import numpy as np

import matplotlib

matplotlib.use("Agg")
import matplotlib.image as mpimg  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402

PYTHON = "/usr/bin/python3"
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
FIGURES = ("radial_forces.png", "relative_velocity.png", "correlation.png", "fabric.png", "stress_contributions.png")
INPUTS = ("radial.csv", "correlation.csv", "fabric.csv", "stress_contributions.csv", "analysis.json")
COMPONENTS = ("xx", "xy", "xz", "yy", "yz", "zz")
RADIAL_HEADER = ["theta", "contact_force", "lubrication_force", "relative_velocity"]
CORRELATION_HEADER = ["r", "c", "pairs", "fit"]
FABRIC_HEADER = (["step", "strain", "contact_pairs", "lubrication_pairs"] + ["contact_" + c for c in COMPONENTS]
                 + ["lubrication_" + c for c in COMPONENTS])
STRESS_HEADER = ["step", "strain", "sigma_xy", "sigma_xy_contact", "sigma_xy_fluid", "sigma_xy_kinetic",
                 "contact_fraction", "fluid_fraction"]
XI, XI_ERR, K = 2.0, 0.08, 0.8
MIN_BYTES, MAX_BYTES = 8000, 5_000_000

failures = []


def fail(msg):
    failures.append(msg)
    print("FAIL: " + msg)


# ---------------------------------------------------------------------------------------------- synthetic data
def write_csv(path, header, rows):
    def cell(v):
        if v is None or (isinstance(v, float) and math.isnan(v)):
            return ""
        return repr(float(v)) if isinstance(v, float) else str(v)
    with open(path, "w") as f:
        f.write(",".join(header) + "\n")
        for row in rows:
            f.write(",".join(cell(v) for v in row) + "\n")


def peaked(theta, axis, width=3.0):
    """A distribution over theta with maxima along axis and axis + pi."""
    return np.exp(width * (np.cos(2 * (theta - axis)) - 1))


def make_inputs(d, lubrication=True, fluid=True, fabric=True, meta=True):
    """Synthetic analyze output in d. lubrication=False drops the lubrication column of radial.csv and the
    lubrication fabric from analysis.json; fluid=False keeps every column but leaves lubrication/fluid empty."""
    rng = np.random.default_rng(7)
    os.makedirs(d, exist_ok=True)
    nbins = 36
    theta = (np.arange(nbins) + 0.5) * 2 * np.pi / nbins
    contact = 0.15 + peaked(theta, 3 * np.pi / 4)
    contact /= contact.max()
    lube = 0.6 + 0.4 * peaked(theta, np.pi / 4, width=1.5)
    lube /= lube.max()
    relvel = 0.3 + peaked(theta, 3 * np.pi / 4, width=2.0)
    relvel /= relvel.sum()
    header = list(RADIAL_HEADER)
    rows = []
    for t, c, lu, v in zip(theta, contact, lube, relvel):
        rows.append([t, c, lu if fluid else math.nan, v])
    if not lubrication:
        header.remove("lubrication_force")
        rows = [[r[0], r[1], r[3]] for r in rows]
    write_csv(os.path.join(d, "radial.csv"), header, rows)

    r = np.arange(0.25, 20.0, 0.5)
    pairs = (4000 * r ** 2).astype(int)
    pairs[r > 17] = 0
    c = K * np.exp(-r / XI) + rng.normal(0, 0.01, r.size)
    rows = [[ri, (ci if p else math.nan), int(p), K * math.exp(-ri / XI)] for ri, ci, p in zip(r, c, pairs)]
    write_csv(os.path.join(d, "correlation.csv"), CORRELATION_HEADER, rows)

    if fabric:
        rows = []
        for i in range(60):
            step, strain = 1000 * i, 0.1 * i
            cp, lp = 3000 + int(rng.integers(-50, 50)), (1500 + int(rng.integers(-50, 50))) if fluid else 0
            ca = rng.normal(0, 0.01, 6) + np.array([0.02, -0.1, 0.0, 0.03, 0.0, -0.05])
            la = rng.normal(0, 0.01, 6) + np.array([-0.01, -0.02, 0.0, 0.01, 0.0, 0.0])
            rows.append([step, strain, cp, lp] + list(ca) + (list(la) if fluid else [math.nan] * 6))
        write_csv(os.path.join(d, "fabric.csv"), FABRIC_HEADER, rows)

    rows = []
    for i in range(60):
        s_c, s_f, s_k = 0.3 + rng.normal(0, 0.02), (0.65 + rng.normal(0, 0.02)) if fluid else 0.0, 0.05
        total = s_c + s_f + s_k
        rows.append([1000 * i, 0.1 * i, total, s_c, s_f if fluid else math.nan, s_k, s_c / total,
                     s_f / total if fluid else math.nan])
    write_csv(os.path.join(d, "stress_contributions.csv"), STRESS_HEADER, rows)

    if meta:
        m = {"correlation": {"xi": {"mean": XI, "stderr": XI_ERR}, "k": K, "fit_range": [1.0, 10.0]},
             "fabric": {"contact": {"A12": {"mean": -0.1, "stderr": 0.004}},
                        "lubrication": {"A12": {"mean": -0.02, "stderr": 0.003}}},
             "regime": {"name": "viscous", "rule": "St < 1 and gammadot_hat < 0.01"},
             "St": 0.1, "phi": 0.5, "gammadot_hat": 1e-4, "eta_hat": 2.15e-3}
        if not lubrication:
            del m["fabric"]["lubrication"]
        with open(os.path.join(d, "analysis.json"), "w") as f:
            json.dump(m, f, indent=1)


def fresh(name, **kw):
    d = os.path.join(WORK, name)
    shutil.rmtree(d, ignore_errors=True)
    make_inputs(d, **kw)
    return d


# ------------------------------------------------------------------------------------------------------ checks
def png_problem(path):
    """Why path is not a valid, non-blank PNG of reasonable size, or None."""
    if not os.path.isfile(path):
        return "missing"
    size = os.path.getsize(path)
    with open(path, "rb") as f:
        magic = f.read(8)
    if magic != PNG_MAGIC:
        return f"not a PNG (starts with {magic!r})"
    if not MIN_BYTES <= size <= MAX_BYTES:
        return f"{size} bytes, outside [{MIN_BYTES}, {MAX_BYTES}]"
    try:
        img = mpimg.imread(path)
    except Exception as e:  # noqa: BLE001 - any reader failure is the finding
        return f"unreadable: {e}"
    if img.ndim != 3 or img.shape[0] < 300 or img.shape[1] < 300:
        return f"image shape {img.shape}"
    rgb = img[..., :3].astype(float)
    if not rgb.var() > 0:
        return "blank (pixel variance 0)"
    return None


def check_png(path, what):
    p = png_problem(path)
    if p:
        fail(f"{what}: {os.path.basename(path)}: {p}")


def run(d):
    return subprocess.run([PYTHON, SCRIPT, d], capture_output=True, text=True, timeout=240)


def check_exit(r, want, what):
    if r.returncode != want:
        fail(f"{what}: exit {r.returncode}, expected {want}\nstdout:\n{r.stdout}\nstderr:\n{r.stderr}")
        return False
    return True


def check_listing(d, expect, what):
    """d holds exactly expect: no temporary or other stray file."""
    have = set(os.listdir(d))
    if have != set(expect):
        fail(f"{what}: {d} holds {sorted(have)}, expected {sorted(expect)} "
             f"(extra {sorted(have - set(expect))}, missing {sorted(set(expect) - have)})")


def written_line(stdout, figure):
    """What the script says it drew in figure (the text after 'DIR/figure:'), or None if not listed."""
    for line in stdout.splitlines():
        m = re.search(r"(^|/)" + re.escape(figure) + r":(.*)$", line.strip())
        if m:
            return m.group(2).strip()
    return None


def peak_of(line, curve):
    m = re.search(re.escape(curve) + r" \(max at (-?[0-9.]+)°", line or "")
    return float(m.group(1)) if m else None


def check_axis(line, curve, axis_deg, what):
    got = peak_of(line, curve)
    if got is None:
        fail(f"{what}: no '{curve} (max at ..°)' in {line!r}")
        return
    diff = min(abs((got - a + 180) % 360 - 180) for a in (axis_deg, axis_deg + 180))
    if diff > 10:
        fail(f"{what}: {curve} peaks at {got}°, expected {axis_deg}° or {axis_deg + 180}°")


def pixels(path):
    return mpimg.imread(path)[..., :3]


# ------------------------------------------------------------------------------------------------------- cases
def case_checks_themselves():
    d = os.path.join(WORK, "self-check")
    shutil.rmtree(d, ignore_errors=True)
    os.makedirs(d)
    blank = os.path.join(d, "blank.png")
    plt.imsave(blank, np.ones((600, 600)), cmap="gray", vmin=0, vmax=1)
    with open(blank, "ab") as f:  # pad past MIN_BYTES so only the blankness check can reject it
        f.write(b"\0" * MIN_BYTES)
    text = os.path.join(d, "text.png")
    with open(text, "w") as f:
        f.write("not a png\n" * 2000)
    good = os.path.join(d, "good.png")
    fig, ax = plt.subplots(figsize=(6, 5))
    ax.plot(np.arange(100), np.sin(np.arange(100) / 5.0))
    ax.text(5, 0.5, "x" * 40)
    fig.savefig(good, dpi=120)
    plt.close(fig)
    truncated = os.path.join(d, "truncated.png")
    with open(good, "rb") as f:
        data = f.read()
    with open(truncated, "wb") as f:
        f.write(data[: len(data) // 2])
    if png_problem(good) is not None:
        fail(f"self-check: a real figure is rejected: {png_problem(good)}")
    for path, expect in ((blank, "blank"), (text, "not a PNG"), (truncated, "")):
        p = png_problem(path)
        if p is None or expect not in p:
            fail(f"self-check: {os.path.basename(path)} not rejected as expected ({p!r})")


def case_full():
    d = fresh("full")
    r = run(d)
    if not check_exit(r, 0, "full"):
        return None
    for fig in FIGURES:
        check_png(os.path.join(d, fig), "full")
        if written_line(r.stdout, fig) is None:
            fail(f"full: {fig} not listed as written:\n{r.stdout}")
    if "skipped" in r.stdout:
        fail(f"full: a figure skipped:\n{r.stdout}")
    line = written_line(r.stdout, "radial_forces.png")
    check_axis(line, "contact", 135, "full radial_forces")
    check_axis(line, "lubrication", 45, "full radial_forces")
    check_axis(written_line(r.stdout, "relative_velocity.png"), "relative velocity", 135, "full relative_velocity")
    corr = written_line(r.stdout, "correlation.png") or ""
    m = re.search(r"xi = ([-0-9.e]+) ± ([-0-9.e]+)", corr)
    if not m or abs(float(m.group(1)) - XI) > 0.01 * XI or abs(float(m.group(2)) - XI_ERR) > 0.01 * XI_ERR:
        fail(f"full: correlation.png not described with xi = {XI} ± {XI_ERR}: {corr!r}")
    fab = written_line(r.stdout, "fabric.png") or ""
    if "contact" not in fab or "lubrication" not in fab:
        fail(f"full: fabric.png should show both networks: {fab!r}")
    st = written_line(r.stdout, "stress_contributions.png") or ""
    if "contact" not in st or "fluid" not in st:
        fail(f"full: stress_contributions.png should show contact and fluid: {st!r}")
    check_listing(d, INPUTS + FIGURES, "full")
    # A second run over the first replaces the figures cleanly.
    r = run(d)
    check_exit(r, 0, "full, second run")
    check_listing(d, INPUTS + FIGURES, "full, second run")
    return os.path.join(d, "radial_forces.png")


def case_no_lubrication(full_radial):
    d = fresh("no-lubrication", lubrication=False, fabric=False)
    with open(os.path.join(d, "radial.csv")) as f:
        if "lubrication" in f.readline():
            fail("no-lubrication: setup: radial.csv still has a lubrication column")
    r = run(d)
    if not check_exit(r, 0, "no-lubrication"):
        return
    present = [f for f in FIGURES if f != "fabric.png"]
    for fig in present:
        check_png(os.path.join(d, fig), "no-lubrication")
    if os.path.exists(os.path.join(d, "fabric.png")):
        fail("no-lubrication: fabric.png written without fabric.csv")
    if not re.search(r"skipped fabric\.png.*fabric\.csv", r.stdout + r.stderr):
        fail(f"no-lubrication: no note that fabric.png is skipped for want of fabric.csv:\n{r.stdout}{r.stderr}")
    line = written_line(r.stdout, "radial_forces.png")
    check_axis(line, "contact", 135, "no-lubrication radial_forces")
    if line is None or "lubrication" in line:
        fail(f"no-lubrication: radial_forces.png should show contact only: {line!r}")
    if full_radial and os.path.exists(full_radial) and os.path.exists(os.path.join(d, "radial_forces.png")):
        a, b = pixels(full_radial), pixels(os.path.join(d, "radial_forces.png"))
        if a.shape == b.shape and np.array_equal(a, b):
            fail("no-lubrication: radial_forces.png identical to the one with lubrication")
    check_listing(d, tuple(i for i in INPUTS if i != "fabric.csv") + tuple(present), "no-lubrication")


def case_no_fluid():
    d = fresh("no-fluid", fluid=False, meta=False)
    r = run(d)
    if not check_exit(r, 0, "no-fluid"):
        return
    for fig in FIGURES:
        check_png(os.path.join(d, fig), "no-fluid")
    for fig, absent in (("radial_forces.png", "lubrication"), ("fabric.png", "lubrication"),
                        ("stress_contributions.png", "fluid")):
        line = written_line(r.stdout, fig)
        if line is None or absent in line:
            fail(f"no-fluid: {fig} should be drawn without {absent}: {line!r}")
    if "xi =" in (written_line(r.stdout, "correlation.png") or ""):
        fail("no-fluid: xi reported without analysis.json")
    check_listing(d, tuple(i for i in INPUTS if i != "analysis.json") + FIGURES, "no-fluid")


def replace_header(path, old, new):
    with open(path) as f:
        lines = f.read().split("\n")
    if old not in lines[0]:
        fail(f"setup: {old!r} not in the header of {path}")
    lines[0] = lines[0].replace(old, new)
    with open(path, "w") as f:
        f.write("\n".join(lines))


def append(path, text):
    with open(path, "a") as f:
        f.write(text)


def case_bad_input():
    stale = b"stale figure, must survive a failed run"
    for name, file, edit in (
            ("bad-header-last", "stress_contributions.csv",
             lambda p: replace_header(p, "fluid_fraction", "fluid_frac")),
            ("bad-header-first", "radial.csv", lambda p: replace_header(p, "theta", "angle")),
            ("bad-header-repeated", "fabric.csv", lambda p: replace_header(p, "contact_yy", "contact_xy")),
            ("bad-value", "correlation.csv", lambda p: append(p, "20.25,abc,5,0.1\n"))):
        d = fresh(name)
        edit(os.path.join(d, file))
        with open(os.path.join(d, "fabric.png"), "wb") as f:
            f.write(stale)
        r = run(d)
        check_exit(r, 1, name)
        if file not in r.stderr:
            fail(f"{name}: stderr does not name {file}:\n{r.stderr}")
        if "Traceback" in r.stderr:
            fail(f"{name}: a traceback instead of a message:\n{r.stderr}")
        with open(os.path.join(d, "fabric.png"), "rb") as f:
            if f.read() != stale:
                fail(f"{name}: the earlier fabric.png was changed")
        check_listing(d, INPUTS + ("fabric.png",), name)


def case_unwritable():
    d = fresh("unwritable")
    os.makedirs(os.path.join(d, "correlation.png", "keep"))
    r = run(d)
    check_exit(r, 1, "unwritable")
    if "correlation.png" not in r.stderr:
        fail(f"unwritable: stderr does not name correlation.png:\n{r.stderr}")
    if "Traceback" in r.stderr:
        fail(f"unwritable: a traceback instead of a message:\n{r.stderr}")
    if not os.path.isdir(os.path.join(d, "correlation.png", "keep")):
        fail("unwritable: the directory in the way was removed")
    for fig in ("radial_forces.png", "relative_velocity.png"):
        check_png(os.path.join(d, fig), "unwritable")
    check_listing(d, INPUTS + ("correlation.png", "radial_forces.png", "relative_velocity.png"), "unwritable")


def case_empty():
    d = os.path.join(WORK, "empty")
    shutil.rmtree(d, ignore_errors=True)
    os.makedirs(d)
    r = run(d)
    check_exit(r, 1, "empty directory")
    if r.returncode == 1 and not r.stderr.strip():
        fail("empty directory: exit 1 without a message")
    check_listing(d, (), "empty directory")


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    SCRIPT, WORK = os.path.abspath(sys.argv[1]), os.path.abspath(sys.argv[2])
    os.makedirs(WORK, exist_ok=True)
    case_checks_themselves()
    radial = case_full()
    case_no_lubrication(radial)
    case_no_fluid()
    case_bad_input()
    case_unwritable()
    case_empty()
    if failures:
        print(f"\n{len(failures)} failure(s):")
        for f in failures:
            print("  - " + f.split("\n")[0])
        sys.exit(1)
    print("all plot_analysis.py checks passed")
