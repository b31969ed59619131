"""Numba kernels behind the spatial samplers: a cell-grid neighbour search and per-pair weights.

Kernels take arrays and scalars only (DESIGN rule 3). Points always arrive as C-contiguous
float64 arrays of shape [n, 3] (1D and 2D points are padded with zero columns by `pad3`), so
each kernel has one compiled signature whatever the dimension, and `cache=True` keeps start-up
cheap. Every kernel has a plain numpy reference in tests/test_spatial.py.

The grid: source points are counting-sorted by cell (cell size h, `nc` cells per axis, linear
cell index (ix * nc1 + iy) * nc2 + iz), so the cells of one z-column are contiguous: a radius
search visits, per query, the columns near enough to the query, each cut in z to the ball, as
contiguous strips of sorted points (adjacent strips merged). What made it fast (measured, 1e5
points): squared distances of a strip into a scratch array through array slices, so the loop
vectorises (3x); the weights of a row computed while it is in cache, with a vectorising exp
(no SVML here); buffers sized from a sample of queries (a regrow copies everything).
"""
from __future__ import annotations

import numpy as np
from numba import njit

# weight modes of `radius_pairs` (D2: plain squared distances, no weights)
D2, UNIFORM, GAUSSIAN, SHEPARD, SPH_QUINTIC = -1, 0, 1, 2, 3
# a source point closer than COINCIDENT * r to the query counts as coincident (Shepard)
COINCIDENT = 1e-12
# fast-math flags that keep inf and NaN semantics (k_nearest relies on inf)
FAST = {"nsz", "arcp", "contract", "afn", "reassoc"}


def pad3(points: np.ndarray) -> np.ndarray:
    """[n, d] (d <= 3) -> C-contiguous float64 [n, 3], zero-padded."""
    n, d = points.shape
    if d == 3:
        return np.ascontiguousarray(points, dtype=np.float64)
    out = np.zeros((n, 3))
    out[:, :d] = points
    return out


def grid_spec(src3: np.ndarray, h_min: float, per_cell: float):
    """Origin, cell size and cells per axis of a grid over `src3`.

    The cell size is at least `h_min` and large enough that the grid holds about
    len(src3) / per_cell cells at most (so clustered or flat point sets never allocate a
    huge empty grid). Axes on which the points do not extend get one cell.
    """
    n = len(src3)
    if n == 0:
        return np.zeros(3), max(h_min, 1.0), np.ones(3, dtype=np.int64)
    lo, hi = _bounds(src3)
    extent = hi - lo
    target = max(n / per_cell, 1.0)
    h = h_min
    active = extent > 0
    for _ in range(3):  # drop axes thinner than the density spacing, then recompute
        if not active.any():
            break
        vol = float(np.prod(extent[active]))
        h_dens = (vol / target) ** (1.0 / active.sum())
        h = max(h_min, h_dens)
        thin = active & (extent < h)
        if not thin.any():
            break
        active &= ~thin
    if not h > 0:
        h = 1.0  # all points coincide and no minimum size was asked for: one cell
    while float(np.prod(np.floor(extent / h) + 1.0)) > 4.0 * target + 8.0:  # in floats: no overflow
        h *= 1.5
    return lo.astype(np.float64), float(h), np.floor(extent / h).astype(np.int64) + 1


@njit(cache=True)
def _bounds(src3):
    """Per-axis min and max of [n, 3] points (n >= 1), one pass."""
    lo = src3[0].copy()
    hi = src3[0].copy()
    for i in range(1, src3.shape[0]):
        for c in range(3):
            lo[c] = min(lo[c], src3[i, c])
            hi[c] = max(hi[c], src3[i, c])
    return lo, hi


@njit(cache=True, error_model="numpy")
def _cell_of(x, lo, hinv, nc):
    """Cell coordinate of x on one axis, clipped to [-2, nc + 1] (outside means: no cells near)."""
    c = np.floor((x - lo) * hinv)
    if c < -2.0:
        return -2
    if c > nc + 1.0:
        return nc + 1
    return int(c)


