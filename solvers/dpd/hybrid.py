"""The DPD program's hybrid mode: a particle region next to a wall, coupled to a continuum program.

Geometry (case coordinates y_case = y - wall_thickness): the bottom frozen wall's surface at 0,
the truncation line at L_p = box[1] - wall_thickness (specular reflection, the boundary pressure
force F_w(h) from the g(r) measured in a short periodic run of the same fluid, the adaptive slab
correction), and the constraint layer Gamma = [L_p - layer, L_p) below it.

Schedule: `coupling.t_equil` at rest (the adaptive force iterates; the constraint holds Gamma at
rest), then the coupled time 0..run.t_end in intervals of run.dt_comm = N_t steps. Every interval
boundary t_k it pushes, stamped t_k, the cell means of v_x over the interval just ended
(`u_particle`: [mean, standard error, samples] at the cell centres; the standard error from 10
blocks of the interval, the samples the particle count summed over its steps), and it fetches the
continuum's `u_continuum` at Gamma's edges (and `tau_continuum`, the shear stress, at the line for
the flux method) stamped t_k for the next interval: a lagged (Jacobi) exchange, both programs run
their intervals at the same time. Within the interval the target is extrapolated linearly from the
last two frames (`coupling.target_time = "linear"`; "hold" keeps the frame of t_k): the continuum
data are smooth, and holding them lags the layer by up to one interval.
"""
from __future__ import annotations

import dataclasses
import math
import time
from pathlib import Path

import numpy as np
from numba import njit

from couplet.interface.errors import ConfigError
from couplet.solvers.common.output import write_fields
from couplet.solvers.common.reference import profile_metrics
from couplet.solvers.particles.analysis import RDF, block_average
from couplet.solvers.particles.boundaries import TruncationLine, dpd_conservative
from couplet.solvers.particles.constraints import make_constraint

from . import measure
from .simulation import DPDSimulation
from .solver import Health

BLOCKS = 10            # blocks of an interval for the standard error of a cell mean


@njit(cache=True)
def cell_sums(x, v, types, wlocal, n, fluid_types, y0, width, nb, out):
    """out[0, k] += count, out[1, k] += sum v_x of own fluid particles in cell k = (y - y0) / width."""
    for i in range(n):
        if types[i] >= fluid_types or wlocal[i] < 0.5:
            continue
        k = int(math.floor((x[i, 1] - y0) / width))
        if 0 <= k < nb:
            out[0, k] += 1.0
            out[1, k] += v[i, 0]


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


def make_truncation(P, seed: int) -> tuple[TruncationLine, dict]:
    r, g, p, kT = measured_rdf(P, seed)
    r = np.concatenate([[0.0], r])
    g = np.concatenate([[0.0], g])
    line = TruncationLine(P.box[1], P.rc, P.rho, r, g, dpd_conservative(r, P.a, P.rc))
    return line, {"rdf_pressure": p, "rdf_kT": kT}


def check_schedule(P, dt_comm: float | None, t_end: float, file="case") -> int:
    """N_t = dt_comm / dt, checked: a whole number, and at least the constraint's relaxation time."""
    if dt_comm is None:
        raise ConfigError(f"{file}: run.dt_comm: the hybrid DPD mode exchanges every dt_comm; none given")
    n_t = round(dt_comm / P.dt)
    if n_t < BLOCKS or abs(n_t * P.dt - dt_comm) > 1e-9 * dt_comm:
        raise ConfigError(f"{file}: run.dt_comm = {dt_comm:g} must be a whole number (>= {BLOCKS}) of DPD steps"
                          f" dt = {P.dt:g}")
    windows = t_end / dt_comm
    if abs(windows - round(windows)) > 1e-9 * windows:
        raise ConfigError(f"{file}: run.dt_comm = {dt_comm:g} must divide run.t_end = {t_end:g}")
    c = P.coupling
    if c.constraint == "relaxation" and 1.0 / c.eps > n_t:
        raise ConfigError(f"{file}: domains.dpd.params.coupling.eps = {c.eps:g}: the relaxation time dt/eps ="
                          f" {P.dt / c.eps:g} is longer than run.dt_comm = {dt_comm:g}: the layer would never"
                          f" reach the continuum's velocity within an interval; use eps >= {1.0 / n_t:.3g}")
    return n_t


