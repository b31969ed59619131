"""Transient channel flow u_t = nu u_yy + f on a uniform grid y_j = j h, j = 0..ny, Dirichlet walls.

Start-up Couette (wall velocities) and Poiseuille (forcing f = -dp/dx / rho) from rest. Schemes:
"explicit" (FTCS, needs nu dt / h^2 <= 1/2), "implicit" (backward Euler), "cn" (Crank-Nicolson);
the implicit operators are factorised once. Wall values are set per step (from the case or a peer).
The program (coupling, metrics) is couplet.solvers.common.channel, shared with the spectral solver.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla


class Channel1D:
    def __init__(self, ny: int, L: float, nu: float, dt: float, scheme: str = "cn"):
        self.y = np.linspace(0.0, L, ny + 1)
        self.h = L / ny
        self.ny, self.nu, self.dt, self.scheme = ny, nu, dt, scheme
        self.r = nu * dt / self.h**2
        if scheme == "explicit" and self.r > 0.5 + 1e-12:
            raise ValueError(f"explicit channel step unstable: nu dt / h^2 = {self.r:.3g} > 1/2")
        m = ny - 1
        lap = sp.diags([np.ones(m - 1), -2 * np.ones(m), np.ones(m - 1)], [-1, 0, 1]) * self.r
        self.lap = lap.tocsr()
        theta = {"explicit": 0.0, "implicit": 1.0, "cn": 0.5}[scheme]
        self.theta = theta
        if theta > 0:
            self.lu = spla.splu((sp.identity(m) - theta * lap).tocsc())

    def step(self, u: np.ndarray, walls: tuple[float, float], forcing: float,
             walls_old: tuple[float, float] | None = None) -> np.ndarray:
        """Advance the interior by dt; walls = (bottom, top) at the new level (old level: u's ends)."""
        th, r = self.theta, self.r
        old = (u[0], u[-1]) if walls_old is None else walls_old
        rhs = u[1:-1] + (1 - th) * (self.lap @ u[1:-1]) + self.dt * forcing
        rhs[0] += r * ((1 - th) * old[0] + th * walls[0])
        rhs[-1] += r * ((1 - th) * old[1] + th * walls[1])
        out = np.empty_like(u)
        out[1:-1] = self.lu.solve(rhs) if th > 0 else rhs
        out[0], out[-1] = walls
        return out

    def shear(self, u: np.ndarray) -> tuple[float, float]:
        """du/dy at the walls, second-order one-sided."""
        h = self.h
        return ((-3 * u[0] + 4 * u[1] - u[2]) / (2 * h), (3 * u[-1] - 4 * u[-2] + u[-3]) / (2 * h))

    def wall_shear(self, u: np.ndarray) -> tuple[float, float]:
        return self.shear(u)

    def at_point(self, u: np.ndarray, y: float) -> float:
        """u at height y, linear between grid points."""
        return float(np.interp(y, self.y, u))

    def max_error(self, u: np.ndarray, exact) -> float:
        """max |u - exact| over the grid points."""
        return float(np.max(np.abs(u - exact(self.y))))


def run_channel(ctx) -> dict:
    """The FDM channel program (problem = "channel"): the coupled channel program of
    couplet.solvers.common.channel on this grid."""
    from couplet.solvers.common.channel import run_channel as run

    from .config import channel_schedule

    c = ctx.params.channel
    if c.bottom == "particles":            # the continuum part of a hybrid particle-continuum case
        from .particle_channel import run_particle_channel

        return run_particle_channel(ctx)
    sched = channel_schedule(c, ctx.run, ctx.case.file, f"domains.{ctx.domain}.params.channel.dt")
    return run(ctx, c, Channel1D(c.ny, c.L, c.nu, sched.dt, c.scheme), sched)