@njit(cache=True, error_model="numpy")
def grid_sort(src3, lo, h, nc):
    """Counting sort of the points by cell: returns (order, cell_start), cell_start has ncells + 1 entries."""
    n = src3.shape[0]
    hinv = 1.0 / h
    ncell = nc[0] * nc[1] * nc[2]
    cell = np.empty(n, dtype=np.int64)
    start = np.zeros(ncell + 1, dtype=np.int64)
    for i in range(n):
        c0 = min(max(_cell_of(src3[i, 0], lo[0], hinv, nc[0]), 0), nc[0] - 1)
        c1 = min(max(_cell_of(src3[i, 1], lo[1], hinv, nc[1]), 0), nc[1] - 1)
        c2 = min(max(_cell_of(src3[i, 2], lo[2], hinv, nc[2]), 0), nc[2] - 1)
        c = (c0 * nc[1] + c1) * nc[2] + c2
        cell[i] = c
        start[c + 1] += 1
    for c in range(ncell):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    order = np.empty(n, dtype=np.int64)
    for i in range(n):
        c = cell[i]
        order[fill[c]] = i
        fill[c] += 1
    return order, start


@njit(cache=True, error_model="numpy")
def _gap(q, lo, h, k, nc):
    """Distance from q to cell k's slab on one axis (0 inside); the last cell is open above
    (it holds the points on the upper bound)."""
    e = lo + k * h - q
    if k < nc - 1:
        e = max(e, q - lo - (k + 1) * h)
    return max(e, 0.0)


@njit(cache=True, error_model="numpy")
def _gaps(q, lo, h, c, reach, nc, pad, out):
    """Squared distances (less `pad`) from q to the slabs of cells c - reach .. c + reach on one
    axis, clipped to the grid; returns the first and last cell index."""
    first, last = max(c - reach, 0), min(c + reach, nc - 1)
    for k in range(first, last + 1):
        e = max(_gap(q, lo, h, k, nc) - pad, 0.0)
        out[k - first] = e * e
    return first, last


@njit(cache=True, error_model="numpy", fastmath=FAST, inline="always")
def strip_d2(xs, ys, zs, a, b, qx, qy, qz, tmp):
    """tmp[:b - a] = squared distances of the sorted points a..b-1 to the query (on slices, so the
    loop vectorises: 3x faster than indexing xs[p])."""
    sx = xs[a:b]
    sy = ys[a:b]
    sz = zs[a:b]
    for t in range(b - a):
        dx = sx[t] - qx
        dy = sy[t] - qy
        dz = sz[t] - qz
        tmp[t] = dx * dx + dy * dy + dz * dz


@njit(cache=True, error_model="numpy", fastmath=FAST)
def _strips(qx, qy, qz, start, lo, h, nc, reach, r2, out, gx, gy):
    """Fill `out` with the ranges of sorted points that can lie within r of the query.

    Columns (ix, iy) within `reach` cells whose rectangle is nearer than r are kept, each cut in
    z to the cells that meet the ball (bounds padded by 1e-9 h against round-off). gx, gy:
    scratch of 2 * reach + 1 entries. Returns (number of ranges, number of candidates).
    """
    hinv = 1.0 / h
    pad = 1e-9 * h
    x0, x1 = _gaps(qx, lo[0], h, _cell_of(qx, lo[0], hinv, nc[0]), reach, nc[0], pad, gx)
    y0, y1 = _gaps(qy, lo[1], h, _cell_of(qy, lo[1], hinv, nc[1]), reach, nc[1], pad, gy)
    ns = 0
    total = 0
    zmax = nc[2] - 1
    for ix in range(x0, x1 + 1):
        rx = r2 - gx[ix - x0]
        for iy in range(y0, y1 + 1):
            rem = rx - gy[iy - y0]
            if rem > 0.0:
                dz = np.sqrt(rem) + pad
                z0 = max(np.floor((qz - dz - lo[2]) * hinv), 0.0)
                z1 = min(np.floor((qz + dz - lo[2]) * hinv), zmax)
                if z0 <= z1:
                    base = (ix * nc[1] + iy) * nc[2]
                    a = start[base + int(z0)]
                    b = start[base + int(z1) + 1]
                    total += b - a
                    if ns > 0 and out[ns - 1, 1] == a:  # contiguous with the previous range: merge
                        out[ns - 1, 1] = b
                    elif b > a:
                        out[ns, 0] = a
                        out[ns, 1] = b
                        ns += 1
    return ns, total


