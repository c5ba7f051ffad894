#!/usr/bin/python3
"""The stability map: does every corner of the parameter space either run with a small energy residual or stop
with a diagnosis?

  /usr/bin/python3 bench/stability_map.py [--rheodem BIN] [--out DIR] [--workers 2] [--count 1000] [--steps 20000]
                                          [--planes rate-viscosity,rate-phi,size-ratio,friction] [--timeout 600]

Each cell is one short run of `rheodem run` from a fresh packing (particles.count spheres, the automatic time step,
`--steps` steps, stresses and energies sampled every 10 steps, nothing discarded), around the base point
phi = 0.55, eta_hat = 2.15e-3, gammadot_hat = 1e-2, size ratio 1.4, mu_p = 1, on four planes:

  rate-viscosity  eta_hat in {1e-6, 1e-4, 1e-2, 1} x gammadot_hat in {1e-6, 1e-4, 1e-2, 1}     (phi 0.55)
  rate-phi        phi in {0.40, 0.50, 0.60, 0.64, 0.70} x gammadot_hat in {1e-4, 1e-2, 1}
  size-ratio      particles.size_ratio in {1, 1.4, 2, 3} x phi in {0.50, 0.62}
  friction        contact.mu_p in {0, 0.1, 1, 10} x gammadot_hat in {1e-4, 1e-2}

A fixed number of steps, not of strain: at gammadot_hat = 1e-6 no affordable run reaches a steady state, but the
energy balance (docs/model.md, energy balance) holds in a transient as well, so a short run tests the integration
wherever it is. Each cell ends in one of:

  ok        exit 0, |residual| <= the run's warning threshold (summary.json energy_balance.warn_above)
  stopped   exit 3 with a diagnosis (an instability: overlap, NaN, energy balance beyond stop_above)
  refused   exit 2 with a message (an impossible input, e.g. a packing that cannot reach phi)
  SILENT    a failure of the map: exit 0 with |residual| above the warning threshold, a NaN in the stresses, an
            undefined residual under shear, any other exit status, or no end within --timeout seconds (a hang)

Writes DIR/stability_map.csv (one row per cell), DIR/stability_map.md (the tables, one per plane) and
DIR/stability_map.png (the planes coloured by outcome, annotated with the residual); prints the tables, the worst
residual of a finished cell and the count of SILENT cells. Exit status 1 when any cell is SILENT.
"""
import argparse
import csv
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BASE = {"packing.phi": 0.55, "fluid.eta_hat": 2.15e-3, "shear.gammadot_hat": 1e-2, "particles.size_ratio": 1.4,
        "contact.mu_p": 1.0}
PLANES = {
    "rate-viscosity": ("fluid.eta_hat", [1e-6, 1e-4, 1e-2, 1.0], "shear.gammadot_hat", [1e-6, 1e-4, 1e-2, 1.0]),
    "rate-phi": ("packing.phi", [0.40, 0.50, 0.60, 0.64, 0.70], "shear.gammadot_hat", [1e-4, 1e-2, 1.0]),
    "size-ratio": ("particles.size_ratio", [1.0, 1.4, 2.0, 3.0], "packing.phi", [0.50, 0.62]),
    "friction": ("contact.mu_p", [0.0, 0.1, 1.0, 10.0], "shear.gammadot_hat", [1e-4, 1e-2]),
}
COLOURS = {"ok": "#4caf50", "stopped": "#ffb300", "refused": "#9e9e9e", "SILENT": "#e53935"}


def last_line(text):
    lines = [line for line in text.strip().splitlines() if line.strip()]
    errors = [line for line in lines if "error" in line or "unstable" in line]
    return (errors or lines or [""])[0][:300]


