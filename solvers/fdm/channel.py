"""Transient channel flow u_t = nu u_yy + f on a uniform grid y_j = j h, j = 0..ny, Dirichlet walls.

Start-up Couette (wall velocities) and Poiseuille (forcing f = -dp/dx / rho) from rest. Schemes:
"explicit" (FTCS, needs nu dt / h^2 <= 1/2), "implicit" (backward Euler), "cn" (Crank-Nicolson);
the implicit operators are factorised once. Wall values are set per step (from the case or a peer).
"""
from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from couplet.interface.errors import ConfigError
from couplet.solvers.common.analytic import startup_channel
from couplet.solvers.common.output import write_fields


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


def run_channel(ctx) -> dict:
    """The FDM channel program (problem = "channel"); coupling as in the spectral channel program."""
    c = ctx.params.channel
    if c.bottom == "particles":            # the continuum part of a hybrid particle-continuum case
        from .particle_channel import run_particle_channel

        return run_particle_channel(ctx)
    t_end = ctx.run.t_end
    dt = c.dt or (0.4 * (c.L / c.ny) ** 2 / c.nu if c.scheme == "explicit" else (ctx.run.dt_comm or t_end / 100))
    if ctx.run.dt_comm is not None:
        per = max(1, math.ceil(ctx.run.dt_comm / dt - 1e-9))
        dt = ctx.run.dt_comm / per
    else:
        per = None
    steps = max(1, round(t_end / dt))
    if abs(steps * dt - t_end) > 1e-9 * t_end:
        raise ConfigError(f"{ctx.case.file}: run.t_end = {t_end:g} is not a whole number of steps dt = {dt:g}")
    try:
        ch = Channel1D(c.ny, c.L, c.nu, dt, c.scheme)
    except ValueError as exc:
        raise ConfigError(f"{ctx.case.file}: domains.{ctx.domain}.params.channel: {exc}") from None
    sends, receives = ctx.split_fields()
    walls_in = {f: link for f, link in receives.items() if f in ("u_bottom", "u_top")}

    def pts(y, dim):
        out = np.zeros((len(y), dim))
        out[:, -1] = y
        return out

    def exchange(t, u):
        for uni, field in sends:
            uni.push(field, pts(ch.y, uni.dim), u)
        for uni in ctx.unifaces.values():
            uni.commit(t)

    u = np.zeros(c.ny + 1)
    u[0], u[-1] = c.u_bottom, c.u_top
    exchange(0.0, u)
    ctx.started()
    walls, t = [c.u_bottom, c.u_top], 0.0
    for k in range(steps):
        for field, (uni, cfg) in walls_in.items():
            y = 0.0 if field == "u_bottom" else c.L
            walls[0 if field == "u_bottom" else 1] = float(uni.fetch(field, pts(np.array([y]), uni.dim), t,
                                                                     cfg.spatial, cfg.temporal)[0])
        u = ch.step(u, tuple(walls), c.forcing)
        t = (k + 1) * dt
        if ctx.unifaces and per is not None and (k + 1) % per == 0:
            exchange(t, u)
        ctx.progress(t, k + 1)
    s0, s1 = ch.shear(u)
    metrics = {"u_mid": float(np.interp(0.5 * c.L, ch.y, u)), "wall_shear_bottom": s0, "wall_shear_top": s1}
    if c.probe is not None:
        metrics["u_probe"] = float(np.interp(c.probe, ch.y, u))
    if not walls_in:
        exact = startup_channel(ch.y, t, c.L, c.nu, c.u_bottom, c.u_top, c.forcing)
        metrics["max_error_vs_analytic"] = float(np.max(np.abs(u - exact)))
    write_fields(ctx.out, {"profile": ("y", ch.y, {"u": u})}, {"time": t})
    return metrics
