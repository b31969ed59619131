"""Spatial samplers prepared on one source frame, for query points that move on every fetch.

`sampler.prepare(source)` bins the source points once and returns an evaluator: `ev(query, values)`
gives the sampled values at any query points, without building the sparse operator (whose cost is
the neighbour search, the weights and the CSR arrays: paid again whenever the query points move).
The Uniface uses it when a frame's points did not move but the query points did (particles that
fetch at their own positions every step); with fixed query points the cached operator stays cheaper.

The radial averages (moving average, Gaussian, Shepard, SPH quintic) search the operator's grid,
sorted once, with the operator's weights and sum them against the values at once: the result equals
`operator(source, query) @ values` to round-off (tests/test_spatial.py). The nearest-point samplers
search a grid sorted once. The others (LinearFit, PseudoLinear, RBF) build their operator per call.
What it saves is the grid and the sparse matrix; the neighbour search and the weights remain, so a
moving-point fetch costs about what building the operator costs, several times a cached-operator
mat-vec where the neighbourhoods are large (scripts/bench_interface.py measures both).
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
        return self.evaluate(query, self.table(values))

    def table(self, values):
        """`values` as `evaluate` reads them (computed once per frame by a caller that keeps it)."""
        return np.asarray(values, dtype=np.float64)

    def evaluate(self, query, table) -> np.ndarray:
        """Values at `query` from a `table` of the source values."""
        return self.evaluate_checked(self._query(query), table)

    def evaluate_checked(self, q: np.ndarray, table) -> np.ndarray:
        """`evaluate` at query points checked already (float64 [m, d], finite): the Uniface checks
        a fetch's points once for all the frames it samples."""
        return self.sampler.operator(self.source, q) @ table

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

    def evaluate_checked(self, q, values):
        r = self.sampler.r
        idx, _ = kernels.k_nearest(kernels.pad3(q), self._sorted, self._order, self._start, self._lo, self._h,
                                   self._nc, 1, r * r)
        missing = np.flatnonzero(idx[:, 0] < 0)
        if missing.size:
            raise self._missing(q, missing)
        return np.asarray(values)[idx[:, 0]]


class PreparedRadial(Prepared):
    """A normalised radial-kernel average (kernels.UNIFORM, GAUSSIAN, SHEPARD, SPH_QUINTIC) on the
    operator's own grid, sorted once: per query the same candidate strips and the same weights
    (kernels._weights) as `operator`, summed against the values at once instead of stored."""

    def __init__(self, sampler, source, mode: int, param: float = 0.0):
        super().__init__(sampler, source)
        self.mode, self.param, self.r = int(mode), float(param), float(sampler.r)
        src3 = kernels.pad3(self.source)
        self._lo, self._h, self._nc = kernels.grid_spec(src3, self.r, 1.0)
        self._order, self._start = kernels.grid_sort(src3, self._lo, self._h, self._nc)
        srt = src3[self._order]
        self._xyz = tuple(np.ascontiguousarray(srt[:, c]) for c in range(3))
        self._reach = max(1, int(np.ceil(self.r / self._h)))

    def table(self, values):
        """(the values [n, k] in grid order, whether they were [n, k])."""
        vals = np.asarray(values, dtype=np.float64)
        return np.ascontiguousarray(vals.reshape(len(vals), -1)[self._order]), vals.ndim == 2

    def evaluate_checked(self, q, table):
        vals, vector = table
        out, missing = _radial(kernels.pad3(q), *self._xyz, self._start, self._lo, self._h, self._nc, self._reach,
                               self.r, vals, self.mode, self.param)
        if missing.size:
            raise self._missing(q, missing)
        return out if vector else out[:, 0]


@njit(cache=True, error_model="numpy", fastmath=kernels.FAST)
def _radial(q, xs, ys, zs, start, lo, h, nc, reach, r, vals, mode, param):
    """Per query: the sorted source points within r (the strips of kernels._strips), their normalised
    weights (kernels._weights), and the weighted sum of vals (in grid order); returns (values [m, k],
    the queries with no source point within r)."""
    m = q.shape[0]
    k = vals.shape[1]
    out = np.zeros((m, k))
    r2 = r * r
    strips = np.empty(((2 * reach + 1) ** 2, 2), dtype=np.int64)
    gx = np.empty(2 * reach + 1)
    gy = np.empty(2 * reach + 1)
    cap = 1024
    tmp = np.empty(cap)
    w = np.empty(cap)
    idx = np.empty(cap, np.int64)
    bits = np.empty(cap, np.int64)
    empty = np.zeros(m, np.bool_)
    for i in range(m):
        qx = q[i, 0]
        qy = q[i, 1]
        qz = q[i, 2]
        ns, total = kernels._strips(qx, qy, qz, start, lo, h, nc, reach, r2, strips, gx, gy)
        if total > cap:
            cap = 2 * total
            tmp = np.empty(cap)
            w = np.empty(cap)
            idx = np.empty(cap, np.int64)
            bits = np.empty(cap, np.int64)
        cnt = 0
        for s in range(ns):
            a = strips[s, 0]
            b = strips[s, 1]
            kernels.strip_d2(xs, ys, zs, a, b, qx, qy, qz, tmp)
            for t in range(b - a):
                if tmp[t] < r2:
                    idx[cnt] = a + t
                    w[cnt] = tmp[t]
                    cnt += 1
        if cnt == 0:
            empty[i] = True
            continue
        kernels._weights(w[:cnt], mode, r, param, bits)
        for c in range(k):
            acc = 0.0
            for p in range(cnt):
                acc += w[p] * vals[idx[p], c]
            out[i, c] = acc
    return out, np.flatnonzero(empty)
