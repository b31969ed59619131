"""Geometry of an interface: axis-aligned boxes, spans for smart send, and a periodic box.

A domain announces where it will send (or wants to receive) data during
[t0, t1]; peers whose send and receive spans do not meet exchange nothing.
A PeriodicBox makes the samplers see a periodic domain: before sampling, the source points
within the support radius of a periodic face get their images beyond the opposite face.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit


@dataclass(frozen=True)
class Box:
    """Axis-aligned box [lo, hi] in dim dimensions (closed)."""

    lo: tuple[float, ...]
    hi: tuple[float, ...]

    def __post_init__(self):
        lo, hi = np.asarray(self.lo, float), np.asarray(self.hi, float)
        if lo.shape != hi.shape or lo.ndim != 1 or np.any(hi < lo) or not np.all(np.isfinite(np.r_[lo, hi])):
            raise ValueError(f"Box: expected finite lo <= hi of equal length, got lo={self.lo}, hi={self.hi}")
        object.__setattr__(self, "lo", tuple(lo.tolist()))
        object.__setattr__(self, "hi", tuple(hi.tolist()))

    @property
    def dim(self) -> int:
        return len(self.lo)

    def intersects(self, other: "Box") -> bool:
        return all(a <= d and c <= b for a, b, c, d in zip(self.lo, self.hi, other.lo, other.hi))


@dataclass(frozen=True)
class Span:
    """A box valid for stamps in [t0, t1]."""

    t0: float
    t1: float
    box: Box

    def covers(self, t: float) -> bool:
        return self.t0 <= t <= self.t1


def find_span(spans: list[Span], t: float) -> Span | None:
    """The latest-announced span covering t, or None."""
    for span in reversed(spans):
        if span.covers(t):
            return span
    return None


def spans_meet(a: list[Span] | None, b: list[Span] | None, t: float) -> bool:
    """True unless both sides announced spans at t and their boxes are disjoint."""
    sa = find_span(a, t) if a else None
    sb = find_span(b, t) if b else None
    if sa is None or sb is None:
        return True
    return sa.box.intersects(sb.box)


@dataclass(frozen=True)
class PeriodicBox:
    """The box [lo, hi) periodic along the axes where `periodic` is true (Uniface.set_periodic)."""

    lo: tuple[float, ...]
    hi: tuple[float, ...]
    periodic: tuple[bool, ...]

    def __post_init__(self):
        box = Box(self.lo, self.hi)
        per = tuple(bool(p) for p in self.periodic)
        if len(per) != box.dim:
            raise ValueError(f"PeriodicBox: expected {box.dim} periodic flags, got {self.periodic}")
        if any(p and h <= l for p, l, h in zip(per, box.lo, box.hi)):
            raise ValueError(f"PeriodicBox: a periodic axis needs lo < hi, got lo={box.lo}, hi={box.hi}")
        object.__setattr__(self, "lo", box.lo)
        object.__setattr__(self, "hi", box.hi)
        object.__setattr__(self, "periodic", per)

    @property
    def dim(self) -> int:
        return len(self.lo)

    def images(self, points: np.ndarray, r: float) -> tuple[np.ndarray, np.ndarray]:
        """(the points followed by their images within r beyond the faces, the index of each one's
        original): per periodic axis in turn (images of images included), the images of the points
        within r of the lower face, then of those within r of the upper face."""
        pts = np.ascontiguousarray(points, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != self.dim:
            raise ValueError(f"PeriodicBox.images: points must have shape (n, {self.dim}), got {pts.shape}")
        lo = np.array(self.lo)
        return _images(pts, np.flatnonzero(self.periodic), lo, np.array(self.hi) - lo, float(r))


@njit(cache=True)
def _images(x, axes, plo, length, r):
    pts = x.copy()
    idx = np.arange(x.shape[0])
    for a in axes:
        m = pts.shape[0]
        lo_edge = plo[a] + r
        hi_edge = plo[a] + length[a] - r
        nlo = 0
        nhi = 0
        for k in range(m):
            if pts[k, a] < lo_edge:
                nlo += 1
            if pts[k, a] >= hi_edge:
                nhi += 1
        if nlo + nhi == 0:
            continue
        out = np.empty((m + nlo + nhi, pts.shape[1]))
        oid = np.empty(m + nlo + nhi, np.int64)
        out[:m] = pts
        oid[:m] = idx
        j = m
        for k in range(m):
            if pts[k, a] < lo_edge:
                out[j] = pts[k]
                out[j, a] += length[a]
                oid[j] = idx[k]
                j += 1
        for k in range(m):
            if pts[k, a] >= hi_edge:
                out[j] = pts[k]
                out[j, a] -= length[a]
                oid[j] = idx[k]
                j += 1
        pts = out
        idx = oid
    return pts, idx