@njit(cache=True, error_model="numpy", fastmath={"nsz", "contract"})
def _exp_inplace(w, bits):
    """w = exp(w) for arguments in [-700, 0]: Cody-Waite reduction, degree-12 Taylor polynomial
    and 2^k built in the exponent bits (bits: int64 scratch of >= len(w) entries). Vectorises
    (numba has no SVML here), about 3x faster than np.exp; relative error ~1e-15."""
    log2e = 1.4426950408889634
    ln2hi = 6.93147180369123816490e-01
    ln2lo = 1.90821492927058770002e-10
    n = w.shape[0]
    for p in range(n):
        x = max(w[p], -700.0)
        k = np.floor(x * log2e + 0.5)
        r = (x - k * ln2hi) - k * ln2lo
        w[p] = 1.0 + r * (1.0 + r * (0.5 + r * (1 / 6 + r * (1 / 24 + r * (1 / 120 + r * (
            1 / 720 + r * (1 / 5040 + r * (1 / 40320 + r * (1 / 362880 + r * (1 / 3628800 + r * (
                1 / 39916800 + r * (1 / 479001600))))))))))))
        bits[p] = (np.int64(k) + 1023) << 52
    scale = bits[:n].view(np.float64)
    for p in range(n):
        w[p] *= scale[p]


@njit(cache=True, error_model="numpy", fastmath=FAST)
def _fill(query3, i0, xs, ys, zs, order, start, lo, h, nc, reach, r2, ind, dd, indptr, cnt, strips, gx, gy, tmp,
          bits, mode, param):
    """Append the pairs of queries i0, i0 + 1, ... until done or a buffer could overflow.

    Per strip the squared distances go to `tmp` first (a loop that vectorises), then those
    inside r are appended. `ind` gets original source indices; `dd` squared distances, or (mode >= 0)
    the row's normalised weights, computed while the row is in cache. Returns (next query, count).
    """
    cap = ind.shape[0]
    r = np.sqrt(r2)
    for i in range(i0, query3.shape[0]):
        qx = query3[i, 0]
        qy = query3[i, 1]
        qz = query3[i, 2]
        ns, total = _strips(qx, qy, qz, start, lo, h, nc, reach, r2, strips, gx, gy)
        if cnt + total > cap or total > tmp.shape[0]:
            return i, cnt
        for s in range(ns):
            a = strips[s, 0]
            b = strips[s, 1]
            strip_d2(xs, ys, zs, a, b, qx, qy, qz, tmp)
            so = order[a:b]
            for t in range(b - a):  # a branch is as fast as branch-free compaction here (measured)
                if tmp[t] < r2:
                    ind[cnt] = so[t]
                    dd[cnt] = tmp[t]
                    cnt += 1
        if mode >= 0:
            _weights(dd[indptr[i]:cnt], mode, r, param, bits)
        indptr[i + 1] = cnt
    return query3.shape[0], cnt


