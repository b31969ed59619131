"""Spatial samplers: turn values pushed at source points into values at query points.

Every sampler is linear in the values, so it is expressed as a sparse operator
`S` (m x n) with `query_values = S @ source_values`. The operator depends on
the point sets only, which lets a fetch reuse it for every frame whose points
did not move (the Uniface caches it). Samplers are pure: no MPI, no state
besides their parameters. A query point with no data inside the support raises
SamplingError naming the point; a sampler never returns a silent 0.

Supports are open balls: a source point counts when its distance d < r. The
neighbour search and the weights run in numba kernels (kernels.py), vectorised
over all query points; points may be 1D, 2D or 3D.
"""
from __future__ import annotations

from typing import ClassVar

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg

from . import kernels
from .errors import ConfigError, SamplingError
from .prepared import Prepared, PreparedNearest, PreparedRadial


def _positive(name: str, value) -> float:
    value = float(value)
    if not np.isfinite(value) or value <= 0:
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    return value


def _no_data(query: np.ndarray, rows: np.ndarray, what: str) -> SamplingError:
    i = int(rows[0])
    return SamplingError(
        f"{what}: no source point within the support of query point {i} at {query[i].tolist()}"
        f" ({len(rows)} of {len(query)} query points have none)")


def _points(source, query):
    """Check shapes once: returns (source [n,d], query [m,d]) as float64 with 1 <= d <= 3."""
    src = np.asarray(source, dtype=np.float64)
    if src.ndim == 1:
        src = src[:, None]
    qry = np.asarray(query, dtype=np.float64)
    if qry.ndim == 1:
        qry = qry.reshape(-1, src.shape[1])
    if src.ndim != 2 or qry.ndim != 2 or src.shape[1] != qry.shape[1] or not 1 <= src.shape[1] <= 3:
        raise ValueError(f"expected source points [n, d] and query points [m, d] with the same d in 1..3;"
                         f" got shapes {np.shape(source)} and {np.shape(query)}")
    if not (np.isfinite(src).all() and np.isfinite(qry).all()):
        raise ValueError("source and query points must be finite (found NaN or inf)")
    return src, qry


def _source(source) -> np.ndarray:
    """Checked source points [n, d] (for prepare)."""
    src = np.asarray(source, dtype=np.float64)
    return _points(src, src[:0] if src.ndim == 2 else src[:0, None])[0]


MAX_PAIRS = 500_000_000  # a radius search that would store more pairs than this is refused


def _csr(data, indices, indptr, shape) -> sp.csr_matrix:
    """CSR matrix from kernel output without extra copies (int32 index arrays where they fit)."""
    itype = np.int32 if len(data) < 2**31 - 1 and shape[1] < 2**31 - 1 else np.int64
    return sp.csr_matrix((data, indices.astype(itype, copy=False), indptr.astype(itype, copy=False)),
                         shape=shape)


def _pairs(src3, qry3, r, mode=kernels.D2, param=0.0, cell=1.0):
    """(indptr, indices, d^2) of all pairs with |q_i - x_j| < r, rows = query points.

    With mode >= 0 (kernels.GAUSSIAN, ...) the third array holds the normalised weights instead.
    Cells of size >= cell * r; the buffers are sized from a sample of 512 queries."""
    lo, h, nc = kernels.grid_spec(src3, cell * r, 1.0)
    order, start = kernels.grid_sort(src3, lo, h, nc)
    srt = src3[order]
    m = len(qry3)
    sample = qry3[(np.arange(min(m, 512), dtype=np.int64) * 2654435761) % max(m, 1)]  # scattered
    guess = kernels.radius_pairs(sample, srt, order, start, lo, h, nc, r * r, 0, kernels.D2, 0.0)[0][-1]
    cap = int(1.5 * guess * m / max(len(sample), 1)) + 1024  # pages past the end are never touched
    if cap > MAX_PAIRS:
        raise ValueError(f"r = {r:g} gives about {cap / 1.5:.3g} (query, source) pairs for {m} query and"
                         f" {len(src3)} source points (limit {MAX_PAIRS:.3g}, 12 bytes each): reduce r")
    return kernels.radius_pairs(qry3, srt, order, start, lo, h, nc, r * r, cap, mode, param)


def _nearest(src3, qry3, k, r):
    """(idx [m,k], d^2 [m,k]) of the k nearest source points within r (idx -1 where fewer)."""
    lo, h, nc = kernels.grid_spec(src3, 0.0, 1.5)
    order, start = kernels.grid_sort(src3, lo, h, nc)
    return kernels.k_nearest(qry3, src3[order], order, start, lo, h, nc, k, r * r)


