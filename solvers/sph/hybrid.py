"""Multi-resolution coupling of one SPH sub-domain to another by domain decomposition
(after Bian, Li & Karniadakis, JCP 297 (2015) 132).

Each sub-domain is its own program with its own spacing, mass and time step. Its region ends at
truncation lines c (geometry.Region); the layer Gamma = {0 <= phi < buffer} next to c is
*constrained*:

- velocity: Gamma particles move with the velocity of the other sub-domain, fetched at their
  positions through the interface with the case's samplers (e.g. SphQuintic, Shepard-normalised, and
  temporal `extrapolate`: linear from the last two exchanges to the time asked for; `hold` keeps the
  last exchange's; the interface knows the periodic box and adds the images). Each step the layer
  drifts with the velocity at t + dt/2, as the free particles' kick-drift-kick does, and the force
  pass sees it too (measured on sph-perturbation: a sound wave crossing the interface was damped
  35 % too much while the layer drifted with the held v(t); 5 % now, 3 % at one resolution);
- pressure correction at the truncation lines c (`pressure_correction`). A Gamma particle near c
  misses its neighbours beyond c, so its summed number density, and with it its pressure, is too
  low (by up to half at c: p ~ -p0); the free particles next to Gamma then feel a spurious pull
  towards c. Bian et al. correct the pressure force there; the paper's text was not at hand, so
  two corrections are implemented, each stated exactly:
  "density" (default): Gamma particles take their number density from the other sub-domain's mass
  density, d = rho_other / m, after the density pass; pressures follow from it, forces unchanged.
  "normal": Gamma keeps its own (truncated) density; in the force pass, for each pair of a free
  particle and a Gamma particle, the component of the conservative (pressure) pair force on the
  free particle along the Gamma particle's inward normal n of its nearest c is kept only when it
  points away from c (n . f > 0, the push a compressed complete neighbourhood gives) and dropped
  when it pulls towards c; tangential components, viscous forces and all other pairs are unchanged
  (physics.truncated_pressure_pair; it needs the layer >= rc wide, so every free particle has a
  complete neighbourhood). "none": neither.
  Measured (cases/sph-perturbation, cases/sph-couette-transient READMEs): equal on shear flows; on
  the sound wave "normal" damps 108 % too much and slows it 10 % (it also drops the genuine pull of
  a rarefaction), "none" 17-25 %, "density" 4-5 %: hence the default;
- mass: a particle that crosses c leaves (deleted); at regular points along c the mass flux
  rho (v . n) l dt of the other sub-domain is accumulated, and a particle of this sub-domain's mass m
  is inserted when a point has gathered m. A deleted particle credits m to the nearest point, so a
  point's account follows the phase of the particle layer at c and stays bounded. The ledger
  `mass_change = m (inserted - deleted) = net inflow - change of the accounts` holds to round-off,
  and the particle count is exactly N0 + inserted - deleted.

Each exchange (every run.dt_comm) pushes the free (non-Gamma) fluid particles' velocity and mass
density as the case's fields (names starting with "v" and "rho", or "state" for both), then commits.

Two objects, built with the system (build.py):
- `LayerConstraint`, the constraint handed to the system's constructor (the hooks of system.SphSystem): classify (mode of every
  row, the own Gamma rows), after_density (d = rho_other / m), impose (v at t + dt/2), normals
  (pressure_correction = "normal"), after_drift (the ledger's flux, deletion and insertion), and the
  exchange. Fetches at the Gamma rows move every step: the interface prepares the sampler once per
  received frame and keeps each frame's values at the last rows, so the density constraint and the
  next step's velocity constraint (same rows, another time) cost one evaluation per frame.
- `MassLedger`, the constraint's mass through c: the insertion points and their accounts, deletion,
  insertion and the balance (Recorder reads it for the metrics).
"""
from __future__ import annotations

import numpy as np
from numba import njit

from couplet.interface.errors import ConfigError

from .geometry import _phi_faces, _phi_hole, classify_rows, minimum_image, rows_beyond
from .physics import BUFFER, FLUID

assert (FLUID, BUFFER) == (0, 1)       # classify_rows writes these


