"""DPD pair functions for the engine's generic pair loop (couplet.solvers.particles.pairs).

Forces (Groot & Warren 1997), r = |r_ij|, e = r_ij / r, w = 1 - r/rc, v_ij = v_i - v_j:
    F^C = a_ij w e,   F^D = -gamma_ij w_D (e . v_ij) e,   F^R = sigma_ij w_R xi_ij / sqrt(dt) e
with w_R = w^p, w_D = w_R^2, sigma_ij^2 = 2 gamma_ij kT, and xi_ij a zero-mean unit-variance
number from the counter-based hash of (seed, step, min id, max id) (particles.rng). Per-type
tables a[t_i, t_j], gamma[t_i, t_j], sigma[t_i, t_j] come in `par`; the conservative energy
is a rc w^2 / 2.

`shardlow_pair` is the pair update of Shardlow's S1 splitting (Shardlow 2003; Nikunen et al.
2003): the dissipative and random parts of every pair, in sequence, over a full step, the
second half implicit; `shardlow_sweep` runs it over all pairs with v_i held in registers.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from couplet.solvers.particles.forces import dpd_thermostat, e_dot_vij
from couplet.solvers.particles.pairs import make_pair_loop, make_pair_sweep
from couplet.solvers.particles.rng import pair_uniform


@njit(inline="always")
def _weight_r(w, p):
    if p == 1.0:
        return w
    if p == 0.5:
        return np.sqrt(w)
    if p == 0.25:
        return np.sqrt(np.sqrt(w))
    return w ** p


def make_dpd_pair(uniform):
    """The DPD pair function with its random number xi = uniform(key, id_i, id_j).

    Runs use `pair_uniform`; scripts/bench_particles.py passes a constant to price the generator.
    """

    @njit(inline="always")
    def dpd_pair(i, j, dx, dy, dz, r2, data, par):
        """Conservative + dissipative + random DPD force on i from j.

        data = (vt [n,3], id [n], type [n]); par = (key, a [T,T], gamma [T,T], sigma/sqrt(dt) [T,T], 1/rc, p, rc)
        """
        v, ids, types = data
        key, a_t, g_t, s_t, inv_rc, p, rc = par
        ti = types[i]
        tj = types[j]
        r = np.sqrt(r2)
        rinv = 1.0 / r
        w = 1.0 - r * inv_rc
        wr = _weight_r(w, p)
        edv = e_dot_vij(i, j, dx, dy, dz, rinv, v)
        xi = uniform(key, ids[i], ids[j])
        a = a_t[ti, tj]
        fm = (a * w + dpd_thermostat(xi, edv, wr, g_t[ti, tj], s_t[ti, tj])) * rinv
        return fm * dx, fm * dy, fm * dz, 0.5 * a * rc * w * w

    return dpd_pair


dpd_pair = make_dpd_pair(pair_uniform)


@njit(inline="always")
def conservative_pair(i, j, dx, dy, dz, r2, data, par):
    """The conservative DPD force alone (Shardlow splitting: the velocity-Verlet part).

    data = (type [n],); par = (a [T,T], 1/rc, rc)
    """
    types = data[0]
    a_t, inv_rc, rc = par
    a = a_t[types[i], types[j]]
    r = np.sqrt(r2)
    w = 1.0 - r * inv_rc
    fm = a * w / r
    return fm * dx, fm * dy, fm * dz, 0.5 * a * rc * w * w


@njit(inline="always")
def shardlow_begin(i, data, par):
    v = data[0]
    return (v[i, 0], v[i, 1], v[i, 2])


@njit(inline="always")
def shardlow_end(i, st, data, par):
    v = data[0]
    v[i, 0] = st[0]
    v[i, 1] = st[1]
    v[i, 2] = st[2]


@njit(inline="always")
def shardlow_pair(i, j, dx, dy, dz, r2, data, par, st):
    """Shardlow S1 update of the pair (i, j) over dt; v_i is the sweep state, v_j is in memory.

    data = (v [n,3], id [n], type [n], mobile [T]); par = (key, gamma [T,T], sigma [T,T], 1/rc, p, dt, 1/m).
    Half a step explicit, half implicit in the dissipation, with one random number:
    D1 = s - g c, c' = c + mu D1, D2 = (s - g c') / (1 + g mu), dp = (D1 + D2) e, where
    c = e . v_ij, g = gamma w_D dt / 2, s = sigma w_R xi sqrt(dt) / 2, mu = 1/m_i + 1/m_j.
    """
    v, ids, types, mobile = data
    key, g_t, s_t, inv_rc, p, dt, inv_m = par
    vix, viy, viz = st
    ti = types[i]
    tj = types[j]
    r = np.sqrt(r2)
    rinv = 1.0 / r
    ex = dx * rinv
    ey = dy * rinv
    ez = dz * rinv
    w = 1.0 - r * inv_rc
    wr = _weight_r(w, p)
    mi = inv_m * mobile[ti]
    mj = inv_m * mobile[tj]
    mu = mi + mj
    g = 0.5 * g_t[ti, tj] * wr * wr * dt
    s = 0.5 * s_t[ti, tj] * wr * pair_uniform(key, ids[i], ids[j]) * np.sqrt(dt)
    c = ex * (vix - v[j, 0]) + ey * (viy - v[j, 1]) + ez * (viz - v[j, 2])
    d1 = s - g * c
    d2 = (s - g * (c + mu * d1)) / (1.0 + g * mu)
    dp = d1 + d2
    v[j, 0] -= mj * dp * ex
    v[j, 1] -= mj * dp * ey
    v[j, 2] -= mj * dp * ez
    return (vix + mi * dp * ex, viy + mi * dp * ey, viz + mi * dp * ez)


dpd_loop = make_pair_loop(dpd_pair)
dpd_loop_fast = make_pair_loop(dpd_pair, virial=False)       # steps that measure nothing
dpd_loop_stress = make_pair_loop(dpd_pair, per_particle=True)  # steps that sample stress profiles
conservative_loop = make_pair_loop(conservative_pair)
conservative_loop_fast = make_pair_loop(conservative_pair, virial=False)
conservative_loop_stress = make_pair_loop(conservative_pair, per_particle=True)
shardlow_sweep = make_pair_sweep(shardlow_pair, shardlow_begin, shardlow_end)


def dpd_pair_np(i, j, d, r2, v, ids, types, key, a_t, g_t, s_t, rc, p):
    """Numpy reference of `dpd_pair` on arrays of pairs (for the brute-force tests)."""
    from couplet.solvers.particles.rng import pair_uniform_np

    r = np.sqrt(r2)
    w = 1.0 - r / rc
    wr = w ** p
    e = d / r[:, None]
    edv = np.einsum("pa,pa->p", e, v[i] - v[j])
    xi = pair_uniform_np(key, ids[i], ids[j])
    ti, tj = types[i], types[j]
    fm = a_t[ti, tj] * w - g_t[ti, tj] * wr * wr * edv + s_t[ti, tj] * wr * xi
    return fm[:, None] * e, 0.5 * a_t[ti, tj] * rc * w * w