class SpatialSampler:
    """Base class. Subclasses implement `operator(source, query)`."""

    kind: ClassVar[str] = ""

    def __init__(self, r: float):
        self.r = _positive(f"{type(self).__name__}: r", r)

    def operator(self, source: np.ndarray, query: np.ndarray) -> sp.csr_matrix:
        """Sparse (len(query), len(source)) matrix mapping source values to query values."""
        raise NotImplementedError

    def sample(self, source: np.ndarray, values: np.ndarray, query: np.ndarray) -> np.ndarray:
        """Values at `query` from `values` given at `source` (convenience: operator @ values)."""
        return self.operator(source, query) @ values

    def prepare(self, source: np.ndarray) -> Prepared:
        """This sampler bound to `source` [n, d]: `ev(query, values)` answers at query points that move
        on every call without rebuilding an operator (prepared.py). The base form builds the operator
        per call; the radial averages and the nearest-point samplers evaluate on a grid built once."""
        return Prepared(self, _source(source))

    def _pairs_checked(self, source, query, mode=kernels.D2, param=0.0):
        """Checked points, padded copies and the radius-r pairs (d^2, or weights for mode >= 0);
        raises if a query has none."""
        src, qry = _points(source, query)
        src3, qry3 = kernels.pad3(src), kernels.pad3(qry)
        indptr, ind, d2 = _pairs(src3, qry3, self.r, mode, param)
        missing = np.flatnonzero(indptr[1:] == indptr[:-1])
        if missing.size:
            raise _no_data(qry, missing, repr(self))
        return src, qry, src3, qry3, indptr, ind, d2

    def __repr__(self):
        params = ", ".join(f"{k}={v!r}" for k, v in vars(self).items() if not k.startswith("_"))
        return f"{type(self).__name__}({params})"


def _nearest_operator(sampler, source, query, radius):
    """One weight 1 per row, on the nearest source point within `radius` (raises if none)."""
    src, qry = _points(source, query)
    idx, _ = _nearest(kernels.pad3(src), kernels.pad3(qry), 1, radius)
    missing = np.flatnonzero(idx[:, 0] < 0)
    if missing.size:
        raise _no_data(qry, missing, repr(sampler))
    m = len(qry)
    return _csr(np.ones(m), idx[:, 0], np.arange(m + 1), (m, len(src)))


class NearestNeighbor(SpatialSampler):
    """The value at the nearest source point, if it lies within `r` (a true nearest: the
    search widens ring by ring, unlike MUI's, which looks in the query's bin only)."""

    kind = "nearest"

    def operator(self, source, query):
        return _nearest_operator(self, source, query, self.r)

    def prepare(self, source):
        return PreparedNearest(self, _source(source))


class Exact(SpatialSampler):
    """The value pushed at (within `tol` of) the query point itself; the nearest such point."""

    kind = "exact"

    def __init__(self, tol: float = 1e-9):
        self.tol = _positive("Exact: tol", tol)

    @property
    def r(self) -> float:
        """The support radius: tol."""
        return self.tol

    def operator(self, source, query):
        return _nearest_operator(self, source, query, self.tol)

    def prepare(self, source):
        return PreparedNearest(self, _source(source))


class PseudoLinear(SpatialSampler):
    """Inverse-distance blend of the two nearest source points within r (MUI's pseudo_n2_linear):
    v = (v1 d2 + v2 d1) / (d1 + d2). Exact at a source point; one point in range gives its value."""

    kind = "pseudo_linear"

    def operator(self, source, query):
        src, qry = _points(source, query)
        idx, d2 = _nearest(kernels.pad3(src), kernels.pad3(qry), 2, self.r)
        missing = np.flatnonzero(idx[:, 0] < 0)
        if missing.size:
            raise _no_data(qry, missing, repr(self))
        two = idx[:, 1] >= 0
        d = np.sqrt(np.where(two[:, None], d2, 0.0))
        tot = d[:, 0] + d[:, 1]
        both_zero = tot == 0  # two coincident points at the query: average them
        tot = np.where(both_zero, 1.0, tot)
        w = np.stack([np.where(two, np.where(both_zero, 0.5, d[:, 1] / tot), 1.0),
                      np.where(both_zero, 0.5, d[:, 0] / tot)], axis=1)
        keep = np.stack([np.ones_like(two), two], axis=1).ravel()
        indptr = np.concatenate([[0], np.cumsum(1 + two)])
        return _csr(w.ravel()[keep], idx.ravel()[keep], indptr, (len(qry), len(src)))


class _Radial(SpatialSampler):
    """A normalised radial-kernel average over all source points within r (rows sum to 1)."""

    _mode: ClassVar[int] = kernels.UNIFORM

    def _param(self) -> float:
        return 0.0

    def operator(self, source, query):
        src, qry, _, _, indptr, ind, w = self._pairs_checked(source, query, self._mode, self._param())
        return _csr(w, ind, indptr, (len(qry), len(src)))

    def prepare(self, source):
        return PreparedRadial(self, _source(source), self._mode, self._param())


