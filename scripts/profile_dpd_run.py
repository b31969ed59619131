"""Where a whole DPD run's CPU time goes: the steps, the sampling, g(r), health checks, output.

    python scripts/profile_dpd_run.py cases/dpd-equilibrium
    python scripts/profile_dpd_run.py cases/dpd-equilibrium "domains.dpd.params.box=[20.0,20.0,20.0]" \\
        run.t_equil=0 run.t_end=16

Runs the case's DPD domain in this process (`run_dpd`, output to a temporary folder) with its
parts wrapped to add up their CPU seconds (process_time), and prints each as a share of the run
(set-up to metrics): the time steps (forces and integration), after_step (the sampling; sample and
g(r) are parts of it), health checks, snapshots and the final files.
"""
from __future__ import annotations

import sys
import tempfile
import time


def main(argv=None) -> dict:
    argv = sys.argv[1:] if argv is None else argv
    from couplet.run.case import load_case
    from couplet.solvers.dpd import measure, simulation, solver
    from couplet.solvers.particles import analysis

    seconds = {}

    def wrap(owner, name, part):
        fn = getattr(owner, name)

        def call(*a, **k):
            t = time.process_time()
            try:
                return fn(*a, **k)
            finally:
                seconds[part] = seconds.get(part, 0.0) + time.process_time() - t
        setattr(owner, name, call)

    wrap(simulation.DPDSimulation, "step", "steps")
    wrap(measure.Measurements, "after_step", "after_step")
    wrap(measure.Measurements, "sample", "sample (of after_step)")
    wrap(analysis.RDF, "add", "g(r) (of after_step)")
    wrap(solver.Health, "check", "health checks")
    wrap(solver, "_snapshot", "snapshots")
    wrap(measure.Measurements, "finish", "final files")
    case = load_case(argv[0], argv[1:])
    with tempfile.TemporaryDirectory() as out:
        t = time.process_time()
        metrics = solver.run_dpd(case.domains["dpd"].params, case.run, out=out)
        total = time.process_time() - t
    print(f"run {total:.2f} CPU-s: " + ", ".join(f"{k} {100 * v / total:.1f} %" for k, v in seconds.items())
          + f"; measure_share (wall, the solver's own figure) {100 * metrics.get('measure_share', float('nan')):.1f} %")
    return {k: v / total for k, v in seconds.items()}


if __name__ == "__main__":
    main()
