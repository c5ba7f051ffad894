#!/usr/bin/python3
"""Strong and weak scaling of the MPI decomposition, with load imbalance and halo volume.

  /usr/bin/python3 bench/bench_scaling.py                     # 1 and 2 ranks timed, 3-8 ranks run for correctness
  /usr/bin/python3 bench/bench_scaling.py --repeat 5 --timed-ranks 1,2 --check-ranks 3,4,6,8

Strong scaling: N = 30 000 at phi = 0.50 and 0.60, sheared state (eta_hat 2.15e-3, gammadot_hat 1e-3, dt 0.02),
the same state and steps at each rank count. Weak scaling: 2000 particles per rank (phi = 0.50). Each timing is
the median of --repeat runs, the rank counts alternating so that a slow spell of the shared machine hits all.
Efficiency: strong t_1 / (P t_P); weak t_1 / t_P (time per step). Load imbalance: max over ranks of the
neighbour + force time over its mean. Halo: bytes and messages of one forward exchange, summed over ranks.
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
ENV = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
           OMPI_MCA_rmaps_base_oversubscribe="1",
           # as scripts/mpirun.sh: CMA single-copy transfers are slow on the development VMs
           OMPI_MCA_btl_vader_single_copy_mechanism=os.environ.get("OMPI_MCA_btl_vader_single_copy_mechanism",
                                                                   "none"))


def rheodem(args, ranks, scene, sets, out):
    cmd = ["mpiexec", "-n", str(ranks), args.rheodem, "run", scene, "--out", out, "--overwrite", "--set", "run.progress_seconds=0"]
    for s in sets:
        cmd += ["--set", s]
    r = subprocess.run(cmd, capture_output=True, text=True, env=ENV)
    if r.returncode != 0:
        sys.exit(f"failed ({r.returncode}): {' '.join(cmd)}\n{r.stderr[-2000:]}")
    with open(os.path.join(out, "summary.json")) as f:
        return json.load(f)


def prepare(args, n, phi, work, strain=0.2):
    """A random packing sheared to `strain` on one rank; returns the --set list that continues from it."""
    out = os.path.join(work, f"prep-{n}-{phi}")
    rheodem(args, 1, os.path.join(ROOT, "scenes", "default.toml"),
            [f"particles.count={n}", f"packing.phi={phi}", "fluid.eta_hat=2.15e-3", "shear.gammadot_hat=1e-3",
             "run.dt=0.02", f"run.strain={strain}", "run.discard_strain=0", "output.trajectory_every=0"], out)
    state = os.path.join(out, "final_state.csv")
    with open(state) as f:
        fields = dict(kv.split("=") for kv in f.readline()[1:].split() if "=" in kv)
    return [f"initial.file={state}", f"box.lengths=[{fields['lx']},{fields['ly']},{fields['lz']}]",
            f"box.strain={fields['strain']}", "fluid.eta_hat=2.15e-3", "shear.gammadot_hat=1e-3", "run.dt=0.02"]


def timed(args, ranks_list, sets_for, steps, work):
    """Median ms/step per rank count, with the last summary of each."""
    times = {r: [] for r in ranks_list}
    last = {}
    for _ in range(args.repeat):
        for r in ranks_list:
            s = rheodem(args, r, os.path.join(HERE, "bench-base.toml"), sets_for(r) + [f"run.steps={steps}"],
                        os.path.join(work, f"t{r}"))
            times[r].append(1e3 * s["wall_seconds"] / s["steps"])
            last[r] = s
    return {r: statistics.median(times[r]) for r in ranks_list}, times, last


def row(kind, n_of, ranks, med, last, base):
    s = last[ranks]
    par = s["parallel"]
    eff = (base / (ranks * med[ranks]) if kind == "strong" else base / med[ranks])
    return (f"| {kind} | {n_of(ranks)} | {ranks} | {med[ranks]:.3f} | {eff:.2f} | {par['load_imbalance']:.3f} | "
            f"{par['owned_min']:.0f}-{par['owned_max']:.0f} | {par['ghosts_mean']:.0f} | "
            f"{par['halo_bytes_per_step'] / 1024:.1f} | {par['halo_messages_per_step']:.0f} |")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rheodem", default=os.path.join(ROOT, "build", "rheodem"))
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--timed-ranks", default="1,2")
    ap.add_argument("--check-ranks", default="3,4,6,8")
    ap.add_argument("--phis", default="0.5,0.6")
    ap.add_argument("--strong-n", type=int, default=30000)
    ap.add_argument("--strong-steps", type=int, default=300)
    ap.add_argument("--weak-per-rank", type=int, default=2000)
    ap.add_argument("--weak-steps", type=int, default=2000)
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    ranks = [int(r) for r in args.timed_ranks.split(",")]
    work = tempfile.mkdtemp(prefix="rheodem-scaling-")
    results = {"strong": {}, "weak": {}, "raw": {}}
    print(f"# median of {args.repeat}; ms per step (wall, rank 0); halo = one forward exchange summed over ranks")
    print("| kind | N | ranks | ms/step | efficiency | load imbalance | owned/rank | ghosts/rank | halo KiB | "
          "messages |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for phi in map(float, args.phis.split(",")):
        sets = prepare(args, args.strong_n, phi, work)
        med, raw, last = timed(args, ranks, lambda r: sets, args.strong_steps, work)
        for r in ranks:
            print(row("strong", lambda _: f"{args.strong_n} (phi {phi})", r, med, last, med[ranks[0]]), flush=True)
        results["strong"][phi] = {"median_ms": med, "runs_ms": raw}
    weak_sets = {r: prepare(args, args.weak_per_rank * r, 0.5, work) for r in ranks}
    med, raw, last = timed(args, ranks, lambda r: weak_sets[r], args.weak_steps, work)
    for r in ranks:
        print(row("weak", lambda rr: args.weak_per_rank * rr, r, med, last, med[ranks[0]]), flush=True)
    results["weak"] = {"median_ms": med, "runs_ms": raw}

    # Larger rank counts on this 2-core machine: correctness only (same particle count, a steady state printed).
    checks = [int(r) for r in args.check_ranks.split(",") if r]
    if checks:
        sets = prepare(args, 8000, 0.5, work)
        print("\n# correctness runs, oversubscribed (not timed): N = 8000, phi 0.50, 200 steps")
        print("| ranks | N in summary | owned/rank | halo KiB | messages |")
        print("|---|---|---|---|---|")
        for r in checks:
            s = rheodem(args, r, os.path.join(HERE, "bench-base.toml"), sets + ["run.steps=200",
                                                                                  "run.sample_every=10"],
                        os.path.join(work, f"c{r}"))
            par = s["parallel"]
            print(f"| {r} | {s['N']} | {par['owned_min']:.0f}-{par['owned_max']:.0f} | "
                  f"{par['halo_bytes_per_step'] / 1024:.1f} | {par['halo_messages_per_step']:.0f} |", flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=1)


if __name__ == "__main__":
    main()
