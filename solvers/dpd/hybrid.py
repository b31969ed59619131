"""The DPD program's hybrid mode: a particle region between walls and truncation lines, coupled to
peer programs (a continuum, or another particle domain) through the engine's particles/hybrid.py.

Geometry (case coordinates y_case = y - y_lo): each side of the region is a frozen wall (bottom:
its surface at 0) or a truncation line (specular reflection, the boundary pressure force F_w(h)
from the g(r) measured in a short periodic run of the same fluid, the adaptive slab correction)
with its constraint layer next to it (coupling.bottom / coupling.top, particles/coupling_params.py).

Schedule: `coupling.t_equil` at rest (the adaptive force iterates; the constraints hold their
layers at rest), then the coupled time 0..run.t_end in intervals of run.dt_comm = N_t steps,
pushing the cell means and fetching the targets at every interval boundary (particles/hybrid.py).
"""
from __future__ import annotations

import dataclasses
import time

import numpy as np

from couplet.solvers.particles.analysis import RDF
from couplet.solvers.particles.boundaries import TruncationLine, dpd_conservative
from couplet.solvers.particles.hybrid import ParticleCoupling, check_schedule

from . import measure
from .simulation import DPDSimulation
from .solver import Health


def measured_rdf(P, seed: int, box: float = 6.0, steps: int = 400, every: int = 10):
    """g(r) (r, g), pressure and kT of the bulk fluid from a short periodic run of the same parameters."""
    Q = dataclasses.replace(P, box=(box, box, box), walls=False, wall_velocity=(0.0, 0.0), body_force=0.0,
                            coupling=dataclasses.replace(P.coupling, constraint="none"), grid=None)
    sim = DPDSimulation(Q, None, seed=seed + 7919)
    sim.virial_always = True
    rdf = RDF(min(2.0 * P.rc, 0.5 * box), 200)
    press, kts = [], []
    for s in range(steps):
        sim.step()
        if s >= steps // 4 and s % every == 0:
            p = sim.system.p
            rdf.add(p.x[: p.n_local].copy(), Q.box)
            th = sim.thermo()
            press.append(th["pressure"])
            kts.append(th["kT"])
    return rdf.r, rdf.g, float(np.mean(press)), float(np.mean(kts))


def make_truncation(P, seed: int) -> tuple[tuple, dict]:
    """The (bottom, top) truncation lines of the region (None on a wall side), from one measured g(r)."""
    r, g, p, kT = measured_rdf(P, seed)
    r = np.concatenate([[0.0], r])
    g = np.concatenate([[0.0], g])
    y_lo, y_hi = P.region
    lines = tuple(TruncationLine(y, P.rc, P.rho, r, g, dpd_conservative(r, P.a, P.rc), side=side)
                  if getattr(P.coupling, side) == "truncation" else None
                  for side, y in (("bottom", y_lo), ("top", y_hi)))
    return lines, {"rdf_pressure": p, "rdf_kT": kT}


def run_hybrid(ctx) -> dict:
    P, run = ctx.params, ctx.run
    c = P.coupling
    log = ctx.log
    t0 = time.perf_counter()
    n_t = check_schedule(c, P.dt, run.dt_comm, run.t_end, ctx.case.file, ctx.domain)
    windows = round(run.t_end / run.dt_comm)
    lines, extra = make_truncation(P, run.seed)
    sim = DPDSimulation(P, ctx.comm, seed=run.seed, timeout=run.timeout, log=log, truncation=lines)
    sim.stress_profiles = False
    area = P.box[0] * P.box[2]
    ex = ParticleCoupling(ctx, sim, c, sim.walls.y_lo, sim.walls.y_hi, area, P.mass, P.kT, P.dt, run.seed)
    sim.constraint = ex.constraint
    n_eq = int(round(c.t_equil / P.dt))
    m = measure.Measurements(sim, n_eq + 1, n_eq)            # its adaptive-force schedule, at rest
    sim.params = dataclasses.replace(P, body_force=0.0)      # at rest: no body force before time 0
    for _ in range(n_eq):
        sim.step()
        m.after_step()
    sim.params = P
    health = Health(sim, m, n_eq, ctx.warn)        # finite data and short steps (else StabilityError)
    sim.walls.counts[:] = 0.0
    sim.walls.samples = 0
    n_before = int(sim.dec.allreduce(np.array([float(sim.system.p.n_local)]))[0])
    setup_s = time.perf_counter() - t0
    ctx.started()

    def step():
        sim.step()
        sim.walls.sample(sim.system.p, sim.n_fluid)
        if sim.step_count % P.sample_every == 0:
            health.check(sim.step_count)

    loop_s = ex.run_intervals(windows, n_t, run.dt_comm, step)
    n_after = int(sim.dec.allreduce(np.array([float(sim.system.p.n_local)]))[0])
    metrics = ex.finish(lines, P.rc, n_before, n_after, setup_s, loop_s, windows * n_t)
    if not metrics:
        return {}
    metrics.update(extra)
    log.info("dpd hybrid metrics: %s", metrics)
    return metrics