class Exchange:
    """The cell sums of one interval and the push / fetch of the coupling."""

    def __init__(self, ctx, sim, P):
        self.ctx, self.sim, self.P = ctx, sim, P
        c = P.coupling
        self.y0 = sim.walls.y_lo
        self.L = P.box[1] - self.y0
        self.nb = max(1, int(round(self.L / c.bin)))
        self.width = self.L / self.nb
        self.centres = (np.arange(self.nb) + 0.5) * self.width     # case coordinates
        self.step_sums = []
        sends, receives = ctx.split_fields()
        self.sends = sends
        self.receives = receives
        for need in ("u_continuum",) + (("tau_continuum",) if sim.constraint.needs == "stress" else ()):
            if need not in receives:
                raise ConfigError(f"{ctx.case.file}: interfaces: the hybrid DPD domain {ctx.domain!r} needs a field"
                                  f" {need!r} from the continuum (constraint {c.constraint!r})")
        self.history = []          # (t, mean, sem) per interval
        self.last = None           # (t, [u_lo, u_hi, tau]) of the latest fetch

    def sample(self):
        p = self.sim.system.p
        out = np.zeros((2, self.nb))
        cell_sums(p.x, p.v, p.type, p.wlocal, p.n, self.sim.n_fluid, self.y0, self.width, self.nb, out)
        self.step_sums.append(out)

    def means(self):
        sums = self.sim.dec.allreduce(np.array(self.step_sums))     # [steps, 2, nb]
        self.step_sums = []
        count = sums[:, 0].sum(axis=0)
        mean = sums[:, 1].sum(axis=0) / np.maximum(count, 1.0)
        per_step = sums[:, 1] / np.maximum(sums[:, 0], 1.0)
        if len(per_step) < 2:      # the snapshot pushed at t = 0: no error estimate, said by -1
            return mean, np.full(self.nb, -1.0), count
        sem = np.array([block_average(per_step[:, k], BLOCKS)[1] for k in range(self.nb)])
        return mean, sem, count    # finite: an interval holds >= BLOCKS steps (checked at load)

    def push(self, t, mean, sem, count):
        """Rank 0 pushes the rank-summed means (the others commit empty frames)."""
        pts = self.centres[:, None]
        if self.sim.dec.rank == 0:
            for uni, name in self.sends:
                uni.push(name, pts, np.stack([mean, sem, count], axis=1))
        for uni in self.ctx.unifaces.values():
            uni.commit(t)
        self.history.append((t, mean, sem))

    def fetch(self, t):
        """The continuum's (u at Gamma's edges, tau at the line) stamped t; and the rate of change
        from the frame before (zero for the first), for `coupling.target_time = "linear"`."""
        uni, cfg = self.receives["u_continuum"]
        y_t = self.L
        edges = np.array([[y_t - self.P.coupling.layer], [y_t]])
        now = np.zeros(3)
        now[:2] = uni.fetch("u_continuum", edges, t, cfg.spatial, cfg.temporal)
        if "tau_continuum" in self.receives:
            uni, cfg = self.receives["tau_continuum"]
            now[2] = float(uni.fetch("tau_continuum", np.array([[y_t]]), t, cfg.spatial, cfg.temporal)[0])
        rate = np.zeros(3) if self.last is None else (now - self.last[1]) / (t - self.last[0])
        self.last = (t, now)
        return now, rate if self.P.coupling.target_time == "linear" else np.zeros(3)


def _time_constraint(constraint) -> list:
    """Wrap the constraint's per-step hooks to sum their time (the constraint's share of the cost)."""
    total = [0.0]
    for name in ("forces", "after_step"):
        fn = getattr(constraint, name)

        def timed(sim, fn=fn):
            t = time.perf_counter()
            fn(sim)
            total[0] += time.perf_counter() - t
        setattr(constraint, name, timed)
    return total


