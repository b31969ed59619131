"""Parameters of the DPD solver program (validated at case load; no numba here).

Reduced DPD units: rc = m = kT = 1 in the standard fluid (every value here may differ).
The TOML key of `lambda_` is `lambda` (couplet.solvers.common.params maps a trailing underscore).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from couplet.solvers.common.params import require, require_above, require_at_least, require_box, require_grid
from couplet.solvers.particles.coupling_params import CouplingParams, check_schedule, coupling_ports


@dataclass
class Params:
    """A DPD fluid in a box, periodic or between walls, optionally sheared or driven."""

    box: tuple[float, float, float] = (10.0, 10.0, 10.0)
    rho: float = 3.0                    # number density (fluid region)
    a: float = 25.0                     # conservative repulsion a_ij between fluid particles
    gamma: float = 4.5                  # dissipation; sigma^2 = 2 gamma kT
    kT: float = 1.0
    rc: float = 1.0
    mass: float = 1.0
    dt: float = 0.04
    integrator: Literal["vv", "shardlow"] = "vv"
    lambda_: float = 0.5                # Groot-Warren lambda (0.5: plain velocity-Verlet)
    exponent: float = 1.0               # p of the weight w_R = (1 - r/rc)^p, w_D = w_R^2
    species: list[float] = (1.0,)       # number fractions of fluid species (types 0..n-1)
    a_matrix: list[list[float]] | None = None     # per-species a_ij (default: a everywhere)
    gamma_matrix: list[list[float]] | None = None  # per-species gamma_ij (default: gamma everywhere)
    grid: list[int] | None = None       # processor grid [px, py, pz] (default: chosen)
    shear_rate: float | None = None     # Lees-Edwards shear (flow x, gradient y); None: off
    body_force: float = 0.0             # force along x on every fluid particle
    body_force_profile: Literal["uniform", "reverse"] = "uniform"   # reverse: +g for y < Ly/2, -g above
    walls: bool = False                 # frozen-particle walls at y = 0 and y = Ly (y not periodic)
    wall_thickness: float = 1.0         # frozen layer on each side (>= rc)
    wall_velocity: tuple[float, float] = (0.0, 0.0)   # x velocity of the bottom and top walls
    wall_reflection: Literal["bounce-back", "specular"] = "bounce-back"
    a_wall: float | None = None         # wall-fluid repulsion (default: a)
    gamma_wall: float | None = None     # wall-fluid dissipation (default: gamma)
    wall_force: Literal["adaptive", "none"] = "adaptive"
    wall_force_bins: int = 5            # slabs of the adaptive force within rc of each wall
    wall_tolerance: float = 0.02        # the adaptive force is converged when the density is this flat
    sample_every: int = 10              # steps between thermodynamic samples
    blocks: int = 10                    # blocks for the statistical errors
    profile_bins: int = 20              # bins along y of the profiles in fields.h5
    rdf_samples: int = 4                # configurations averaged into the radial distribution function
    rdf_rmax: float = 3.0
    rdf_bins: int = 120
    modes_every: int = 0                # steps between Fourier-mode samples for the fluctuation ACFs (0: off)
    modes_k: list[list[int]] = ((1, 0, 0), (2, 0, 0))   # wave numbers n: k = 2 pi (n_x/L_x, n_y/L_y, n_z/L_z)
    modes_max_lag: float = 30.0         # longest lag of the ACFs (time units)
    modes_nu_ref: float | None = None   # reference nu and c_T drawn (dashed) in modes.png
    modes_c_ref: float | None = None
    modes_gamma_ref: float | None = None   # with modes_c_ref: Gamma_T of the sheared C_L theory (Lees-Edwards)
    snapshot_every: float | None = None  # time between particle snapshots (the final one is always written)
    checkpoint_every: float | None = None  # time between checkpoints (RUN_DIR/DOMAIN/checkpoint.h5)
    restart: str | None = None          # continue from this checkpoint file
    plots: bool = False                 # PNG figures (matplotlib costs 1-2 s; `couplet report RUN` draws fields.h5)
    coupling: CouplingParams = field(default_factory=CouplingParams)   # hybrid particle-continuum mode

    def __post_init__(self):
        require_box(self.box)
        require_above(self, 0, "rc", "rho", "kT", "mass", "dt", "exponent", "wall_tolerance", "modes_max_lag")
        require_at_least(self, 0, "gamma", "rdf_samples")
        require_at_least(self, 1, "wall_force_bins", "sample_every", "profile_bins")
        require_at_least(self, 2, "blocks")
        require(all(b >= 2 * self.rc for b in self.box), "box",
                f"every side must be at least 2 rc = {2 * self.rc:g}, got {list(self.box)}")
        require(0.0 <= self.lambda_ <= 1.0, "lambda", f"must be in [0, 1], got {self.lambda_}")
        require(len(self.species) >= 1 and all(s >= 0 for s in self.species) and sum(self.species) > 0,
                "species", f"must be non-negative fractions, got {list(self.species)}")
        ns = len(self.species)
        for key in ("a_matrix", "gamma_matrix"):
            m = getattr(self, key)
            if m is None:
                continue
            ok = len(m) == ns and all(len(r) == ns for r in m)
            require(ok, key, f"must be {ns} x {ns} (one row per species), got {m}")
            require(all(m[i][j] == m[j][i] for i in range(ns) for j in range(ns)), key, "must be symmetric")
            require(key != "gamma_matrix" or all(v >= 0 for r in m for v in r), key, "must be >= 0")
        require_grid(self.grid)
        require(not (self.walls and self.shear_rate is not None), "shear_rate",
                "Lees-Edwards shear and walls exclude each other (walls shear by wall_velocity)")
        require(not self.walls or self.wall_thickness >= self.rc, "wall_thickness",
                f"must be >= rc = {self.rc:g}, got {self.wall_thickness}")
        require(not self.walls or self.hybrid or self.box[1] - 2 * self.wall_thickness >= 2 * self.rc, "box",
                f"the channel between the walls (box[1] - 2 wall_thickness) must be at least 2 rc, got {self.box}")
        require(self.gamma_wall is None or self.gamma_wall >= 0, "gamma_wall", f"must be >= 0, got {self.gamma_wall}")
        require(self.rdf_rmax > 0 and self.rdf_bins >= 1, "rdf_rmax", "rdf_rmax > 0 and rdf_bins >= 1 required")
        require(self.modes_every >= 0, "modes_every", f"must be >= 0 (0: off), got {self.modes_every}")
        require(all(len(n) == 3 and any(n) and all(float(c).is_integer() for c in n) for n in self.modes_k),
                "modes_k", f"must be non-zero integer triples (n_x, n_y, n_z), got {list(self.modes_k)}")
        require(not self.modes_every or not self.walls, "modes_every",
                "Fourier modes need a periodic box (walls are on); set modes_every = 0")
        if self.modes_every and self.shear_rate:
            period = self.box[0] / (abs(self.shear_rate) * self.box[1]) / (self.modes_every * self.dt)
            require(abs(period - round(period)) < 1e-6 * period and round(period) >= 1, "modes_every",
                    f"under Lees-Edwards the ACF origins come every L_x / (gdot L_y) = "
                    f"{self.box[0] / (abs(self.shear_rate) * self.box[1]):g}: it must be a whole number of"
                    f" sampling intervals modes_every * dt = {self.modes_every * self.dt:g}")
        require(not (self.modes_every and self.shear_rate is not None and self.restart), "restart",
                "the Lees-Edwards mode ACFs (modes_every) are not kept in checkpoints: set modes_every = 0 to restart")
        require(not self.modes_every or self.shear_rate is None or self.modes_nu_ref is not None, "modes_nu_ref",
                "under Lees-Edwards the ACFs are compared with exp(-nu alpha): give the reference nu")
        require(self.snapshot_every is None or self.snapshot_every > 0, "snapshot_every",
                f"must be > 0, got {self.snapshot_every}")
        require(self.checkpoint_every is None or self.checkpoint_every > 0, "checkpoint_every",
                f"must be > 0, got {self.checkpoint_every}")
        if self.hybrid:
            c = self.coupling
            require(self.walls, "walls", "the hybrid mode (coupling.constraint) needs walls = true (y bounded by"
                    " walls or truncation lines)")
            c.require_region(self.region, self.rc)

    @property
    def hybrid(self) -> bool:
        return self.coupling.constraint != "none"

    @property
    def region(self) -> tuple[float, float]:
        """The fluid's y range [y_lo, y_hi) in the hybrid mode: a frozen wall of wall_thickness on each
        wall side, the box's end on each truncated side."""
        c, w = self.coupling, self.wall_thickness
        return (w if c.bottom == "wall" else 0.0, self.box[1] - (w if c.top == "wall" else 0.0))

    @property
    def dt_safe(self) -> float:
        """The longest step that keeps velocity-Verlet DPD within a few per cent of its kT.

        The standard fluid (a = 25, gamma = 4.5, rc = m = kT = 1) runs 2.8% hot at dt = 0.04
        (Groot & Warren 1997; LAMMPS gives kT = 1.028); the error grows with (omega dt)^2 of the
        pair stiffness omega = sqrt(2 a / (m rc)), with gamma dt / m, and with the thermal step
        sqrt(kT / m) dt / rc, so each is held at its value in the standard fluid at dt = 0.04."""
        a = max([abs(self.a), abs(self.a_wall or 0.0)] + [abs(v) for r in (self.a_matrix or []) for v in r])
        g = max([self.gamma, self.gamma_wall or 0.0] + [v for r in (self.gamma_matrix or []) for v in r])
        limits = [0.04 * self.rc * np.sqrt(self.mass / self.kT)]
        if a > 0:
            limits.append(0.04 * np.sqrt(25.0 * self.mass * self.rc / a))
        if g > 0:
            limits.append(0.04 * 4.5 * self.mass / g)
        return float(min(limits))

    @property
    def n_species(self) -> int:
        return len(self.species)

    @property
    def periodic(self) -> tuple[bool, bool, bool]:
        return (True, not self.walls, True)


