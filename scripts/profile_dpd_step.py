"""Where a DPD step's time goes, on one rank or under mpiexec on several.

    python scripts/profile_dpd_step.py --n 24000 --dt 0.04 --steps 300
    mpiexec -n 2 python scripts/profile_dpd_step.py --n 24000

Prints, per rank, the wall time per step, the CPU time per step without polling, and its parts:
sorting, pair loops, the particle exchange (with the ghost forces sent back in Newton mode) and, of
that, waiting for neighbours (ms per step).
"""
from __future__ import annotations

import argparse
import time


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=24000, help="particles (box side (n/3)^(1/3))")
    ap.add_argument("--dt", type=float, default=0.04)
    ap.add_argument("--steps", type=int, default=300)
    args = ap.parse_args(argv)
    from mpi4py import MPI

    from couplet.solvers.dpd.config import Params
    from couplet.solvers.dpd.simulation import DPDSimulation

    comm = MPI.COMM_WORLD if MPI.COMM_WORLD.size > 1 else None
    side = (args.n / 3.0) ** (1.0 / 3.0)
    sim = DPDSimulation(Params(box=(side, side, side), dt=args.dt, sample_every=10**9), comm=comm, seed=1)
    for _ in range(30):
        sim.step()
    s, d = sim.system, sim.dec
    before = (s.sort_s, s.pair_s, d.exchange_s, d.wait_s)
    if comm:
        comm.Barrier()
    t0, c0, wc0 = time.perf_counter(), time.process_time(), d.wait_cpu_s
    for _ in range(args.steps):
        sim.step()
    d.wait_sends()
    if comm:
        comm.Barrier()
    wall = time.perf_counter() - t0
    cpu = time.process_time() - c0 - (d.wait_cpu_s - wc0)
    after = (s.sort_s, s.pair_s, d.exchange_s, d.wait_s)
    parts = " ".join(f"{name} {1e3 * (b - a) / args.steps:.3f}"
                     for name, a, b in zip(("sort", "pairs", "exchange", "wait"), before, after))
    print(f"rank {d.rank} grid {[int(v) for v in d.dims]}: step {1e3 * wall / args.steps:.3f} ms,"
          f" CPU without polling {1e3 * cpu / args.steps:.3f} ms: {parts}", flush=True)


if __name__ == "__main__":
    main()
