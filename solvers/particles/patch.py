"""A particle patch in a 2D flow (x along the flow, y across, z periodic and averaged): the pieces a
particle solver needs to sit inside a continuum that is two-dimensional in (x, y).

- `StripBuffer`: the Maxwell buffer (constraints.MaxwellBuffer, Hadjiconstantinou & Patera 1997) on
  a region of strips x in [x0, x1) (any y): each step the fluid particles there get the continuum's
  velocity (u, v)(x, y), bilinear on the grid the continuum sends, plus a Maxwellian at kT. With the
  engine periodic in x, the inflow and outflow strips of a patch that spans a channel meet across the
  periodic seam: the fluid that leaves through the outflow re-enters in the inflow buffer, where its
  velocity is reset to the continuum's, so no particle is inserted or deleted (mass is exact) while
  the flux through the patch is the continuum's.
- `BlockObstacle`: a solid block [x0, x1] x [y0, y1] (all z) of frozen particles at the fluid's
  density, with bounce-back (v -> -v, the position mirrored out through the nearest face) for fluid
  particles that enter it: no slip on average, as the engine's walls.
- `Bins2D`: per-step sums of count, v_x, v_y of the fluid in (x, y) bins, for the cell means the
  continuum takes as Dirichlet data.
- `PatchHooks`: what the simulation calls each step (its `constraint`): the obstacle's bounce-back,
  then the buffer.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from .constraints import MaxwellBuffer


@njit(cache=True)
def strip_rows(x, types, wlocal, n, fluid_types, x_lo, x_hi):
    """Own fluid rows with x_lo[k] <= x < x_hi[k] for some strip k."""
    out = np.empty(n, np.int64)
    m = 0
    for i in range(n):
        if types[i] >= fluid_types or wlocal[i] < 0.5:
            continue
        for k in range(x_lo.shape[0]):
            if x_lo[k] <= x[i, 0] < x_hi[k]:
                out[m] = i
                m += 1
                break
    return out[:m]


def bilinear(xs, ys, field, px, py) -> np.ndarray:
    """field [len(xs), len(ys), c] (ascending grids) at the points (px, py), clamped to the grid."""
    fx = np.clip(np.interp(px, xs, np.arange(len(xs))), 0, len(xs) - 1 - 1e-12)
    fy = np.clip(np.interp(py, ys, np.arange(len(ys))), 0, len(ys) - 1 - 1e-12)
    i, j = fx.astype(int), fy.astype(int)
    a, b = (fx - i)[:, None], (fy - j)[:, None]
    return ((1 - a) * (1 - b) * field[i, j] + a * (1 - b) * field[i + 1, j]
            + (1 - a) * b * field[i, j + 1] + a * b * field[i + 1, j + 1])


class StripBuffer(MaxwellBuffer):
    """The Maxwell buffer on strips [x_lo[k], x_hi[k]) of the patch (engine coordinates), its target
    the continuum's (u, v) on a grid (xs, ys) in engine coordinates (`set_field`)."""

    name = "maxwell_buffer_strips"

    def __init__(self, strips, mass: float, kT: float, dt: float, seed: int = 1, rank: int = 0):
        # the base's y layer and area are not used: rows() and mean_velocity() give the region and target
        super().__init__((0.0, 1.0), 1.0, mass, kT, dt, seed=seed, sublayers=1, line="top", rank=rank)
        strips = np.asarray(strips, float).reshape(-1, 2)
        if np.any(strips[:, 1] <= strips[:, 0]):
            raise ValueError(f"StripBuffer: every strip needs x0 < x1, got {strips.tolist()}")
        self.x_lo, self.x_hi = strips[:, 0].copy(), strips[:, 1].copy()
        self.field = None

    def set_field(self, xs, ys, uv) -> None:
        """The continuum's velocity uv [len(xs), len(ys), 2] on the grid xs, ys (engine coordinates)."""
        self.xs, self.ys = np.asarray(xs, float), np.asarray(ys, float)
        self.field = np.asarray(uv, float)

    def rows(self, sim) -> np.ndarray:
        p = sim.system.p
        return strip_rows(p.x, p.type, p.wlocal, p.n, sim.n_fluid, self.x_lo, self.x_hi)

    def mean_velocity(self, p, rows) -> np.ndarray:
        out = np.zeros((len(rows), 3))
        if self.field is not None:
            out[:, :2] = bilinear(self.xs, self.ys, self.field, p.x[rows, 0], p.x[rows, 1])
        return out


@njit(cache=True)
def bounce_block(x, v, types, n, fluid_types, x0, x1, y0, y1):
    """Fluid rows inside the block: position mirrored out through the nearest face, v -> -v."""
    hit = 0
    for i in range(n):
        if types[i] >= fluid_types:
            continue
        px, py = x[i, 0], x[i, 1]
        if not (x0 < px < x1 and y0 < py < y1):
            continue
        d = np.array([px - x0, x1 - px, py - y0, y1 - py])
        k = np.argmin(d)
        if k == 0:
            x[i, 0] = x0 - d[0]
        elif k == 1:
            x[i, 0] = x1 + d[1]
        elif k == 2:
            x[i, 1] = y0 - d[2]
        else:
            x[i, 1] = y1 + d[3]
        for c in range(3):
            v[i, c] = -v[i, c]
        hit += 1
    return hit