def ports(params: Params) -> list:
    """The hybrid mode (solvers/dpd/hybrid.py on the engine's particles/hybrid.py) sends cell means of
    v_x and receives each truncated side's target (particles/coupling_params.py); otherwise no interface."""
    return coupling_ports(params.coupling)


SUPPORTS_UNITS = True     # runs in its own units under [domains.D.units] (solvers/common/units.py)


def fluid_properties(params: Params) -> dict:
    """The mass density its params give (its viscosity is measured, not an input: units.nu)."""
    return {"rho": params.rho * params.mass}


def schedule(p: Params, run, file: str, dt_key: str = "domains.DOMAIN.params.dt"):
    """dt kept; t_end rounded to the nearest step (at least one)."""
    from couplet.solvers.common.schedule import Schedule

    return Schedule.make(run.t_end, p.dt, None, fit="nearest", where=file, dt_key=dt_key)


def check(case, domain: str) -> None:
    """At load: at least one step, and the Shardlow splitting only where it runs (one rank, no shear)."""
    from couplet.interface.errors import ConfigError

    dom = case.domains[domain]
    p = dom.params
    schedule(p, case.run, case.file, f"domains.{domain}.params.dt")
    if p.hybrid:               # N_t = dt_comm / dt whole, and the relaxation time within dt_comm
        check_schedule(p.coupling, p.dt, case.run.dt_comm, case.run.t_end, case.file, domain)
    if p.integrator == "shardlow" and (dom.ranks > 1 or p.shear_rate is not None):
        raise ConfigError(f"{case.file}: domains.{domain}.params.integrator: 'shardlow' sweeps the pairs in sequence"
                          f" and runs on one rank without Lees-Edwards images (got {dom.ranks} ranks, shear_rate"
                          f" {p.shear_rate}); use integrator = 'vv' or ranks = 1")