class MassLedger:
    """Mass through the truncation lines c of one sub-domain: insertion points along c with their
    accounts, deletion beyond c, insertion where an account holds one particle's mass, the balance."""

    def __init__(self, region, spacing, mass: float, rho0: float, next_id: int):
        self.region, self.mass, self.rho0 = region, float(mass), float(rho0)
        self.points, self.normals, self.lengths = region.insertion_points(spacing)
        self._region_args = region.kernel_args()
        self.account = np.zeros(len(self.points))
        self.account0 = 0.0
        self.inserted = 0
        self.deleted = 0
        self.inflow = 0.0               # integrated signed mass flux through c
        self.next_id = int(next_id)
        self.n0 = None

    def open(self, system) -> None:
        """Each point's account starts at the phase of the particle layer next to it: m (1 - delta/s)
        with delta the depth of the nearest particle in front of the point and s the spacing along
        the normal (an insertion is due when the layer has moved a full spacing inside)."""
        m = self.mass
        if len(self.points) == 0:
            return
        x = system.physical(system.fluid_rows())
        depth = np.full(len(self.points), np.inf)
        for k, (pt, nv, seg) in enumerate(zip(self.points, self.normals, self.lengths)):
            d = minimum_image(x - pt, self.region.length, self.region.periodic)
            normal = d @ nv
            tangential = np.abs(d @ np.array([-nv[1], nv[0]]))
            front = (tangential <= 0.5 * seg + 1e-12) & (normal >= -1e-12)
            if front.any():
                depth[k] = normal[front].min()
        gathered = system.decomp.gather_rows(depth)[0]
        if gathered is not None:
            depth = gathered.reshape(-1, len(self.points)).min(0)
        depth = system.decomp.bcast(depth)
        spacing_n = m / (self.rho0 * self.lengths)         # the layer spacing along the normal
        self.account = m * np.clip(1.0 - depth / spacing_n, 0.0, 1.0 - 1e-12)
        self.account0 = float(self.account.sum())

    def add_flux(self, v, rho, dt: float, dim: int) -> None:
        """Accumulate the mass flux rho (v . n) l dt at each point (v [k, dim]; rho [k], or None: rho0)."""
        flux = _point_flux(self.account, np.ascontiguousarray(v), np.zeros(len(v)) if rho is None else
                           np.ascontiguousarray(rho), rho is not None, self.rho0, self.normals, self.lengths, dt, dim)
        self.inflow += float(flux.sum())

    def delete(self, system) -> None:
        """Own fluid particles beyond c leave; each credits m to its nearest insertion point."""
        p, dim, m = system.p, system.dim, self.mass
        gone = rows_beyond(p.x, system.origin, p.type, p.n, dim, *self._region_args)
        n_gone = len(gone)
        credit = np.zeros(len(self.points)) if (n_gone and len(self.points)) or system.decomp.size > 1 else None
        if n_gone:
            if len(self.points):
                xg = p.x[gone, :dim] + system.origin[:dim]
                d = minimum_image(self.points[None, :, :] - xg[:, None, :], self.region.length, self.region.periodic)
                np.add.at(credit, np.argmin((d ** 2).sum(2), axis=1), m)
            keep = np.ones(p.n, bool)
            keep[gone] = False
            p.compact(keep)
            system.layout += 1
        if system.decomp.size > 1:
            both = system.decomp.allreduce(np.concatenate([credit, [n_gone]]))
            credit, n_gone = both[:-1], int(round(both[-1]))
        if credit is not None:
            self.account += credit
        self.deleted += n_gone

    def due(self) -> np.ndarray:
        """The points whose account holds one particle's mass."""
        return np.flatnonzero(self.account >= self.mass)

    def insert(self, system, full, rho, velocity) -> None:
        """One particle at each point of `full` (rho [len(full)] there), a little inside along the
        normal; velocity(points) gives their velocities."""
        m = self.mass
        depth = np.clip((self.account[full] - m) / (rho * self.lengths[full]), 0.0, 0.5 * self.region.buffer)
        new_x = self.points[full] + self.normals[full] * depth[:, None]
        new_v = velocity(new_x)
        ids = self.next_id + np.arange(len(full))
        self.next_id += len(full)
        self.account[full] -= m
        self.inserted += len(full)
        system.add(new_x, new_v, ids, np.zeros(len(full), np.int32))

    def ledger(self, n_fluid_global: int) -> dict:
        if self.n0 is None:
            self.n0 = n_fluid_global
        change = self.mass * (self.inserted - self.deleted)
        return {"n_fluid": n_fluid_global, "inserted": self.inserted, "deleted": self.deleted,
                "count_mismatch": n_fluid_global - (self.n0 + self.inserted - self.deleted),
                "mass_change": change, "inflow": self.inflow,
                "account_change": float(self.account.sum()) - self.account0,
                "mass_balance_residual": change - (self.inflow - (float(self.account.sum()) - self.account0))}


