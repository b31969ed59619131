"""Walls normal to y: frozen-particle layers, reflection, and the adaptive wall force.

The box [0, Ly) holds a frozen layer [0, w) at the bottom and [Ly - w, Ly) at the top (particles
of a wall type that never feel forces and drift with the wall velocity along x); the fluid lives
in [w, Ly - w). A fluid particle that crosses a wall surface is put back by reflection:
bounce-back (v -> 2 u_wall - v, no slip on average) or specular (v_y -> -v_y).

Frozen layers and the reflecting surface leave a density peak at the surface and oscillations
within rc of it. The adaptive wall force (in the spirit of Fedosov & Karniadakis' adaptive
boundary force) adds a force F_k normal to the wall on fluid particles in each of `bins` slabs
within rc of a surface, adjusted from the measured density profile. The force derives from a
slab potential U_k (U = 0 beyond the last slab; F_k = (U_k - U_{k+1}) / delta, pointing away
from the wall), and each iteration raises U_k by alpha kT ln(rho_k / rho_bulk) (each wall on its own; alpha = 2, decaying as 16 / k after 8 iterations, while the solver lengthens the averaging window by 1.3x per iteration): the ideal-gas
response, the right one on scales below rc and a damped one on longer scales (where a dense
fluid responds as c^2 = dp/drho >> kT), so the iteration is stable. Iterated during the
equilibration; `last_flatness` is max |rho_k / rho_bulk - 1| of the latest iteration.

With `truncation` (boundaries.TruncationLine, for the top; or a pair (bottom, top), either None) a
side is not a wall but the end of a particle domain inside the fluid: no frozen layer there, y_lo or
y_hi = the line, specular reflection and the boundary pressure force there, and the adaptive slabs
next to it correct what F_w(h) leaves.
"""
from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def reflect(x, v, types, n, fluid_types, y_lo, y_hi, u_lo, u_hi, bounce_back):
    """Reflect fluid particles that left [y_lo, y_hi) back into the channel (rows [0, n))."""
    crossed = 0
    for i in range(n):
        if types[i] >= fluid_types:
            continue
        y = x[i, 1]
        if y < y_lo:
            x[i, 1] = 2.0 * y_lo - y
            u = u_lo
        elif y >= y_hi:
            x[i, 1] = 2.0 * y_hi - y
            u = u_hi
        else:
            continue
        crossed += 1
        if bounce_back:
            v[i, 0] = 2.0 * u - v[i, 0]
            v[i, 1] = -v[i, 1]
            v[i, 2] = -v[i, 2]
        else:
            v[i, 1] = -v[i, 1]
        if x[i, 1] < y_lo or x[i, 1] >= y_hi:      # moved further than the channel width: clamp
            x[i, 1] = min(max(x[i, 1], y_lo), np.nextafter(y_hi, y_lo))
    return crossed


@njit(cache=True)
def add_wall_force(x, f, types, n, fluid_types, y_lo, y_hi, width, force):
    """f_y += F[0, k] for fluid particles in slab k above the bottom surface, f_y -= F[1, k] below the top."""
    nb = force.shape[1]
    for i in range(n):
        if types[i] >= fluid_types:
            continue
        d = x[i, 1] - y_lo
        if 0.0 <= d < width:
            f[i, 1] += force[0, min(int(d / width * nb), nb - 1)]
            continue
        d = y_hi - x[i, 1]
        if 0.0 < d <= width:
            f[i, 1] -= force[1, min(int(d / width * nb), nb - 1)]


@njit(cache=True)
def slab_counts(x, types, n, wlocal, fluid_types, y_lo, y_hi, width, nb):
    """Own fluid particles per slab of each wall ([0, :nb] bottom, [1, :nb] top) and in the bulk ([0, nb])."""
    out = np.zeros((2, nb + 1))
    for i in range(n):
        if types[i] >= fluid_types or wlocal[i] < 0.5:
            continue
        d0 = x[i, 1] - y_lo
        d1 = y_hi - x[i, 1]
        if d0 < width:
            out[0, min(max(int(d0 / width * nb), 0), nb - 1)] += 1.0
        elif d1 < width:
            out[1, min(max(int(d1 / width * nb), 0), nb - 1)] += 1.0
        else:
            out[0, nb] += 1.0
    return out


