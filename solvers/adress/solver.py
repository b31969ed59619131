"""The AdResS solver program: a tetrahedral liquid, atomistic in a slab, coarse-grained outside.

Phases: [0, t_equil) Langevin equilibration (whatever the production thermostat); then the
calibration of the thermodynamic force (`calibrate`: params.tf_table, the H-AdResS free-energy
compensation, tf_iterations density iterations, tf_time each, always Langevin: an update of F_th
changes the Hamiltonian, and NVE would carry the change as heat), not counted in t; then the
production [t_equil, t_end) with the configured thermostat ("none": NVE, the H-AdResS Hamiltonian
is conserved), sampling the density and temperature profiles along x (a runaway temperature
profile stops it, params.kT_limit).

Metrics: density_deviation = max over bins of |rho - rho0| / rho0 (bins of bin_width along x,
rho0 = N / V); density_err = the median over bins of the density's standard error / rho0 (10
blocks); kT_deviation = max over bins of |kT - <kT>| / <kT> (atoms binned by x);
at_density_excess = mean rho / rho0 - 1 over the bins inside the atomistic slab; energy_drift
(NVE) = |dE/dt| per atom per 1000 steps from a linear fit; atom_fraction = mean share of the atoms
that took part in atomistic pairs (the cost of the atomistic work against full MD);
tf_final_deviation = the calibration's last folded density deviation; atom_loop_ms_per_step and
bead_loop_ms_per_step = the production's wall time in the atomistic and the CG pair loops per step.
Output: profiles.txt, thermoforce.txt (s, F_th, Phi and how it was made; a case can read it back as
params.tf_table), profiles.png.
"""
from __future__ import annotations

import time

import numpy as np

from couplet.interface.errors import ConfigError
from couplet.solvers.common.plots import save, subplots
from couplet.solvers.md.potentials import WCA_RC, lj_params

from .build import TETRA_BONDS, tetra_liquid
from .cgtable import CGTable
from .config import cg_potential, thermoforce_table
from .integrate import Integrator
from .profiles import KTGuard, SlabProfiles
from .system import AdresSystem, Regions
from .thermoforce import ThermoForce


def build(p, seed: int, cg: CGTable | None = None):
    """The AdresSystem and its integrator for Params p (cg: the CG potential, default the Morse one)."""
    rng = np.random.default_rng(seed)
    x, v = tetra_liquid(p.n_molecules, p.box, p.bond, p.T, rng)
    cg = cg if cg is not None else CGTable.from_morse(p.cg_epsilon, p.cg_alpha, p.cg_rmin)
    system = AdresSystem(p.box, x, np.ones(len(x)), TETRA_BONDS, 4, Regions(p.centre, p.d_at, p.d_hy), p.form,
                         lj_params(1.0, 1.0, WCA_RC, True), WCA_RC, cg, (p.fene_k, p.fene_r0))
    return system, Integrator(system, v, p.dt, p.T, p.gamma, rng)


def folded_density(offsets, half: float, width: float, area: float):
    """(s centres, counts histogram) of |X - xc| in bins of width over [0, half]."""
    bins = max(int(round(half / width)), 1)
    counts = np.bincount(np.minimum((np.abs(offsets) / half * bins).astype(int), bins - 1), minlength=bins)
    centres = (np.arange(bins) + 0.5) * half / bins
    return centres, counts / (2.0 * area * half / bins)


