#!/usr/bin/python3
"""Generate a valid rheodem particle state for the LAMMPS comparison.

Bidisperse spheres, diameters 1 and 1.4 (equal total volume of the two species,
N_s/N_l = 1.4^3), random, at volume fraction PHI in a cubic periodic box, with no
overlaps.  Method: random placement at the target PHI, then steepest descent on a
harmonic overlap energy with the diameters inflated by 1 % (stopped as soon as no
pair overlaps with diameters inflated by 0.1 %, so every surface gap ends up > 0.1 % of
the contact distance: no initial contacts).  Velocities follow the simple-shear profile u = gammadot (y - Ly/2) e_x and
angular velocity -gammadot/2 about z (docs/model.md §M3).

Writes STATE.csv with header id,diameter,x,y,z,vx,vy,vz,wx,wy,wz (positions in [0,L))
and prints the box edge L so that it can be passed to lammps_compare.py --box L L L.

  /usr/bin/python3 bench/lammps/make_test_state.py --n 2000 --phi 0.5 --out /tmp/state.csv
"""
import argparse
import json
import math
import sys

import numpy as np
from scipy.spatial import cKDTree


def overlaps(x, d, L, margin):
    """Pairs (i, j, overlap, unit vector from j to i) with overlap > 0 for diameters d*(1+margin)."""
    tree = cKDTree(x, boxsize=L)
    dmax = d.max() * (1.0 + margin)
    pairs = tree.query_pairs(dmax, output_type="ndarray")
    if len(pairs) == 0:
        return pairs, np.zeros(0), np.zeros((0, 3))
    i, j = pairs[:, 0], pairs[:, 1]
    r = x[i] - x[j]
    r -= L * np.round(r / L)
    dist = np.linalg.norm(r, axis=1)
    contact = 0.5 * (d[i] + d[j]) * (1.0 + margin)
    ov = contact - dist
    keep = ov > 0
    n = r[keep] / np.maximum(dist[keep], 1e-12)[:, None]
    return pairs[keep], ov[keep], n


def make_state(n, phi, seed, margin_relax=1e-2, margin_done=1e-3, max_iter=20000):
    rng = np.random.default_rng(seed)
    ratio = 1.4
    n_l = int(round(n / (1.0 + ratio ** 3)))
    n_s = n - n_l
    d = np.concatenate([np.ones(n_s), np.full(n_l, ratio)])
    rng.shuffle(d)
    vol_p = np.sum(math.pi * d ** 3 / 6.0)
    L = (vol_p / phi) ** (1.0 / 3.0)
    x = rng.uniform(0.0, L, size=(n, 3))
    step = 0.5
    for it in range(max_iter):
        if len(overlaps(x, d, L, margin_done)[1]) == 0:
            break
        pairs, ov, nv = overlaps(x, d, L, margin_relax)
        # harmonic repulsion, displacement proportional to force (steepest descent)
        f = np.zeros_like(x)
        fij = (step * ov)[:, None] * nv
        np.add.at(f, pairs[:, 0], fij)
        np.add.at(f, pairs[:, 1], -fij)
        x = np.mod(x + f, L)
    else:
        raise RuntimeError("could not remove overlaps in %d iterations" % max_iter)
    x = np.mod(x, L)
    x[x >= L] -= L  # np.mod can return L for tiny negatives
    return d, x, L, it


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=2000)
    ap.add_argument("--phi", type=float, default=0.5)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--gammadot-hat", type=float, default=1e-3)
    ap.add_argument("--out", required=True)
    ap.add_argument("--json", help="also write {L, n, phi, ...} here")
    a = ap.parse_args()
    d, x, L, iters = make_state(a.n, a.phi, a.seed)
    gd = a.gammadot_hat
    v = np.zeros_like(x)
    v[:, 0] = gd * (x[:, 1] - 0.5 * L)
    w = np.zeros_like(x)
    w[:, 2] = -0.5 * gd
    with open(a.out, "w") as fh:
        fh.write("id,diameter,x,y,z,vx,vy,vz,wx,wy,wz\n")
        for k in range(len(d)):
            vals = [d[k], *x[k], *v[k], *w[k]]
            fh.write("%d," % k + ",".join(repr(float(q)) for q in vals) + "\n")
    # final check: smallest surface gap (no margin)
    pairs, ov, _ = overlaps(x, d, L, 0.0)
    phi = float(np.sum(math.pi * d ** 3 / 6.0) / L ** 3)
    info = {"n": int(len(d)), "n_small": int(np.sum(d == 1.0)), "n_large": int(np.sum(d != 1.0)),
            "L": L, "phi": phi, "relax_iterations": iters, "overlapping_pairs": int(len(ov))}
    print(json.dumps(info))
    print("box: --box %r %r %r" % (L, L, L), file=sys.stderr)
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(info, fh, indent=1)


if __name__ == "__main__":
    main()
