"""Constraint dynamics: how a particle domain takes the continuum's velocity (or stress) in a layer
Gamma = [y0, y1) next to its truncation line. One small class per method, one registry:

    CONSTRAINTS["relaxation" | "maxwell_buffer" | "flux" | "least_constraint"]

The continuum gives the velocity u_lo, u_hi at the layer's edges (target V(y) linear between them,
along x; zero along z; relaxation and least constraint act on x and z only: the normal direction
is the boundary force's, and removing the layer's mean normal force would undo it) and its shear stress tau_xy at the truncation line. <.>_Gamma is a
mean over the own fluid particles of a sub-layer on all ranks: the layer is cut into `sublayers`
slabs, each driven to V at its centre. One slab for the whole layer leaves the profile inside it
free, and it bends there (the stress falls to zero at the reflecting line), so the layer mean
sits at V while the profile below it does not continue the continuum's (measured: 7 % of U at
steady state on the reduced Couette case with least constraint).

1. relaxation (O'Connell & Thompson, Phys. Rev. E 52, R5792, 1995):
   dv_i/dt = F_i/m + (eps/dt)(V - <v>_Gamma); 0 < eps <= 1 (0.01-0.02 in the papers).
2. maxwell_buffer (Hadjiconstantinou & Patera, Int. J. Mod. Phys. C 8, 967, 1997): after every
   step v_i = V(y_i) + a Maxwellian at kT/m.
3. flux (Flekkoy, Wagner & Feder, Europhys. Lett. 52, 271, 2000): F_i += tau_xy A lambda(y_i) along
   x, lambda = g(y_i) / sum_j g(y_j) with the ramp g = (y - y0) / (y1 - y0): the momentum flux the
   missing fluid sends through the line, put on the particles nearest it (a layer whose line is its
   bottom edge, `line = "bottom"`: the ramp rises towards y0 and the fluid below pulls with -tau_xy).
4. least_constraint (Nie, Chen, E & Robbins, J. Fluid Mech. 500, 55, 2004):
   dv_i/dt = F_i/m - <F/m>_Gamma + (1/dt)(V - <v>_Gamma).

Forces are added after the pair forces of each step (`forces`), the Maxwell reset after the step
(`after_step`); the kernels are numba, one pass over the rows.
"""
from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def _sublayer(y, y0, y1, nsub):
    """Index of the sub-layer of [y0, y1) (nsub equal slabs) holding y, or -1 outside the layer."""
    if y0 <= y < y1:
        return min(int((y - y0) / (y1 - y0) * nsub), nsub - 1)
    return -1


@njit(cache=True)
def layer_sums(x, v, f, types, wlocal, n, fluid_types, y0, y1, nsub, flip):
    """Per sub-layer k of [y0, y1): [count, sum v (3), sum f (3), sum g] of own fluid particles
    (g the flux ramp (y - y0) / (y1 - y0), rising towards the line at y1; 1 - that when `flip`:
    the line at y0)."""
    out = np.zeros((nsub, 8))
    for i in range(n):
        if types[i] >= fluid_types or wlocal[i] < 0.5:
            continue
        k = _sublayer(x[i, 1], y0, y1, nsub)
        if k >= 0:
            out[k, 0] += 1.0
            for d in range(3):
                out[k, 1 + d] += v[i, d]
                out[k, 4 + d] += f[i, d]
            g = (x[i, 1] - y0) / (y1 - y0)
            out[k, 7] += 1.0 - g if flip else g
    return out


@njit(cache=True)
def add_layer_force(x, f, types, wlocal, n, fluid_types, y0, y1, df, ramp, flip):
    """f_i += df[k] on own fluid particles of sub-layer k (times the ramp (y - y0)/(y1 - y0) when
    `ramp`, 1 - that when also `flip`)."""
    nsub = df.shape[0]
    for i in range(n):
        if types[i] >= fluid_types or wlocal[i] < 0.5:
            continue
        y = x[i, 1]
        k = _sublayer(y, y0, y1, nsub)
        if k >= 0:
            w = (y - y0) / (y1 - y0) if ramp else 1.0
            if ramp and flip:
                w = 1.0 - w
            for d in range(3):
                f[i, d] += w * df[k, d]


