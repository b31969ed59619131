"""Where a DPD step's time goes, on one rank or under mpiexec on several.

    python scripts/profile_dpd_step.py --n 24000 --dt 0.04 --steps 300
    python scripts/profile_dpd_step.py --n 3000 --steps 3000      # the shipped dpd-equilibrium's step
    mpiexec -n 2 python scripts/profile_dpd_step.py --n 24000

Prints, per rank, the wall time per step, the CPU time per step without polling, and its parts:
sorting, pair loops, the particle exchange (with the ghost forces sent back in Newton mode) and, of
that, waiting for neighbours (ms per step); then the CPU time of the pair loops, the sort and the
integration (the kernels timed one by one with process_time) as shares of the step's CPU time, the
rest being the Python around them. Steps sample every `--sample-every` steps as dpd-equilibrium
does (the per-particle virial loop on those steps).
"""
from __future__ import annotations

import argparse
import time


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=24000, help="particles (box side (n/3)^(1/3))")
    ap.add_argument("--dt", type=float, default=0.04)
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--sample-every", type=int, default=10, help="steps between measuring steps (case default 10)")
    args = ap.parse_args(argv)
    from mpi4py import MPI

    from couplet.solvers.dpd.config import Params
    from couplet.solvers.dpd.simulation import DPDSimulation

    comm = MPI.COMM_WORLD if MPI.COMM_WORLD.size > 1 else None
    side = (args.n / 3.0) ** (1.0 / 3.0)
    sim = DPDSimulation(Params(box=(side, side, side), dt=args.dt, sample_every=args.sample_every), comm=comm,
                        seed=1)
    for _ in range(30):
        sim.step()
    cpu_parts = _time_kernels(sim)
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
    shares = {k: v / cpu for k, v in cpu_parts.items()}
    print(f"rank {d.rank} CPU shares of the step: " + ", ".join(f"{k} {100 * v:.1f} %" for k, v in shares.items())
          + f"; together {100 * sum(shares.values()):.1f} %", flush=True)


def _time_kernels(sim) -> dict:
    """Wrap the step's kernels (pair loops, sort, kicks) to add up their CPU seconds in the returned dict."""
    from couplet.solvers.dpd import kernels
    from couplet.solvers.particles import integrate

    seconds = {"pair loops": 0.0, "sort": 0.0, "integration": 0.0}

    def timed(fn, part):
        def call(*a, **k):
            t = time.process_time()
            try:
                return fn(*a, **k)
            finally:
                seconds[part] += time.process_time() - t
        return call

    for name in ("dpd_loop", "dpd_loop_fast", "dpd_loop_stress"):
        setattr(kernels, name, timed(getattr(kernels, name), "pair loops"))
    for name in ("kick_drift", "kick"):
        setattr(integrate, name, timed(getattr(integrate, name), "integration"))
    sim.system.sort = timed(sim.system.sort, "sort")
    return seconds


if __name__ == "__main__":
    main()