def radius_pairs(query3, sorted3, order, start, lo, h, nc, r2, cap, mode, param):
    """All (query i, source j) with |q_i - x_j|^2 < r2, as CSR rows: (indptr, indices, d2).

    Any cell size works (columns within ceil(r / h) cells are searched, cut to the ball);
    `cap` is a first guess of the number of pairs (buffers grow when it is short). With mode
    >= 0 the third array holds normalised weights (`_weights`) instead of d^2. `indices`
    are original source indices; within a row they follow the grid order, not ascending order.
    A plain-Python driver of `_fill`: numpy allocates the big buffers (with huge pages, which
    makes first touching them 2x cheaper than numba-allocated memory here).
    """
    m = query3.shape[0]
    xs, ys, zs = (np.ascontiguousarray(sorted3[:, c]) for c in range(3))
    order32 = order.astype(np.int32)
    reach = max(1, int(np.ceil(np.sqrt(r2) / h)))
    strips = np.empty(((2 * reach + 1) ** 2, 2), dtype=np.int64)
    gx, gy = np.empty(2 * reach + 1), np.empty(2 * reach + 1)
    cap = max(int(cap), 4096)
    ind, dd = np.empty(cap, dtype=np.int32), np.empty(cap)
    tmp, bits = np.empty(1024), np.empty(1024, dtype=np.int64)
    indptr = np.zeros(m + 1, dtype=np.int64)
    i, cnt = 0, 0
    while True:
        i, cnt = _fill(query3, i, xs, ys, zs, order32, start, lo, h, nc, reach, r2, ind, dd, indptr, cnt, strips,
                       gx, gy, tmp, bits, mode, param)
        if i == m:
            return indptr, ind[:cnt], dd[:cnt]
        _, total = _strips(query3[i, 0], query3[i, 1], query3[i, 2], start, lo, h, nc, reach, r2, strips, gx, gy)
        if total > tmp.shape[0]:
            tmp, bits = np.empty(2 * total), np.empty(2 * total, dtype=np.int64)
        if cnt + total > cap:
            cap = max(int(1.5 * cap), cnt + total)
            ind = np.concatenate([ind[:cnt], np.empty(cap - cnt, dtype=np.int32)])
            dd = np.concatenate([dd[:cnt], np.empty(cap - cnt)])


@njit(cache=True, error_model="numpy")
def _keep_k(xs, ys, zs, order, a, b, q0, q1, q2, r2, bi, bd):
    """Offer sorted points a..b-1 to the k best (bi, bd: sorted by distance, inf/-1 when empty)."""
    k = bd.shape[0]
    for p in range(a, b):
        e0 = xs[p] - q0
        e1 = ys[p] - q1
        e2 = zs[p] - q2
        d2 = e0 * e0 + e1 * e1 + e2 * e2
        if d2 < r2 and d2 < bd[k - 1]:
            s = k - 1
            while s > 0 and bd[s - 1] > d2:
                bd[s] = bd[s - 1]
                bi[s] = bi[s - 1]
                s -= 1
            bd[s] = d2
            bi[s] = order[p]


@njit(cache=True, error_model="numpy")
def k_nearest(query3, sorted3, order, start, lo, h, nc, k, r2):
    """The k nearest source points with d^2 < r2 of every query: (idx [m, k], d2 [m, k]).

    Rings of cells (Chebyshev distance L from the query's cell) are searched outward; a column
    of the ring is skipped when its rectangle is farther than the k-th best (or r), and the
    search stops when the faces of the searched block are. Missing neighbours are idx -1,
    d2 inf; columns are sorted by distance (ties keep the first point met).
    """
    m = query3.shape[0]
    idx = np.full((m, k), -1, dtype=np.int64)
    dd = np.full((m, k), np.inf)
    xs = sorted3[:, 0].copy()
    ys = sorted3[:, 1].copy()
    zs = sorted3[:, 2].copy()
    ring_max = max(nc[0], max(nc[1], nc[2])) + 3
    hinv = 1.0 / h
    for i in range(m):
        q0 = query3[i, 0]
        q1 = query3[i, 1]
        q2 = query3[i, 2]
        c0 = _cell_of(q0, lo[0], hinv, nc[0])
        c1 = _cell_of(q1, lo[1], hinv, nc[1])
        c2 = _cell_of(q2, lo[2], hinv, nc[2])
        bi = idx[i]
        bd = dd[i]
        for L in range(ring_max):
            for ix in range(max(c0 - L, 0), min(c0 + L, nc[0] - 1) + 1):
                ex = _gap(q0, lo[0], h, ix, nc[0])
                edge_x = abs(ix - c0) == L
                for iy in range(max(c1 - L, 0), min(c1 + L, nc[1] - 1) + 1):
                    ey = _gap(q1, lo[1], h, iy, nc[1])
                    if ex * ex + ey * ey >= min(bd[k - 1], r2):
                        continue
                    base = (ix * nc[1] + iy) * nc[2]
                    if edge_x or abs(iy - c1) == L:  # on the ring: the column's z range is one strip
                        z0 = max(c2 - L, 0)
                        z1 = min(c2 + L, nc[2] - 1)
                        if z0 <= z1:
                            _keep_k(xs, ys, zs, order, start[base + z0], start[base + z1 + 1],
                                    q0, q1, q2, r2, bi, bd)
                    else:  # inside the ring: only its top and bottom cells
                        for iz in (c2 - L, c2 + L):
                            if 0 <= iz < nc[2]:
                                _keep_k(xs, ys, zs, order, start[base + iz], start[base + iz + 1],
                                        q0, q1, q2, r2, bi, bd)
            # nearest face of the searched block with cells beyond it: no point outside is nearer
            face = np.inf
            if c0 - L > 0:
                face = min(face, q0 - lo[0] - (c0 - L) * h)
            if c0 + L < nc[0] - 1:
                face = min(face, lo[0] + (c0 + L + 1) * h - q0)
            if c1 - L > 0:
                face = min(face, q1 - lo[1] - (c1 - L) * h)
            if c1 + L < nc[1] - 1:
                face = min(face, lo[1] + (c1 + L + 1) * h - q1)
            if c2 - L > 0:
                face = min(face, q2 - lo[2] - (c2 - L) * h)
            if c2 + L < nc[2] - 1:
                face = min(face, lo[2] + (c2 + L + 1) * h - q2)
            face = max(face, 0.0)
            if face * face >= min(bd[k - 1], r2):
                break
    return idx, dd