def calibrate(ctx, p, system, it, area: float, rho0: float) -> list:
    """The thermodynamic force before production: starting from params.tf_table (if set, the system has
    it already) or zero, (H-AdResS, params.fec) one free-energy-compensation step, then
    params.tf_iterations density steps. Each step follows a
    Langevin run of tf_time that measures the state it updates from, and one more run after the last
    step relaxes the system under the final force (and measures it). Returns the log, one entry per
    run: (the step that followed or "final", max |rho/rho0 - 1| folded in bins of bin_width, max |dF|).
    The density update reads the folded profile in bins of bin_width / 2."""
    lo, hi = p.d_at - p.tf_pad, p.d_at + p.d_hy + p.tf_pad
    if system.thermoforce is None and (p.fec or p.tf_iterations):
        system.thermoforce = ThermoForce(0.5 * p.box[0], lo, hi, taper=p.tf_pad)
    steps = ["FEC"] * int(p.fec) + ["TF"] * p.tf_iterations
    n_tf = int(round(p.tf_time / p.dt))
    log = []
    for k, kind in enumerate(steps + ["final"] if steps else []):
        offsets, dv = [], []

        def sample(s):
            if s.step_count % p.sample_every == 0:
                off = system.offset()
                offsets.append(off.copy())
                hy = (system.w > 0) & (system.w < 1)
                dv.append((np.abs(off[hy]), (system.v_md - system.v_cg)[hy]))
            ctx.progress(ctx.run.t_equil, s.step_count)
        it.run(n_tf, True, sample)
        every = np.concatenate(offsets)
        dev = float(np.abs(folded_density(every, 0.5 * p.box[0], p.bin_width, area)[1] / (len(offsets) * rho0)
                           - 1).max())
        change = 0.0
        if kind == "FEC":
            sc, mean = _mean_by_distance(dv, p.d_at, p.d_at + p.d_hy, 0.5)
            change = system.thermoforce.add_fec(sc, mean, p.d_at, p.d_hy)
        elif kind == "TF":
            sc, dens = folded_density(every, 0.5 * p.box[0], 0.5 * p.bin_width, area)
            change = system.thermoforce.update((sc, dens / len(offsets)), p.tf_prefactor, p.tf_smooth)
        log.append((kind, dev, change))
        ctx.log.info("calibration run %d: max |rho/rho0 - 1| (folded, width %g) = %.4f, then %s (max |dF| = %.4g)",
                     k + 1, p.bin_width, dev, kind, change)
    return log


def _mean_by_distance(samples, lo: float, hi: float, width: float):
    """(bin centres, mean value) of (distance, value) sample pairs in bins of width over [lo, hi]."""
    edges = np.linspace(lo, hi, max(int(round((hi - lo) / width)), 1) + 1)
    s = np.concatenate([d[0] for d in samples])
    v = np.concatenate([d[1] for d in samples])
    idx = np.clip(np.digitize(s, edges) - 1, 0, len(edges) - 2)
    n = len(edges) - 1
    return 0.5 * (edges[1:] + edges[:-1]), np.bincount(idx, v, n) / np.maximum(np.bincount(idx, minlength=n), 1)