def run_cell(exe, work, plane, x_key, x, y_key, y, count, steps, timeout):
    sets = dict(BASE, **{x_key: x, y_key: y})
    name = f"{plane}_{x_key}={x:g}_{y_key}={y:g}"
    out = os.path.join(work, name)
    cmd = [exe, "run", os.path.join(ROOT, "bench", "bench-base.toml"), "--out", out, "--set", f"particles.count={count}",
           "--set", f"run.steps={steps}", "--set", "run.sample_every=10", "--set", "run.discard_strain=0",
           "--set", "run.progress_seconds=0", "--set", "output.trajectory_every=0"]
    for key, value in sets.items():
        cmd += ["--set", f"{key}={value!r}"]
    row = {"plane": plane, "x_key": x_key, "x": x, "y_key": y_key, "y": y, "exit": "", "outcome": "", "residual": "",
           "dt": "", "limited_by": "", "sigma_xy": "", "pressure": "", "wall_s": "", "message": ""}
    start = time.monotonic()
    try:
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        row.update(outcome="SILENT", exit="timeout", message=f"no end within {timeout} s (a hang)")
        return row
    row["wall_s"] = round(time.monotonic() - start, 2)
    row["exit"] = r.returncode
    summary = None
    if os.path.isfile(os.path.join(out, "summary.json")):
        with open(os.path.join(out, "summary.json")) as f:
            summary = json.load(f)
    if summary:
        energy = summary.get("energy_balance", {})
        row["residual"] = energy.get("residual", "")
        row["dt"] = summary.get("dt", "")
        row["limited_by"] = summary.get("time_step", {}).get("limited_by", "")
        for q in ("sigma_xy", "pressure"):
            value = summary.get(q)
            row[q] = value.get("mean", "") if isinstance(value, dict) else ""
    if r.returncode == 3:
        row.update(outcome="stopped", message=last_line(r.stderr))
    elif r.returncode == 2:
        row.update(outcome="refused", message=last_line(r.stderr))
    elif r.returncode != 0 or summary is None:
        row.update(outcome="SILENT", message=f"exit {r.returncode}: {last_line(r.stderr)}")
    else:
        warn = summary.get("energy_balance", {}).get("warn_above", math.nan)
        residual = row["residual"]
        stresses = [row[q] for q in ("sigma_xy", "pressure")]
        if any(not isinstance(s, (int, float)) or not math.isfinite(s) for s in stresses):
            row.update(outcome="SILENT", message="finished with a NaN or missing stress")
        elif not isinstance(residual, (int, float)) or not math.isfinite(residual):
            row.update(outcome="SILENT", message="finished without a defined energy residual")
        elif abs(residual) > warn:
            row.update(outcome="SILENT", message=f"finished with residual {residual:.3g} above {warn:g}")
        else:
            row.update(outcome="ok")
    return row


def fmt(v):
    return f"{v:.3g}" if isinstance(v, float) else str(v)


def tables(rows):
    lines = []
    for plane, (x_key, xs, y_key, ys) in PLANES.items():
        cells = {(r["x"], r["y"]): r for r in rows if r["plane"] == plane}
        if not cells:
            continue
        lines += [f"### {plane}: {x_key} (columns) x {y_key} (rows)", "",
                  f"| {y_key} \\ {x_key} | " + " | ".join(fmt(x) for x in xs) + " |",
                  "|---|" + "---|" * len(xs)]
        for y in ys:
            entries = []
            for x in xs:
                r = cells.get((x, y))
                if r is None:
                    entries.append("")
                    continue
                res = f" {r['residual']:.1e}" if isinstance(r["residual"], float) else ""
                entries.append(f"{r['outcome']}{res}")
            lines.append(f"| {fmt(y)} | " + " | ".join(entries) + " |")
        lines.append("")
    return lines


