"""The DPD program's hybrid mode: a particle region between walls and truncation lines, coupled to
peer programs (a continuum, or another particle domain) through the engine's particles/hybrid.py.

Geometry (case coordinates y_case = y - y_lo): each side of the region is a frozen wall (bottom:
its surface at 0) or a truncation line (specular reflection, the boundary pressure force F_w(h)
from the g(r) measured in a short periodic run of the same fluid, the adaptive slab correction)
with its constraint layer next to it (coupling.bottom / coupling.top, particles/coupling_params.py).

Schedule: `coupling.t_equil` at rest (the adaptive force iterates; the constraints hold their
layers at rest), then the coupled time 0..run.t_end in intervals of run.dt_comm = N_t steps,
pushing the cell means and fetching the targets at every interval boundary (particles/hybrid.py).

Coupled restart (run.checkpoint_every, run.stop_at, run.restart; solvers/common/checkpoint.py):
after an interval's push, each rank's own particles (id, x, v, f, type), the walls' force and
near-line counts, the truncation lines' crossings, the interval history, each side's latest target
and the constraints' random streams; a restarted job skips the equilibration and continues bit
for bit.
"""
from __future__ import annotations

import dataclasses
import pickle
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


def checkpoint_state(sim, ex, lines, n_before: int) -> tuple[dict, dict]:
    """(arrays, scalars) of this rank at an interval boundary: what a restart needs to continue."""
    p = sim.system.p
    rows = p.local_view()
    arrays = {k: np.asarray(getattr(p, k)[rows]).copy() for k in ("id", "x", "v", "f", "type")}
    arrays.update(acc=sim.dec.allreduce(sim.acc), wall_force=sim.walls.force, wall_potential=sim.walls.potential,
                  wall_counts=sim.walls.counts, history_t=np.array([h[0] for h in ex.history]),
                  history_mean=np.array([h[1] for h in ex.history]), history_sem=np.array([h[2] for h in ex.history]),
                  targets=np.array([[s.last[0], *s.last[1]] for s in ex.sides]),
                  crossed=np.array([float(ln.crossed) if ln is not None else 0.0 for ln in lines]),
                  streams=np.frombuffer(pickle.dumps([(s.constraint.rng.bit_generator.state, s.constraint.applied)
                                                      for s in ex.sides]), np.uint8))
    scalars = {"step": sim.step_count, "seed": sim.seed, "wall_samples": sim.walls.samples,
               "wall_iterations": sim.walls.iterations, "n_before": n_before}
    return arrays, scalars


def restore_state(sim, ex, lines, arrays, scalars) -> int:
    """The rest of checkpoint_state (the particles went to DPDSimulation); returns n_before."""
    sim.walls.counts[:] = arrays["wall_counts"]
    sim.walls.samples, sim.walls.iterations = scalars["wall_samples"], scalars["wall_iterations"]
    for ln, crossed in zip(lines, arrays["crossed"]):
        if ln is not None:
            ln.crossed = int(crossed)
    ex.history = list(zip(arrays["history_t"], arrays["history_mean"], arrays["history_sem"]))
    for side, row, (state, applied) in zip(ex.sides, arrays["targets"], pickle.loads(arrays["streams"].tobytes())):
        side.last = (float(row[0]), np.array(row[1:]))
        side.constraint.rng.bit_generator.state = state
        side.constraint.applied = applied
    return int(scalars["n_before"])


def run_hybrid(ctx) -> dict:
    P, run = ctx.params, ctx.run
    c = P.coupling
    log = ctx.log
    t0 = time.perf_counter()
    n_t = check_schedule(c, P.dt, run.dt_comm, run.t_end, ctx.case.file, ctx.domain)
    windows = round(run.t_end / run.dt_comm)
    lines, extra = make_truncation(P, run.seed)
    resumed = ctx.checkpoints.load()        # run.restart: interfaces restored, continue at its time
    restart = None if resumed is None else resumed[1:]
    sim = DPDSimulation(P, ctx.comm, seed=run.seed, timeout=run.timeout, log=log, truncation=lines, restart=restart)
    sim.stress_profiles = False
    area = P.box[0] * P.box[2]
    ex = ParticleCoupling(ctx, sim, c, sim.walls.y_lo, sim.walls.y_hi, area, P.mass, P.kT, P.dt, run.seed)
    sim.constraint = ex.constraint
    n_eq = int(round(c.t_equil / P.dt))
    m = measure.Measurements(sim, n_eq + 1, n_eq)            # its adaptive-force schedule, at rest
    if resumed is None:
        sim.params = dataclasses.replace(P, body_force=0.0)      # at rest: no body force before time 0
        for _ in range(n_eq):
            sim.step()
            m.after_step()
        sim.params = P
        sim.walls.counts[:] = 0.0
        sim.walls.samples = 0
        n_before = int(sim.dec.allreduce(np.array([float(sim.system.p.n_local)]))[0])
        start = 0
    else:
        n_before = restore_state(sim, ex, lines, *resumed[1:])
        start = int(round(resumed[0] / run.dt_comm))
    health = Health(sim, m, n_eq, ctx.warn)        # finite data and short steps (else StabilityError)
    setup_s = time.perf_counter() - t0
    ctx.started()

    def step():
        sim.step()
        sim.walls.sample(sim.system.p, sim.n_fluid)
        if sim.step_count % P.sample_every == 0:
            health.check(sim.step_count)

    def checkpoint(t):
        if ctx.checkpoints.due(t):             # every interface committed t
            ctx.checkpoints.write(t, *checkpoint_state(sim, ex, lines, n_before))

    loop_s = ex.run_intervals(windows, n_t, run.dt_comm, step, start=start, after_push=checkpoint)
    n_after = int(sim.dec.allreduce(np.array([float(sim.system.p.n_local)]))[0])
    metrics = ex.finish(lines, P.rc, n_before, n_after, setup_s, loop_s, (windows - start) * n_t)
    if not metrics:
        return {}
    metrics.update(extra)
    log.info("dpd hybrid metrics: %s", metrics)
    return metrics
