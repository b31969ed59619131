"""2D heat equation u_t = D (u_xx + u_yy) on a uniform grid: explicit (FTCS) and implicit (backward Euler).

Nodes u[i, j] at (x0 + i dx, y0 + j dy), i = 0..nx, j = 0..ny. The boundary nodes hold Dirichlet
values the caller sets before each step (from the case or, segment by segment, from a peer);
only interior nodes are advanced. The implicit operator is factorised once.
"""
from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from couplet.interface.errors import ConfigError
from couplet.solvers.common.output import write_fields
from couplet.solvers.common.ports import wire

from .config import heat2d_schedule, ports


class Heat2D:
    def __init__(self, x: tuple[float, float], y: tuple[float, float], nx: int, ny: int, D: float, dt: float,
                 scheme: str = "explicit"):
        if scheme not in ("explicit", "implicit"):
            raise ValueError(f"Heat2D: scheme must be 'explicit' or 'implicit', got {scheme!r}")
        self.x = np.linspace(x[0], x[1], nx + 1)
        self.y = np.linspace(y[0], y[1], ny + 1)
        self.dx, self.dy = (x[1] - x[0]) / nx, (y[1] - y[0]) / ny
        self.rx, self.ry = D * dt / self.dx**2, D * dt / self.dy**2
        self.scheme = scheme
        if scheme == "explicit" and self.rx + self.ry > 0.5:
            raise ValueError(f"Heat2D: explicit diffusion needs D dt (1/dx^2 + 1/dy^2) <= 1/2, got {self.rx + self.ry:.3g}")
        if scheme == "implicit":
            lap_x = sp.diags([-1.0, 2.0, -1.0], [-1, 0, 1], shape=(nx - 1, nx - 1))
            lap_y = sp.diags([-1.0, 2.0, -1.0], [-1, 0, 1], shape=(ny - 1, ny - 1))
            A = sp.identity((nx - 1) * (ny - 1)) + self.rx * sp.kron(lap_x, sp.identity(ny - 1)) \
                + self.ry * sp.kron(sp.identity(nx - 1), lap_y)
            self._lu = spla.splu(A.tocsc())

    def step(self, u: np.ndarray) -> np.ndarray:
        """Advance the interior one step; u's boundary nodes hold this step's Dirichlet values."""
        new = u.copy()
        c = u[1:-1, 1:-1]
        if self.scheme == "explicit":
            new[1:-1, 1:-1] = c + self.rx * (u[:-2, 1:-1] - 2 * c + u[2:, 1:-1]) \
                + self.ry * (u[1:-1, :-2] - 2 * c + u[1:-1, 2:])
        else:
            rhs = c.copy()
            rhs[0, :] += self.rx * u[0, 1:-1]
            rhs[-1, :] += self.rx * u[-1, 1:-1]
            rhs[:, 0] += self.ry * u[1:-1, 0]
            rhs[:, -1] += self.ry * u[1:-1, -1]
            new[1:-1, 1:-1] = self._lu.solve(rhs.ravel()).reshape(c.shape)
        return new


def analytic(x: np.ndarray, y: np.ndarray, t: float, D: float, Lx: float, Ly: float) -> np.ndarray:
    """sin(pi x/Lx) sin(pi y/Ly) exp(-D pi^2 (1/Lx^2 + 1/Ly^2) t) on the grid x by y."""
    decay = math.exp(-D * math.pi**2 * (1 / Lx**2 + 1 / Ly**2) * t)
    return decay * np.sin(np.pi * x[:, None] / Lx) * np.sin(np.pi * y[None, :] / Ly)


# the boundary nodes of each side without the corners (which belong to the outer Dirichlet boundary)
_EDGES = {"left": np.s_[0, 1:-1], "right": np.s_[-1, 1:-1], "bottom": np.s_[1:-1, 0], "top": np.s_[1:-1, -1]}
_OUTER = {"left": np.s_[0, :], "right": np.s_[-1, :], "bottom": np.s_[:, 0], "top": np.s_[:, -1]}


def _steps(u0, solver, steps, set_boundary):
    u = u0
    for k in range(steps):
        set_boundary(u, k)
        u = solver.step(u)
    return u