class MovingAverage(_Radial):
    """Plain average of all source points within distance r (a particle-to-grid averager)."""

    kind = "moving_average"
    _mode = kernels.UNIFORM


class Gaussian(_Radial):
    """Weights exp(-d^2 / (2 sigma^2)) for d < r, normalised to sum 1.

    sigma is the standard deviation (MUI uses its parameter as a variance)."""

    kind = "gaussian"
    _mode = kernels.GAUSSIAN

    def __init__(self, r: float, sigma: float):
        super().__init__(r)
        self.sigma = _positive("Gaussian: sigma", sigma)

    def _param(self):
        return self.sigma


class Shepard(_Radial):
    """Quintic Shepard interpolation: weights (1 - d/r)^5 / (d/r)^2 for d < r, normalised.

    The inverse-square Shepard weight made compact by a quintic cut-off (smooth, C4, at d = r).
    It interpolates: a source point within 1e-12 r of the query (coincident) gets all the weight
    (several coincident points share it equally). MUI's shepard_quintic is our SphQuintic."""

    kind = "shepard"
    _mode = kernels.SHEPARD


class SphQuintic(_Radial):
    """SPH quintic spline kernel (the 3-2-1 spline, h = r / 3, support r), normalised by the
    discrete sum of the weights (Shepard-corrected) so constants are exact. A smoother, not an
    interpolant. MUI's sph_quintic skips the normalisation and so is only approximately consistent."""

    kind = "sph_quintic"
    _mode = kernels.SPH_QUINTIC


class LinearFit(SpatialSampler):
    """Local weighted least-squares fit of value + gradient over the source points within r,
    evaluated at the query. Weights (1 - d^2/r^2)^2 if `weighted` (so the fit changes smoothly
    as points enter the support), else 1.

    Written as the centred normal equations: value = mean + g . (q - mean_x), g from the
    pseudo-inverse of the local covariance. It reproduces any linear field to round-off where the
    neighbourhood spans d + 1 affinely independent points. Where it does not (one point, points
    on a line in 2D, a plane in 3D: e.g. a coupling surface), the rule is: the gradient along the
    unspanned directions is taken as zero (eigenvalues of the covariance below `rcond` times the
    largest, or below 1e-12 r^2 per unit weight, are dropped); constants are always exact, and a
    single point in range gives its value."""

    kind = "linear_fit"

    def __init__(self, r: float, weighted: bool = True, rcond: float = 1e-10):
        super().__init__(r)
        self.weighted = bool(weighted)
        self.rcond = _positive("LinearFit: rcond", rcond)

    def operator(self, source, query):
        src, qry, src3, qry3, indptr, ind, d2 = self._pairs_checked(source, query)
        data = kernels.linear_fit_weights(indptr, ind, d2, qry3, src3, self.r, self.weighted, self.rcond)
        return _csr(data, ind, indptr, (len(qry), len(src)))


def _wendland(k):
    polys = {0: lambda q: np.ones_like(q), 2: lambda q: 4 * q + 1,
             4: lambda q: (35 * q * q + 18 * q + 3) / 3, 6: lambda q: ((32 * q + 25) * q + 8) * q + 1}
    power = {0: 2, 2: 4, 4: 6, 6: 8}[k]
    return lambda q: (1 - q) ** power * polys[k](q)


