"""SPH / SDPD pair interactions in the particle engine's pair-function form, the equation of state,
and plain numpy references of both passes.

Number-density SPH (Espanol & Revenga 2003; Hu & Adams 2006): every particle has the number density
d_i = sum_j W_ij (self term included), mass density rho_i = m_i d_i and pressure p_i = p(rho_i).
The force on particle i from j (F_ij = -W'(r_ij)/r_ij >= 0, e_ij = r_ij / r_ij, r_ij = x_i - x_j,
v_ij = v_i - v_j) is

    conservative  (p_i / d_i^2 + p_j / d_j^2) F_ij r_ij
    dissipative   -eta F_ij / (d_i d_j) [A v_ij + B (e_ij . v_ij) e_ij],  A = (2D-1)/D, B = (D+2)/D
    random        sqrt(2 kT eta F_ij / (d_i d_j) / dt) [sqrt(A) w_ij + (sqrt(A+B) - sqrt(A)) (e_ij . w_ij) e_ij]

A + B/(D+2) = 2 makes the dissipative sum eta lap v (shear viscosity eta); its grad div v term is
eta / D, so the longitudinal viscosity is (D+1)/D eta (4/3 eta in 3D, 3/2 eta in 2D). The random term
has covariance 2 kT times the friction matrix eta F/(d_i d_j) (A (1 - ee) + (A+B) ee), the
fluctuation-dissipation balance of SDPD; w_ij is a vector of zero-mean, unit-variance pair random
numbers from the engine's counter-based generator, antisymmetric in (i, j) by the sign of id_j - id_i.

Walls are frozen particles of a wall group (type g + 1) whose velocity is the wall's. Between a
fluid particle and a wall particle the relative velocity is Morris et al.'s (1997) extrapolation
v_ij = beta (v_i - v_j), beta = 1 + min(beta_max - 1, d_w / d_f), with d_f the distance of the
fluid particle from the nearest wall surface and d_w the depth of the wall particle below its
surface (the extrapolated wall velocity makes the no-slip condition hold on the surface). It is
written branch-free from one per-particle number, the *Morris carrier* c: c = 1 / d_f > 0 for fluid,
c = -d_w <= 0 for walls, so beta - 1 = min(beta_max - 1, a_i b_j + a_j b_i) with a = max(-c, 0),
b = max(c, 0) (zero for fluid-fluid and wall-wall pairs). Wall-wall pairs exert forces on each
other that cancel within a wall group (forces on walls only serve the drag of a body).

Two pair functions: `force_pair` (deterministic, 2D) keeps exactly three arrays in its data
tuple, (d, p, v), and carries c in the unused z column of v: the engine's pair loop runs about 3x
faster with three arrays than with four (measured; see scripts/bench_sph.py). `sdpd_pair`
(3D, or thermal noise) takes (d, p, v, c, id).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from couplet.solvers.particles.rng import pair_uniform

from .kernels import w_and_f

PLANE, CYLINDER = 0, 1
FLUID, BUFFER = 0, 1   # `mode` of a fluid particle: evolves by SPH, or has its velocity imposed


def viscous_coefficients(dim: int) -> tuple[float, float]:
    """(A, B) of the dissipative pair force in dim dimensions."""
    return (2.0 * dim - 1.0) / dim, (dim + 2.0) / dim


def surface_distance_np(kind: int, params, x) -> np.ndarray:
    """Signed distance of points [n, >=2] from a wall surface, positive on the fluid side.
    plane: params (axis, position, side); cylinder along z: (cx, cy, 0, R)."""
    if kind == PLANE:
        axis, pos, side = int(params[0]), params[1], params[2]
        return side * (x[:, axis] - pos)
    return np.hypot(x[:, 0] - params[0], x[:, 1] - params[1]) - params[3]


def morris_carrier(x, types, gkind, gpar, floor: float) -> np.ndarray:
    """c = 1 / max(d_f, floor) for fluid, -max(d_w, 0) for walls (numba; `morris_carrier_np` is the
    reference)."""
    out = np.zeros(len(types))
    if len(gkind):
        _carrier(np.ascontiguousarray(x), types, gkind, gpar, floor, out)
    return out


@njit(cache=True)
def _carrier(x, types, gkind, gpar, floor, out):
    for k in range(len(types)):
        t = types[k]
        best = np.inf
        own = 0.0
        for g in range(len(gkind)):
            if gkind[g] == PLANE:
                a = int(gpar[g, 0])
                dist = gpar[g, 2] * (x[k, a] - gpar[g, 1])
            else:
                dist = math.hypot(x[k, 0] - gpar[g, 0], x[k, 1] - gpar[g, 1]) - gpar[g, 3]
            if dist < best:
                best = dist
            if g == t - 1:
                own = dist
        out[k] = 1.0 / max(best, floor) if t == 0 else -max(-own, 0.0)


def morris_carrier_np(x, types, gkind, gpar, floor: float) -> np.ndarray:
    """c = 1 / max(d_f, floor) for fluid (d_f: distance from the nearest wall surface),
    c = -max(d_w, 0) for a wall particle (its depth below its own surface)."""
    n = len(types)
    if len(gkind) == 0:
        return np.zeros(n)
    dist = np.stack([surface_distance_np(k, gpar[g], x) for g, k in enumerate(gkind)], 1)
    fluid = types == 0
    c = np.empty(n)
    c[fluid] = 1.0 / np.maximum(dist[fluid].min(1), floor)
    w = ~fluid
    c[w] = -np.maximum(-dist[np.flatnonzero(w), types[w] - 1], 0.0)
    return c


@njit(inline="always")
def density_pair(i, j, dx, dy, dz, r2, data, par):
    """Pass 1: number density; adds W_ij to d_i and d_j (the self term is added by the caller)."""
    dens = data[0]
    w, _ = w_and_f(par[0], math.sqrt(r2), par[1], par[2])
    dens[i] += w
    dens[j] += w
    return 0.0, 0.0, 0.0, 0.0


@njit(inline="always")
def _pressure_and_viscous(i, j, dx, dy, r2, d, p, v, par):
    """The conservative (pressure) and viscous parts of the deterministic 2D pair force on i from j."""
    kind, rc, sigma, eta, A, B, bm1 = par
    r = math.sqrt(r2)
    _, F = w_and_f(kind, r, rc, sigma)
    di = d[i]
    dj = d[j]
    ci = v[i, 2]
    cj = v[j, 2]
    beta = 1.0 + min(bm1, max(-ci, 0.0) * max(cj, 0.0) + max(-cj, 0.0) * max(ci, 0.0))
    fp = (p[i] / (di * di) + p[j] / (dj * dj)) * F
    vx = v[i, 0] - v[j, 0]
    vy = v[i, 1] - v[j, 1]
    inv = 1.0 / max(r, 1e-12 * rc)
    ex = dx * inv
    ey = dy * inv
    ev = ex * vx + ey * vy
    gam = beta * eta * F / (di * dj)
    return fp * dx, fp * dy, gam * (A * vx + B * ev * ex), gam * (A * vy + B * ev * ey)


@njit(inline="always")
def force_pair(i, j, dx, dy, dz, r2, data, par):
    """Pass 2, deterministic 2D: the SPH pair force on i from j (the loop applies -f to j).
    data = (d, p, v) with the Morris carrier in v[:, 2]; par = (kind, rc, sigma, eta, A, B, beta_max - 1)."""
    d, p, v = data
    cx, cy, gx, gy = _pressure_and_viscous(i, j, dx, dy, r2, d, p, v, par)
    return cx - gx, cy - gy, 0.0, 0.0


@njit(inline="always")
def truncated_pressure_pair(i, j, dx, dy, dz, r2, data, par):
    """Pass 2, deterministic 2D, with the "normal" pressure correction of a coupled sub-domain:
    data = (d, p, v, nrm), nrm[k] the inward normal of the truncation line c nearest to a particle
    of the constrained layer Gamma (zero for free particles); par as `force_pair`.

    Between a free particle and a Gamma particle the normal component (along the Gamma particle's
    normal) of the conservative force on the free particle is kept only when it points away from
    c; the tangential component, the viscous force and every other pair are unchanged."""
    d, p, v, nrm = data
    cx, cy, gx, gy = _pressure_and_viscous(i, j, dx, dy, r2, d, p, v, par)
    gi = nrm[i, 0] != 0.0 or nrm[i, 1] != 0.0
    gj = nrm[j, 0] != 0.0 or nrm[j, 1] != 0.0
    if gj and not gi:             # on free i from Gamma j: drop a pull towards c
        fn = cx * nrm[j, 0] + cy * nrm[j, 1]
        if fn < 0.0:
            cx -= fn * nrm[j, 0]
            cy -= fn * nrm[j, 1]
    elif gi and not gj:           # on free j (gets -c) from Gamma i
        fn = cx * nrm[i, 0] + cy * nrm[i, 1]
        if fn > 0.0:
            cx -= fn * nrm[i, 0]
            cy -= fn * nrm[i, 1]
    return cx - gx, cy - gy, 0.0, 0.0


@njit(inline="always")
def sdpd_pair(i, j, dx, dy, dz, r2, data, par):
    """Pass 2, general (2D/3D, thermal noise): data = (d, p, v, c, id);
    par = (kind, rc, sigma, eta, A, B, beta_max - 1, noise, sqrt A, sqrt(A+B), key0, key1, key2, z)
    with noise = sqrt(2 kT eta / dt) (0: none) and z = 1 in 3D, 0 in 2D."""
    d, p, v, c, ids = data
    kind, rc, sigma, eta, A, B, bm1, noise, sqa, sqab, k0, k1, k2, zon = par
    r = math.sqrt(r2)
    _, F = w_and_f(kind, r, rc, sigma)
    di = d[i]
    dj = d[j]
    ci = c[i]
    cj = c[j]
    beta = 1.0 + min(bm1, max(-ci, 0.0) * max(cj, 0.0) + max(-cj, 0.0) * max(ci, 0.0))
    fp = (p[i] / (di * di) + p[j] / (dj * dj)) * F
    vx = v[i, 0] - v[j, 0]
    vy = v[i, 1] - v[j, 1]
    vz = (v[i, 2] - v[j, 2]) * zon
    inv = 1.0 / max(r, 1e-12 * rc)
    ex = dx * inv
    ey = dy * inv
    ez = dz * inv
    ev = ex * vx + ey * vy + ez * vz
    gam = beta * eta * F / (di * dj)
    fx = fp * dx - gam * (A * vx + B * ev * ex)
    fy = fp * dy - gam * (A * vy + B * ev * ey)
    fz = fp * dz - gam * (A * vz + B * ev * ez)
    if noise > 0.0:
        cc = noise * math.sqrt(gam / eta)
        idi = ids[i]
        idj = ids[j]
        s = 1.0 if idi < idj else -1.0
        wx = s * pair_uniform(k0, idi, idj)
        wy = s * pair_uniform(k1, idi, idj)
        wz = s * pair_uniform(k2, idi, idj) * zon
        ew = ex * wx + ey * wy + ez * wz
        fx += cc * (sqa * wx + (sqab - sqa) * ew * ex)
        fy += cc * (sqa * wy + (sqab - sqa) * ew * ey)
        fz += cc * (sqa * wz + (sqab - sqa) * ew * ez)
    return fx, fy, fz, 0.0


@njit(cache=True)
def tait_pressure(d, mass, rho_ref, p0, gamma, p_back, out, n):
    """p = p0 [(rho / rho_ref)^gamma - 1] + p_back with rho = m d (one mass), for rows [0, n)."""
    c = mass / rho_ref
    if gamma == 1.0:
        for k in range(n):
            out[k] = p0 * (c * d[k] - 1.0) + p_back
    elif gamma == 7.0:
        for k in range(n):
            s = c * d[k]
            s2 = s * s
            out[k] = p0 * (s2 * s2 * s2 * s - 1.0) + p_back
    else:
        for k in range(n):
            out[k] = p0 * ((c * d[k]) ** gamma - 1.0) + p_back


def pressure_np(d, mass, rho_ref, p0, gamma, p_back):
    return p0 * ((mass * d / rho_ref) ** gamma - 1.0) + p_back


# ---------------------------------------------------------------------------- numpy reference

def pairs_np(x, box, periodic, rc):
    """All pairs i < j within rc under the minimum image along the periodic axes."""
    box = np.asarray(box, float)
    per = np.asarray(periodic, bool)
    i, j = np.triu_indices(len(x), 1)
    dd = x[i] - x[j]
    dd -= np.where(per, box * np.round(dd / box), 0.0)
    r = np.sqrt((dd ** 2).sum(1))
    m = r < rc
    return i[m], j[m], dd[m], r[m]


def density_np(x, box, periodic, kernel, rc, dim):
    """Number densities d_i = sum_j W_ij (self included), brute force."""
    from .kernels import kernel_np

    i, j, _, r = pairs_np(x, box, periodic, rc)
    w, _ = kernel_np(kernel, r, rc, dim)
    w0, _ = kernel_np(kernel, np.zeros(1), rc, dim)
    d = np.full(len(x), w0[0])
    np.add.at(d, i, w)
    np.add.at(d, j, w)
    return d


def forces_np(x, v, d, p, types, box, periodic, kernel, rc, dim, eta, walls=(), beta_max=1.5, form="espanol",
              normals=None):
    """Deterministic SPH forces (no noise), brute force. walls: per group (kind, params, velocity).
    normals [n, d] (like x): the "normal" pressure correction (`truncated_pressure_pair`), nonzero rows Gamma."""
    from .kernels import kernel_np

    A, B = viscous_coefficients(dim) if form == "espanol" else (2.0, 0.0)
    i, j, dd, r = pairs_np(x, box, periodic, rc)
    _, dw = kernel_np(kernel, r, rc, dim)
    F = -dw / r
    fp = (p[i] / d[i] ** 2 + p[j] / d[j] ** 2) * F
    fc = fp[:, None] * dd
    if normals is not None:
        g = np.abs(normals).sum(1) > 0
        for k in np.flatnonzero(g[i] != g[j]):      # free-Gamma pairs
            a, b, sign = (i[k], j[k], 1.0) if not g[i[k]] else (j[k], i[k], -1.0)   # a free, b Gamma
            on_free = sign * fc[k]
            fn = on_free @ normals[b]
            if fn < 0.0:
                fc[k] -= sign * fn * normals[b]
    beta = np.ones(len(i))
    for k in np.flatnonzero((types[i] > 0) != (types[j] > 0)):    # Morris: fluid-wall pairs
        a, b = (i[k], j[k]) if types[i[k]] == 0 else (j[k], i[k])
        depth = -_surface_np(walls[types[b] - 1], x[b])
        dist = min(_surface_np(w, x[a]) for w in walls)
        beta[k] = 1.0 + min(beta_max - 1.0, max(depth, 0.0) / max(dist, 1e-12 * rc))
    vij = (v[i] - v[j]) * beta[:, None]
    e = dd / r[:, None]
    ev = (e * vij).sum(1)
    gam = eta * F / (d[i] * d[j])
    fpair = fc - gam[:, None] * (A * vij + B * ev[:, None] * e)
    f = np.zeros_like(x)
    np.add.at(f, i, fpair)
    np.add.at(f, j, -fpair)
    return f


def _surface_np(wall, pt):
    kind, par, _ = wall
    if kind == PLANE:
        return par[2] * (pt[int(par[0])] - par[1])
    return math.hypot(pt[0] - par[0], pt[1] - par[1]) - par[3]
