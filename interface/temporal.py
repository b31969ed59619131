"""Temporal samplers: which committed frames a fetch at time t needs, and their weights.

A temporal sampler answers three questions for a fetch at time t:
  horizon(t)        the time every needed peer must have committed before the fetch can be answered;
  span(t)           the interval of frame stamps worth keeping/looking at;
  weights(stamps,t) indices into the sorted available stamps and the weight of each.
A fetch is then sum_j w_j * spatial(frames at stamp_j).

Hold and Extrapolate are the samplers of explicit coupling, where a program steps from its exchange
at t_k to the next one with the peer's data of t_k (and before): they read only the frames stamped
at or before the fetching program's own last commit (`lagged`), so they never wait for the peer's
next exchange, and the answer does not depend on how far the peer has run ahead.
"""
from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from .errors import SamplingError
from .spatial import _build


def _nonneg(name: str, value) -> float:
    value = float(value)
    if not math.isfinite(value) or value < 0:
        raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
    return value


class TemporalSampler:
    kind: ClassVar[str] = ""
    # True when the horizon must be reached by a real frame, not by a forecast: interpolation needs
    # the frame after t itself, while a forecast only says that no frame comes before it.
    needs_frame_at_horizon: ClassVar[bool] = False
    # True when only frames stamped at or before the fetching side's own last commit count: the
    # Uniface then asks horizon and span at min(t, last commit) instead of t (Hold, Extrapolate)
    lagged: ClassVar[bool] = False

    def horizon(self, t: float) -> float:
        raise NotImplementedError

    def span(self, t: float) -> tuple[float, float]:
        raise NotImplementedError

    def weights(self, stamps: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError

    def weight_list(self, stamps: np.ndarray, t: float) -> tuple[tuple, list]:
        """`weights` as a tuple of indices and a list of floats (what the Uniface's fetch reads)."""
        idx, w = self.weights(stamps, t)
        return tuple(np.asarray(idx).tolist()), np.asarray(w).tolist()

    def __repr__(self):
        params = ", ".join(f"{k}={v!r}" for k, v in vars(self).items())
        return f"{type(self).__name__}({params})"


def _no_frames(name: str, t: float, lo: float, hi: float, stamps) -> SamplingError:
    have = np.asarray(stamps)
    shown = f"{have.min():g} .. {have.max():g} ({have.size} frames)" if have.size else "none"
    return SamplingError(f"{name}: no frame stamped in [{lo:g}, {hi:g}] for t = {t:g}; stamps in that window: {shown}")


class Exact(TemporalSampler):
    """The frame stamped t (within tol)."""

    kind = "exact"

    def __init__(self, tol: float = 1e-9):
        self.tol = _nonneg("Exact: tol", tol)

    def horizon(self, t):
        return t - self.tol

    def span(self, t):
        return (t - self.tol, t + self.tol)

    def weights(self, stamps, t):
        idx = np.flatnonzero(np.abs(stamps - t) <= self.tol)
        if idx.size == 0:
            raise _no_frames("temporal Exact", t, t - self.tol, t + self.tol, stamps)
        best = idx[np.argmin(np.abs(stamps[idx] - t))]
        return np.array([best]), np.ones(1)


class _Window(TemporalSampler):
    """A sampler of the frames stamped in [t - before, t + after], (before, after) = self.reach();
    a fetch waits for the frames up to t + after."""

    def reach(self) -> tuple[float, float]:
        raise NotImplementedError

    def horizon(self, t):
        return t + self.reach()[1]

    def span(self, t):
        before, after = self.reach()
        return (t - before, t + after)


class Sum(_Window):
    """Sum of all frames stamped in [t - lower, t + upper] (e.g. accumulated fluxes)."""

    kind = "sum"

    def __init__(self, lower: float = 0.0, upper: float = 0.0):
        self.lower = _nonneg(f"{type(self).__name__}: lower", lower)
        self.upper = _nonneg(f"{type(self).__name__}: upper", upper)

    def reach(self):
        return self.lower, self.upper

    def _inside(self, stamps, t):
        lo, hi = self.span(t)
        eps = 1e-12 * max(1.0, abs(t))
        idx = np.flatnonzero((stamps >= lo - eps) & (stamps <= hi + eps))
        if idx.size == 0:
            raise _no_frames(f"temporal {type(self).__name__}", t, lo, hi, stamps)
        return idx

    def weights(self, stamps, t):
        idx = self._inside(stamps, t)
        return idx, np.ones(idx.size)


class Mean(Sum):
    """Plain average of the frames stamped in [t - lower, t + upper], each counted once."""

    kind = "mean"

    def weights(self, stamps, t):
        idx = self._inside(stamps, t)
        return idx, np.full(idx.size, 1.0 / idx.size)


class Linear(TemporalSampler):
    """Linear interpolation between the two frames bracketing t (exact at a stamp)."""

    kind = "linear"
    needs_frame_at_horizon = True

    def horizon(self, t):
        return t

    def span(self, t):
        return (-math.inf, math.inf)

    def weights(self, stamps, t):
        eps = 1e-12 * max(1.0, abs(t))
        hit = np.flatnonzero(np.abs(stamps - t) <= eps)
        if hit.size:
            return hit[:1], np.ones(1)
        after = np.searchsorted(stamps, t)
        if after == 0 or after == len(stamps):
            raise _no_frames("temporal Linear (needs frames before and after t)", t, t, t, stamps)
        t0, t1 = stamps[after - 1], stamps[after]
        a = (t - t0) / (t1 - t0)
        return np.array([after - 1, after]), np.array([1.0 - a, a])


class Gauss(_Window):
    """Gaussian-weighted average of frames within t +- cutoff; sigma is the standard deviation."""

    kind = "gauss"

    def __init__(self, sigma: float, cutoff: float | None = None):
        self.sigma = _nonneg("Gauss: sigma", sigma)
        if self.sigma == 0:
            raise ValueError("Gauss: sigma must be > 0")
        self.cutoff = _nonneg("Gauss: cutoff", 3.0 * self.sigma if cutoff is None else cutoff)

    def reach(self):
        return self.cutoff, self.cutoff

    def weights(self, stamps, t):
        lo, hi = self.span(t)
        idx = np.flatnonzero((stamps >= lo) & (stamps <= hi))
        if idx.size == 0:
            raise _no_frames("temporal Gauss", t, lo, hi, stamps)
        z2 = ((stamps[idx] - t) / self.sigma) ** 2
        w = np.exp(-0.5 * (z2 - z2.min()))  # relative to the nearest frame: never 0 / 0 when all are far
        return idx, w / w.sum()


class Hold(TemporalSampler):
    """The latest frame stamped at or before min(t, this side's last commit): zero-order hold of the
    peer's data between exchanges."""

    kind = "hold"
    lagged = True

    def horizon(self, t):
        return t

    def span(self, t):
        return (-math.inf, t)

    def weights(self, stamps, t):
        idx, w = self.weight_list(stamps, t)
        return np.array(idx), np.array(w)

    def weight_list(self, stamps, t):
        if len(stamps) == 0:
            raise _no_frames(f"temporal {type(self).__name__}", t, -math.inf, t, stamps)
        return (len(stamps) - 1,), [1.0]


class Extrapolate(Hold):
    """Linear extrapolation to t from the two latest frames stamped at or before min(t, this side's
    last commit), s0 < s1: v(t) = v1 + (t - s1) / (s1 - s0) (v1 - v0); with one frame, or t = s1,
    that frame (as Hold)."""

    kind = "extrapolate"

    def weight_list(self, stamps, t):
        n = len(stamps)
        if n < 2 or t <= stamps[-1]:
            return super().weight_list(stamps, t)
        s1 = float(stamps[-1])                 # Python floats: the same doubles as numpy's
        a = (t - s1) / (s1 - float(stamps[-2]))
        return (n - 1, n - 2), [1.0 + a, -a]


TEMPORAL: dict[str, type[TemporalSampler]] = {cls.kind: cls for cls in (
    Exact, Mean, Linear, Gauss, Sum, Hold, Extrapolate)}


def from_config(spec: dict, where: str = "temporal") -> TemporalSampler:
    """Build a temporal sampler from a config table such as {kind = "mean", lower = 0.5}."""
    return _build(TEMPORAL, spec, where)