class RBF(SpatialSampler):
    """Radial basis function interpolation with compactly supported bases of radius r.

    basis: "wendland_c0|c2|c4|c6" (phi(q), q = d / r) or "gaussian", exp(-(s d)^2) cut at d = r
    with s chosen so phi(r) = 1e-9 (as MUI). Take r large for a global interpolant.
    polynomial=True augments with a linear polynomial (the saddle-point system
    [[Phi, P], [P^T, 0]]) so constants and linear fields are reproduced to round-off; when the
    centres do not span d dimensions (e.g. a plane in 3D) only the spanned directions enter P.
    conservative=False is the consistent map (interpolate at the query points, centres = source);
    conservative=True is the transpose of the consistent map from query to source (as preCICE and
    MUI), so the sum of the query values equals the sum of the source values (exactly so with
    polynomial=True).

    Limits: the interpolation operator of a global RBF is dense, so it is built densely
    (dense LU up to 5000 centres, scipy.sparse splu beyond) and stored with all its entries;
    n_source * n_query may not exceed `max_entries` (ValueError otherwise: use a local sampler
    such as LinearFit for large point sets). Cost here: ~0.3 s for 1000 + 1000 points, ~3 s for
    3000 + 3000 (build once: the Uniface reuses the operator while the points stay put).
    """

    kind = "rbf"
    BASES = {"gaussian": None, "wendland_c0": _wendland(0), "wendland_c2": _wendland(2),
             "wendland_c4": _wendland(4), "wendland_c6": _wendland(6)}

    def __init__(self, r: float, basis: str = "wendland_c2", conservative: bool = False,
                 polynomial: bool = True, max_entries: int = 20_000_000):
        super().__init__(r)
        if basis not in self.BASES:
            raise ValueError(f"RBF: basis must be one of {sorted(self.BASES)}, got {basis!r}")
        self.basis = basis
        self.conservative = bool(conservative)
        self.polynomial = bool(polynomial)
        self.max_entries = int(_positive("RBF: max_entries", max_entries))

    def _phi(self, d2):
        if self.basis == "gaussian":
            return np.exp(np.log(1e-9) * d2 / (self.r * self.r))
        return self.BASES[self.basis](np.sqrt(d2) / self.r)

    def _poly(self, centres, points):
        """Linear polynomial basis [1, spanned coordinates / r] at `points`, fitted to `centres`."""
        if not self.polynomial:
            return np.zeros((len(points), 0))
        mid = centres.mean(axis=0)
        _, s, vt = np.linalg.svd(centres - mid, full_matrices=False)
        spread = s / np.sqrt(len(centres))
        axes = vt[spread > 1e-10 * max(self.r, spread.max(initial=0.0))]
        return np.hstack([np.ones((len(points), 1)), (points - mid) @ axes.T / self.r])

    def operator(self, source, query):
        src, qry, src3, qry3, indptr, ind, d2 = self._pairs_checked(source, query)
        n, m = len(src), len(qry)
        if n * m > self.max_entries:
            raise ValueError(f"{self!r}: the RBF operator is dense and {n} x {m} = {n * m} entries exceed"
                             f" max_entries = {self.max_entries}; use a local sampler (LinearFit) or"
                             f" raise max_entries")
        phi_qs = _csr(self._phi(d2), ind, indptr, (m, n))
        if self.conservative:  # centres = query points, evaluated at the source points
            c, c3, e, b_eval = qry, qry3, src, phi_qs.T.tocsr()
        else:
            c, c3, e, b_eval = src, src3, qry, phi_qs
        cp, ci, cd2 = _pairs(c3, c3, self.r)
        k_cc = _csr(self._phi(cd2), ci, cp, (len(c), len(c)))
        p_c, p_e = self._poly(c, c), self._poly(c, e)
        big = sp.bmat([[k_cc, sp.csr_matrix(p_c)], [sp.csr_matrix(p_c.T), None]], format="csc")
        rhs = sp.hstack([b_eval, sp.csr_matrix(p_e)]).T.toarray()
        if big.shape[0] <= 5000:  # LU with partial pivoting (LAPACK gesv: 10x faster than sysv here)
            z = np.linalg.solve(big.toarray(), rhs)
        else:
            z = scipy.sparse.linalg.splu(big).solve(rhs)
        h = z[:len(c)]  # (centres, evaluation points): H^T of the consistent map c -> e
        return sp.csr_matrix(h if self.conservative else np.ascontiguousarray(h.T))


SPATIAL: dict[str, type[SpatialSampler]] = {cls.kind: cls for cls in (
    Exact, NearestNeighbor, Gaussian, MovingAverage, PseudoLinear, LinearFit, Shepard, SphQuintic, RBF)}


def from_config(spec: dict, where: str = "spatial") -> SpatialSampler:
    """Build a sampler from a config table such as {kind = "gaussian", r = 1.0, sigma = 0.3}."""
    return _build(SPATIAL, spec, where)


def _build(registry: dict, spec: dict, where: str):
    import inspect

    from .errors import did_you_mean

    if not isinstance(spec, dict) or "kind" not in spec:
        raise ConfigError(f"{where}: expected a table with a 'kind' key, one of {sorted(registry)}; found {spec!r}")
    kind = spec["kind"]
    if kind not in registry:
        raise ConfigError(f"{where}.kind: unknown sampler {kind!r}{did_you_mean(str(kind), registry)};"
                          f" expected one of {sorted(registry)}")
    cls = registry[kind]
    params = {k: v for k, v in spec.items() if k != "kind"}
    named = (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY)
    allowed = [n for n, p in inspect.signature(cls.__init__).parameters.items() if n != "self" and p.kind in named]
    for key in params:
        if key not in allowed:
            expected = f"expected {allowed}" if allowed else f"{kind!r} takes no parameters"
            raise ConfigError(f"{where}.{key}: unknown parameter of {cls.__name__}{did_you_mean(key, allowed)};"
                              f" {expected}")
    try:
        return cls(**params)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{where}: {exc}") from None
