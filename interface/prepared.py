"""Spatial samplers prepared on one source frame, for query points that move on every fetch.

`sampler.prepare(source)` bins the source points once and returns an evaluator: `ev(query, values)`
gives the sampled values at any query points, without building the sparse operator (whose cost is
the neighbour search, the weights and the CSR arrays: paid again whenever the query points move).
The Uniface uses it when a frame's points did not move but the query points did (particles that
fetch at their own positions every step); with fixed query points the cached operator stays cheaper.

The radial averages (moving average, Gaussian, Shepard, SPH quintic) are evaluated directly on a
cell grid of width >= r: per query the 3^d cells around it, cells and points in a fixed order, the
weighted sum and the weight total accumulated together. The result equals `operator(source, query)
@ values` to round-off (tests/test_spatial.py). The nearest-point samplers search the prepared grid.
The others (LinearFit, PseudoLinear, RBF) build their operator per call.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from . import kernels
from .errors import SamplingError


class Prepared:
    """A sampler bound to one set of source points: `ev(query, values)` -> values at the query."""

    def __init__(self, sampler, source: np.ndarray):
        self.sampler = sampler
        self.source = np.asarray(source, dtype=np.float64)
        if self.source.ndim != 2 or not 1 <= self.source.shape[1] <= 3:
            raise ValueError(f"{sampler!r}.prepare: source points must have shape (n, d) with d in 1..3,"
                             f" got {self.source.shape}")

    def _query(self, query) -> np.ndarray:
        q = np.asarray(query, dtype=np.float64)
        if q.ndim != 2 or q.shape[1] != self.source.shape[1]:
            raise ValueError(f"{self.sampler!r}: query points must have shape (m, {self.source.shape[1]}),"
                             f" got {q.shape}")
        if not np.isfinite(q).all():
            raise ValueError(f"{self.sampler!r}: query points contain NaN or inf")
        return q

    def __call__(self, query, values) -> np.ndarray:
        """Values [m] or [m, k] at `query` from `values` [n] or [n, k] given at the source points."""
        return self.sampler.operator(self.source, self._query(query)) @ values

    def _missing(self, q, rows) -> SamplingError:
        i = int(rows[0])
        return SamplingError(f"{self.sampler!r}: no source point within the support of query point {i} at"
                             f" {q[i].tolist()} ({len(rows)} of {len(q)} query points have none)")


class PreparedNearest(Prepared):
    """Nearest source point within the sampler's radius, on a grid sorted once."""

    def __init__(self, sampler, source):
        super().__init__(sampler, source)
        src3 = kernels.pad3(self.source)
        self._lo, self._h, self._nc = kernels.grid_spec(src3, 0.0, 1.5)
        order, self._start = kernels.grid_sort(src3, self._lo, self._h, self._nc)
        self._sorted, self._order = src3[order], order

    def __call__(self, query, values):
        q = self._query(query)
        r = self.sampler.r
        idx, _ = kernels.k_nearest(kernels.pad3(q), self._sorted, self._order, self._start, self._lo, self._h,
                                   self._nc, 1, r * r)
        missing = np.flatnonzero(idx[:, 0] < 0)
        if missing.size:
            raise self._missing(q, missing)
        return np.asarray(values)[idx[:, 0]]


class PreparedRadial(Prepared):
    """A normalised radial-kernel average (kernels.UNIFORM, GAUSSIAN, SHEPARD, SPH_QUINTIC)."""

    def __init__(self, sampler, source, mode: int, param: float = 0.0):
        super().__init__(sampler, source)
        self.mode, self.param, self.r = int(mode), float(param), float(sampler.r)
        src3 = kernels.pad3(self.source)
        n = len(src3)
        if n:
            self._lo = src3.min(0) - 1e-9
            extent = src3.max(0) - self._lo
        else:
            self._lo, extent = np.zeros(3), np.zeros(3)
        h = self.r
        # cells of width r, wider where that would give many more cells than points
        while float(np.prod(np.maximum(np.ceil(extent / h), 1.0))) > 4.0 * n + 64.0:
            h *= 1.5
        self._h = h
        self._n = np.maximum(np.ceil(extent / h).astype(np.int64), 1)
        self._pts, self._perm, self._start = _bin(src3, self._lo, h, self._n)

    def __call__(self, query, values):
        q = self._query(query)
        vals = np.asarray(values, dtype=np.float64)
        vector = vals.ndim == 2
        table = np.ascontiguousarray(vals.reshape(len(vals), -1)[self._perm])
        out, missing = _radial(kernels.pad3(q), self._pts, table, self._start, self._lo, self._h, self._n, self.r,
                               self.mode, self.param)
        if missing >= 0:
            rows = np.flatnonzero(_empty_rows(kernels.pad3(q), self._pts, self._start, self._lo, self._h,
                                              self._n, self.r))
            raise self._missing(q, rows if rows.size else np.array([missing]))
        return out if vector else out[:, 0]


@njit(cache=True)
def _bin(pts, lo, h, n):
    """(points sorted stably by flat cell index, the permutation, start offsets [n_cells + 1])."""
    m = pts.shape[0]
    ncell = n[0] * n[1] * n[2]
    cell = np.empty(m, np.int64)
    count = np.zeros(ncell + 1, np.int64)
    for j in range(m):
        flat = 0
        for a in range(3):
            c = min(max(int((pts[j, a] - lo[a]) / h), 0), n[a] - 1)
            flat = flat * n[a] + c
        cell[j] = flat
        count[flat + 1] += 1
    for c in range(ncell):
        count[c + 1] += count[c]
    start = count.copy()
    spts = np.empty_like(pts)
    perm = np.empty(m, np.int64)
    for j in range(m):
        slot = count[cell[j]]
        count[cell[j]] += 1
        spts[slot] = pts[j]
        perm[slot] = j
    return spts, perm, start


