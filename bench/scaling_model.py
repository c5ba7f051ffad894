#!/usr/bin/python3
"""Performance model of rheodem's domain decomposition, for strong and weak scaling to 64-1024 ranks.

Time per step on one rank holding n particles (cubic sub-domain, 26 neighbours):
  T = c n + t_g g(n) + 2 (alpha + m o) + (72 + 48) g(n) / beta + alpha log2(P)
    compute          | forward + reverse exchange: latency, per-message overhead, bytes | allreduce
with g(n) = rho ((l + 2 r_c)^3 - l^3), l = (n / rho)^(1/3), the ghosts within the list cut-off r_c of the region.

Measured on the development machine (bench/README.md):
  c   = 96 ns per particle-step (neighbour + force + integrate, N = 30 000, phi = 0.50, one rank)
  rho = 0.651 particles per d^3 at phi = 0.50 (bidisperse 1 : 1.4), r_c = 1.535 d (list cut-off of two large
        spheres + 0.05 d_ij + skin 0.1); the formula gives 8385 ghosts for N = 30 000 on one rank, 8489 measured
  t_g = 10 ns per ghost (copy and shift: the one-rank comm phase is 0.0177 ms per step for 1590 ghosts, 11 ns)
  bytes: 9 doubles forward (x, v, omega), 6 back (f, tau) per ghost
Assumed for an HPC interconnect (not measurable here): alpha = 2 us latency, o = 0.4 us per message with all
sends posted at once, beta = 5 GB/s per rank, m = 26 messages per exchange.
The 'with overlap' column assumes the exchange fully hidden behind the interior pairs (an upper bound: the code
overlaps the forward exchange only):
  T = max(c n + t_g g, comm).
"""
import argparse
import math


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--c", type=float, default=96e-9)
    ap.add_argument("--rho", type=float, default=0.651)
    ap.add_argument("--rc", type=float, default=1.535)
    ap.add_argument("--tg", type=float, default=10e-9)
    ap.add_argument("--alpha", type=float, default=2e-6)
    ap.add_argument("--o", type=float, default=0.4e-6)
    ap.add_argument("--beta", type=float, default=5e9)
    args = ap.parse_args()

    def ghosts(n):
        l = (n / args.rho) ** (1 / 3)
        return args.rho * ((l + 2 * args.rc) ** 3 - l ** 3)

    def step(n, p, overlap=False):
        g = ghosts(n)
        comm = 0.0 if p == 1 else 2 * (args.alpha + 26 * args.o) + 120 * g / args.beta + args.alpha * math.log2(p)
        compute = args.c * n + args.tg * g
        return max(compute, comm) if overlap else compute + comm

    print("| scaling | N | ranks | particles/rank | ghosts/rank | us/step | efficiency | with overlap |")
    print("|---|---|---|---|---|---|---|---|")
    for total in (30000, 1_000_000):
        t1 = step(total, 1)
        for p in (1, 2, 8, 64, 256, 1024):
            n = total / p
            t, to = step(n, p), step(n, p, True)
            print(f"| strong | {total} | {p} | {n:.0f} | {ghosts(n):.0f} | {1e6 * t:.0f} | {t1 / (p * t):.2f} | "
                  f"{t1 / (p * to):.2f} |")
    t1 = step(2000, 1)
    for p in (1, 2, 64, 256, 1024):
        t, to = step(2000, p), step(2000, p, True)
        print(f"| weak | {2000 * p} | {p} | 2000 | {ghosts(2000):.0f} | {1e6 * t:.0f} | {t1 / t:.2f} | {t1 / to:.2f} |")


if __name__ == "__main__":
    main()
