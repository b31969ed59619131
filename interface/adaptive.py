"""An adaptive communication interval: the next exchange comes when the peer's temporal sampler
would err by about `tol`.

The peer reads this side's data between exchanges by linear extrapolation from the last two
(temporal.Extrapolate). After each exchange the controller estimates that error from the last
three exchanged states: the quadratic through them minus the line through the last two, at the
next exchange time t + h (the leading term of the linear extrapolation's error),

    e(h) = max_i |q_i(t + h) - l_i(t + h)| = c h (h + h_prev),   c = max_i |second divided difference|,

and takes the h with e(h) = tol, within [h_min, h_max] and at most `grow` times the last interval.
Until three states exist it takes h_min. Where the data carry noise (particles), `noise` is the
level below which differences are not trusted: tol is raised to at least 4 noise.
"""
from __future__ import annotations

import math

import numpy as np


class IntervalController:
    """Chooses each next communication interval from the data sent so far."""

    def __init__(self, tol: float, h_min: float, h_max: float, grow: float = 2.0, noise: float = 0.0):
        if not (tol > 0 and 0 < h_min <= h_max and grow > 1 and noise >= 0):
            raise ValueError(f"IntervalController: need tol > 0, 0 < h_min <= h_max, grow > 1, noise >= 0;"
                             f" got tol={tol!r}, h_min={h_min!r}, h_max={h_max!r}, grow={grow!r}, noise={noise!r}")
        self.tol, self.h_min, self.h_max, self.grow = max(float(tol), 4.0 * noise), h_min, h_max, grow
        self._history: list[tuple[float, np.ndarray]] = []
        self.estimates: list[float] = []      # e(h) of each interval chosen (nan before three states)

    def estimate(self, h: float) -> float:
        """max |quadratic - linear| extrapolation at t_last + h (nan with fewer than three states)."""
        if len(self._history) < 3:
            return math.nan
        return self._curvature() * h * (h + self._history[-1][0] - self._history[-2][0])

    def _curvature(self) -> float:
        (t0, u0), (t1, u1), (t2, u2) = self._history
        d2 = ((u2 - u1) / (t2 - t1) - (u1 - u0) / (t1 - t0)) / (t2 - t0)
        return float(np.max(np.abs(d2), initial=0.0))

    def next(self, t: float, values) -> float:
        """Record the state sent at t; return the interval to the next exchange."""
        values = np.array(values, dtype=float).ravel()
        if self._history and t <= self._history[-1][0]:
            raise ValueError(f"IntervalController: t = {t:g} must follow the last exchange {self._history[-1][0]:g}")
        self._history = (self._history + [(float(t), values)])[-3:]
        if len(self._history) < 3:
            self.estimates.append(math.nan)
            return self.h_min
        h_prev = self._history[-1][0] - self._history[-2][0]
        c = self._curvature()
        h = self.h_max if c == 0 else 0.5 * (-h_prev + math.sqrt(h_prev * h_prev + 4.0 * self.tol / c))
        h = min(max(h, self.h_min), self.h_max, self.grow * h_prev)
        self.estimates.append(self.estimate(h))
        return h