@njit(cache=True, error_model="numpy", fastmath=FAST)
def _weights(w, mode, r, param, bits):
    """Turn the squared distances w of one row into normalised kernel weights, in place.

    mode UNIFORM: 1 (moving average); GAUSSIAN: exp(-d^2 / (2 param^2)), taken relative to the
    row's nearest pair so it never underflows to an all-zero row; SHEPARD: (1 - d/r)^5 / (d/r)^2,
    and only the coincident points (d < COINCIDENT * r) when there are any; SPH_QUINTIC: the
    3-2-1 quintic spline with h = r / 3. An empty row is left empty. `bits`: int64 scratch.
    """
    n = w.shape[0]
    if n == 0:
        return
    if mode == UNIFORM:
        inv = 1.0 / n
        for p in range(n):
            w[p] = inv
        return
    if mode == GAUSSIAN:
        dmin = w[0]
        for p in range(1, n):
            dmin = min(dmin, w[p])
        c = -0.5 / (param * param)
        for p in range(n):
            w[p] = (w[p] - dmin) * c
        _exp_inplace(w, bits)
    elif mode == SHEPARD:
        eps2 = (COINCIDENT * r) ** 2
        dmin = w[0]
        for p in range(1, n):
            dmin = min(dmin, w[p])
        if dmin < eps2:
            for p in range(n):
                w[p] = 1.0 if w[p] < eps2 else 0.0
        else:
            rinv = 1.0 / r
            r2 = r * r
            for p in range(n):
                u = 1.0 - np.sqrt(w[p]) * rinv
                w[p] = u * u * u * u * u * r2 / w[p]
    else:
        c = 3.0 / r
        for p in range(n):
            s = np.sqrt(w[p]) * c
            s3 = 3.0 - s
            s2 = max(2.0 - s, 0.0)
            s1 = max(1.0 - s, 0.0)
            w[p] = s3 * s3 * s3 * s3 * s3 - 6.0 * s2 * s2 * s2 * s2 * s2 + 15.0 * s1 * s1 * s1 * s1 * s1
    tot = 0.0
    for p in range(n):
        tot += w[p]
    inv = 1.0 / tot
    for p in range(n):
        w[p] *= inv


