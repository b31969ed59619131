"""The generic pair loop: half-stencil segments, branch-free candidate compaction, any pair force.

`make_pair_loop(pair_fn)` compiles one loop per pair function. A pair function is a numba
function inlined into the loop:

    @njit(inline="always")
    def pair_fn(i, j, dx, dy, dz, r2, data, par):   # dx = x_i - x_j (image), r2 = |dx|^2 < rc^2
        ...
        return fx, fy, fz, energy                    # force on i from j (j gets -f)

`data` is a tuple of per-particle arrays (velocities, ids, types, ...) and `par` a tuple of
parameters (scalars, per-type tables) that the pair function unpacks as it likes; the loop never
looks inside them. So DPD, LJ/WCA and SPH share the cell table, the sort and this loop, and
per-type parameters are just tables in `par`.

For each particle i of a home cell, the loop first collects the candidates of every stencil
segment into small buffers, advancing the buffer index by (r2 < rc2) instead of branching
(only about a sixth of the candidates are inside rc), then runs the force loop over the
compacted list. Forces go to f[i] and -f to f[j]; forces on ghosts are discarded by the caller
(or, in Newton mode, returned to their owners). The pair virial sum r_ij x F_ij (6 components)
and energy are weighted by 0.5 * (w_i + w_j) with the weights the caller passes
(`ParticleSystem.pair_weights`): 1 for own particles and 0 for ghosts where a pair shared with a
ghost is evaluated on both of its ranks, 1 for all in Newton mode where it is evaluated once.
"""
from __future__ import annotations

import hashlib
import inspect
from pathlib import Path

import numpy as np
from numba import njit
from numba.core.caching import FunctionCache

# layout of the accumulator array filled by every pair loop
VXX, VYY, VZZ, VXY, VXZ, VYZ, ENERGY, NPAIRS = range(8)
N_ACC = 8


def _source_digest(pair_fn) -> str:
    """Hash of the sources a pair loop is compiled from: this package and the pair function's module."""
    digest = hashlib.sha256()
    files = sorted(Path(__file__).parent.glob("*.py")) + [Path(inspect.getfile(pair_fn.py_func))]
    for path in files:
        digest.update(path.read_bytes())
    digest.update(pair_fn.py_func.__qualname__.encode())
    for cell in pair_fn.py_func.__closure__ or ():     # a pair function made by a factory: what it closes over
        fn = getattr(cell.cell_contents, "py_func", cell.cell_contents)
        if inspect.isfunction(fn):
            digest.update(Path(inspect.getfile(fn)).read_bytes() + fn.__qualname__.encode())
    return digest.hexdigest()


class _PairLoopCache(FunctionCache):
    """Disk cache of one pair loop, keyed by the pair function's source instead of a pickle of it.

    Numba keys the cache of a closure by a pickle of its cell contents, and a dispatcher pickles
    with a random per-process uuid, so every process would recompile the loop. Here the key is
    the loop's bytecode and a hash of the sources (editing either recompiles).
    """

    def __init__(self, py_func, tag: str):
        super().__init__(py_func)
        self._tag = tag

    def _index_key(self, sig, codegen):
        code = hashlib.sha256(self._py_func.__code__.co_code).hexdigest()
        return (sig, codegen.magic_tuple(), (code, self._tag))


@njit(inline="always")
def _gather(h, cell_start, seg_c0, seg_c1, seg_self, seg_shift, s0, s1, x, bx, by, bz, bj):
    """Home cell h, then its forward neighbour segments shifted to their images, into the buffers."""
    h0 = cell_start[h]
    nh = cell_start[h + 1] - h0
    for q in range(nh):
        bx[q] = x[h0 + q, 0]
        by[q] = x[h0 + q, 1]
        bz[q] = x[h0 + q, 2]
        bj[q] = h0 + q
    nbuf = nh
    for s in range(s0, s1):
        j0 = cell_start[h + 1] if seg_self[s] else cell_start[seg_c0[s]]
        m = cell_start[seg_c1[s] + 1] - j0
        sx = seg_shift[s, 0]
        sy = seg_shift[s, 1]
        sz = seg_shift[s, 2]
        for q in range(m):
            j = j0 + q
            bx[nbuf + q] = x[j, 0] + sx
            by[nbuf + q] = x[j, 1] + sy
            bz[nbuf + q] = x[j, 2] + sz
            bj[nbuf + q] = j
        nbuf += m
    return nbuf