class BlockObstacle:
    """A solid block [x0, x1] x [y0, y1] (all z): frozen particles inside, bounce-back at its faces."""

    def __init__(self, x0: float, x1: float, y0: float, y1: float):
        if not (x1 > x0 and y1 > y0):
            raise ValueError(f"BlockObstacle: need x0 < x1 and y0 < y1, got {(x0, x1, y0, y1)}")
        self.x0, self.x1, self.y0, self.y1 = float(x0), float(x1), float(y0), float(y1)
        self.hits = 0

    def inside(self, x) -> np.ndarray:
        return (x[:, 0] > self.x0) & (x[:, 0] < self.x1) & (x[:, 1] > self.y0) & (x[:, 1] < self.y1)

    def frozen(self, rho: float, lz: float, rng) -> np.ndarray:
        """Random positions of the frozen particles filling the block at density rho."""
        size = np.array([self.x1 - self.x0, self.y1 - self.y0, lz])
        n = int(round(rho * np.prod(size)))
        return np.array([self.x0, self.y0, 0.0]) + rng.random((n, 3)) * size

    def reflect(self, p, fluid_types) -> None:
        self.hits += bounce_block(p.x, p.v, p.type, p.n, fluid_types, self.x0, self.x1, self.y0, self.y1)


def embed_obstacle(sim, obstacle: BlockObstacle, seed: int) -> None:
    """Replace the fluid inside the block of a one-rank simulation by frozen particles (the wall type)."""
    if sim.walls is None or sim.dec.size != 1:
        raise ValueError("embed_obstacle: needs a one-rank simulation with walls (the frozen type)")
    p = sim.system.p
    n = p.n_local
    x, v, ids, types = p.x[:n].copy(), p.v[:n].copy(), p.id[:n].copy(), p.type[:n].copy()
    keep = ~(obstacle.inside(x) & (types < sim.n_fluid))
    xb = obstacle.frozen(sim.params.rho, sim.params.box[2], np.random.default_rng([seed, 0xB10C]))
    x = np.concatenate([x[keep], xb])
    v = np.concatenate([v[keep], np.zeros_like(xb)])
    ids = np.concatenate([ids[keep], ids.max() + 1 + np.arange(len(xb))])
    types = np.concatenate([types[keep], np.full(len(xb), sim.n_fluid, np.int32)])
    sim.system.set_particles(x, v, ids, types)
    sim.n_total = len(x)
    sim.forces(refresh_at=sim.t)


@njit(cache=True)
def bin_sums(x, v, types, wlocal, n, fluid_types, x0, y0, bx, by, nx, ny, out):
    """out[k, i, j] += (count, v_x, v_y)[k] of own fluid particles in bin (i, j) of size bx x by from (x0, y0)."""
    for r in range(n):
        if types[r] >= fluid_types or wlocal[r] < 0.5:
            continue
        i = int(np.floor((x[r, 0] - x0) / bx))
        j = int(np.floor((x[r, 1] - y0) / by))
        if 0 <= i < nx and 0 <= j < ny:
            out[0, i, j] += 1.0
            out[1, i, j] += v[r, 0]
            out[2, i, j] += v[r, 1]


class Bins2D:
    """Cell sums of the fluid over (x, y) bins of [x0, x0 + nx bx) x [y0, y0 + ny by), summed over steps."""

    def __init__(self, x0: float, y0: float, bx: float, by: float, nx: int, ny: int):
        self.x0, self.y0, self.bx, self.by, self.nx, self.ny = float(x0), float(y0), float(bx), float(by), nx, ny
        self.xc = self.x0 + (np.arange(nx) + 0.5) * bx
        self.yc = self.y0 + (np.arange(ny) + 0.5) * by
        self.sums = np.zeros((3, nx, ny))
        self.steps = 0

    def sample(self, sim) -> None:
        p = sim.system.p
        bin_sums(p.x, p.v, p.type, p.wlocal, p.n, sim.n_fluid, self.x0, self.y0, self.bx, self.by, self.nx,
                 self.ny, self.sums)
        self.steps += 1

    def take(self) -> np.ndarray:
        """The sums so far (then cleared)."""
        out, self.sums, self.steps = self.sums, np.zeros_like(self.sums), 0
        return out

    @staticmethod
    def means(sums) -> np.ndarray:
        """(u, v) means [nx, ny, 2] of summed bins (0 where a bin stayed empty: inside the obstacle)."""
        count = np.maximum(sums[0], 1.0)
        return np.stack([sums[1] / count, sums[2] / count], axis=-1)


class PatchHooks:
    """The per-step hooks of the patch for the simulation (`sim.constraint`): the obstacle's
    bounce-back after each step, then the buffer's reset."""

    def __init__(self, buffer: StripBuffer, obstacle: BlockObstacle | None = None):
        self.buffer, self.obstacle = buffer, obstacle

    def forces(self, sim) -> None:
        self.buffer.forces(sim)

    def after_step(self, sim) -> None:
        if self.obstacle is not None:
            self.obstacle.reflect(sim.system.p, sim.n_fluid)
        self.buffer.after_step(sim)
