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
from pathlib import Path

import numpy as np

from couplet.solvers.common.output import write_fields
from couplet.solvers.common.reference import profile_metrics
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
    out = Path(ctx.out)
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
    ex.constraint_s[0] = 0.0
    ex.sample()
    ex.push(0.0)
    ex.coupling_s, t_loop = 0.0, time.perf_counter()
    for k in range(windows):
        ex.fetch(k * run.dt_comm)
        for j in range(n_t):
            ex.set_targets(j)
            sim.step()
            sim.walls.sample(sim.system.p, sim.n_fluid)
            ex.sample()
            if sim.step_count % P.sample_every == 0:
                health.check(sim.step_count)
        ex.push((k + 1) * run.dt_comm)
        ctx.progress((k + 1) * run.dt_comm, (k + 1) * n_t)
    loop_s = time.perf_counter() - t_loop
    n_after = int(sim.dec.allreduce(np.array([float(sim.system.p.n_local)]))[0])
    counts = sim.dec.allreduce(sim.walls.counts)
    crossed = float(sim.dec.allreduce(np.array([float(sum(ln.crossed for ln in lines if ln is not None))]))[0])
    if sim.dec.rank != 0:
        return {}
    nb = counts.shape[1] - 1
    slab = area * P.rc / nb
    rho_bulk = counts[0, nb] / (area * (sim.walls.channel - 2.0 * P.rc))
    near = [counts[i, :nb] / slab / rho_bulk - 1.0 for i, ln in enumerate(lines) if ln is not None]
    times = np.array([h[0] for h in ex.history])
    means = np.array([h[1] for h in ex.history])
    sems = np.array([h[2] for h in ex.history])
    write_fields(out, {"cells": ("y", ex.centres, {"u_mean_final": means[-1]})},
                 {"time": float(times[-1])})
    np.savez(out / "history.npz", t=times, y=ex.centres, u=means, sem=sems)
    steps = windows * n_t
    coupling_s = ex.coupling_s
    metrics = {"density_flatness": float(np.max(np.abs(near))), "truncation_crossings": crossed,
               # the truncation reflects: nothing is inserted or deleted, so the count itself must not change
               "mass_mismatch": float(0 - (n_after - n_before)), "inserted": 0.0, "deleted": 0.0,
               "n_particles": float(n_after), "setup_s": setup_s, "loop_s": loop_s,
               "coupling_s": coupling_s, "coupling_share": coupling_s / loop_s if loop_s > 0 else float("nan"),
               "constraint_s": ex.constraint_s[0],
               "particle_steps_per_s": steps * n_after / loop_s if loop_s > 0 else float("nan"),
               "wall_force_iterations": float(sim.walls.iterations), **extra}
    metrics.update(profile_metrics(ctx, ex.centres, times, means))     # against the case's [reference.profile]
    metrics["density_deviation"] = metrics["density_flatness"]         # the Triple-Decker cases' name for it
    log.info("dpd hybrid metrics: %s", metrics)
    return metrics