@njit(cache=True)
def layer_rows(x, types, wlocal, n, fluid_types, y0, y1):
    out = np.empty(n, np.int64)
    k = 0
    for i in range(n):
        if types[i] < fluid_types and wlocal[i] > 0.5 and y0 <= x[i, 1] < y1:
            out[k] = i
            k += 1
    return out[:k]


TANGENTIAL = np.array([1.0, 0.0, 1.0])      # the components relaxation and least constraint act on


class Constraint:
    """The layer, the targets from the continuum, and the rank-summed layer means."""

    name = ""
    needs = "velocity"            # what the continuum must send: "velocity" or "stress"
    at_rest = True                # acts during the equilibration at rest (MD: see MaxwellBuffer)

    def __init__(self, layer, area: float, mass: float, kT: float, dt: float, seed: int = 1, sublayers: int = 4,
                 line: str = "top", rank: int = 0, **params):
        self.y0, self.y1 = float(layer[0]), float(layer[1])
        self.line = line          # the truncation line is the layer's "top" (y1) or "bottom" (y0) edge
        self.flip = line == "bottom"
        self.nsub = int(sublayers)
        self.area, self.mass, self.kT, self.dt = float(area), float(mass), float(kT), float(dt)
        self.u_lo = self.u_hi = 0.0
        self.tau = 0.0
        # one stream per rank (rank 0 keeps the one-rank stream): equal streams would correlate the
        # velocities the Maxwell buffer draws in different bricks of the layer
        self.rng = np.random.default_rng([seed, 0xC0DE] if rank == 0 else [seed, 0xC0DE, rank])
        self.applied = 0          # steps the constraint acted on

    def set_target(self, u_lo: float, u_hi: float, tau: float = 0.0) -> None:
        self.u_lo, self.u_hi, self.tau = float(u_lo), float(u_hi), float(tau)

    @property
    def target(self) -> np.ndarray:
        """[nsub, 3]: V at each sub-layer's centre."""
        frac = (np.arange(self.nsub) + 0.5) / self.nsub
        out = np.zeros((self.nsub, 3))
        out[:, 0] = self.u_lo + (self.u_hi - self.u_lo) * frac
        return out

    def _sums(self, sim):
        p = sim.system.p
        return sim.dec.allreduce(layer_sums(p.x, p.v, p.f, p.type, p.wlocal, p.n, sim.n_fluid, self.y0, self.y1,
                                            self.nsub, self.flip))

    @staticmethod
    def _mean(s, cols):
        return s[:, cols] / np.maximum(s[:, :1], 1.0)

    def _add(self, sim, df, ramp=False):
        p = sim.system.p
        add_layer_force(p.x, p.f, p.type, p.wlocal, p.n, sim.n_fluid, self.y0, self.y1,
                        np.asarray(df, float), ramp, self.flip)
        self.applied += 1

    def forces(self, sim) -> None:
        """Add the constraint's forces (after the pair forces of a step)."""

    def after_step(self, sim) -> None:
        """Act on the velocities after a step."""

    def relaxation_steps(self) -> float:
        """Steps the layer mean needs to relax to the target (for the dt_comm check)."""
        return 1.0


class Relaxation(Constraint):
    name = "relaxation"

    def __init__(self, *args, eps: float = 0.02, **kw):
        super().__init__(*args, **kw)
        self.eps = float(eps)

    def forces(self, sim):
        s = self._sums(sim)
        dv = (self.target - self._mean(s, slice(1, 4))) * TANGENTIAL
        self._add(sim, self.mass * self.eps / self.dt * dv * (s[:, :1] > 0))

    def relaxation_steps(self):
        return 1.0 / self.eps


