"""The DPD solver program's run: schedule, measurements, output, metrics.

`run(ctx)` is what `python -m couplet.solvers.dpd` calls under the driver; `run_dpd(params, run,
out, comm)` is the same without the driver (tests call it in-process). Schedule: steps of dt up
to run.t_end; measurements after run.t_equil (thermodynamic samples every `sample_every` steps,
binned profiles, `rdf_samples` configurations for g(r)); walls adapt their force during the
equilibration. Output in RUN_DIR/DOMAIN: particles.h5 (+ .xdmf) with the final snapshot (and
every `snapshot_every`), fields.h5 (+ .xdmf) with the profiles and g(r), thermo.csv, PNG plots
with plots = true, checkpoint.h5 when asked.

Metrics (rank 0): kT, kT_err, pressure, pressure_err (block averages), momentum_max (largest
|total momentum| / N seen), pair_energy, n_particles; particle_steps_per_s (the stepping phase,
its sampling and output included), measure_share (sampling, health checks, snapshots and the final
files, of the solver's wall time from set-up to metrics) and output_share (the final files); with
Lees-Edwards viscosity from the shear stress; with the reverse-Poiseuille body force viscosity
from parabolic fits of the two halves; with walls density_flatness (max |rho_bin / rho_mean - 1| over the channel) and
wall_slab_flatness (the slabs of the adaptive force), and, when the walls move, couette_deviation
(max |u - linear fit| / |u_top - u_bottom|), slip, and viscosity (the binned shear stress sigma_xy
away from the walls over the fitted shear rate).
"""
from __future__ import annotations

import logging
import time
from pathlib import Path

from couplet.solvers.common.output import SnapshotWriter, save_checkpoint
from couplet.solvers.particles.health import TemperatureBand, check_motion

from . import measure
from .config import schedule
from .simulation import DPDSimulation


def run(ctx) -> dict:
    if ctx.params.hybrid:                  # coupled to a continuum program (solvers/dpd/hybrid.py)
        from .hybrid import run_hybrid

        return run_hybrid(ctx)
    return run_dpd(ctx.params, ctx.run, ctx.out, ctx.comm, ctx.log, ctx)


def run_dpd(params, run, out, comm=None, log=None, ctx=None) -> dict:
    P = params
    log = log or logging.getLogger("couplet.dpd")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    where = ctx.case.file if ctx is not None else "<run>"
    n_steps = schedule(P, run, where).steps
    n_equil = int(round(run.t_equil / P.dt))
    if n_equil >= n_steps:     # an equilibration-only run (e.g. to write a checkpoint): no measurements
        log.warning("dpd: run.t_equil = %g >= run.t_end = %g: nothing is measured", run.t_equil, run.t_end)
    t0 = time.perf_counter()
    sim = DPDSimulation(P, comm, seed=run.seed, timeout=run.timeout, log=log, restart=P.restart)
    rank0 = sim.dec.rank == 0
    m = measure.Measurements(sim, n_steps, n_equil)
    if P.restart:
        m.restore(sim.restored_arrays, sim.restored_scalars)
    snaps = SnapshotWriter(out) if rank0 else None
    every_snap = None if P.snapshot_every is None else max(1, int(round(P.snapshot_every / P.dt)))
    every_ckpt = None if P.checkpoint_every is None else max(1, int(round(P.checkpoint_every / P.dt)))
    log.info("dpd: N = %d, box %s, grid %s, dt %g, %s, %d steps (%d equilibration)", sim.n_total, list(P.box),
             list(sim.dec.dims), P.dt, P.integrator, n_steps, n_equil)
    health = Health(sim, m, n_equil, ctx.warn if ctx is not None else log.warning)
    if ctx is not None:
        ctx.started()
    setup_s = time.perf_counter() - t0
    t_loop, steps_run, first = time.perf_counter(), 0, True
    measure_s = 0.0                  # wall seconds of the steps' sampling, health checks and output
    while sim.step_count < n_steps:
        sim.step()
        t_step = time.perf_counter()
        if first:                    # the first step compiles what the set-up did not: time from here
            t_loop, first = t_step, False
        else:
            steps_run += 1
        m.after_step()
        s = sim.step_count
        if s % P.sample_every == 0:
            health.check(s)
        if every_snap and s % every_snap == 0 and s < n_steps:
            _snapshot(sim, snaps)
        if every_ckpt and s % every_ckpt == 0:
            _checkpoint(sim, m, out / "checkpoint.h5")
        if ctx is not None:
            ctx.progress(sim.t, s)
        measure_s += time.perf_counter() - t_step
    t_end = time.perf_counter()
    loop_s = t_end - t_loop
    _snapshot(sim, snaps)
    metrics = m.finish(out, rank0, plots=P.plots)
    output_s = time.perf_counter() - t_end
    run_s = time.perf_counter() - t0
    metrics.update(steps_per_s=steps_run / loop_s if loop_s > 0 else float("nan"),
                   particle_steps_per_s=steps_run * sim.n_total / loop_s if loop_s > 0 else float("nan"),
                   setup_s=setup_s, n_particles=float(sim.n_total),
                   # of the solver's run (set-up to metrics): the measurements and output, the final files
                   measure_share=(measure_s + output_s) / run_s, output_share=output_s / run_s)
    if "modes_s" in metrics and loop_s > 0:
        metrics["modes_share"] = metrics["modes_s"] / loop_s        # share of the run the mode sampling took
    if rank0:
        log.info("dpd metrics: %s", {k: round(v, 6) if isinstance(v, float) else v for k, v in metrics.items()})
    return metrics if rank0 else {}


