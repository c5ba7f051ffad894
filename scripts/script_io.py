"""Reading and writing shared by the figure and model scripts (plot_analysis.py, plot_regimes.py, fit_model.py,
regime_model.py): the input error whose message names the file, JSON objects and CSV number cells read with such
errors, files written atomically (a temporary file in the target directory, synced, renamed: a reader never sees
half a figure or table, and a failure leaves the earlier file as it was), and the drawing of a list of figures with
its closing report.

The scripts import it from their own directory (installed next to them in share/rheodem/scripts).
"""
import json
import math
import os
import sys
import tempfile


class InputError(Exception):
    """A malformed input file; the message names it (and the line, where there is one)."""


def load_json(path):
    """The JSON value in `path`; InputError when it cannot be read or is not JSON."""
    try:
        with open(path) as f:
            return json.load(f)
    except (OSError, UnicodeDecodeError, ValueError) as e:
        raise InputError(f"{path}: cannot read as JSON: {e}")


def read_json_object(path):
    """The JSON object in `path`; InputError when it cannot be read, is not JSON or is not an object."""
    value = load_json(path)
    if not isinstance(value, dict):
        raise InputError(f"{path}: expected a JSON object at the top level")
    return value


def number_cell(path, lineno, column, cell):
    """A CSV cell as a float: empty is nan; anything else that is not a number is an InputError naming the line."""
    cell = cell.strip()
    try:
        return float(cell) if cell else math.nan
    except ValueError:
        raise InputError(f"{path}:{lineno}: column '{column}': not a number: {cell!r}")


def write_atomic(path, write, binary=False):
    """Calls write(f) on a temporary file next to `path`, then puts it in place (mode 644)."""
    directory, base = os.path.split(path)
    fd, tmp = tempfile.mkstemp(dir=directory or ".", prefix="." + base + ".", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb" if binary else "w") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def write_text_atomic(path, text):
    write_atomic(path, lambda f: f.write(text))


def save_figure_atomic(fig, path, dpi=120):
    """A matplotlib figure as PNG at `path`, atomically; the figure is closed either way."""
    import matplotlib.pyplot as plt
    try:
        write_atomic(path, lambda f: fig.savefig(f, format="png", dpi=dpi), binary=True)
    finally:
        plt.close(fig)


def draw_figures(figures, error_prefix=""):
    """Draws each (name, path, draw) in turn, draw() returning (what the figure shows, why it was skipped or '').
    Prints a note per skipped figure, then the figures written; returns 0. A figure that cannot be written (OSError)
    ends it with a message on stderr and returns 1."""
    written = []
    for name, out, draw in figures:
        try:
            desc, why = draw()
        except OSError as e:
            print(f"{error_prefix}error: {out}: cannot write: {e}", file=sys.stderr)
            return 1
        if why:
            print(f"note: skipped {name}: {why}")
        else:
            written.append(f"{out}: {desc}")
    print("figures written:" if written else "no figures written")
    for line in written:
        print("  " + line)
    return 0