class MaxwellBuffer(Constraint):
    """reset = "all" (Hadjiconstantinou & Patera) or "tangential": v_x, v_z only, v_y kept (the normal
    dynamics the boundary pressure force balances: a dense LJ fluid's near-line structure does not
    survive a normal reset every step).

    A reset every step makes the layer overdamped: the displacement per step is dt times a fresh
    Maxwellian, a Brownian walk with D = kT dt / 2m (0.0028 for LJ at T = 1.1, dt = 0.005, some 30
    times below the liquid's own). Its equilibrium structure is still the canonical one (a fresh
    Maxwellian is the exact conditional distribution of the momenta), but it relaxes over ~100 time
    units: a start lattice persists in it, and the adaptive boundary force, iterated on windows of a
    few time units, chases a response that does not come and winds up (density ripple 0.10-0.23 next
    to the line at rest, measured). Hence `at_rest = False`: the MD hybrid equilibrates with the
    layer's ordinary dynamics (same equilibrium, fast) and resets from time 0 on."""

    name = "maxwell_buffer"
    at_rest = False

    def __init__(self, *args, reset: str = "all", **kw):
        super().__init__(*args, **kw)
        if reset not in ("all", "tangential"):
            raise ValueError(f"reset must be 'all' or 'tangential', got {reset!r}")
        self.reset = reset

    def rows(self, sim) -> np.ndarray:
        """The own fluid rows the buffer resets (the region-shape hook: here the layer [y0, y1))."""
        p = sim.system.p
        return layer_rows(p.x, p.type, p.wlocal, p.n, sim.n_fluid, self.y0, self.y1)

    def mean_velocity(self, p, rows) -> np.ndarray:
        """[len(rows), 3]: the continuum's velocity at the rows (here V(y) along x, linear in the layer)."""
        frac = (p.x[rows, 1] - self.y0) / (self.y1 - self.y0)
        out = np.zeros((len(rows), 3))
        out[:, 0] = self.u_lo + (self.u_hi - self.u_lo) * frac
        return out

    def after_step(self, sim):
        p = sim.system.p
        rows = self.rows(sim)
        if len(rows):
            v = self.rng.normal(0.0, np.sqrt(self.kT / self.mass), (len(rows), 3))
            v += self.mean_velocity(p, rows)
            if self.reset == "tangential":
                v[:, 1] = p.v[rows, 1]
            p.v[rows] = v
        self.applied += 1


class Flux(Constraint):
    name = "flux"
    needs = "stress"

    def forces(self, sim):
        g = self._sums(sim)[:, 7].sum()
        if g > 0:         # the missing fluid beyond a top line pulls with +tau, beyond a bottom line with -tau
            tau = self.tau if self.line == "top" else -self.tau
            self._add(sim, np.tile([tau * self.area / g, 0.0, 0.0], (self.nsub, 1)), ramp=True)


class LeastConstraint(Constraint):
    name = "least_constraint"

    def forces(self, sim):
        s = self._sums(sim)
        df = -self._mean(s, slice(4, 7)) + self.mass / self.dt * (self.target - self._mean(s, slice(1, 4)))
        self._add(sim, df * TANGENTIAL * (s[:, :1] > 0))


CONSTRAINTS: dict[str, type[Constraint]] = {c.name: c for c in (Relaxation, MaxwellBuffer, Flux, LeastConstraint)}


def make_constraint(name: str, layer, area, mass, kT, dt, seed=1, eps=0.02, sublayers=4, line="top",
                    maxwell_reset="all", rank=0) -> Constraint:
    cls = CONSTRAINTS[name]
    extra = {"eps": eps} if cls is Relaxation else {"reset": maxwell_reset} if cls is MaxwellBuffer else {}
    return cls(layer, area, mass, kT, dt, seed=seed, sublayers=sublayers, line=line, rank=rank, **extra)


class Layers:
    """The constraints of several layers (one per truncated side), acting as one on a simulation."""

    def __init__(self, constraints):
        self.constraints = list(constraints)

    def forces(self, sim) -> None:
        for c in self.constraints:
            c.forces(sim)

    def after_step(self, sim) -> None:
        for c in self.constraints:
            c.after_step(sim)