KT_BAND = 0.05      # velocity-Verlet DPD at dt = 0.04 is legitimately 2.8% hot


class Health:
    """Every sampling interval: finite particle data and short steps (else StabilityError), and,
    for a thermostatted fluid at rest or under Lees-Edwards shear, the measured kT within
    KT_BAND of the target (else a warning)."""

    def __init__(self, sim, m, n_equil: int, warn):
        P = sim.params
        self.sim, self.m, self.warn = sim, m, warn
        self.fix = (f"domains.dpd.params.dt = {P.dt:g}: use at most {P.dt_safe:.3g} for a = {P.a:g},"
                    f" gamma = {P.gamma:g}")
        free = sim.walls is None and P.body_force == 0.0      # no imposed flow inflates the kT sample
        self.kT = TemperatureBand(P.kT, KT_BAND, sim.n_total) if (free and P.gamma > 0) else None
        self.seen = 0

    def check(self, step: int) -> None:
        sim = self.sim
        p = sim.system.p
        check_motion(p.x, p.v, p.f, p.n, sim.params.dt, sim.params.rc, step, self.fix,
                     sim.dec.allmax)
        series = self.m.series["kT"]
        if self.kT is not None and len(series) > self.seen:
            self.seen = len(series)
            message = self.kT.add(series[-1], step, self.fix)
            if message:
                self.warn(message)


def _snapshot(sim, snaps) -> None:
    got = sim.system.gather("x", "v", "type")
    if got is not None:
        snaps.write(sim.step_count, sim.t, got["id"], got["x"], got["v"], type=got["type"])


def _checkpoint(sim, m, path: Path) -> None:
    got = sim.checkpoint_arrays()
    extra_arrays, extra_scalars = m.state()
    acc = sim.dec.allreduce(sim.acc)
    if got is None:
        return
    arrays = {k: got[k] for k in ("id", "x", "v", "f", "type")}
    arrays["acc"] = acc
    if sim.walls is not None:
        arrays["wall_force"] = sim.walls.force
        arrays["wall_potential"] = sim.walls.potential
    arrays.update(extra_arrays)
    save_checkpoint(path, arrays, {"step": sim.step_count, "time": sim.t, "seed": sim.seed, **extra_scalars})
