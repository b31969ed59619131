"""One rank's SPH system on the shared particle engine: density pass, equation of state, force pass,
velocity-Verlet steps, walls, body force, and a constraint for particles whose velocity is imposed.

The engine works in three dimensions; a 2D system is a slab z in [0, 2 rc) that is not periodic in z,
so its cell grid has two z-layers, every particle sits in the lower one at z = 0, and the half stencil
never reaches a second image (the pair loop then visits exactly the 2D neighbours).

Per step (kick-drift-kick; the dissipative and random forces see the half-step velocities), with
the methods of the constraint handed to the constructor (hybrid.LayerConstraint; None: every row is
FLUID and nothing is imposed):

    v += dt/2 a                      own fluid particles in FLUID mode
    constraint.impose(system, t)     BUFFER rows get the imposed velocity at t + dt/2 (they drift with it)
    x += dt v                        fluid and moving walls (x and y only in 2D)
    constraint.after_drift(system)   (multi-resolution: deletion and insertion)
    migrate, ghosts, sort by cell
    constraint.classify(system)      writes mode[:n] (FLUID / BUFFER) of every row, ghosts included
    d_i = sum_j W_ij                 pass 1, constraint.after_density(system), then the ghosts'
                                     densities from their owners (exchange_ghost_values)
    p_i = p(m d_i)                   Tait equation of state
    f_i = sum_j F_ij                 pass 2 (forces on walls are kept: they give the drag on a body); in
                                     2D the z column of v carries the Morris numbers during the pass
                                     (physics.py); where constraint.normals(system) gives normals, the
                                     "normal" pressure correction
    v += dt/2 a                      own fluid particles in FLUID mode

Positions are relative to `origin` (the engine's box starts at 0); `physical(x)` adds it back.

`layout` counts the changes of the rows' positions or order (drift, sort, add, restore; a constraint
that removes rows bumps it too): values computed at the rows stay valid while `layout` is unchanged.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from couplet.solvers.particles.pairs import N_ACC, make_pair_loop
from couplet.solvers.particles.rng import step_key
from couplet.solvers.particles.system import ParticleSystem

from .kernels import kind_of, norm
from .physics import (FLUID, density_pair, force_pair, morris_carrier, sdpd_pair, tait_pressure,
                      truncated_pressure_pair, viscous_coefficients)

_density_loop = make_pair_loop(density_pair, virial=False)
_force_loop = make_pair_loop(force_pair, virial=False)
_sdpd_loop = make_pair_loop(sdpd_pair, virial=False)
_truncated_loop = make_pair_loop(truncated_pressure_pair, virial=False)


@dataclass
class WallGroup:
    """A wall surface: plane (axis, position, side +1/-1: fluid at larger/smaller coordinate) or
    cylinder (centre x, y, R; fluid outside), moving rigidly with `velocity`."""

    kind: str
    params: tuple
    velocity: tuple = (0.0, 0.0, 0.0)

    def row(self):
        if self.kind == "plane":
            axis, pos, side = self.params
            return 0, [float(axis), float(pos), float(side), 0.0]
        if self.kind == "cylinder":
            cx, cy, radius = self.params
            return 1, [float(cx), float(cy), 0.0, float(radius)]
        raise ValueError(f"wall kind {self.kind!r}: expected 'plane' or 'cylinder'")


@dataclass
class Fluid:
    """Material and numerical constants of one SPH system."""

    dim: int
    mass: float
    rho0: float
    eta: float
    c: float                    # artificial sound speed: p0 = rho0 c^2 / gamma
    gamma: float = 7.0
    p_back: float = 0.0         # background pressure (keeps p > 0 against the tensile instability)
    kernel: str = "quintic"
    rc: float = 0.1
    kT: float = 0.0             # SDPD thermal energy (0: deterministic SPH)
    beta_max: float = 4.0       # cap of Morris' extrapolation factor (1.5 in Morris et al. slips by
                                # about 5% at 20 particles across; 4 leaves a lattice's first rows uncapped)
    viscous_form: str = "espanol"   # "espanol": A v + B (e.v) e; "morris": 2 v (B = 0)
    body_force: tuple = (0.0, 0.0, 0.0)   # acceleration
    walls: list = field(default_factory=list)

    @property
    def p0(self) -> float:
        return self.rho0 * self.c ** 2 / self.gamma


class SphSystem:
    """SPH particles of one domain on this rank (engine: Particles + Decomposition + pair loops)."""

    def __init__(self, comm, box, periodic, fluid: Fluid, dt: float, seed: int = 1, origin=None,
                 timeout: float = 120.0, constraint=None):
        self.fluid, self.dt, self.seed = fluid, float(dt), int(seed)
        dim = fluid.dim
        box = [float(b) for b in box]
        periodic = [bool(b) for b in periodic]
        if len(box) != dim or len(periodic) != dim:
            raise ValueError(f"box/periodic: expected {dim} values each, got {box}, {periodic}")
        if dim == 2:
            box, periodic = box + [2.0 * fluid.rc * (1.0 + 1e-9)], periodic + [False]
        self.origin = np.zeros(3)
        if origin is not None:
            self.origin[:dim] = origin
        self.engine = ParticleSystem(comm, box, periodic, fluid.rc, timeout=timeout)
        self.decomp = self.engine.dec
        self.p = self.engine.p
        self.kind = kind_of(fluid.kernel)
        self.sigma = norm(self.kind, dim, fluid.rc)
        self.w0 = self.sigma * _w_at_zero(self.kind)
        A, B = viscous_coefficients(dim) if fluid.viscous_form == "espanol" else (2.0, 0.0)
        self._visc = (A, B, math.sqrt(A), math.sqrt(A + B))
        rows = [w.row() for w in fluid.walls]
        self.gkind = np.array([k for k, _ in rows], np.int64)
        self.gpar = np.array([r for _, r in rows], float).reshape(len(rows), 4)
        for g, (kind, _) in enumerate(rows):       # surfaces in the engine's frame (origin at 0)
            if kind == 0:
                self.gpar[g, 1] -= self.origin[int(self.gpar[g, 0])]
            else:
                self.gpar[g, :2] -= self.origin[:2]
        self.carrier = np.zeros(0)
        self.g = np.zeros(3)
        self.g[:dim] = fluid.body_force[:dim]
        self.d = np.zeros(0)
        self.pres = np.zeros(0)
        self.mode = np.zeros(0, np.int8)
        self.acc = np.zeros(N_ACC)
        self.t = 0.0
        self.step_count = 0
        self.layout = 0                  # bumped whenever rows move or change order (see the module doc)
        self.constraint = constraint     # classify, impose, after_drift, after_density, normals (module doc)

    # ------------------------------------------------------------------ set-up
    @property
    def dim(self) -> int:
        return self.fluid.dim

    def add(self, x, v, ids, types) -> None:
        """Add particles in physical coordinates (each rank keeps those in its brick)."""
        x3 = np.zeros((len(x), 3))
        x3[:, :self.dim] = np.asarray(x, float).reshape(len(x), -1)[:, :self.dim]
        x3 -= self.origin
        v3 = np.zeros((len(x), 3))
        v3[:, :self.dim] = np.asarray(v, float).reshape(len(x), -1)[:, :self.dim]
        x3[:, self.dim:] = 0.0
        mine = self.decomp.owns(np.clip(x3, 0.0, np.nextafter(self.decomp.box, 0)))
        p = self.p
        p.drop_ghosts()
        p.append_local(x3[mine], v3[mine], np.asarray(ids, np.int64)[mine], np.asarray(types, np.int32)[mine])
        self.layout += 1

    def start(self) -> None:
        """Densities, pressures and forces of the current state, then the constrained velocities
        (after adding particles; a coupled system again after its first exchange brought data)."""
        self._rebuild()
        self._forces()
        if self.constraint is not None:
            self.constraint.impose(self, self.t)

    def own_state(self):
        """The own particles of all ranks on rank 0 (None elsewhere), in row order (ranks in order):
        id, type, x (engine frame), v, f. Row order matters: in 2D every particle has z = 0, so the
        sort by cell keeps the order of the particles inside a cell from the step before."""
        rows = self.local_rows()
        p = self.p
        got = self.decomp.gather_rows(p.id[rows], p.type[rows], p.x[rows], p.v[rows], p.f[rows])
        if got[0] is None:
            return None
        return dict(zip(("id", "type", "x", "v", "f"), got))

    def restore_state(self, state: dict, t: float, step: int) -> None:
        """Replace the particles by a saved `own_state` (same box and origin): each rank keeps the
        rows in its brick in their saved order, with their forces, so the next `step` repeats the
        step of the run that saved it (FLUID mode everywhere: a single-resolution system)."""
        p = self.p
        x = np.asarray(state["x"], float)
        mine = self.decomp.owns(x)
        p.drop_ghosts()
        p.set_local(x[mine], state["v"][mine], np.asarray(state["id"], np.int64)[mine],
                    np.asarray(state["type"], np.int32)[mine])
        p.f[:p.n] = state["f"][mine]
        self.d = np.zeros(p.capacity)
        self.pres = np.zeros(p.capacity)
        self.mode = np.full(p.capacity, FLUID, np.int8)
        self.t, self.step_count = float(t), int(step)
        self.layout += 1

    # ------------------------------------------------------------------ stepping
    def step(self) -> None:
        p, dt = self.p, self.dt
        n = p.n
        _kick(p.v, p.f, p.type, self.mode, p.wlocal, n, 1.0 / self.fluid.mass, self.g, 0.5 * dt, self.dim)
        if self.constraint is not None:                  # BUFFER rows drift with the peer's v(t + dt/2)
            self.constraint.impose(self, self.t + 0.5 * dt)
        _drift(p.x, p.v, p.wlocal, n, dt, self.dim)      # BUFFER rows keep the velocity imposed last step
        self.layout += 1
        self.t += dt
        self.step_count += 1
        if self.constraint is not None:
            self.constraint.after_drift(self)
        self._rebuild()
        self._forces()
        n = p.n
        _kick(p.v, p.f, p.type, self.mode, p.wlocal, n, 1.0 / self.fluid.mass, self.g, 0.5 * dt, self.dim)
        # (BUFFER rows keep v(t + dt/2) until the next step imposes theirs: nothing reads them between)

    def _rebuild(self) -> None:
        """Own particles to their bricks, ghosts, sort by cell, densities and pressures."""
        p, dec = self.p, self.decomp
        self.engine.refresh(self.t)
        self.layout += 1
        n = p.n
        if self.d.shape[0] < p.capacity:
            self.d = np.zeros(p.capacity)
            self.pres = np.zeros(p.capacity)
            self.mode = np.zeros(p.capacity, np.int8)
        if self.constraint is None:
            self.mode[:n] = FLUID
        else:
            self.constraint.classify(self)
        d = self.d
        d[:n] = self.w0
        self.engine.pair(_density_loop, (d,), (self.kind, self.fluid.rc, self.sigma), self.acc, zero=False)
        if self.constraint is not None:
            self.constraint.after_density(self)
        dec.exchange_ghost_values(p, d)      # ghosts get their owners' complete densities
        fl = self.fluid
        tait_pressure(d, fl.mass, fl.rho0, fl.p0, fl.gamma, fl.p_back, self.pres, n)

    def _forces(self) -> None:
        p, fl = self.p, self.fluid
        n = p.n
        self.acc[:] = 0.0
        A, B, sqa, sqab = self._visc
        c = morris_carrier(p.x[:n], p.type[:n], self.gkind, self.gpar, 1e-12 * fl.rc)
        if self.dim == 2 and fl.kT == 0:
            p.v[:n, 2] = c           # the z column of a 2D system carries the Morris numbers
            par = (self.kind, fl.rc, self.sigma, fl.eta, A, B, fl.beta_max - 1.0)
            nrm = None if self.constraint is None else self.constraint.normals(self)
            if nrm is None:
                self.engine.pair(_force_loop, (self.d, self.pres, p.v), par, self.acc)
            else:
                self.engine.pair(_truncated_loop, (self.d, self.pres, p.v, nrm), par, self.acc)
            p.v[:n, 2] = 0.0
        else:
            if self.constraint is not None and self.constraint.normals(self) is not None:
                raise ValueError("pressure_correction = 'normal' is implemented for deterministic 2D SPH (kT = 0)")
            if self.carrier.shape[0] < p.capacity:
                self.carrier = np.zeros(p.capacity)
            self.carrier[:n] = c
            noise = math.sqrt(2.0 * fl.kT * fl.eta / self.dt) if fl.kT > 0 else 0.0
            keys = [step_key(self.seed, 3 * self.step_count + k) for k in range(3)]
            par = (self.kind, fl.rc, self.sigma, fl.eta, A, B, fl.beta_max - 1.0, noise, sqa, sqab,
                   keys[0], keys[1], keys[2], 1.0 if self.dim == 3 else 0.0)
            self.engine.pair(_sdpd_loop, (self.d, self.pres, p.v, self.carrier, p.id), par, self.acc)
        if self.dim == 2:
            p.f[:n, 2] = 0.0

    # ------------------------------------------------------------------ views
    def local_rows(self) -> np.ndarray:
        return np.flatnonzero(self.p.wlocal[: self.p.n] > 0.5)

    def physical(self, rows) -> np.ndarray:
        """Physical positions [k, dim] of these rows."""
        return self.p.x[rows, :self.dim] + self.origin[:self.dim]

    def fluid_rows(self, mode: int | None = None) -> np.ndarray:
        """Own fluid rows (optionally only those of one mode)."""
        n = self.p.n
        sel = (self.p.wlocal[:n] > 0.5) & (self.p.type[:n] == 0)
        if mode is not None:
            sel &= self.mode[:n] == mode
        return np.flatnonzero(sel)

    def wall_force(self, group: int) -> np.ndarray:
        """Total force of the fluid on the own particles of wall group `group` (this rank's part)."""
        rows = self.local_rows()
        rows = rows[self.p.type[rows] == group + 1]
        return self.p.f[rows, :self.dim].sum(0)

    def count(self) -> int:
        """Own fluid particles on this rank."""
        return len(self.fluid_rows())


def _w_at_zero(kind: int) -> float:
    from .kernels import w_and_f

    return w_and_f(kind, 0.0, 1.0, 1.0)[0]


@njit(cache=True)
def _kick(v, f, typ, mode, wlocal, n, inv_m, g, h, dim):
    for k in range(n):
        if typ[k] == 0 and mode[k] == 0 and wlocal[k] > 0.5:
            for a in range(dim):
                v[k, a] += h * (f[k, a] * inv_m + g[a])


@njit(cache=True)
def _drift(x, v, wlocal, n, dt, dim):
    for k in range(n):
        if wlocal[k] > 0.5:
            for a in range(dim):
                x[k, a] += dt * v[k, a]