class LayerConstraint:
    """The constraint of a coupled sub-domain, handed to SphSystem: its hooks impose the other
    sub-domain's data on the layer Gamma and keep the mass ledger; `exchange` pushes and commits.
    Before the first exchange there is no data: the hooks then only classify."""

    def __init__(self, region, links, where: str, ledger: MassLedger, rc: float, dim: int, kT: float,
                 pressure_correction: str = "density", push_band: float | None = None):
        """links: [(uniface, {field: role} sent, {role: (field, FieldConfig)} received)]."""
        self.region, self.links, self.where, self.ledger = region, links, where, ledger
        self.push_band = np.inf if push_band is None else float(push_band)
        recv = {}             # the fields, temporal samplers and roles: checked at load (config.check)
        for uniface, _, receives in links:
            for role, (name, cfg) in receives.items():
                for r in (("velocity", "density") if role == "state" else (role,)):
                    recv[r] = (uniface, name, cfg, role == "state")
        self.recv = recv
        self.correction = pressure_correction
        self.use_density = "density" in recv          # the mass flux through c uses the peer's density
        if pressure_correction == "normal" and region.buffer < rc * (1 - 1e-9):
            raise ConfigError(f"{where}.params.buffer = {region.buffer:g}: pressure_correction = 'normal'"
                              f" needs the constrained layer at least rc = {rc:g} wide (free particles"
                              " must have complete neighbourhoods)")
        # the column of each role in its field's values: state = [v (dim), rho]
        self._col = {role: (dim if role == "density" and state else 0) for role, (_, _, _, state) in recv.items()}
        self._normals = np.zeros((0, 3))
        self._rows = np.zeros(0, np.int64)     # own BUFFER rows (classify)
        self._rows_x = (None, None)            # (layout, their positions): the same for density and velocity
        self._region_args = region.kernel_args()
        if region.periodic.any():              # the interface adds the periodic images
            for uniface, _, _ in links:
                uniface.set_periodic(region.plo, region.phi_hi, region.periodic)
        self.t_k = None                        # the last exchange
        self.t_prev = None
        self._memo = {}                        # (field, where, t) -> values: one fetch serves both roles

    # ------------------------------------------------------------------ the other program's data
    def sample(self, role: str, points, t: float, where=None) -> np.ndarray:
        """The other program's velocity [m, dim] or density [m] at points and time t, through the
        interface with the case's samplers. `where` names the point set (the insertion points, or the
        rows of one layout): a field carrying both roles is then fetched once for both."""
        uniface, name, cfg, _ = self.recv[role]
        key = (name, where, t)
        vals = None if where is None else self._memo.get(key)
        if vals is None:
            pts = np.asarray(points, float)
            vals = uniface.fetch(name, pts, t, cfg.spatial, cfg.temporal).reshape(len(pts), -1)
            if where is not None:
                if len(self._memo) > 4:
                    self._memo.clear()
                self._memo[key] = vals
        j = self._col[role]
        dim = uniface.dim
        return vals[:, j:j + dim] if role == "velocity" else vals[:, j]

    def exchange(self, system, t: float) -> None:
        """Push the free (FLUID) own fluid particles (within push_band of c) and commit t."""
        p, dim, band = system.p, system.dim, self.push_band
        rows = _free_rows(p.x, system.origin, p.type, system.mode, p.wlocal, p.n, dim, bool(np.isfinite(band)),
                          band if np.isfinite(band) else 0.0, *self._region_args)
        x = system.physical(rows)
        state = np.empty((len(rows), dim + 1))
        state[:, :dim] = p.v[rows, :dim]
        state[:, dim] = system.fluid.mass * system.d[rows]
        values = {"velocity": state[:, :dim], "density": state[:, dim], "state": state}
        for uniface, sends, _ in self.links:
            for name, role in sends.items():
                uniface.push(name, x, values[role])
            uniface.commit(t)
        self.t_prev, self.t_k = self.t_k, t
        self._memo.clear()
        if self.t_prev is not None:
            for uniface, _, _ in self.links:
                uniface.forget(self.t_prev - 1e-6 * (t - self.t_prev))   # keep t_prev and t_k

    def check_coverage(self, system) -> None:
        """The other sub-domain's points must surround every constrained point, else its kernel
        average is one-sided and biased: their kernel-weighted centroid within the sampler's r must
        lie within 0.02 r of the query (a full support over a lattice of spacing r/2 shifts it by
        under 0.01 r; a query on the last row of the data by 0.05 r, the quintic being concentrated
        within r/3). The centroid offset times the velocity gradient is the constraint's error for a
        linear field."""
        uniface, name, cfg, _ = self.recv["velocity"]
        src = uniface.fetch_points(name, self.t_k)
        r = float(getattr(cfg.spatial, "r", np.inf))
        if uniface.periodic is not None:
            src = uniface.periodic.images(src, r)[0]
        query = np.concatenate([system.physical(system.fluid_rows(BUFFER)), self.ledger.points])
        if len(query) == 0:
            return
        op = cfg.spatial.operator(src, query)
        off = np.sqrt(((op @ src - query) ** 2).sum(1))
        self.coverage = float(off.max() / r)
        bad = np.flatnonzero(off > 0.02 * r)
        if len(bad):
            k = bad[0]
            raise ConfigError(f"{self.where}: the other sub-domain's {name!r} points do not surround the"
                              f" constrained layer: at {query[k].tolist()} their kernel centroid is {off[k]:.3g}"
                              f" away (sampler r = {r:g}); widen the overlap so the other domain's free"
                              " particles reach r beyond this domain's buffer layer and truncation line")

    # ------------------------------------------------------------------ hooks of SphSystem
    def classify(self, system) -> None:
        """mode[:n] of every row (ghosts included), and the own BUFFER rows for the constraints."""
        p = system.p
        self._rows = classify_rows(p.x, system.origin, p.type, p.wlocal, p.n, system.dim, self.region.buffer,
                                   *self._region_args, system.mode)
        self._rows_x = (None, None)

    def _at_rows(self, system) -> np.ndarray:
        """Positions of the own BUFFER rows, computed once per layout (the density constraint and the
        next step's velocity constraint query the same points)."""
        layout, x = self._rows_x
        if layout != system.layout:
            x = system.physical(self._rows)
            self._rows_x = (system.layout, x)
        return x

    def impose(self, system, t: float) -> None:
        """Own BUFFER rows take the other program's velocity at time t."""
        rows = self._rows
        if self.t_k is not None and len(rows):
            system.p.v[rows, :system.dim] = self.sample("velocity", self._at_rows(system), t, ("rows", system.layout))

    def after_density(self, system) -> None:
        """Own BUFFER rows take the number density rho_other / m (pressure_correction = "density")."""
        rows = self._rows
        if self.correction == "density" and self.t_k is not None and len(rows):
            system.d[rows] = self.sample("density", self._at_rows(system), system.t,
                                         ("rows", system.layout)) / system.fluid.mass

    def normals(self, system):
        """pressure_correction = "normal": [capacity, 3], the inward normal of the nearest truncation
        line for BUFFER rows (ghosts included), zero for the others; otherwise None."""
        if self.correction != "normal" or self.t_k is None:
            return None
        p, n = system.p, system.p.n
        if self._normals.shape[0] < p.capacity:
            self._normals = np.zeros((p.capacity, 3))
        out = self._normals
        out[:n] = 0.0
        rows = np.flatnonzero(system.mode[:n] == BUFFER)
        if len(rows):
            out[rows, :system.dim] = self.region.normal(system.physical(rows))
        return out

    def after_drift(self, system) -> None:
        """Flux through the insertion points (the same numbers on every rank), deletion, insertion."""
        system.p.drop_ghosts()
        led, t = self.ledger, system.t
        if len(led.points):
            v = self.sample("velocity", led.points, t, "points")
            rho = self.sample("density", led.points, t, "points") if self.use_density else None
            led.add_flux(v, rho, system.dt, system.dim)
        led.delete(system)
        full = led.due()
        if len(full):
            rho = self.sample("density", led.points, t, "points")[full] if self.use_density else \
                np.full(len(full), led.rho0)
            led.insert(system, full, rho, lambda x: self.sample("velocity", x, t))


