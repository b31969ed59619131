"""Periodic LJ runs that measure what a hybrid MD case needs: the shear viscosity (reverse Poiseuille)
and the bulk g(r) and pressure (for the boundary pressure force), with the DPD thermostat the hybrid uses.

Reverse Poiseuille (Backer, Lowe, Hoefsloot & Iedema, J. Chem. Phys. 122, 154503, 2005): a body force
+g along x on particles with y < L_y/2 and -g above drives two opposite parabolic profiles in the
periodic box; u'' = -n g / eta in the lower half and +n g / eta in the upper, so eta follows from
the curvatures of parabolas fitted to the two halves; its error from the scatter of `blocks` blocks.

    python -m couplet.solvers.md.viscosity          # the Nie et al. state point, rho 0.81, T 1.1
"""
from __future__ import annotations

import argparse

import numpy as np
from numba import njit

from couplet.solvers.particles.analysis import RDF
from couplet.solvers.particles.integrate import kick, kick_drift

from .initial import fcc_lattice, maxwell_velocities
from .system import MDSystem

MOBILE = np.ones(1, np.bool_)


@njit(cache=True)
def add_reverse_force(x, f, n, g, half):
    """f_x += g below y = half, -g above (rows [0, n))."""
    for i in range(n):
        f[i, 0] += g if x[i, 1] < half else -g


@njit(cache=True)
def bin_vx(x, v, n, width, nb, out):
    """out[0, k] += count, out[1, k] += sum v_x in bin k = y / width."""
    for i in range(n):
        k = min(int(x[i, 1] / width), nb - 1)
        out[0, k] += 1.0
        out[1, k] += v[i, 0]


def lj_system(box, rho, T, gamma, rc, rc_t, dt, seed, comm=None, skin=0.3, eta_guess=None, g=0.0):
    """An LJ fluid (shifted, cut at rc) with the DPD thermostat (gamma, cut at rc_t) on an fcc start;
    with g and eta_guess the reverse-Poiseuille profile is put on the start velocities."""
    box = np.asarray(box, float)
    rng = np.random.default_rng([seed, 0x715])
    n = int(round(rho * np.prod(box)))
    x = fcc_lattice(box, n, rng)
    v = maxwell_velocities(n, T, rng)
    if eta_guess:
        h = 0.5 * box[1]
        y = np.mod(x[:, 1], h)
        v[:, 0] += np.where(x[:, 1] < h, 1.0, -1.0) * rho * g / (2.0 * eta_guess) * y * (h - y)
    md = MDSystem(comm, box, max(rc, rc_t), skin=skin, seed=seed)
    md.set_particles(x, v, np.arange(n))
    md.set_lj(rc, 1.0, 1.0, True)
    md.set_dpd(gamma, T, dt, rc_t)
    md.use_verlet(skin > 0)
    return md


def run(md, steps, dt, g=0.0, on_step=None, s0=0):
    """Velocity-Verlet steps s0 + 1 .. s0 + steps (LJ + DPD thermostat, the reverse body force g);
    on_step(md) after each. Returns the last step's sums [pair energy, pair virial, ...]."""
    half = 0.5 * md.box[1]

    def forces(s, energy):
        acc = md.forces(s, s * dt, energy=energy)
        if g:
            add_reverse_force(md.p.x, md.p.f, md.p.n_local, g, half)
        return acc

    acc = forces(s0, False)
    for s in range(s0 + 1, s0 + steps + 1):
        p = md.p
        kick_drift(p.x, p.v, p.f, p.vt, p.n_local, dt, 1.0, 0.5, MOBILE, p.type, False)
        acc = forces(s, s == s0 + steps)
        p = md.p
        kick(p.v, p.f, p.n_local, dt, 1.0, MOBILE, p.type)
        if on_step is not None:
            on_step(md)
    return acc


