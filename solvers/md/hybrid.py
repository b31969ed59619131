"""The MD program's hybrid mode: an LJ fluid (DPD thermostat) bounded in y by frozen walls and
truncation lines, coupled to peers through the engine's particles/hybrid.py (as DPD is).

- Walls (coupling.bottom / top = "wall"): a frozen fcc layer of `wall_thickness` at the fluid's
  density, at rest, continuing the fluid's start lattice; its particles interact with the fluid by
  LJ and the DPD thermostat (the friction that makes the wall no-slip), and a fluid particle that
  crosses the surface is put back by bounce-back reflection.
- Truncation lines: specular reflection and the boundary pressure force F_w(h) of the missing
  fluid from the g(r) and the LJ force of a short periodic run of the same fluid (md/viscosity.py
  `bulk_rdf`), plus the adaptive slab correction of walls.Walls (only at the lines: the layering
  at a solid wall is physical), iterated during coupling.t_equil at rest.

Case coordinates y_case = y - y_lo (0 at the bottom wall's surface). Metrics as the DPD hybrid:
density_flatness (near the lines), mass_mismatch (the lines reflect: N must not change), costs.
"""
from __future__ import annotations

import time

import numpy as np

from couplet.solvers.particles.boundaries import TruncationLine
from couplet.solvers.particles.constraints import Layers
from couplet.solvers.particles.health import StabilityError
from couplet.solvers.particles.hybrid import ParticleCoupling, check_schedule
from couplet.solvers.particles.integrate import kick, kick_drift
from couplet.solvers.particles.walls import Walls

from .initial import fcc_lattice, maxwell_velocities
from .potentials import lj_force
from .system import MDSystem
from .viscosity import bulk_rdf

FLUID, WALL = 0, 1
ADAPT_FIRST = 400          # steps of the first adaptive-force window (x 1.3 per window after the 8th)


def lj_truncation_force(r, rc: float):
    """The LJ pair force magnitude for r < rc (0 beyond, and below 0.5 sigma where g(r) = 0)."""
    r = np.asarray(r, float)
    return np.where((r > 0.5) & (r < rc), lj_force(np.maximum(r, 0.5)), 0.0)


def make_lines(P, seed: int):
    """(bottom, top) truncation lines of the region (None on a wall side) and the bulk run's numbers."""
    r, g, p, kT = bulk_rdf(P.rho, P.T, P.gamma, P.cutoff, P.thermostat_cutoff, dt=P.dt, t_equil=5.0, t_run=5.0,
                           seed=seed)
    r = np.concatenate([[0.0], r, [P.cutoff]])
    g = np.concatenate([[0.0], g, [g[-1]]])
    y_lo, y_hi = P.region
    lines = tuple(TruncationLine(y, P.cutoff, P.rho, r, g, lj_truncation_force(r, P.cutoff), side=side)
                  if getattr(P.coupling, side) == "truncation" else None
                  for side, y in (("bottom", y_lo), ("top", y_hi)))
    return lines, {"rdf_pressure": p, "rdf_kT": kT}