@njit(inline="always")
def _compact(xi, yi, zi, k0, nbuf, bx, by, bz, rc2, kb):
    """Buffer indices k >= k0 within rc of (xi, yi, zi) into kb, branch-free; returns their count."""
    nb = 0
    for q in range(nbuf - k0):
        k = k0 + q
        dx = xi - bx[k]
        dy = yi - by[k]
        dz = zi - bz[k]
        kb[nb] = k
        nb += dx * dx + dy * dy + dz * dz < rc2
    return nb


@njit(inline="always")
def _buffers(cell_start):
    ncell = cell_start.shape[0] - 1
    maxocc = 0
    for c in range(ncell):
        maxocc = max(maxocc, cell_start[c + 1] - cell_start[c])
    cap = 16 * maxocc + 16
    return np.empty(cap), np.empty(cap), np.empty(cap), np.empty(cap, np.int64), np.empty(cap, np.int64)


@njit(inline="always")
def _share(pvir, i, j, c, val):
    pvir[i, c] += 0.5 * val
    pvir[j, c] += 0.5 * val


def make_pair_loop(pair_fn, virial: bool = True, per_particle: bool = False):
    """Compile the half-stencil loop around `pair_fn` (cached on disk per pair function).

    virial=False compiles a loop that skips the virial and energy sums (steps that do not
    measure them), about 10 % faster for DPD; acc then only counts the pairs.
    per_particle=True also adds half of every pair's virial r_ij F_ij (xx yy zz xy xz yz) to each
    of its two particles in pvir [n, 6] (binned stress profiles); otherwise pvir is not touched.
    """
    virial = virial or per_particle

    @njit(fastmath=True)
    def pair_loop(cell_start, seg_ptr, seg_c0, seg_c1, seg_self, seg_shift, home_pairs,
                  x, wlocal, rc2, data, par, f, acc, pvir):
        ncell = seg_ptr.shape[0] - 1
        bx, by, bz, bj, kb = _buffers(cell_start)
        vxx = vyy = vzz = vxy = vxz = vyz = en = 0.0
        npairs = 0
        for h in range(ncell):
            s0 = seg_ptr[h]
            s1 = seg_ptr[h + 1]
            if s0 == s1:
                continue
            h0 = cell_start[h]
            nh = cell_start[h + 1] - h0
            nbuf = _gather(h, cell_start, seg_c0, seg_c1, seg_self, seg_shift, s0, s1, x, bx, by, bz, bj)
            for p in range(nh):
                i = h0 + p
                xi = bx[p]
                yi = by[p]
                zi = bz[p]
                k0 = p + 1 if home_pairs[h] else nh
                nb = _compact(xi, yi, zi, k0, nbuf, bx, by, bz, rc2, kb)
                fxi = fyi = fzi = 0.0
                wi = wlocal[i]
                for q in range(nb):
                    k = kb[q]
                    j = bj[k]
                    dx = xi - bx[k]
                    dy = yi - by[k]
                    dz = zi - bz[k]
                    fx, fy, fz, e = pair_fn(i, j, dx, dy, dz, dx * dx + dy * dy + dz * dz, data, par)
                    fxi += fx
                    fyi += fy
                    fzi += fz
                    f[j, 0] -= fx
                    f[j, 1] -= fy
                    f[j, 2] -= fz
                    if virial:
                        w = 0.5 * (wi + wlocal[j])
                        vxx += w * dx * fx
                        vyy += w * dy * fy
                        vzz += w * dz * fz
                        vxy += w * dx * fy
                        vxz += w * dx * fz
                        vyz += w * dy * fz
                        en += w * e
                    if per_particle:
                        _share(pvir, i, j, 0, dx * fx)
                        _share(pvir, i, j, 1, dy * fy)
                        _share(pvir, i, j, 2, dz * fz)
                        _share(pvir, i, j, 3, dx * fy)
                        _share(pvir, i, j, 4, dx * fz)
                        _share(pvir, i, j, 5, dy * fz)
                npairs += nb
                f[i, 0] += fxi
                f[i, 1] += fyi
                f[i, 2] += fzi
        acc[VXX] += vxx
        acc[VYY] += vyy
        acc[VZZ] += vzz
        acc[VXY] += vxy
        acc[VXZ] += vxz
        acc[VYZ] += vyz
        acc[ENERGY] += en
        acc[NPAIRS] += npairs

    pair_loop._cache = _PairLoopCache(pair_loop.py_func, f"{_source_digest(pair_fn)}:virial={virial}:pp={per_particle}")
    return pair_loop


