"""Parameters of the MD solver program (validated at case load; no numba here).

LJ units: sigma = epsilon = m = k_B = 1 (time in sqrt(m sigma^2 / epsilon)).
"""
from __future__ import annotations

import math

from dataclasses import dataclass, field
from typing import Literal

from couplet.solvers.common.params import require, require_above, require_at_least, require_box, require_grid
from couplet.solvers.particles.coupling_params import CouplingParams, check_schedule, coupling_ports

HYBRID_DT_MAX = 0.015      # largest stable hybrid step measured, in sigma sqrt(m / epsilon) (unit mass)

WCA_RC = 2.0 ** (1.0 / 6.0)


@dataclass
class Params:
    """A Lennard-Jones fluid (chain_length = 0) or a Kremer-Grest bead-spring melt in a periodic box."""

    box: tuple[float, float, float] = (12.0, 12.0, 12.0)
    rho: float = 0.75                   # number density (beads for a melt)
    T: float = 1.0                      # thermostat temperature kT (and of the initial velocities)
    potential: Literal["lj", "wca"] = "lj"
    rc: float | None = None             # pair cut-off: 2.5 sigma for lj by default; wca is cut at 2^(1/6) sigma
    shift: bool = True                  # shift U(rc) to 0 (wca is always shifted)
    epsilon: float = 1.0
    sigma: float = 1.0
    dt: float = 0.005
    thermostat: Literal["dpd", "langevin", "none"] = "dpd"
    gamma: float = 1.0                  # friction: DPD pair friction or Langevin per-particle friction
    rc_thermostat: float | None = None  # DPD thermostat cut-off (default: rc, but at least 1.5 sigma)
    skin: float = 0.3                   # Verlet-list skin (0: cell search every step)
    chain_length: int = 0               # beads per chain (0: simple fluid from an fcc lattice)
    fene_k: float = 30.0                # Kremer-Grest FENE spring (eps / sigma^2)
    fene_r0: float = 1.5                # FENE maximum extension (sigma)
    pushoff_steps: int = 2000           # soft push-off steps of a melt before WCA is switched on
    sample_every: int = 10              # steps between thermodynamic samples
    blocks: int = 10                    # blocks for the statistical errors
    structure_every: int = 100          # steps between RDF / chain-conformation samples
    rdf_rmax: float = 4.0
    rdf_bins: int = 160
    profile_bins: int = 20              # bins along z of the density / velocity / temperature profiles
    drift_steps: int = 1000             # NVE steps (thermostat off) at the end of production for energy_drift
    snapshot_every: float | None = None  # time between particle snapshots (the final one is always written)
    grid: list[int] | None = None       # processor grid (default: chosen by the engine)
    plots: bool = False                 # PNG figures (matplotlib costs 1-2 s; `couplet report RUN` draws fields.h5)
    # the hybrid mode (coupling.constraint != "none", md/hybrid.py): y bounded by frozen fcc walls at rest
    # (coupling.bottom / top = "wall", wall_thickness thick) or truncation lines, the DPD thermostat
    coupling: CouplingParams = field(default_factory=CouplingParams)
    wall_thickness: float = 3.0         # frozen fcc layer of each wall side (>= the pair reach)
    body_force: float = 0.0             # hybrid mode: force along x on every fluid atom in the coupled run (Poiseuille)
    wall_force_bins: int = 5            # slabs of the adaptive correction within rc of each truncation line

    def __post_init__(self):
        require_box(self.box)
        require_above(self, 0, "rho", "T", "epsilon", "sigma", "dt", "fene_k", "fene_r0")
        require_at_least(self, 0, "gamma", "skin", "pushoff_steps", "drift_steps")
        require_at_least(self, 1, "sample_every", "structure_every", "profile_bins")
        require_at_least(self, 2, "blocks")
        if self.potential == "wca":
            require(self.rc is None or abs(self.rc - WCA_RC * self.sigma) < 1e-9, "rc",
                    f"wca is cut at 2^(1/6) sigma = {WCA_RC * self.sigma:.6g}; leave rc unset, got {self.rc}")
            require(self.shift, "shift", "wca is always shifted (U(rc) = 0); leave shift = true")
        require(self.rc is None or self.rc > 0, "rc", f"must be > 0, got {self.rc}")
        require(self.rc_thermostat is None or self.rc_thermostat > 0, "rc_thermostat",
                f"must be > 0, got {self.rc_thermostat}")
        require(self.chain_length == 0 or self.chain_length >= 2, "chain_length",
                f"must be 0 (simple fluid) or >= 2, got {self.chain_length}")
        reach = max(self.reach, self.fene_r0 if self.chain_length else 0.0)
        require(all(b >= 2 * reach for b in self.box), "box",
                f"every side must be at least {2 * reach:g} (2 x the largest of rc, the thermostat cut-off and"
                f" the bond reach), got {list(self.box)}")
        require(self.n_particles >= 2, "rho", f"rho x volume gives {self.n_particles} particles; need at least 2")
        require(self.rdf_rmax > 0 and self.rdf_bins >= 1, "rdf_rmax", "rdf_rmax > 0 and rdf_bins >= 1 required")
        require(self.snapshot_every is None or self.snapshot_every > 0, "snapshot_every",
                f"must be > 0, got {self.snapshot_every}")
        require_grid(self.grid)
        require(self.body_force == 0.0 or self.coupling.hybrid, "body_force",
                "drives the hybrid mode's channel only (coupling.constraint); the periodic run has none")
        if self.coupling.hybrid:
            c = self.coupling
            require(self.thermostat == "dpd", "thermostat", "the hybrid mode runs with the DPD thermostat (as the"
                    f" Triple-Decker's MD): set thermostat = 'dpd', got {self.thermostat!r}")
            require(self.chain_length == 0, "chain_length", "the hybrid mode couples a simple LJ fluid")
            dt_max = HYBRID_DT_MAX * self.sigma * math.sqrt(1.0 / self.epsilon)
            require(self.dt <= dt_max, "dt", f"the hybrid LJ fluid (walls, lines, DPD thermostat) is stable to dt ="
                    f" {dt_max:.3g} (measured: 0.015 runs, 0.03 blows up; standard 0.005 sigma sqrt(m / epsilon)),"
                    f" got {self.dt}")
            require(self.wall_thickness >= self.reach, "wall_thickness",
                    f"must be >= the pair reach {self.reach:g} (a fluid particle must see a full wall), got"
                    f" {self.wall_thickness}")
            require_at_least(self, 1, "wall_force_bins")
            c.require_region(self.region, self.cutoff)

    @property
    def cutoff(self) -> float:
        """The pair cut-off in use."""
        if self.potential == "wca":
            return WCA_RC * self.sigma
        return 2.5 * self.sigma if self.rc is None else self.rc

    @property
    def thermostat_cutoff(self) -> float:
        """Cut-off of the DPD thermostat: rc_thermostat, else rc but at least 1.5 sigma."""
        return self.rc_thermostat if self.rc_thermostat is not None else max(self.cutoff, 1.5 * self.sigma)

    @property
    def reach(self) -> float:
        """The largest pair distance the run looks at (pair and thermostat cut-offs)."""
        return max(self.cutoff, self.thermostat_cutoff if self.thermostat == "dpd" else 0.0)

    @property
    def region(self) -> tuple[float, float]:
        """The fluid's y range [y_lo, y_hi) in the hybrid mode (a wall_thickness per wall side)."""
        c, w = self.coupling, self.wall_thickness
        return (w if c.bottom == "wall" else 0.0, self.box[1] - (w if c.top == "wall" else 0.0))

    @property
    def volume(self) -> float:
        return self.box[0] * self.box[1] * self.box[2]

    @property
    def n_chains(self) -> int:
        return int(round(self.rho * self.volume / self.chain_length)) if self.chain_length else 0

    @property
    def n_particles(self) -> int:
        if self.chain_length:
            return self.n_chains * self.chain_length
        return int(round(self.rho * self.volume))