class HybridMD:
    """The MD system of a hybrid domain: what particles/hybrid.py and the constraints act on
    (`system`, `dec`, `n_fluid`, `walls`), and its velocity-Verlet step with the walls, the lines
    and the constraint layers."""

    n_fluid = 1                         # type 0 fluid, type 1 frozen wall

    def __init__(self, P, comm, seed: int, lines, timeout: float = 120.0):
        self.P, self.dt = P, float(P.dt)
        box = np.asarray(P.box, float)
        self.walls = Walls(box, P.wall_thickness, P.cutoff, (0.0, 0.0), True, P.wall_force_bins, 0.02, P.T,
                           True, truncation=lines, adapt_sides=tuple(ln is not None for ln in lines))
        self.md = MDSystem(comm, box, P.reach, skin=P.skin, seed=seed, grid=P.grid, timeout=timeout,
                           periodic=(True, False, True))
        self.system, self.dec = self.md.system, self.md.dec
        rng = np.random.default_rng([seed, 0x3D])
        y_lo, y_hi = self.walls.y_lo, self.walls.y_hi
        xs, vs, ts = [], [], []
        span = np.array([box[0], y_hi - y_lo, box[2]])
        n = int(round(P.rho * np.prod(span)))
        xs.append(fcc_lattice(span, n, rng) + [0.0, y_lo, 0.0])
        vs.append(maxwell_velocities(n, P.T, rng))
        ts.append(np.full(n, FLUID, np.int32))
        for line, (y0, y1) in zip(lines, ((0.0, y_lo), (y_hi, box[1]))):
            if line is None:            # a frozen fcc wall at the fluid's density, at rest
                w = np.array([box[0], y1 - y0, box[2]])
                nw = int(round(P.rho * np.prod(w)))
                xs.append(fcc_lattice(w, nw, rng) + [0.0, y0, 0.0])
                vs.append(np.zeros((nw, 3)))
                ts.append(np.full(nw, WALL, np.int32))
        x, v, types = np.concatenate(xs), np.concatenate(vs), np.concatenate(ts)
        self.md.set_particles(x, v, np.arange(len(x)), types)
        self.md.set_lj(P.cutoff, P.epsilon, P.sigma, P.shift)
        self.md.set_dpd(P.gamma, P.T, P.dt, P.thermostat_cutoff)
        self.md.use_verlet(P.skin > 0)
        self.mobile = np.array([True, False])
        self.constraint = None
        self.body_force = 0.0           # set to P.body_force for the coupled run (none at rest)
        self.step_count = 0
        self.forces()

    def forces(self) -> None:
        md = self.md
        md.forces(self.step_count, self.step_count * self.dt, energy=False)
        if self.body_force:
            p = md.p
            p.f[: p.n_local, 0] += np.where(p.type[: p.n_local] == FLUID, self.body_force, 0.0)
        self.walls.apply(md.p, self.n_fluid)
        if self.constraint is not None:
            self.constraint.forces(self)

    def step(self) -> None:
        p, dt = self.md.p, self.dt
        kick_drift(p.x, p.v, p.f, p.vt, p.n_local, dt, 1.0, 0.5, self.mobile, p.type, False)
        self.walls.reflect(p, self.n_fluid)
        self.step_count += 1
        self.forces()
        p = self.md.p
        kick(p.v, p.f, p.n_local, dt, 1.0, self.mobile, p.type)
        if self.constraint is not None:
            self.constraint.after_step(self)

    def fluid_count(self) -> int:
        p = self.md.p
        return int(self.dec.allreduce(np.array([float(np.sum(p.type[: p.n_local] == FLUID))]))[0])

    def check_finite(self) -> None:
        p = self.md.p
        bad = self.dec.allreduce(np.array([float(not np.isfinite(p.v[: p.n_local]).all())]))[0]
        if bad:
            raise StabilityError(f"hybrid MD: non-finite velocities at step {self.step_count}"
                                 f" (t = {self.step_count * self.dt:g}): reduce params.dt")


def equilibrate(sim, steps: int) -> None:
    """`steps` at rest, the adaptive slab force iterating on windows of ADAPT_FIRST steps, then 1.3x longer."""
    walls, window, nxt = sim.walls, float(ADAPT_FIRST), ADAPT_FIRST
    for s in range(1, steps + 1):
        sim.step()
        walls.sample(sim.md.p, sim.n_fluid)
        if s == nxt:
            if walls.iterations >= 8:
                window *= 1.3
            nxt = s + int(window)
            walls.adapt(sim.dec.allreduce(walls.counts))
        if s % 1000 == 0:
            sim.check_finite()


def run_hybrid(ctx) -> dict:
    P, run = ctx.params, ctx.run
    c = P.coupling
    t0 = time.perf_counter()
    n_t = check_schedule(c, P.dt, run.dt_comm, run.t_end, ctx.case.file, ctx.domain, "hybrid MD")
    windows = round(run.t_end / run.dt_comm)
    lines, extra = make_lines(P, run.seed)
    sim = HybridMD(P, ctx.comm, run.seed, lines, run.timeout)
    area = P.box[0] * P.box[2]
    ex = ParticleCoupling(ctx, sim, c, sim.walls.y_lo, sim.walls.y_hi, area, 1.0, P.T, P.dt, run.seed, "MD")
    # at rest with the constraints that act at rest (not the Maxwell buffer: constraints.MaxwellBuffer)
    sim.constraint = Layers([s.constraint for s in ex.sides if s.constraint.at_rest])
    equilibrate(sim, int(round(c.t_equil / P.dt)))
    sim.constraint = ex.constraint
    sim.body_force = P.body_force       # from the coupled run's first step on (its first half-kick has none)
    sim.walls.counts[:] = 0.0
    sim.walls.samples = 0
    n_before = sim.fluid_count()
    setup_s = time.perf_counter() - t0
    ctx.started()

    def step():
        sim.step()
        sim.walls.sample(sim.md.p, sim.n_fluid)

    loop_s = ex.run_intervals(windows, n_t, run.dt_comm, step, after_interval=sim.check_finite)
    n_after = sim.fluid_count()
    metrics = ex.finish(lines, sim.walls.width, n_before, n_after, setup_s, loop_s, windows * n_t)
    if not metrics:
        return {}
    metrics.update({"verlet_builds": float(sim.md.builds()), **extra})
    ctx.log.info("md hybrid metrics: %s", metrics)
    return metrics
