"""Health checks of a particle run, made every sampling interval by the solver.

A run that has gone unstable stops with a `StabilityError` naming the quantity, the step and
the parameter to change with a safe value (the driver aborts the job and the launcher prints
the message as the domain's failure). A run that is only inaccurate (a thermostatted fluid
whose temperature left its band) goes on and the solver passes the message to `ctx.warn`,
which summary.json carries under `warnings`.

- `check_motion`: positions, velocities and forces finite; no particle moving more than
  MAX_CELL_FRACTION of a cell (the cut-off) in one step, which the cell lists do not survive
  for long and which no accurate integration does.
- `TemperatureBand`: the mean of the last `window` kT samples within a relative band of the
  thermostat's target, widened by four standard errors of an ideal sample of N particles. The
  first `window` samples are not judged: they hold the relaxation from the initial state.
"""
from __future__ import annotations

import numpy as np
from numba import njit

MAX_CELL_FRACTION = 0.5      # the largest step, in cells, a particle may make


class StabilityError(RuntimeError):
    """The run went unstable; the message says what, when, and what to change."""


@njit(cache=True)
def motion_stats(x, v, f, n):
    """(all of x, v, f finite on rows [0, n), the largest |v|^2 there)."""
    finite = True
    vmax2 = 0.0
    for i in range(n):
        v2 = 0.0
        for d in range(3):
            if not (np.isfinite(x[i, d]) and np.isfinite(v[i, d]) and np.isfinite(f[i, d])):
                finite = False
            v2 += v[i, d] * v[i, d]
        if v2 > vmax2:
            vmax2 = v2
    return finite, vmax2


def check_motion(x, v, f, n: int, dt: float, cell: float, step: int, fix: str, allmax=None) -> float:
    """Raise StabilityError on non-finite particle data or a step longer than MAX_CELL_FRACTION cells
    (`cell`: the smallest cell width the solver allows, its cut-off).

    `fix` says which parameter to change and to what (e.g. "domains.dpd.params.dt = 0.12: use
    at most 0.04"); `allmax` reduces a float over ranks (max). Returns the largest step length."""
    finite, vmax2 = motion_stats(x, v, f, n)
    worst = np.inf if not finite else float(np.sqrt(vmax2)) * dt
    if allmax is not None:
        worst = allmax(worst)
    if not np.isfinite(worst):
        raise StabilityError(f"non-finite particle positions, velocities or forces at step {step}: the run"
                             f" blew up; {fix}")
    if worst > MAX_CELL_FRACTION * cell:
        raise StabilityError(f"a particle moved {worst:.3g} in one step at step {step}, more than"
                             f" {MAX_CELL_FRACTION:g} of a cell (cells are at least {cell:g} wide): the step is"
                             f" too long; {fix}")
    return worst


class TemperatureBand:
    """Watch the measured kT of a thermostatted fluid against its target."""

    def __init__(self, target: float, band: float, n_particles: float, window: int = 10):
        self.target, self.band, self.window = float(target), float(band), int(window)
        self.noise = 4.0 * np.sqrt(2.0 / (3.0 * max(n_particles, 1.0) * self.window))
        self.samples: list[float] = []
        self.reported = False

    @property
    def limit(self) -> float:
        """The relative deviation the window mean may reach (band plus statistical noise)."""
        return self.band + self.noise

    def add(self, kT: float, step: int, fix: str) -> str | None:
        """One sample; the warning (once per run) when the window mean leaves the band, else None."""
        self.samples.append(float(kT))
        if self.reported or len(self.samples) < 2 * self.window:
            return None
        mean = float(np.mean(self.samples[-self.window:]))
        dev = mean / self.target - 1.0
        if abs(dev) <= self.limit:
            return None
        self.reported = True
        return (f"kT = {mean:.4g} (mean of the last {self.window} samples, step {step}) is {100 * dev:+.1f}% off"
                f" the thermostat's kT = {self.target:g}, beyond the {100 * self.band:g}% band; {fix}")
