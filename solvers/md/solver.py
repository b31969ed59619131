"""The MD solver program: a Lennard-Jones fluid or a Kremer-Grest melt, equilibrated, then measured.

Phases (simulated time): melts are first pushed apart (not counted in t); then [0, t_equil)
equilibrates with the configured thermostat (Langevin when it is "none"); [t_equil, t_end)
measures, and its last `drift_steps` run without a thermostat (plain velocity Verlet) to measure
the energy drift. With thermostat = "none" the velocities are rescaled to T at t_equil and the
whole production is NVE.

Output in the domain folder: thermo.txt (time series), fields.h5/.xdmf (RDF; for melts the
bond-length distribution and the centre-of-mass RDF), particles.h5/.xdmf (snapshots, the last
one always); with plots = true rdf.png, bond_length.png, com_rdf.png. g(r) of more than
RDF_MAX_PARTICLES atoms counts a fixed random subset of them (rank 0 computes it while the others
wait: at N = 32,000 and rmax = 4 the whole count cost about 50 ms every structure sample).
"""
from __future__ import annotations

import time

import numpy as np

from couplet.solvers.common.plots import save, subplots
from couplet.solvers.particles.analysis import RDF, RDF_MAX_PARTICLES, Profiles, block_average, load_kernels
from couplet.solvers.common.output import SnapshotWriter, write_fields
from couplet.solvers.particles.health import TemperatureBand, check_motion

from .config import production
from .observables import ChainStats, drift_per_1000
from .simulation import Simulation


def run(ctx) -> dict:
    p = ctx.params
    if p.coupling.hybrid:                  # coupled to peers through truncation lines (md/hybrid.py)
        from .hybrid import run_hybrid

        return run_hybrid(ctx)
    t_equil = ctx.run.t_equil
    dt = p.dt
    n_equil = int(round(t_equil / dt))
    n_prod = production(p, ctx.run, ctx.case.file, f"domains.{ctx.domain}.params.dt").steps   # checked at load
    sim = Simulation(p, ctx.run.seed, ctx.comm, ctx.log, ctx.run.timeout)
    md = sim.md
    ctx.log.info("%d particles in box %s on %d ranks (%s search, grid %s)", sim.n, list(p.box), md.size,
                 md.mode, list(md.dec.dims))
    ctx.started()
    sim.pushoff()
    sim.step, sim.t = 0, 0.0
    fix = (f"domains.{ctx.domain}.params.dt = {dt:g}: use at most {0.005 * p.sigma / np.sqrt(p.epsilon):.3g}"
           " (the Lennard-Jones standard step 0.005 sigma sqrt(m / epsilon))")

    def watch(s):            # every sampling interval: finite data, steps short against the cells
        if s.step % p.sample_every == 0:
            q = s.md.p
            check_motion(q.x, q.v, q.f, q.n_local, dt, p.reach, s.step, fix, s.md.dec.allmax)   # own rows
        ctx.progress(s.t, s.step)

    equil_kind = "langevin" if p.thermostat == "none" else p.thermostat
    sim.integrate(n_equil, equil_kind, dt, on_step=watch, energy_every=n_equil + 1)
    if p.thermostat == "none":
        _rescale(sim)
    n_nve = n_prod if p.thermostat == "none" else min(p.drift_steps, n_prod)
    root = ctx.rank == 0
    rec = Recorder(sim, p, root)
    snaps = SnapshotWriter(ctx.out) if root else None
    next_snap = [t_equil if p.snapshot_every else np.inf]
    band = TemperatureBand(p.T, 0.05, sim.n)        # thermostatted samples only

    def on_step(s):
        kind = p.thermostat if s.step <= n_equil + n_prod - n_nve else "none"
        if s.step % p.sample_every == 0:
            rec.thermo(s, kind)
            if kind != "none":
                warning = band.add(rec.series["kT"][-1], s.step, fix)
                if warning:
                    ctx.warn(warning)
        if s.step % p.structure_every == 0:
            rec.structure(s)
        if s.t >= next_snap[0] - 1e-9 * dt:
            _snapshot(s, snaps)
            next_snap[0] += p.snapshot_every
        watch(s)

    w0 = time.perf_counter()
    every = int(np.gcd(p.sample_every, p.structure_every))
    sim.integrate(n_prod - n_nve, p.thermostat, dt, on_step, energy_every=every)
    rec.mark_nve()
    sim.integrate(n_nve, "none", dt, on_step, energy_every=every)
    wall = time.perf_counter() - w0
    _snapshot(sim, snaps)
    metrics = rec.metrics(dt)
    metrics.update({"n_particles": sim.n, "steps": sim.step, "production_wall_s": wall,
                    "particle_steps_per_s": sim.n * n_prod / wall if wall > 0 else float("nan"),
                    "verlet_builds": md.builds(), "ranks": md.size})
    if root:
        rec.write(ctx.out, p.plots)
    return metrics


