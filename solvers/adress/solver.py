"""The AdResS solver program: a tetrahedral liquid, atomistic in a slab, coarse-grained outside.

Phases: [0, t_equil) Langevin equilibration (whatever the production thermostat); then, if
tf_iterations > 0, that many thermodynamic-force iterations of tf_time each, with the Langevin
thermostat whatever the production's (an update of F_th changes the Hamiltonian; NVE would carry
the change as heat into the next iteration), not counted in t, each measuring the folded
centre-of-mass density and updating F_th; then the production [t_equil, t_end) with the configured thermostat ("none": NVE, the
H-AdResS Hamiltonian is conserved), sampling the density and temperature profiles along x.

Metrics: density_deviation = max over bins of |rho - rho0| / rho0 (bins of bin_width along x,
rho0 = N / V); density_err = the median over bins of the density's standard error / rho0 (10
blocks); kT_deviation = max over bins of |kT - <kT>| / <kT> (atoms binned by x);
at_density_excess = mean rho / rho0 - 1 over the bins inside the atomistic slab; energy_drift
(NVE) = |dE/dt| per atom per 1000 steps from a linear fit; atom_fraction = mean share of the atoms
that took part in atomistic pairs (the cost of the atomistic work against full MD).
Output: profiles.txt, thermoforce.txt (s, F_th, when iterated), profiles.png.
"""
from __future__ import annotations

import time

import numpy as np

from couplet.interface.errors import ConfigError
from couplet.solvers.md.potentials import WCA_RC, lj_params

from .build import TETRA_BONDS, tetra_liquid
from .integrate import Integrator
from .profiles import SlabProfiles
from .system import AdresSystem, Regions
from .thermoforce import ThermoForce


def build(p, seed: int):
    """The AdresSystem and its integrator for Params p."""
    rng = np.random.default_rng(seed)
    x, v = tetra_liquid(p.n_molecules, p.box, p.bond, p.T, rng)
    system = AdresSystem(p.box, x, np.ones(len(x)), TETRA_BONDS, 4, Regions(p.centre, p.d_at, p.d_hy), p.form,
                         lj_params(1.0, 1.0, WCA_RC, True), WCA_RC, (p.cg_epsilon, p.cg_alpha, p.cg_rmin),
                         p.cg_rmin, (p.fene_k, p.fene_r0))
    return system, Integrator(system, v, p.dt, p.T, p.gamma, rng)


def folded_density(offsets, half: float, width: float, area: float):
    """(s centres, counts histogram) of |X - xc| in bins of width over [0, half]."""
    bins = max(int(round(half / width)), 1)
    counts = np.bincount(np.minimum((np.abs(offsets) / half * bins).astype(int), bins - 1), minlength=bins)
    centres = (np.arange(bins) + 0.5) * half / bins
    return centres, counts / (2.0 * area * half / bins)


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
    system, it = build(p, ctx.run.seed)
    n_atoms, rho0 = system.n, p.n_molecules / np.prod(p.box)
    area = p.box[1] * p.box[2]
    ctx.log.info("%d molecules (%d atoms) in box %s, form %s, thermostat %s", system.n_mol, n_atoms,
                 list(p.box), p.form, p.thermostat)
    ctx.started()
    langevin = p.thermostat == "langevin"
    it.run(n_equil, True, lambda k: ctx.progress(k.step_count * p.dt, k.step_count))

    tf_log = []
    if p.tf_iterations:
        system.thermoforce = ThermoForce(0.5 * p.box[0], p.d_at - p.tf_pad, p.d_at + p.d_hy + p.tf_pad)
        n_tf = int(round(p.tf_time / p.dt))
        for k in range(p.tf_iterations):
            acc = []

            def sample(s):
                if s.step_count % p.sample_every == 0:
                    acc.append(system.offset().copy())
                ctx.progress(t_equil, s.step_count)
            it.run(n_tf, True, sample)
            sc, dens = folded_density(np.concatenate(acc), 0.5 * p.box[0], 0.5 * p.bin_width, area)
            dens /= len(acc)
            change = system.thermoforce.update((sc, dens), p.tf_prefactor, p.tf_smooth)
            tf_log.append((k, float(np.abs(dens / rho0 - 1).max()), change))
            ctx.log.info("thermodynamic force iteration %d: max |rho/rho0 - 1| (folded, width %g) = %.4f,"
                         " max |dF| = %.4g", k + 1, 0.5 * p.bin_width, tf_log[-1][1], change)

    prof = SlabProfiles(p.box[0], p.bin_width, area)
    energy, atoms_used = [], []
    step0 = it.step_count

    def on_step(s):
        if s.step_count % p.sample_every == 0:
            prof.add(system.com_wrapped[:, 0], system.x[:, 0], system.mass, s.v)
            energy.append((s.step_count, s.total_energy()))
            atoms_used.append(system.active["atoms"])
        ctx.progress(t_equil + (s.step_count - step0) * p.dt, n_equil + s.step_count - step0)

    w0 = time.perf_counter()
    it.run(n_prod, langevin, on_step)
    wall = time.perf_counter() - w0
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
        "tf_iterations": len(tf_log),
        "n_molecules": system.n_mol, "steps": n_equil + n_prod, "production_wall_s": wall,
        "steps_per_s": n_prod / wall if wall > 0 else float("nan"),
    }
    _write(ctx.out, prof, rho0, kT_mean, system.thermoforce, p, tf_log)
    return metrics


def _write(out, prof, rho0, kT_mean, tf, p, tf_log) -> None:
    rho, kT = prof.density(), prof.kT()
    np.savetxt(out / "profiles.txt", np.column_stack([prof.centres, rho, rho / rho0, kT, prof.density_err()]),
               header=f"x rho rho/rho0 kT rho_err   (rho0 = {rho0:.6g}, <kT> = {kT_mean:.6g}, samples {prof.samples})")
    if tf is not None:
        np.savetxt(out / "thermoforce.txt", np.column_stack([tf.s, tf.f, tf.phi]),
                   header="s=|x-xc| F_th Phi   iterations: " + "; ".join(f"{k + 1}: dev {d:.4f} dF {c:.3g}"
                                                                           for k, d, c in tf_log))
    if not p.plots:
        return
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(2, 1, figsize=(6, 6), sharex=True)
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
    fig.tight_layout()
    fig.savefig(out / "profiles.png", dpi=100)
    plt.close(fig)