@njit(cache=True, error_model="numpy")
def _sym_eig(a, v, d, sweeps):
    """Cyclic Jacobi on the leading d x d block of symmetric `a` (in place): eigenvalues on its
    diagonal, eigenvectors in the columns of `v`."""
    for c in range(3):
        for e in range(3):
            v[c, e] = 1.0 if c == e else 0.0
    for _ in range(sweeps):
        off = 0.0
        diag = 1e-300
        for p in range(d):
            diag += a[p, p] * a[p, p]
            for q in range(p + 1, d):
                off += a[p, q] * a[p, q]
        if off <= 1e-32 * diag:  # converged to round-off (quadratically: a few sweeps)
            return
        for p in range(d):
            for q in range(p + 1, d):
                if a[p, q] == 0.0:
                    continue
                theta = (a[q, q] - a[p, p]) / (2.0 * a[p, q])
                t = (1.0 if theta >= 0 else -1.0) / (abs(theta) + np.sqrt(theta * theta + 1.0))
                c = 1.0 / np.sqrt(t * t + 1.0)
                s = t * c
                for k in range(d):  # a <- J^T a J, v <- v J
                    akp, akq = a[k, p], a[k, q]
                    a[k, p], a[k, q] = c * akp - s * akq, s * akp + c * akq
                for k in range(d):
                    apk, aqk = a[p, k], a[q, k]
                    a[p, k], a[q, k] = c * apk - s * aqk, s * apk + c * aqk
                for k in range(d):
                    vkp, vkq = v[k, p], v[k, q]
                    v[k, p], v[k, q] = c * vkp - s * vkq, s * vkp + c * vkq


@njit(cache=True, error_model="numpy")
def linear_fit_weights(indptr, indices, d2, query3, src3, r, weighted, rcond):
    """Weights of a local weighted least-squares linear fit evaluated at each query.

    With kernel weights w_j = (1 - d^2/r^2)^2 (or 1), offsets a_j = (x_j - q) / r, their weighted
    mean m and covariance C: weight_j = w_j / W + w_j (a_j - m) . g, g = pinv(C) (-m). The
    pseudo-inverse keeps eigenvalues above rcond * the largest and 1e-12 W (a spread of 1e-6 r):
    the gradient along directions the neighbourhood does not span (padded axes included) is zero.
    """
    m = indptr.shape[0] - 1
    longest = 0
    for i in range(m):
        longest = max(longest, indptr[i + 1] - indptr[i])
    off = np.empty((longest, 3))
    out = np.empty(d2.shape[0])
    rinv = 1.0 / r
    cov = np.zeros((3, 3))
    vec = np.zeros((3, 3))
    for i in range(m):
        a, b = indptr[i], indptr[i + 1]
        wsum = m0 = m1 = m2 = 0.0
        for p in range(a, b):
            j = indices[p]
            u = 1.0 - d2[p] * rinv * rinv
            w = u * u if weighted else 1.0
            out[p] = w
            wsum += w
            o0 = (src3[j, 0] - query3[i, 0]) * rinv
            o1 = (src3[j, 1] - query3[i, 1]) * rinv
            o2 = (src3[j, 2] - query3[i, 2]) * rinv
            off[p - a, 0], off[p - a, 1], off[p - a, 2] = o0, o1, o2
            m0 += w * o0
            m1 += w * o1
            m2 += w * o2
        m0, m1, m2 = m0 / wsum, m1 / wsum, m2 / wsum
        c00 = c01 = c02 = c11 = c12 = c22 = 0.0
        for t in range(b - a):
            w = out[a + t]
            e0, e1, e2 = off[t, 0] - m0, off[t, 1] - m1, off[t, 2] - m2
            off[t, 0], off[t, 1], off[t, 2] = e0, e1, e2
            c00 += w * e0 * e0
            c01 += w * e0 * e1
            c02 += w * e0 * e2
            c11 += w * e1 * e1
            c12 += w * e1 * e2
            c22 += w * e2 * e2
        cov[0, 0], cov[0, 1], cov[0, 2] = c00, c01, c02
        cov[1, 0], cov[1, 1], cov[1, 2] = c01, c11, c12
        cov[2, 0], cov[2, 1], cov[2, 2] = c02, c12, c22
        _sym_eig(cov, vec, 3, 12)
        top = max(cov[0, 0], max(cov[1, 1], cov[2, 2]))
        g0 = g1 = g2 = 0.0
        for k in range(3):
            lam = cov[k, k]
            if lam > rcond * top and lam > 1e-12 * wsum:
                proj = -(vec[0, k] * m0 + vec[1, k] * m1 + vec[2, k] * m2) / lam
                g0 += vec[0, k] * proj
                g1 += vec[1, k] * proj
                g2 += vec[2, k] * proj
        for t in range(b - a):
            w = out[a + t]
            out[a + t] = w / wsum + w * (off[t, 0] * g0 + off[t, 1] * g1 + off[t, 2] * g2)
    return out