SUPPORTS_UNITS = True     # runs in its own units (sigma, tau, m) under [domains.D.units]


def fluid_properties(params: Params) -> dict:
    """The mass density its params give (m = 1; its viscosity is measured, not an input: units.nu)."""
    return {"rho": params.rho}


def ports(params: Params) -> list:
    """The hybrid mode (md/hybrid.py on the engine's particles/hybrid.py) sends cell means of v_x and
    receives each truncated side's target (particles/coupling_params.py); otherwise no interface."""
    return coupling_ports(params.coupling)


def production(p: Params, run, file: str, dt_key: str):
    """The production part of the run, t_equil to t_end: dt kept, rounded to the nearest step."""
    from couplet.interface.errors import ConfigError
    from couplet.solvers.common.schedule import Schedule

    if run.t_end <= run.t_equil:
        raise ConfigError(f"{file}: run.t_end = {run.t_end} must exceed run.t_equil = {run.t_equil}"
                          " (production runs from t_equil to t_end)")
    return Schedule.make(run.t_end - run.t_equil, p.dt, None, fit="nearest", where=file, dt_key=dt_key)


def check(case, domain: str) -> None:
    p = case.domains[domain].params
    if p.coupling.hybrid:       # N_t = dt_comm / dt whole, and the relaxation time within dt_comm
        check_schedule(p.coupling, p.dt, case.run.dt_comm, case.run.t_end, case.file, domain, "hybrid MD")
    else:
        production(p, case.run, case.file, f"domains.{domain}.params.dt")