def _rescale(sim) -> None:
    """Velocities rescaled to kT = T exactly (the start of an NVE production)."""
    s = sim.sample("none")
    sim.md.p.v[: sim.md.p.n] *= np.sqrt(sim.p.T / s["kT"])


def _snapshot(sim, writer) -> None:
    got = sim.md.gather("x", "v")
    if writer is not None and got is not None:
        writer.write(sim.step, sim.t, got["id"], got["x"] - sim.box * np.floor(got["x"] / sim.box), got["v"])


class Recorder:
    """Time series, structure and the metrics of a production run (rank 0 keeps the structure)."""

    def __init__(self, sim, p, root: bool):
        self.p = p
        self.root = root
        self.series = {k: [] for k in ("t", "kT", "pressure", "pe", "etot")}
        self.nve_from = None
        self.rdf = RDF(min(p.rdf_rmax, 0.5 * min(p.box)), p.rdf_bins, RDF_MAX_PARTICLES)
        self.chains = ChainStats(p.n_chains, p.chain_length, p.box, p.rdf_rmax, p.rdf_bins, p.fene_r0) \
            if p.chain_length else None
        self.profile = Profiles(2, p.box[2], p.profile_bins, p.box[0] * p.box[1], 1.0)   # along z, own particles
        self.dec = sim.md.dec
        load_kernels()                     # the measurement kernels' compiled code, before production

    def thermo(self, sim, kind: str) -> None:
        s = sim.sample(kind)
        self.series["t"].append(sim.t)
        for k in ("kT", "pressure", "pe", "etot"):
            self.series[k].append(s[k])

    def mark_nve(self) -> None:
        self.nve_from = len(self.series["t"])

    def structure(self, sim) -> None:
        p = sim.md.p
        rows = p.local_view()
        self.profile.add(p.x[rows] - sim.box * np.floor(p.x[rows] / sim.box), p.v[rows])
        x = sim.gather_positions()
        if x is None:
            return
        self.rdf.add(x, sim.box)
        if self.chains is not None:
            self.chains.add(x)

    def metrics(self, dt: float) -> dict:
        s = {k: np.asarray(v) for k, v in self.series.items()}
        out = {}
        names = {"kT": "kT", "pressure": "pressure", "etot": "total_energy_per_particle",
                 "pe": "potential_energy_per_particle"}
        for key, name in names.items():
            m, e = block_average(s[key], self.p.blocks)
            out[name] = m
            out[name + "_err" if key != "pressure" else "pressure_err"] = e
        nve = slice(self.nve_from or 0, None)
        out["energy_drift"] = drift_per_1000(s["t"][nve], s["etot"][nve], dt)
        out["energy_fluctuation"] = float(np.std(s["etot"][nve])) if len(s["etot"][nve]) else float("nan")
        out["samples"] = len(s["t"])
        if self.chains is not None and self.root:
            out.update(self.chains.results(self.p.blocks))
        self.profile_sums = self.dec.allreduce(self.profile.sums)
        return out

    def write(self, folder, plots: bool) -> None:
        s = self.series
        np.savetxt(folder / "thermo.txt", np.c_[s["t"], s["kT"], s["pressure"], s["pe"], s["etot"]],
                   header="t kT pressure potential_energy_per_particle total_energy_per_particle")
        groups = {"rdf": ("r", self.rdf.r, {"g": self.rdf.g})}
        if self.profile.samples:
            z, prof = self.profile.result(self.profile_sums)
            groups["profile_z"] = ("z", z, {k: prof[k] for k in ("density", "vx", "vy", "vz", "temperature")})
        if self.chains is not None:
            b, pb = self.chains.bond_distribution()
            groups["bond_length"] = ("b", b, {"p": pb})
            groups["com_rdf"] = ("r", self.chains.com_rdf.r, {"g": self.chains.com_rdf.g})
        write_fields(folder, groups)
        if plots:
            _plot(folder / "rdf.png", self.rdf.r, self.rdf.g, "r / sigma", "g(r)", "radial distribution function")
            if self.chains is not None:
                _plot(folder / "bond_length.png", b, pb, "bond length b / sigma", "P(b)",
                      f"bond lengths, mean {np.mean(self.chains.mean_bond):.4f}")
                _plot(folder / "com_rdf.png", self.chains.com_rdf.r, self.chains.com_rdf.g, "r / sigma",
                      "g_com(r)", "centre-of-mass RDF of the chains")


def _plot(path, x, y, xlabel, ylabel, title) -> None:
    fig, ax = subplots(figsize=(5, 3.5))
    ax.plot(x, y)
    ax.axhline(1.0 if ylabel.startswith("g") else 0.0, color="0.7", lw=0.8)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    save(fig, path, dpi=100)