# ---------------------------------------------------------------------------- numba: per-step kernels

@njit(cache=True)
def _point_flux(account, v, rho, use_rho, rho0, normals, lengths, dt, dim):
    """Mass flux rho (v . n) l dt at each insertion point, added to its account; returns the fluxes."""
    k = account.shape[0]
    flux = np.empty(k)
    for i in range(k):
        r = rho[i] if use_rho else rho0
        vn = 0.0
        for a in range(dim):
            vn = v[i, a] * normals[i, a] if a == 0 else vn + v[i, a] * normals[i, a]
        flux[i] = r * vn * lengths[i] * dt
        account[i] += flux[i]
    return flux


@njit(cache=True)
def _free_rows(x, origin, types, mode, wlocal, n, dim, banded, band, fa, fs, fv, hole, hc, half, per, length):
    """Own fluid rows in FLUID mode, in increasing order (banded: only those with phi < band)."""
    rows = np.empty(n, np.int64)
    m = 0
    for k in range(n):
        if types[k] != 0 or mode[k] != 0 or wlocal[k] <= 0.5:
            continue
        if banded:
            phi = _phi_faces(x, k, origin, fa, fs, fv)
            if hole:
                phi = min(phi, _phi_hole(x, k, origin, dim, hc, half, per, length))
            if not phi < band:
                continue
        rows[m] = k
        m += 1
    return rows[:m].copy()