def reverse_poiseuille(rho=0.81, T=1.1, gamma=1.0, rc=2.5, rc_t=2.5, box=(8.0, 20.0, 8.0), g=0.05, dt=0.005,
                       t_equil=20.0, t_run=200.0, bins=20, blocks=8, seed=1, eta_guess=2.4):
    """(eta, its standard error, the profile's y and u): eta = n g / (c_hi - c_lo) of the fitted curvatures."""
    md = lj_system(box, rho, T, gamma, rc, rc_t, dt, seed, g=g, eta_guess=eta_guess)
    n_eq, n_run = int(round(t_equil / dt)), int(round(t_run / dt))
    run(md, n_eq, dt, g)
    per = n_run // blocks
    width = md.box[1] / bins
    sums = np.zeros((blocks, 2, bins))
    k = [0]

    def sample(m):
        b = min(k[0] // per, blocks - 1)
        bin_vx(m.p.x, m.p.v, m.p.n_local, width, bins, sums[b])
        k[0] += 1
    run(md, n_run, dt, g, sample, s0=n_eq)
    y = (np.arange(bins) + 0.5) * width
    n_density = md.n_total() / np.prod(md.box)

    def eta_of(s):
        u = s[1] / np.maximum(s[0], 1.0)
        lo, hi = y < 0.5 * md.box[1], y >= 0.5 * md.box[1]
        return n_density * g / (np.polyfit(y[hi], u[hi], 2)[0] - np.polyfit(y[lo], u[lo], 2)[0]), u

    eta, u = eta_of(sums.sum(axis=0))
    per_block = np.array([eta_of(s)[0] for s in sums])
    return float(eta), float(per_block.std(ddof=1) / np.sqrt(blocks)), y, u


def bulk_rdf(rho=0.81, T=1.1, gamma=1.0, rc=2.5, rc_t=2.5, box=8.0, dt=0.005, t_equil=10.0, t_run=10.0,
             every=20, seed=1, bins=250):
    """g(r) on [0, rc] (r, g), and the mean kT and virial pressure of a periodic run at rest."""
    md = lj_system((box,) * 3, rho, T, gamma, rc, rc_t, dt, seed + 7919)
    s0 = int(round(t_equil / dt))
    run(md, s0, dt)
    rdf = RDF(min(rc, 0.5 * box), bins)
    kin, vir = [], []
    n = md.n_total()
    for chunk in range(int(round(t_run / dt)) // every):
        acc = run(md, every, dt, s0=s0 + chunk * every)      # acc[1]: the conservative pair virial sum r.F
        p = md.p
        rdf.add(p.x[: p.n_local].copy(), md.box)
        kin.append(float(np.sum(p.v[: p.n_local] ** 2)))
        vir.append(float(acc[1]))
    kT = np.mean(kin) / (3.0 * n - 3.0)
    pressure = (np.mean(kin) + np.mean(vir)) / (3.0 * box ** 3)
    return rdf.r, rdf.g, float(pressure), float(kT)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rho", type=float, default=0.81)
    ap.add_argument("--T", type=float, default=1.1)
    ap.add_argument("--gamma", type=float, default=1.0, help="DPD thermostat friction")
    ap.add_argument("--rc-thermostat", type=float, default=2.5)
    ap.add_argument("--g", type=float, default=0.05, help="body force per particle")
    ap.add_argument("--t-run", type=float, default=200.0)
    ap.add_argument("--box", type=float, nargs=3, default=(8.0, 20.0, 8.0))
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args(argv)
    eta, err, y, u = reverse_poiseuille(a.rho, a.T, a.gamma, 2.5, a.rc_thermostat, tuple(a.box), a.g,
                                        t_run=a.t_run, seed=a.seed)
    print(f"rho {a.rho} T {a.T} gamma {a.gamma} rc_t {a.rc_thermostat} g {a.g} box {list(a.box)} t_run {a.t_run}:"
          f" eta = {eta:.4f} +- {err:.4f}, nu = eta / rho = {eta / a.rho:.4f}; peak |u| = {np.abs(u).max():.3f}")


if __name__ == "__main__":
    main()