@njit(cache=True)
def _quintic(d, r):
    """The 3-2-1 quintic spline at distance d < r (h = r / 3), unnormalised."""
    s = 3.0 * (d / r)
    a = 3.0 - s
    a2 = a * a
    a4 = a2 * a2
    w = a4 * a
    if s < 2.0:
        b = 2.0 - s
        b2 = b * b
        b4 = b2 * b2
        w -= 6.0 * b4 * b
        if s < 1.0:
            c = 1.0 - s
            c2 = c * c
            c4 = c2 * c2
            w += 15.0 * c4 * c
    return w


@njit(cache=True)
def _cell(q, lo, h, n):
    return min(max(int((q - lo) / h), 0), n - 1)


@njit(cache=True)
def _radial(q, pts, vals, start, lo, h, n, r, mode, param):
    """Normalised radial average of vals at each query over the 3^3 cells around it (cells and points
    in a fixed order); returns (values [m, k], the first query with no source point within r or -1)."""
    m = q.shape[0]
    k = vals.shape[1]
    out = np.zeros((m, k))
    acc = np.zeros(k)
    r2 = r * r
    eps2 = (kernels.COINCIDENT * r) ** 2
    c_gauss = -0.5 / (param * param) if mode == kernels.GAUSSIAN else 0.0
    missing = -1
    for i in range(m):
        qx = q[i, 0]
        qy = q[i, 1]
        qz = q[i, 2]
        c0 = _cell(qx, lo[0], h, n[0])
        c1 = _cell(qy, lo[1], h, n[1])
        c2 = _cell(qz, lo[2], h, n[2])
        dmin = np.inf
        if mode == kernels.GAUSSIAN or mode == kernels.SHEPARD:   # a first pass for the nearest distance
            for cx in range(max(c0 - 1, 0), min(c0 + 2, n[0])):
                for cy in range(max(c1 - 1, 0), min(c1 + 2, n[1])):
                    for cz in range(max(c2 - 1, 0), min(c2 + 2, n[2])):
                        cell = (cx * n[1] + cy) * n[2] + cz
                        for j in range(start[cell], start[cell + 1]):
                            tx = pts[j, 0] - qx
                            ty = pts[j, 1] - qy
                            tz = pts[j, 2] - qz
                            d2 = 0.0 + tx * tx + ty * ty + tz * tz
                            if d2 < r2 and d2 < dmin:
                                dmin = d2
        wsum = 0.0
        for b in range(k):
            acc[b] = 0.0
        for cx in range(max(c0 - 1, 0), min(c0 + 2, n[0])):
            for cy in range(max(c1 - 1, 0), min(c1 + 2, n[1])):
                for cz in range(max(c2 - 1, 0), min(c2 + 2, n[2])):
                    cell = (cx * n[1] + cy) * n[2] + cz
                    for j in range(start[cell], start[cell + 1]):
                        tx = pts[j, 0] - qx
                        ty = pts[j, 1] - qy
                        tz = pts[j, 2] - qz
                        d2 = 0.0 + tx * tx + ty * ty + tz * tz
                        if d2 < r2:
                            if mode == kernels.SPH_QUINTIC:
                                w = _quintic(np.sqrt(d2), r)
                            elif mode == kernels.GAUSSIAN:
                                w = np.exp((d2 - dmin) * c_gauss)
                            elif mode == kernels.SHEPARD:
                                if dmin < eps2:
                                    w = 1.0 if d2 < eps2 else 0.0
                                else:
                                    u = 1.0 - np.sqrt(d2) / r
                                    w = u * u * u * u * u * r2 / d2
                            else:
                                w = 1.0
                            wsum += w
                            for b in range(k):
                                acc[b] += w * vals[j, b]
        if wsum > 0.0:
            for b in range(k):
                out[i, b] = acc[b] / wsum
        elif missing < 0:
            missing = i
    return out, missing


@njit(cache=True)
def _empty_rows(q, pts, start, lo, h, n, r):
    """True for each query with no source point within r (for the error message)."""
    m = q.shape[0]
    out = np.ones(m, np.bool_)
    r2 = r * r
    for i in range(m):
        c0 = _cell(q[i, 0], lo[0], h, n[0])
        c1 = _cell(q[i, 1], lo[1], h, n[1])
        c2 = _cell(q[i, 2], lo[2], h, n[2])
        for cx in range(max(c0 - 1, 0), min(c0 + 2, n[0])):
            for cy in range(max(c1 - 1, 0), min(c1 + 2, n[1])):
                for cz in range(max(c2 - 1, 0), min(c2 + 2, n[2])):
                    cell = (cx * n[1] + cy) * n[2] + cz
                    for j in range(start[cell], start[cell + 1]):
                        d2 = (pts[j, 0] - q[i, 0]) ** 2 + (pts[j, 1] - q[i, 1]) ** 2 + (pts[j, 2] - q[i, 2]) ** 2
                        if d2 < r2:
                            out[i] = False
    return out
