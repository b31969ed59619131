"""One home for a solver's time schedule: step dt, number of steps, steps between exchanges.

    sched = Schedule.make(run.t_end, dt, run.dt_comm, fit="window", where=case.file,
                          dt_key="domains.D.params.dt")

`fit` says how the program fits its step to the run (each solver keeps the rule its numbers were
always computed with, so results stay bit-identical):

  "window"   dt shrinks to the largest dt_comm / k <= dt (without dt_comm: t_end / k), so every
             exchange falls on a step                                  (fdm heat1d, channel, cavity)
  "end"      dt shrinks to the largest t_end / k <= dt; dt_comm must then be a whole number of steps
                                                                        (spectral, fem, fdm heat2d)
  "given"    dt is kept; t_end and dt_comm must be whole numbers of steps (within rtol)
                                                                        (sph, fem Dirichlet-Neumann)
  "nearest"  dt is kept; t_end is rounded to the nearest step           (dpd, md: long runs)
  "at_least" dt is kept; the run ends at the first step at or after t_end

With dt_comm, t_end must be a whole number of exchange windows. Errors are ConfigErrors naming the
file and the keys (run.t_end, run.dt_comm and the solver's dt key), raised at load by the solvers'
`check` hooks and again by the programs (which call the same function).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from couplet.interface.errors import ConfigError

FITS = ("window", "end", "given", "nearest", "at_least")


@dataclass(frozen=True)
class Schedule:
    dt: float
    steps: int
    per_exchange: int = 1              # steps between exchanges (1 without run.dt_comm)
    dt_comm: float | None = None

    @property
    def windowed(self) -> bool:
        """True when the run has an exchange interval (run.dt_comm)."""
        return self.dt_comm is not None

    def exchange_after(self, step: int) -> bool:
        """Whether an exchange falls after step `step` (1-based): every per_exchange steps."""
        return step % self.per_exchange == 0

    @classmethod
    def make(cls, t_end: float, dt: float, dt_comm: float | None = None, *, fit: str,
             where: str = "<case>", dt_key: str = "dt", rtol: float = 1e-9) -> "Schedule":
        if fit not in FITS:
            raise ValueError(f"Schedule.make: fit must be one of {FITS}, got {fit!r}")
        if not dt > 0:
            raise ConfigError(f"{where}: {dt_key} = {dt}: the time step must be > 0")
        if fit == "window":
            if dt_comm is None:
                n = math.ceil(t_end / dt - 1e-9)
                return cls(t_end / n, n, 1, None)
            windows = cls._windows(t_end, dt_comm, where, rtol)
            per = max(1, math.ceil(dt_comm / dt - 1e-9))
            return cls(dt_comm / per, per * windows, per, dt_comm)
        if fit == "end":
            n = max(1, math.ceil(t_end / dt - 1e-9))
            dt = t_end / n
            per = cls._per(dt, dt_comm, where, dt_key, 1e-9, shrunk=True)
        elif fit == "given":
            total = t_end / dt
            if abs(total - round(total)) > rtol * total or round(total) < 1:
                raise ConfigError(f"{where}: {dt_key} = {dt:g} must divide run.t_end = {t_end:g}"
                                  f" (t_end / dt = {total:.6g})")
            n = int(round(total))
            per = cls._per(dt, dt_comm, where, dt_key, rtol)
        elif fit == "nearest":
            n = int(round(t_end / dt))
            if n < 1:
                raise ConfigError(f"{where}: run.t_end = {t_end:g} is shorter than one step {dt_key} = {dt:g}")
            per = cls._per(dt, dt_comm, where, dt_key, rtol)
        else:                                             # at_least
            n = max(1, math.ceil(t_end / dt - 1e-9))
            per = cls._per(dt, dt_comm, where, dt_key, rtol)
        if dt_comm is not None:
            cls._windows(t_end, dt_comm, where, rtol)
        return cls(dt, n, per, dt_comm)

    @staticmethod
    def _windows(t_end: float, dt_comm: float, where: str, rtol: float) -> int:
        """Exchange windows in the run: run.dt_comm must divide run.t_end."""
        windows = t_end / dt_comm
        if abs(windows - round(windows)) > rtol * windows or round(windows) < 1:
            raise ConfigError(f"{where}: run.dt_comm = {dt_comm:g} must divide run.t_end = {t_end:g}"
                              f" (t_end / dt_comm = {windows:.6g})")
        return int(round(windows))

    @staticmethod
    def _per(dt: float, dt_comm: float | None, where: str, dt_key: str, rtol: float, shrunk: bool = False) -> int:
        """Steps per exchange window: dt_comm must be a whole number of steps dt."""
        if dt_comm is None:
            return 1
        per = dt_comm / dt
        if abs(per - round(per)) > rtol * per or round(per) < 1:
            how = f" (from {dt_key}, shrunk to divide run.t_end)" if shrunk else f" ({dt_key})"
            raise ConfigError(f"{where}: run.dt_comm = {dt_comm:g} must be a whole number of time steps"
                              f" dt = {dt:g}{how}; dt_comm / dt = {per:.6g}")
        return int(round(per))
