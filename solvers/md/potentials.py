"""Pair potentials of the MD solver as pair functions of the engine's generic loop, with numpy twins.

Lennard-Jones 12-6, U(r) = 4 eps [(s/r)^12 - (s/r)^6] for r < rc, truncated (shift = False) or
truncated and shifted (U(rc) = 0, shift = True); WCA is LJ cut at 2^(1/6) s and shifted (purely
repulsive). Every pair function has the engine's form (couplet.solvers.particles.pairs):

    pair_fn(i, j, dx, dy, dz, r2, data, par) -> (fx, fy, fz, energy)    # force on i from j

LJ parameters travel as `par = (c12, c6, e_shift)` with c12 = 4 eps s^12 and c6 = 4 eps s^6, so
F/r = (12 c12 r^-12 - 6 c6 r^-6) / r^2 costs one division. `lj_dpd_pair` adds the DPD
thermostat (Soddemann, Duenweg & Kremer, PRE 68, 046702, 2003): the pairwise dissipative and random
forces of DPD with weight w(r) = 1 - r/rc_t inside the thermostat cutoff rc_t,

    F^D = -gamma w^2 (e . v_ij) e,    F^R = sqrt(2 gamma kT / dt) w xi_ij e,

with xi_ij the engine's counter-based pair number (a function of the seed, the step and the two
ids: the same on every rank and for every particle order). The thermostat forces conserve
momentum, so hydrodynamics survives. rc_t may exceed the LJ cut-off (w = 1 - r/rc_t at
rc_t = 2^(1/6) sigma hardly couples a WCA melt: its neighbours sit near r = 1, where w^2 ~ 0.01).
Their share of the virial trace is summed into
`data[3][0]` so that the pressure can be reported from the conservative forces alone.

`soft_pair` is the cosine push-off potential U = A (1 + cos(pi r / rc)) (LAMMPS `pair soft`)
used to separate overlapping random-walk chains before WCA is switched on.

Each pair function is compiled twice: into the engine's cell loop (`*_loop`) and into its Verlet
list loop (`*_list`, particles/verlet.py), which walks pairs up to rc + skin and drops those
beyond rc by a multiply.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from couplet.solvers.particles.pairs import make_pair_loop
from couplet.solvers.particles.rng import pair_uniform
from couplet.solvers.particles.forces import dpd_thermostat, e_dot_vij, lj
from couplet.solvers.particles.verlet import make_list_loop

WCA_RC = 2.0 ** (1.0 / 6.0)


def lj_params(epsilon: float, sigma: float, rc: float, shift: bool) -> tuple[float, float, float]:
    """(c12, c6, e_shift) of the pair functions."""
    c12 = 4.0 * epsilon * sigma ** 12
    c6 = 4.0 * epsilon * sigma ** 6
    shift_e = lj_energy(rc, epsilon, sigma) if shift else 0.0
    return c12, c6, shift_e


def lj_energy(r, epsilon: float = 1.0, sigma: float = 1.0):
    """Plain 12-6 energy (no cut, no shift)."""
    sr6 = (sigma / np.asarray(r, float)) ** 6
    return 4.0 * epsilon * (sr6 * sr6 - sr6)


def lj_force(r, epsilon: float = 1.0, sigma: float = 1.0):
    """-dU/dr of the plain 12-6 potential."""
    r = np.asarray(r, float)
    sr6 = (sigma / r) ** 6
    return 24.0 * epsilon * (2.0 * sr6 * sr6 - sr6) / r


@njit(inline="always")
def lj_pair(i, j, dx, dy, dz, r2, data, par):
    """LJ 12-6 (cut at the loop's rc, shifted by e_shift). data unused; par = (c12, c6, e_shift)."""
    c12, c6, e_shift = par
    fr, e = lj(r2, c12, c6, e_shift)
    return fr * dx, fr * dy, fr * dz, e


@njit(inline="always")
def lj_dpd_pair(i, j, dx, dy, dz, r2, data, par):
    """LJ inside rc plus the DPD thermostat inside rc_t (the loop's cut-off is the larger of the two).

    data = (v [n,3], id [n], wlocal [n], thermo_virial [1]);
    par = (c12, c6, e_shift, rc^2, key, gamma, sqrt(2 gamma kT / dt), 1 / rc_t)
    """
    v, ids, wl, tv = data
    c12, c6, e_shift, rc2, key, gamma, sig, inv_rct = par
    inside = 1.0 if r2 < rc2 else 0.0
    fr, e = lj(r2, c12, c6, e_shift)
    fr *= inside
    e *= inside
    rinv = math.sqrt(1.0 / r2)
    w = max(1.0 - r2 * rinv * inv_rct, 0.0)
    edv = e_dot_vij(i, j, dx, dy, dz, rinv, v)
    ft = dpd_thermostat(pair_uniform(key, ids[i], ids[j]), edv, w, gamma, sig) * rinv
    tv[0] += 0.5 * (wl[i] + wl[j]) * ft * r2
    return (fr + ft) * dx, (fr + ft) * dy, (fr + ft) * dz, e


@njit(inline="always")
def soft_pair(i, j, dx, dy, dz, r2, data, par):
    """Cosine push-off U = A (1 + cos(pi r / rc)). par = (A, pi / rc)."""
    amp, k = par
    r = math.sqrt(r2)
    fr = amp * k * math.sin(k * r) / max(r, 1e-12)
    return fr * dx, fr * dy, fr * dz, amp * (1.0 + math.cos(k * r))


lj_loop = make_pair_loop(lj_pair)
lj_dpd_loop = make_pair_loop(lj_dpd_pair)
soft_loop = make_pair_loop(soft_pair)
lj_loop_fast = make_pair_loop(lj_pair, virial=False)          # steps that measure nothing
lj_dpd_loop_fast = make_pair_loop(lj_dpd_pair, virial=False)
lj_list = make_list_loop(lj_pair)
lj_list_fast = make_list_loop(lj_pair, virial=False)
lj_dpd_list = make_list_loop(lj_dpd_pair)
lj_dpd_list_fast = make_list_loop(lj_dpd_pair, virial=False)


# ----------------------------------------------------------------------------- numpy twins
def lj_pair_np(i, j, d, r2, c12, c6, e_shift):
    """Numpy reference of `lj_pair` on arrays of pairs: (forces on i [p,3], energies [p])."""
    ir6 = 1.0 / r2 ** 3
    fr = ir6 * (12.0 * c12 * ir6 - 6.0 * c6) / r2
    return fr[:, None] * d, ir6 * (c12 * ir6 - c6) - e_shift


def lj_dpd_pair_np(i, j, d, r2, v, ids, c12, c6, e_shift, rc, key, gamma, sig, rct):
    """Numpy reference of `lj_dpd_pair`: (forces [p,3], energies [p], thermostat virial trace)."""
    from couplet.solvers.particles.rng import pair_uniform_np

    f, e = lj_pair_np(i, j, d, r2, c12, c6, e_shift)
    lj_in = r2 < rc * rc
    f, e = f * lj_in[:, None], e * lj_in
    r = np.sqrt(r2)
    inside = r < rct
    w = np.where(inside, 1.0 - r / rct, 0.0)
    edv = np.einsum("pa,pa->p", d, v[i] - v[j]) / r
    xi = pair_uniform_np(key, ids[i], ids[j])
    ft = (sig * xi - gamma * w * edv) * w / r
    return f + ft[:, None] * d, e, float(np.sum(ft * r2))


def soft_pair_np(i, j, d, r2, amp, k):
    r = np.sqrt(r2)
    fr = amp * k * np.sin(k * r) / r
    return fr[:, None] * d, amp * (1.0 + np.cos(k * r))