def run(ctx) -> dict:
    p = ctx.params
    if ctx.size != 1:
        raise ConfigError(f"{ctx.case.file}: domains.{ctx.domain}.ranks = {ctx.size}: the adress solver runs on"
                          " one rank (molecules are not split across ranks); set ranks = 1")
    t_end, t_equil = ctx.run.t_end, ctx.run.t_equil
    if t_end <= t_equil:
        raise ConfigError(f"{ctx.case.file}: run.t_end = {t_end} must exceed run.t_equil = {t_equil}")
    n_equil = int(round(t_equil / p.dt))
    n_prod = int(round((t_end - t_equil) / p.dt))
    system, it = build(p, ctx.run.seed, cg_potential(p, ctx.case.dir, str(ctx.case.file)))
    n_atoms, rho0 = system.n, p.n_molecules / np.prod(p.box)
    area = p.box[1] * p.box[2]
    ctx.log.info("%d molecules (%d atoms) in box %s, form %s, thermostat %s", system.n_mol, n_atoms,
                 list(p.box), p.form, p.thermostat)
    if p.tf_table:                          # the equilibration already feels a saved thermodynamic force
        system.thermoforce = thermoforce_table(p, ctx.case.dir, str(ctx.case.file))
    ctx.started()
    langevin = p.thermostat == "langevin"
    it.run(n_equil, True, lambda k: ctx.progress(k.step_count * p.dt, k.step_count))

    tf_log = calibrate(ctx, p, system, it, area, rho0)
    prof = SlabProfiles(p.box[0], p.bin_width, area)
    energy, atoms_used = [], []
    step0 = it.step_count
    fix = ("reduce params.dt (0.004 is stable for the shipped liquid)" if langevin else
           "lengthen run.t_equil (the Langevin start; 10 relaxes the lattice), reduce params.dt (0.004 is"
           " stable for the shipped liquid) or set params.thermostat = 'langevin'")
    guard = KTGuard(prof.bins, p.T, p.kT_limit, 50, fix)

    def on_step(s):
        if s.step_count % p.sample_every == 0:
            prof.add(system.com_wrapped[:, 0], system.x[:, 0], system.mass, s.v)
            guard.add(prof, system.x[:, 0], system.mass, s.v, n_equil + s.step_count - step0)
            energy.append((s.step_count, s.total_energy()))
            atoms_used.append(system.active["atoms"])
        ctx.progress(t_equil + (s.step_count - step0) * p.dt, n_equil + s.step_count - step0)

    w0 = time.perf_counter()
    loops0 = (system.atoms.pair_s, system.beads.pair_s)
    it.run(n_prod, langevin, on_step)
    wall = time.perf_counter() - w0
    atom_loop_s, bead_loop_s = system.atoms.pair_s - loops0[0], system.beads.pair_s - loops0[1]
    rho, kT = prof.density(), prof.kT()
    kT_mean = float(prof.ke2.sum() / (3.0 * prof.atoms.sum()))
    at_bins = np.abs(prof.centres - p.centre) + 0.5 * p.bin_width <= p.d_at + 1e-9
    e = np.array(energy)
    slope = np.polyfit(e[:, 0] * p.dt, e[:, 1] / n_atoms, 1)[0] if len(e) > 2 else float("nan")
    metrics = {
        "density_deviation": float(np.abs(rho / rho0 - 1.0).max()),
        "density_err": float(np.median(prof.density_err()) / rho0),
        "kT_deviation": float(np.abs(kT / kT_mean - 1.0).max()),
        "kT": kT_mean,
        "at_density_excess": float(rho[at_bins].mean() / rho0 - 1.0) if at_bins.any() else float("nan"),
        "energy_drift": abs(slope) * 1000 * p.dt if not langevin else float("nan"),
        "atom_fraction": float(np.mean(atoms_used)) / n_atoms if atoms_used else float("nan"),
        "tf_iterations": sum(kind == "TF" for kind, _, _ in tf_log),
        "tf_final_deviation": tf_log[-1][1] if tf_log else float("nan"),
        "n_molecules": system.n_mol, "steps": n_equil + n_prod, "production_wall_s": wall,
        "steps_per_s": n_prod / wall if wall > 0 else float("nan"),
        "atom_loop_ms_per_step": 1e3 * atom_loop_s / n_prod, "bead_loop_ms_per_step": 1e3 * bead_loop_s / n_prod,
    }
    _write(ctx.out, prof, rho0, kT_mean, system.thermoforce, p, tf_log, metrics["density_deviation"])
    return metrics


def _write(out, prof, rho0, kT_mean, tf, p, tf_log, density_deviation) -> None:
    rho, kT = prof.density(), prof.kT()
    np.savetxt(out / "profiles.txt", np.column_stack([prof.centres, rho, rho / rho0, kT, prof.density_err()]),
               header=f"x rho rho/rho0 kT rho_err   (rho0 = {rho0:.6g}, <kT> = {kT_mean:.6g}, samples {prof.samples})")
    if tf is not None:
        steps = "; ".join(f"run {k + 1}: dev {d:.4f}, then {kind} dF {c:.3g}"
                          for k, (kind, d, c) in enumerate(tf_log))
        tf.save(out / "thermoforce.txt",
                f"thermodynamic force, s = |x - xc|, form {p.form}, from params.tf_table = {p.tf_table!r} then"
                f" Langevin runs of tf_time = {p.tf_time:g} (dev: max |rho/rho0 - 1| folded, bins {p.bin_width:g}):"
                f" {steps or 'none'};"
                f" production density_deviation {density_deviation:.4f} (bins {p.bin_width:g})")
    if not p.plots:
        return
    fig, ax = subplots(2, 1, figsize=(6, 6), sharex=True)
    ax[0].plot(prof.centres, rho / rho0, "o-")
    ax[0].axhline(1.0, color="k", lw=0.5)
    ax[0].set_ylabel("rho / rho0")
    ax[1].plot(prof.centres, kT, "o-")
    ax[1].axhline(kT_mean, color="k", lw=0.5)
    ax[1].set_ylabel("kT")
    ax[1].set_xlabel("x")
    for a in ax:
        for edge in (p.d_at, p.d_at + p.d_hy):
            for sgn in (-1, 1):
                a.axvline(p.centre + sgn * edge, color="grey", ls=":", lw=0.8)
    ax[0].set_title(f"AdResS tetrahedral liquid ({p.form}, thermostat {p.thermostat})")
    save(fig, out / "profiles.png", dpi=100)