def make_pair_sweep(pair_fn, begin, end):
    """Compile a sequential pair sweep: the same pairs in the same order as `make_pair_loop`, with state.

    For each particle i of a home cell: st = begin(i, data, par); then for each pair
    st = pair_fn(i, j, dx, dy, dz, r2, data, par, st); then end(i, st, data, par). The state
    (a tuple of scalars) lives in registers, so a sweep that updates particle i pair after pair
    (Shardlow's splitting) does not go through memory for i. Returns the number of pairs.
    """

    @njit(fastmath=True)
    def pair_sweep(cell_start, seg_ptr, seg_c0, seg_c1, seg_self, seg_shift, home_pairs, x, rc2, data, par):
        ncell = seg_ptr.shape[0] - 1
        bx, by, bz, bj, kb = _buffers(cell_start)
        npairs = 0
        for h in range(ncell):
            s0 = seg_ptr[h]
            s1 = seg_ptr[h + 1]
            if s0 == s1:
                continue
            h0 = cell_start[h]
            nh = cell_start[h + 1] - h0
            nbuf = _gather(h, cell_start, seg_c0, seg_c1, seg_self, seg_shift, s0, s1, x, bx, by, bz, bj)
            for p in range(nh):
                i = h0 + p
                xi = bx[p]
                yi = by[p]
                zi = bz[p]
                k0 = p + 1 if home_pairs[h] else nh
                nb = _compact(xi, yi, zi, k0, nbuf, bx, by, bz, rc2, kb)
                st = begin(i, data, par)
                for q in range(nb):
                    k = kb[q]
                    dx = xi - bx[k]
                    dy = yi - by[k]
                    dz = zi - bz[k]
                    st = pair_fn(i, bj[k], dx, dy, dz, dx * dx + dy * dy + dz * dz, data, par, st)
                end(i, st, data, par)
                npairs += nb
        return npairs

    tag = "|".join(_source_digest(fn) for fn in (pair_fn, begin, end))
    pair_sweep._cache = _PairLoopCache(pair_sweep.py_func, f"sweep:{tag}")
    return pair_sweep


def pair_loop_args(grid, cell_start, part: str = "all"):
    """The grid part of a pair loop's arguments: all pairs, or the "interior", "rest", "ghost" or
    "local" part of them (`CellGrid`).

    home_pairs[h] says whether the loop pairs the particles of home cell h among themselves.
    """
    if part == "all":
        return (cell_start, grid.seg_ptr, grid.seg_c0, grid.seg_c1, grid.seg_self, grid.seg_shift, grid.home_local)
    return (cell_start,) + grid.parts[part]


def brute_force(pair_fn_np, x, box, rc, *args):
    """Numpy reference: forces and virial from all minimum-image pairs within rc (periodic box)."""
    box = np.asarray(box, float)
    n = len(x)
    i, j = np.triu_indices(n, 1)
    d = x[i] - x[j]
    d -= box * np.round(d / box)
    r2 = (d ** 2).sum(1)
    m = r2 < rc * rc
    i, j, d, r2 = i[m], j[m], d[m], r2[m]
    fp, e = pair_fn_np(i, j, d, r2, *args)
    f = np.zeros((n, 3))
    np.add.at(f, i, fp)
    np.add.at(f, j, -fp)
    virial = np.einsum("pa,pb->ab", d, fp)
    return f, virial, e.sum(), len(i)
