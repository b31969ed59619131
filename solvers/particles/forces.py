"""Pair-force pieces shared by the particle solvers, inlined into their pair functions.

- `lj`: the Lennard-Jones 12-6 force and energy, U = c12 r^-12 - c6 r^-6 - e_shift with
  c12 = 4 eps s^12, c6 = 4 eps s^6 (MD's LJ and WCA, alone and under the DPD thermostat);
- `dpd_thermostat`: the dissipative and random DPD pair force (Groot & Warren 1997; as a
  thermostat for MD, Soddemann, Duenweg & Kremer 2003), sigma w_R xi - gamma w_R^2 (e . v_ij),
  with xi the engine's counter-based pair number (rng.py): the same on every rank for every
  particle order. DPD adds its conservative force to it, MD its LJ force.
"""
from __future__ import annotations

from numba import njit


@njit(inline="always")
def lj(r2, c12, c6, e_shift):
    """(F/r, energy) of LJ 12-6 at r^2 (one division)."""
    ir2 = 1.0 / r2
    ir6 = ir2 * ir2 * ir2
    a = c12 * ir6
    return ir6 * (12.0 * a - 6.0 * c6) * ir2, ir6 * (a - c6) - e_shift


@njit(inline="always")
def e_dot_vij(i, j, dx, dy, dz, rinv, v):
    """e . (v_i - v_j), e = r_ij / r (rinv = 1 / r)."""
    return (dx * (v[i, 0] - v[j, 0]) + dy * (v[i, 1] - v[j, 1]) + dz * (v[i, 2] - v[j, 2])) * rinv


@njit(inline="always")
def dpd_thermostat(xi, edv, wr, gamma, sigma):
    """The dissipative and random DPD force on i from j along e = r_ij / r:
    (sigma xi_ij - gamma w_R (e . v_ij)) w_R with xi_ij = `rng.pair_uniform(key, id_i, id_j)` and
    edv = `e_dot_vij` of the velocities the forces see (times 1 / r: F/r). sigma includes the
    1 / sqrt(dt) of the random force."""
    return (sigma * xi - gamma * wr * edv) * wr