def run_heat2d(ctx) -> dict:
    """One rectangle of a 2D heat problem; interface sides exchange values with the peer every step.

    Explicit scheme: the split reproduces the single-domain scheme bit for bit (each program owns its
    interior nodes and takes the neighbour's row beyond its interface side). Implicit: the interface
    values lag one step (explicit coupling of implicit sub-steps)."""
    p = ctx.params.heat2d
    where = f"{ctx.case.file}: domains.{ctx.domain}.params.heat2d"
    dx, dy = (p.x[1] - p.x[0]) / p.nx, (p.y[1] - p.y[0]) / p.ny
    sched = heat2d_schedule(p, ctx.run, ctx.case.file, f"domains.{ctx.domain}.params.heat2d.cfl")  # checked at load
    dt, steps = sched.dt, sched.steps
    solver = Heat2D(p.x, p.y, p.nx, p.ny, p.D, dt, p.scheme)
    u = analytic(solver.x, solver.y, 0.0, p.D, p.Lx, p.Ly)
    for side in set(_OUTER) - set(p.interface):
        u[_OUTER[side]] = 0.0
    X, Y = np.meshgrid(solver.x, solver.y, indexing="ij")
    interior = np.c_[X[1:-1, 1:-1].ravel(), Y[1:-1, 1:-1].ravel()]
    edge_points = {s: np.c_[X[_EDGES[s]].ravel(), Y[_EDGES[s]].ravel()] for s in p.interface}
    wired = [w for ws in wire(ctx, ports(ctx.params)).values() for w in ws]
    sends = [(w.uniface, w.field) for w in wired if w.port.direction == "send"]
    receives = {w.field: (w.uniface, w.config) for w in wired if w.port.direction == "receive"}

    def exchange(t):
        for uniface, name in sends:
            uniface.push(name, interior, u[1:-1, 1:-1].ravel())
        for uniface in ctx.unifaces.values():
            uniface.commit(t)

    exchange(0.0)
    feeds = {}   # side -> (uniface, field, config): the side whose nodes lie inside the peer's data
    for name, (uniface, cfg) in receives.items():
        pts = uniface.fetch_points(name, 0.0)
        lo, hi = pts.min(axis=0) - 1e-9, pts.max(axis=0) + 1e-9
        fed = [s for s in p.interface if s not in feeds and np.all((edge_points[s] >= lo) & (edge_points[s] <= hi))]
        if len(fed) != 1:
            raise ConfigError(f"{where}.interface: field {name!r} covers {len(fed)} of the sides {p.interface};"
                              " expected exactly one")
        feeds[fed[0]] = (uniface, name, cfg)
    # every side is fed: at least as many fields as sides (config.check), each feeding a side of its own
    ctx.started()
    t = 0.0
    for k in range(steps):
        for side, (uniface, name, cfg) in feeds.items():
            u[_EDGES[side]] = uniface.fetch(name, edge_points[side], t, cfg.spatial, cfg.temporal)
            uniface.forget(t - 2 * dt)
        u = solver.step(u)
        t = (k + 1) * dt
        exchange(t)
        ctx.progress(t, k + 1)
    exact = analytic(solver.x, solver.y, t, p.D, p.Lx, p.Ly)
    inner = np.s_[1:-1, 1:-1]
    err = u[inner] - exact[inner]
    whole = Heat2D((0.0, p.Lx), (0.0, p.Ly), round(p.Lx / dx), round(p.Ly / dy), p.D, dt, p.scheme)
    ref = analytic(whole.x, whole.y, 0.0, p.D, p.Lx, p.Ly)

    def zero_boundary(v, k):
        for sl in _OUTER.values():
            v[sl] = 0.0

    ref = _steps(ref, whole, steps, zero_boundary)
    i0, j0 = round(p.x[0] / dx), round(p.y[0] / dy)
    ref_here = ref[i0:i0 + p.nx + 1, j0:j0 + p.ny + 1]
    write_fields(ctx.out, {f"u_y{j}": ("x", solver.x, {"u": u[:, j], "u_analytic": exact[:, j]})
                           for j in (p.ny // 4, p.ny // 2)}, {"time": t})
    return {"l2_error_vs_analytic": float(np.sqrt(dx * dy * np.sum(err**2))),
            "max_diff_vs_single_domain": float(np.max(np.abs(u[inner] - ref_here[inner]))), "dt": dt}
