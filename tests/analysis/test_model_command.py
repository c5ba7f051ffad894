#!/usr/bin/python3
"""`rheodem model`: value lists and ranges, --table, --params with flag overrides, output, bad input.

  /usr/bin/python3 tests/analysis/test_model_command.py RHEODEM MODEL_MD WORKDIR

  1. --phi/--eta-hat/--gammadot-hat lists and ranges make the grid phi x eta_hat x gammadot_hat in that order,
     log ranges exact at decades, linear ranges with both ends; the printed table has one line per point;
  2. the CSV header is the list of docs/model.md CM8; numbers agree with scripts/regime_model.py;
  3. parameters: Table 1, then --params (TOML or JSON), then the flags, each overriding the one before;
  4. --table: phi, gammadot_hat, eta_hat in any order; other columns only with --allow-extra-columns;
  5. bad input: exit 2 and one line 'rheodem: error: ...' naming the problem, and no --out file.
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
sys.path.insert(0, os.path.join(HERE, "..", "..", "scripts"))
import regime_model as rm  # noqa: E402

failures = []


def fail(msg):
    failures.append(msg)
    print("FAIL: " + msg)


def model(*args):
    return subprocess.run([RHEODEM, "model", *args], capture_output=True, text=True, timeout=60)


def read(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def case_grid():
    out = os.path.join(WORK, "grid.csv")
    r = model("--phi", "0.5,0.6", "--eta-hat", "1e-3,2e-3", "--gammadot-hat", "1e-5:1e-1:5:log", "--out", out)
    if r.returncode != 0:
        fail(f"grid: exit {r.returncode}: {r.stderr}")
        return
    rows = read(out)
    expect = [(p, e, g) for p in (0.5, 0.6) for e in (1e-3, 2e-3) for g in (1e-5, 1e-4, 1e-3, 1e-2, 1e-1)]
    got = [(float(x["phi"]), float(x["eta_hat"]), float(x["gammadot_hat"])) for x in rows]
    if got != expect:
        fail(f"grid: state points {got[:6]}..., expected {expect[:6]}... (exact decades, phi then eta then rate)")
    table_lines = [line for line in r.stdout.splitlines() if re.match(r"^0\.[56] ", line)]
    if len(table_lines) != 20 or "regime" not in r.stdout:
        fail(f"grid: the printed table should have a header and 20 lines:\n{r.stdout}")
    lin = os.path.join(WORK, "lin.csv")
    r = model("--phi", "0.48:0.68:11", "--gammadot-hat", "1e-3", "--out", lin, "--quiet")
    phis = [float(x["phi"]) for x in read(lin)] if r.returncode == 0 else []
    if r.stdout.strip() or len(phis) != 11 or phis[0] != 0.48 or phis[-1] != 0.68 or \
            np.max(np.abs(np.diff(phis) - 0.02)) > 1e-12:
        fail(f"linear range: {phis}, stdout {r.stdout!r}")


def cm8_columns():
    with open(MODEL_MD) as f:
        text = f.read()
    m = re.search(r"### CM8\..*?\n`([^`]+)`", text, re.S)
    if not m:
        fail("docs/model.md has no CM8 column list")
        return []
    return [c.strip() for c in m.group(1).replace("\n", " ").split(",")]


def case_columns_and_values():
    out = os.path.join(WORK, "values.csv")
    r = model("--phi", "0.47,0.55,0.585,0.6,0.66", "--gammadot-hat", "1e-5:1:6:log", "--eta-hat", "0,5e-5,1e-2",
              "--out", out, "--quiet")
    if r.returncode != 0:
        fail(f"values: exit {r.returncode}: {r.stderr}")
        return
    with open(out) as f:
        header = f.readline().strip().split(",")
    if header != cm8_columns():
        fail(f"the CSV header {header} is not docs/model.md CM8's {cm8_columns()}")
    rows = read(out)
    col = lambda c: np.array([float(x[c]) for x in rows])  # noqa: E731
    m = rm.predict(col("phi"), col("gammadot_hat"), col("eta_hat"), rm.TABLE1)
    for c, k in (("P_hat", "P"), ("sigma_xy_hat", "sigma_xy"), ("P_hat_fluid", "P_fluid"), ("mu", "mu")):
        if not np.allclose(col(c), m[k], rtol=1e-12, atol=0):
            fail(f"values: {c} differs from regime_model.py")
    dry = [x for x in rows if float(x["eta_hat"]) == 0]
    if not dry or any(x["St"] != "inf" or x["eta_s"] != "inf" or float(x["I_V"]) != 0 for x in dry):
        fail("values: a dry point (eta_hat = 0) should have St = eta_s = inf and I_V = 0")


def case_parameters():
    toml = os.path.join(WORK, "p.toml")
    with open(toml, "w") as f:
        f.write("[parameters]\nalpha_qs = 0.5\nbeta_qs = 1\n")
    js = os.path.join(WORK, "p.json")
    with open(js, "w") as f:
        json.dump({"parameters": {"alpha_qs": {"value": 0.4, "stderr": 0.1}, "beta_qs": 1}, "other": {"x": None}}, f)
    d = 0.62 - 0.585
    for args, expect in (((), 0.25 * d ** (2 / 3)), (("--params", toml), 0.5 * d), (("--params", js), 0.4 * d),
                         (("--params", toml, "--alpha-qs", "0.7"), 0.7 * d)):
        out = os.path.join(WORK, "params.csv")
        r = model("--phi", "0.62", "--gammadot-hat", "1e-4", *args, "--out", out, "--quiet")
        got = float(read(out)[0]["P_QS"]) if r.returncode == 0 else None
        if got is None or abs(got - expect) > 1e-12 * expect:
            fail(f"parameters {args}: P_QS = {got}, expected {expect} ({r.stderr.strip()})")


def case_table():
    path = os.path.join(WORK, "points.csv")
    with open(path, "w") as f:
        f.write("# state points\neta_hat,phi,gammadot_hat\n2.15e-3,0.5,5e-4\n\n1e-3,0.62,1e-2\n")
    out = os.path.join(WORK, "table.csv")
    r = model("--table", path, "--out", out, "--quiet")
    rows = read(out) if r.returncode == 0 else []
    if [(float(x["phi"]), float(x["gammadot_hat"]), float(x["eta_hat"])) for x in rows] != \
            [(0.5, 5e-4, 2.15e-3), (0.62, 1e-2, 1e-3)]:
        fail(f"--table: rows {rows}, {r.stderr}")
    wide = os.path.join(WORK, "wide.csv")
    with open(wide, "w") as f:
        f.write("run,phi,gammadot_hat,eta_hat,regime\na,0.5,5e-4,2.15e-3,soft viscous\n")
    r = model("--table", wide, "--quiet")
    if r.returncode != 2 or "unknown column 'run'" not in r.stderr:
        fail(f"--table with extra columns: exit {r.returncode}, {r.stderr!r}")
    r = model("--table", wide, "--allow-extra-columns", "--quiet")
    if r.returncode != 0:
        fail(f"--table --allow-extra-columns: exit {r.returncode}, {r.stderr!r}")


def case_errors():
    table = os.path.join(WORK, "bad_table.csv")
    with open(table, "w") as f:
        f.write("phi,gammadot_hat,eta_hat\n0.5,1e-3,1e-3\n0.5,fast,1e-3\n")
    neg = os.path.join(WORK, "neg_table.csv")
    with open(neg, "w") as f:
        f.write("phi,gammadot_hat,eta_hat\n0.5,-1e-3,1e-3\n")
    unknown = os.path.join(WORK, "unknown.toml")
    with open(unknown, "w") as f:
        f.write("[parameters]\nalpha_zz = 1\n")
    grid = ("--gammadot-hat", "1e-3")
    cases = (
        (("--phi", "0", *grid), "phi"), (("--phi", "1.2", *grid), "phi"),
        (("--phi", "0.5", "--gammadot-hat", "-1e-3"), "gammadot_hat"),
        (("--phi", "0.5", *grid, "--eta-hat", "-1"), "eta_hat"),
        (("--phi", "0.5", "--gammadot-hat", "1:2:1"), "COUNT"),
        (("--phi", "0.5", "--gammadot-hat", "0:1:3:log"), "logarithmic"),
        (("--phi", "abc", *grid), "--phi"), (("--phi", "0.5,,0.6", *grid), "empty item"),
        (("--phi", "0.5", *grid, "--alpha-qs", "-1"), "alpha_qs"),
        (("--phi", "0.5", *grid, "--phi-c", "2"), "phi_c"),
        (("--phi", "0.5", *grid, "--beta-qs", "x"), "--beta-qs"),
        (("--table", table), "bad_table.csv:3"), (("--table", neg), "neg_table.csv:2"),
        (("--phi", "0.5", *grid, "--params", unknown), "alpha_zz"),
        (("--phi", "0.5", *grid, "--params", os.path.join(WORK, "missing.json")), "missing.json"),
        (("--table", table, "--phi", "0.5"), "not both"), (("--eta-hat", "1e-3",), "--phi"),
    )
    for args, named in cases:
        out = os.path.join(WORK, "error.csv")
        if os.path.exists(out):
            os.unlink(out)
        r = model(*args, "--out", out)
        err = [x for x in r.stderr.splitlines() if x.strip()]
        if r.returncode != 2 or len(err) != 1 or not err[0].startswith("rheodem: error: ") or named not in err[0]:
            fail(f"{' '.join(args)}: exit {r.returncode}, stderr {r.stderr!r}: expected exit 2 and one line "
                 f"'rheodem: error: ...' naming {named!r}")
        if os.path.exists(out):
            fail(f"{' '.join(args)}: {out} written despite the error")


if __name__ == "__main__":
    if len(sys.argv) != 4:
        sys.exit(__doc__)
    RHEODEM, MODEL_MD, WORK = (os.path.abspath(a) for a in sys.argv[1:])
    shutil.rmtree(WORK, ignore_errors=True)
    os.makedirs(WORK)
    case_grid()
    case_columns_and_values()
    case_parameters()
    case_table()
    case_errors()
    if failures:
        print(f"\n{len(failures)} failure(s):")
        for f in failures:
            print("  - " + f.split("\n")[0])
        sys.exit(1)
    print("all rheodem model checks passed")