def figure(rows, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, len(PLANES), figsize=(4.2 * len(PLANES), 4.0))
    for ax, (plane, (x_key, xs, y_key, ys)) in zip(axes, PLANES.items()):
        for r in (r for r in rows if r["plane"] == plane):
            i, j = xs.index(r["x"]), ys.index(r["y"])
            ax.add_patch(plt.Rectangle((i - 0.45, j - 0.45), 0.9, 0.9, color=COLOURS[r["outcome"]]))
            label = r["outcome"] if not isinstance(r["residual"], float) else f"{r['outcome']}\n{r['residual']:.1e}"
            ax.text(i, j, label, ha="center", va="center", fontsize=7)
        ax.set_xlim(-0.5, len(xs) - 0.5)
        ax.set_ylim(-0.5, len(ys) - 0.5)
        ax.set_xticks(range(len(xs)), [fmt(x) for x in xs])
        ax.set_yticks(range(len(ys)), [fmt(y) for y in ys])
        ax.set_xlabel(x_key)
        ax.set_ylabel(y_key)
        ax.set_title(plane, fontsize=10)
    fig.suptitle("Stability map: outcome and energy residual of each cell", fontsize=11)
    fig.tight_layout()
    tmp = path + ".tmp.png"
    fig.savefig(tmp, dpi=110)
    os.replace(tmp, path)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rheodem", default=os.path.join(ROOT, "build", "rheodem"))
    ap.add_argument("--out", default=os.path.join(ROOT, "docs", "accuracy"))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--count", type=int, default=1000)
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--timeout", type=float, default=600)
    ap.add_argument("--planes", default=",".join(PLANES))
    args = ap.parse_args()
    planes = args.planes.split(",")
    unknown = [p for p in planes if p not in PLANES]
    if unknown:
        sys.exit(f"stability_map.py: unknown plane(s) {unknown}; known: {list(PLANES)}")
    os.makedirs(args.out, exist_ok=True)
    jobs = [(p, PLANES[p][0], x, PLANES[p][2], y) for p in planes for y in PLANES[p][3] for x in PLANES[p][1]]
    start = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="rheodem-stability-") as work, ThreadPoolExecutor(args.workers) as pool:
        rows = list(pool.map(lambda j: run_cell(args.rheodem, work, *j, args.count, args.steps, args.timeout), jobs))
    wall = time.monotonic() - start
    with open(os.path.join(args.out, "stability_map.csv.tmp"), "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    os.replace(os.path.join(args.out, "stability_map.csv.tmp"), os.path.join(args.out, "stability_map.csv"))
    finished = [r for r in rows if r["outcome"] in ("ok", "SILENT") and isinstance(r["residual"], float)]
    worst = max(finished, key=lambda r: abs(r["residual"]), default=None)
    silent = [r for r in rows if r["outcome"] == "SILENT"]
    counts = {o: sum(r["outcome"] == o for r in rows) for o in COLOURS}
    lines = tables(rows) + [
        f"{len(rows)} cells ({', '.join(f'{n} {o}' for o, n in counts.items())}) of {args.count} spheres and "
        f"{args.steps} steps each, in {wall:.0f} s on {args.workers} worker(s).",
        f"Worst residual of a finished cell: {worst['residual']:.3g} ({worst['plane']}, {worst['x_key']} = "
        f"{fmt(worst['x'])}, {worst['y_key']} = {fmt(worst['y'])})." if worst else "No cell finished.", ""]
    for r in rows:
        if r["outcome"] in ("stopped", "refused", "SILENT"):
            lines.append(f"- {r['outcome']}: {r['plane']} {r['x_key']} = {fmt(r['x'])}, {r['y_key']} = {fmt(r['y'])}: "
                         f"{r['message']}")
    with open(os.path.join(args.out, "stability_map.md.tmp"), "w") as f:
        f.write("\n".join(lines) + "\n")
    os.replace(os.path.join(args.out, "stability_map.md.tmp"), os.path.join(args.out, "stability_map.md"))
    figure(rows, os.path.join(args.out, "stability_map.png"))
    print("\n".join(lines))
    return 1 if silent else 0


if __name__ == "__main__":
    sys.exit(main())
