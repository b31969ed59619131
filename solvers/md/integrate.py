"""The MD solver's Langevin integrator (mass 1, LJ units), with per-particle counter-based noise.

velocity Verlet (NVE, and the DPD thermostat, whose pair forces see the half-step velocity as
in LAMMPS `fix nve` + `pair dpd/tstat`) is the engine's (particles/integrate.py, lambda = 1/2):
    v += dt/2 f;  x += dt v;  f = F(x, v);  v += dt/2 f
Langevin by BAOAB (Leimkuhler & Matthews, AMRX 2013: configurational averages exact to O(dt^2)
with a small constant):
    v += dt/2 f;  x += dt/2 v;  v = c1 v + c2 xi;  x += dt/2 v;  f = F(x);  v += dt/2 f
with c1 = exp(-gamma dt), c2 = sqrt((1 - c1^2) kT). The Gaussian numbers xi are a pure function of
(seed, step, particle id, component) (Box-Muller on SplitMix64 words), so a Langevin run does not
depend on the particle order or the number of ranks.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from couplet.solvers.particles.rng import mix64, step_key

LANGEVIN_SALT = 0x4C414E4745564E   # keeps the Langevin stream apart from the DPD pair stream
_TWO_PI = 2.0 * math.pi
_S32 = np.uint64(32)
_LOW = np.uint64(0xFFFFFFFF)
_ONE = np.uint64(1)
_C = np.uint64(0xD1B54A32D192ED03)


def langevin_key(seed: int, step: int) -> np.uint64:
    return step_key(int(seed) ^ LANGEVIN_SALT, step)


@njit(inline="always")
def _normal_pair(w):
    """Two standard normal numbers from one 64-bit word (Box-Muller on its two 32-bit halves)."""
    u1 = (float(w >> _S32) + 0.5) * (1.0 / 4294967296.0)
    u2 = (float(w & _LOW) + 0.5) * (1.0 / 4294967296.0)
    rad = math.sqrt(-2.0 * math.log(u1))
    return rad * math.cos(_TWO_PI * u2), rad * math.sin(_TWO_PI * u2)


@njit(inline="always")
def particle_normals(key, pid):
    """Three standard normal numbers of particle `pid` at this step's key."""
    z = key ^ (np.uint64(pid) * _C)
    a, b = _normal_pair(mix64(z))
    c, _ = _normal_pair(mix64(z ^ _ONE))
    return a, b, c


@njit(cache=True)
def normals_array(key, ids):
    """[n, 3] of the kernel's normal numbers (for tests)."""
    out = np.empty((ids.shape[0], 3))
    for i in range(ids.shape[0]):
        a, b, c = particle_normals(key, ids[i])
        out[i, 0] = a
        out[i, 1] = b
        out[i, 2] = c
    return out


@njit(cache=True, fastmath=True)
def baoab_first(x, v, f, ids, n, dt, c1, c2, key):
    """B A O A of BAOAB: the force of the new positions and the last B follow."""
    h = 0.5 * dt
    for i in range(n):
        g0, g1, g2 = particle_normals(key, ids[i])
        v0 = v[i, 0] + h * f[i, 0]
        v1 = v[i, 1] + h * f[i, 1]
        v2 = v[i, 2] + h * f[i, 2]
        x[i, 0] += h * v0
        x[i, 1] += h * v1
        x[i, 2] += h * v2
        v0 = c1 * v0 + c2 * g0
        v1 = c1 * v1 + c2 * g1
        v2 = c1 * v2 + c2 * g2
        x[i, 0] += h * v0
        x[i, 1] += h * v1
        x[i, 2] += h * v2
        v[i, 0] = v0
        v[i, 1] = v1
        v[i, 2] = v2