def run_hybrid(ctx) -> dict:
    P, run = ctx.params, ctx.run
    c = P.coupling
    log = ctx.log
    out = Path(ctx.out)
    t0 = time.perf_counter()
    n_t = check_schedule(P, run.dt_comm, run.t_end, ctx.case.file)
    windows = round(run.t_end / run.dt_comm)
    line, extra = make_truncation(P, run.seed)
    sim = DPDSimulation(P, ctx.comm, seed=run.seed, timeout=run.timeout, log=log, truncation=line)
    sim.stress_profiles = False
    area = P.box[0] * P.box[2]
    layer = (P.box[1] - c.layer, P.box[1])
    sim.constraint = make_constraint(c.constraint, layer, area, P.mass, P.kT, P.dt, seed=run.seed, eps=c.eps,
                                     sublayers=c.sublayers)
    constraint_s = _time_constraint(sim.constraint)
    ex = Exchange(ctx, sim, P)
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
    constraint_s[0] = 0.0
    ex.sample()
    mean, sem, count = ex.means()
    ex.push(0.0, mean, sem, count)
    coupling_s, t_loop = 0.0, time.perf_counter()
    for k in range(windows):
        tc = time.perf_counter()
        now, rate = ex.fetch(k * run.dt_comm)
        coupling_s += time.perf_counter() - tc
        for j in range(n_t):
            sim.constraint.set_target(*(now + rate * (j + 1) * P.dt))     # the forces of step j are at t_k + (j + 1) dt
            sim.step()
            sim.walls.sample(sim.system.p, sim.n_fluid)
            ex.sample()
            if sim.step_count % P.sample_every == 0:
                health.check(sim.step_count)
        mean, sem, count = ex.means()
        tc = time.perf_counter()
        ex.push((k + 1) * run.dt_comm, mean, sem, count)
        coupling_s += time.perf_counter() - tc
        ctx.progress((k + 1) * run.dt_comm, (k + 1) * n_t)
    loop_s = time.perf_counter() - t_loop
    n_after = int(sim.dec.allreduce(np.array([float(sim.system.p.n_local)]))[0])
    counts = sim.dec.allreduce(sim.walls.counts)
    crossed = float(sim.dec.allreduce(np.array([float(line.crossed)]))[0])
    if sim.dec.rank != 0:
        return {}
    nb = counts.shape[1] - 1
    slab = area * P.rc / nb
    rho_bulk = counts[0, nb] / (area * (sim.walls.channel - 2.0 * P.rc))
    top = counts[1, :nb] / slab / rho_bulk - 1.0
    times = np.array([h[0] for h in ex.history])
    means = np.array([h[1] for h in ex.history])
    sems = np.array([h[2] for h in ex.history])
    write_fields(out, {"cells": ("y", ex.centres, {"u_mean_final": means[-1]})},
                 {"time": float(times[-1])})
    np.savez(out / "history.npz", t=times, y=ex.centres, u=means, sem=sems)
    steps = windows * n_t
    metrics = {"density_flatness": float(np.max(np.abs(top))), "truncation_crossings": crossed,
               # the truncation reflects: nothing is inserted or deleted, so the count itself must not change
               "mass_mismatch": float(0 - (n_after - n_before)), "inserted": 0.0, "deleted": 0.0,
               "n_particles": float(n_after), "setup_s": setup_s, "loop_s": loop_s,
               "coupling_s": coupling_s, "coupling_share": coupling_s / loop_s if loop_s > 0 else float("nan"),
               "constraint_s": constraint_s[0],
               "particle_steps_per_s": steps * n_after / loop_s if loop_s > 0 else float("nan"),
               "wall_force_iterations": float(sim.walls.iterations), **extra}
    metrics.update(profile_metrics(ctx, ex.centres, times, means))     # against the case's [reference.profile]
    log.info("dpd hybrid metrics: %s", metrics)
    return metrics