class Walls:
    """Geometry, frozen layers and the adaptive force of two walls normal to y."""

    def __init__(self, box, thickness, rc, velocity=(0.0, 0.0), bounce_back=True, bins=10,
                 tolerance=0.02, kT=1.0, adaptive=True, truncation=None, adapt_sides=(True, True)):
        self.box = np.asarray(box, float)
        self.thickness = float(thickness)
        lines = truncation if isinstance(truncation, (tuple, list)) else (None, truncation)
        self.lines = tuple(lines)                       # (bottom, top) TruncationLine or None
        self.truncation = self.lines[1]                 # the top line (None: a wall)
        self.y_lo = self.thickness if self.lines[0] is None else self.lines[0].y_t
        self.y_hi = self.box[1] - self.thickness if self.lines[1] is None else self.lines[1].y_t
        self.width = float(rc)
        self.u = (float(velocity[0]), float(velocity[1]))
        self.bounce_back = bool(bounce_back)
        self.force = np.zeros((2, int(bins)))          # [bottom, top] x slabs
        self.tolerance = float(tolerance)
        self.kT = float(kT)
        self.potential = np.zeros((2, int(bins)))
        self.adaptive = bool(adaptive)
        self.adapt_sides = np.array(adapt_sides, bool)   # (bottom, top): which sides' slabs adapt
        self.counts = np.zeros((2, int(bins) + 1))
        self.samples = 0
        self.last_flatness = float("nan")
        self.iterations = 0

    @property
    def channel(self) -> float:
        return self.y_hi - self.y_lo

    def frozen_particles(self, rho, rng):
        """Random positions and velocities of the two frozen layers at density rho."""
        area = self.box[0] * self.box[2]
        n_layer = int(round(rho * area * self.thickness))
        out_x, out_v = [], []
        layers = [(y0, u) for line, y0, u in zip(self.lines, (0.0, self.y_hi), self.u) if line is None]
        if not layers:
            return np.zeros((0, 3)), np.zeros((0, 3))
        for y0, u in layers:
            x = rng.random((n_layer, 3)) * np.array([self.box[0], self.thickness, self.box[2]])
            x[:, 1] += y0
            v = np.zeros((n_layer, 3))
            v[:, 0] = u
            out_x.append(x)
            out_v.append(v)
        return np.concatenate(out_x), np.concatenate(out_v)

    def reflect(self, p, fluid_types) -> int:
        bottom, top = self.lines
        if bottom is not None or top is not None:
            return (reflect(p.x, p.v, p.type, p.n, fluid_types, -np.inf if bottom else self.y_lo,
                            np.inf if top else self.y_hi, self.u[0], self.u[1], self.bounce_back)
                    + sum(line.reflect(p, fluid_types) for line in self.lines if line is not None))
        return reflect(p.x, p.v, p.type, p.n, fluid_types, self.y_lo, self.y_hi, self.u[0], self.u[1],
                       self.bounce_back)

    def apply(self, p, fluid_types) -> None:
        for line in self.lines:
            if line is not None:
                line.apply(p, fluid_types)
        if np.any(self.force):
            add_wall_force(p.x, p.f, p.type, p.n, fluid_types, self.y_lo, self.y_hi, self.width, self.force)

    def sample(self, p, fluid_types) -> None:
        self.counts += slab_counts(p.x, p.type, p.n, p.wlocal, fluid_types, self.y_lo, self.y_hi,
                                   self.width, self.force.shape[1])
        self.samples += 1

    def adapt(self, counts, alpha: float | None = None, update: bool = True) -> float:
        """Update the force from rank-summed slab counts; returns max |eps| before the update.

        Each wall is adapted on its own (the two frozen layers are different random packings).
        The gain is 2 for the first 8 iterations, then decays as 16 / k (a Robbins-Monro
        schedule), so the noise of the measured profiles averages out in the potential.
        """
        if alpha is None:
            alpha = 2.0 * min(1.0, 8.0 / max(self.iterations, 1))
        nb = self.force.shape[1]
        area = self.box[0] * self.box[2]
        slab = area * self.width / nb
        bulk_vol = area * (self.channel - 2.0 * self.width)
        if counts[0, nb] <= 0 or self.samples == 0:
            return float("nan")
        rho_bulk = counts[0, nb] / bulk_vol
        eps = (counts[:, :nb] / slab) / rho_bulk - 1.0
        flat = float(np.max(np.abs(eps)))
        self.last_flatness = flat
        if self.adaptive and update:
            # slab-to-slab (short) modes respond like an ideal gas (gain < 1 or they oscillate);
            # modes over several slabs respond more slowly and get the full gain
            lnr = np.log(np.maximum(eps + 1.0, 0.05))
            padded = np.concatenate([lnr[:, :1], lnr, lnr[:, -1:]], axis=1)
            smooth = 0.25 * padded[:, :-2] + 0.5 * padded[:, 1:-1] + 0.25 * padded[:, 2:]
            step = self.kT * (alpha * smooth + 0.4 * alpha * (lnr - smooth))
            self.potential += step if self.adapt_sides.all() else step * self.adapt_sides[:, None]
            nxt = np.concatenate([self.potential[:, 1:], np.zeros((2, 1))], axis=1)
            self.force[:] = (self.potential - nxt) / (self.width / nb)
            self.iterations += 1
        self.counts[:] = 0.0
        self.samples = 0
        return flat
