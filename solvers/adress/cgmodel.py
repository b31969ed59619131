"""The coarse-grained liquid alone: one bead per molecule, a tabulated pair potential, a DPD thermostat.

    liquid = CGLiquid(box, x, mass, table, kT, gamma, dt, seed)
    liquid.run(n, on_step)          # liquid.x (wrapped), liquid.v

Forces on bead i from j: F_table(r) e plus the DPD dissipative and random forces (Groot & Warren,
J. Chem. Phys. 107, 4423, 1997) with w_R = 1 - r/rc on the table's cut-off, sigma^2 = 2 gamma kT,
the pair random numbers of the engine's counter-based hash. Time stepping: DPD velocity Verlet
with lambda = 1/2 (the dissipative force sees the half-step velocity). Momentum is conserved pair
by pair, so the thermostat leaves the hydrodynamics of the CG liquid intact. This is the model
the iterative Boltzmann inversion (ibi.py) runs to fit the table to an atomistic RDF.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from couplet.solvers.particles.forces import dpd_thermostat, e_dot_vij
from couplet.solvers.particles.pairs import make_pair_loop
from couplet.solvers.particles.rng import pair_uniform, step_key
from couplet.solvers.particles.system import ParticleSystem

from .cgtable import table_eval


@njit(inline="always")
def cg_dpd_pair(i, j, dx, dy, dz, r2, data, par):
    """Tabulated conservative + DPD dissipative/random force on i from j.

    data = (v [n, 3], ids [n]); par = (h, U table, F table, key, gamma, sigma / sqrt(dt), 1 / rc)"""
    v, ids = data
    h, utab, ftab, key, gamma, sigma, inv_rc = par
    r = math.sqrt(r2)
    rinv = 1.0 / r
    e, fc = table_eval(r, h, utab, ftab)
    wr = 1.0 - r * inv_rc
    edv = e_dot_vij(i, j, dx, dy, dz, rinv, v)
    fm = (fc + dpd_thermostat(pair_uniform(key, ids[i], ids[j]), edv, wr, gamma, sigma)) * rinv
    return fm * dx, fm * dy, fm * dz, e


cg_dpd_loop = make_pair_loop(cg_dpd_pair)


class CGLiquid:
    def __init__(self, box, x, mass: float, table, kT: float, gamma: float, dt: float, seed: int, v=None):
        self.box = np.asarray(box, float)
        if min(self.box) < 3 * table.rc:
            raise ValueError(f"every side of the box {list(self.box)} must be at least 3 cut-offs ({table.rc:g})")
        self.x = np.array(x, float) % self.box
        self.n = len(self.x)
        self.mass = float(mass)
        self.table = table
        self.kT, self.gamma, self.dt, self.seed = float(kT), float(gamma), float(dt), int(seed)
        rng = np.random.default_rng(seed)
        self.v = rng.normal(0.0, math.sqrt(kT / mass), self.x.shape) if v is None else np.array(v, float)
        self.v -= self.v.mean(0)
        self.sys = ParticleSystem(None, self.box, (True, True, True), table.rc)
        self.step_count = 0
        self.energy = 0.0
        self.f = self._forces(self.v)

    def _forces(self, v) -> np.ndarray:
        s, t = self.sys, self.table
        s.p.set_local(self.x, v, np.arange(self.n), 0)
        s.refresh(0.0)
        p = s.p
        sigma = math.sqrt(2.0 * self.gamma * self.kT / self.dt)
        par = (t.h, t.u, t.f, step_key(self.seed, self.step_count), self.gamma, sigma, 1.0 / t.rc)
        acc = s.pair(cg_dpd_loop, (p.v, p.id), par)
        self.energy = float(acc[6])
        f = np.empty_like(self.x)
        f[p.id[: p.n_local]] = p.f[: p.n_local]
        return f

    def run(self, n: int, on_step=None) -> None:
        dt, inv_m = self.dt, 1.0 / self.mass
        for _ in range(n):
            self.v += 0.5 * dt * inv_m * self.f
            self.x += dt * self.v
            self.x %= self.box
            self.step_count += 1
            self.f = self._forces(self.v)
            self.v += 0.5 * dt * inv_m * self.f
            if on_step is not None:
                on_step(self)

    def kT_now(self) -> float:
        return self.mass * float((self.v ** 2).sum()) / (3.0 * (self.n - 1))
