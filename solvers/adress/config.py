"""Parameters of the AdResS solver program (validated at case load; no numba here).

LJ units (sigma = epsilon = m = k_B = 1). A tetrahedral liquid (Praprotnik, Delle Site & Kremer,
J. Chem. Phys. 123, 224106, 2005; the ESPResSo++ AdResS example): 4-atom molecules, WCA between
atoms of different molecules, FENE + WCA on the 6 bonds of a molecule, and one CG bead per
molecule at its centre of mass with a tabulated pair potential (`cg_table`, e.g. from iterative
Boltzmann inversion, ibi.py) or else a Morse potential cut at its minimum. The atomistic slab
|x - xc| < d_at is flanked by hybrid ramps of width d_hy; the rest of the periodic box is CG
(d_at >= box[0]/2: all atomistic, the full-MD reference at the same size).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from couplet.interface.errors import ConfigError
from couplet.solvers.common.params import require, require_above, require_at_least, require_box

WCA_RC = 2.0 ** (1.0 / 6.0)


@dataclass
class Params:
    box: tuple[float, float, float] = (30.0, 10.0, 10.0)
    rho: float = 0.1                      # molecule number density (atoms: 4 rho)
    T: float = 1.0                        # kT of the thermostat and of the initial velocities
    form: Literal["product", "symmetric"] = "symmetric"   # lambda = w_a w_b (force AdResS) or (w_a + w_b)/2 (H-AdResS)
    thermostat: Literal["langevin", "none"] = "none"      # production; equilibration is always Langevin
    gamma: float = 0.5                    # Langevin friction (ESPResSo++ example: 0.5)
    dt: float = 0.004
    xc: float | None = None               # centre of the atomistic slab along x (default: box centre)
    d_at: float = 5.0                     # half-width of the atomistic slab
    d_hy: float = 5.0                     # width of each hybrid ramp
    bond: float = 0.97                    # initial bond length of the tetrahedra
    fene_k: float = 30.0
    fene_r0: float = 1.5
    cg_epsilon: float = 0.105             # Morse CG potential (ESPResSo++ example values)
    cg_alpha: float = 2.4
    cg_rmin: float = 2.31                 # also its cut-off
    cg_table: str = ""                    # a tabulated CG potential (columns r U F, cgtable.CGTable) beside
                                          # case.toml, used instead of the Morse potential when set
    bin_width: float = 2.0                # density / temperature profile bins along x
    sample_every: int = 10                # steps between profile and energy samples
    tf_table: str = ""                    # initial F_th (columns s F_th Phi) beside case.toml, e.g. a converged one
    fec: bool = False                     # H-AdResS: one free-energy-compensation run before the TF iterations
    tf_iterations: int = 0                # thermodynamic-force iterations before production (0: plain)
    tf_time: float = 20.0                 # simulated time per iteration (density measured over it)
    tf_prefactor: float = 5.0             # 1 / (rho0^2 kappa_T) for the number density (ideal gas: kT / rho0 = 10)
    tf_smooth: float = 1.0                # Gaussian smoothing length of the density profile
    tf_pad: float = 1.0                   # F_th acts on |x - xc| in [d_at - pad, d_at + d_hy + pad]
    kT_limit: float = 0.25                # production stops when a bin's kT (last 50 samples) is off T by more
    plots: bool = True

    def __post_init__(self):
        require_box(self.box)
        require_above(self, 0, "rho", "T")
        require(self.gamma > 0, "gamma", f"must be > 0 (equilibration is Langevin), got {self.gamma}")
        require_above(self, 0, "dt")
        require_at_least(self, 0, "d_at")
        require(self.d_hy > 0, "d_hy", f"must be > 0 (w' is continuous only with a ramp), got {self.d_hy}")
        require(2 * (self.d_at + self.d_hy) < self.box[0] or self.all_atomistic, "d_hy",
                f"the atomistic slab and its ramps (2 (d_at + d_hy) = {2 * (self.d_at + self.d_hy):g}) must leave"
                f" a CG region inside box[0] = {self.box[0]:g} (or d_at >= box[0] / 2: all atomistic, the full-MD"
                " reference)")
        require(self.xc is None or 0 <= self.xc < self.box[0], "xc", f"must lie in [0, box[0]), got {self.xc}")
        require(0.7 < self.bond < self.fene_r0, "bond", f"must lie in (0.7, fene_r0), got {self.bond}")
        require(self.fene_k > 0 and self.fene_r0 > 0, "fene_k", "fene_k and fene_r0 must be > 0")
        require(self.cg_epsilon >= 0 and self.cg_alpha > 0 and self.cg_rmin > 0, "cg_epsilon",
                "cg_epsilon >= 0, cg_alpha > 0 and cg_rmin > 0 required")
        require(all(b >= 3 * self.cg_rmin for b in self.box), "box",
                f"every side must be at least 3 cg_rmin = {3 * self.cg_rmin:g}, got {list(self.box)}")
        require(self.n_molecules >= 2, "rho", f"rho x volume gives {self.n_molecules} molecules; need at least 2")
        require(0 < self.bin_width <= self.box[0] / 2, "bin_width", f"must be in (0, box[0]/2], got {self.bin_width}")
        require_at_least(self, 1, "sample_every")
        require(self.kT_limit > 0, "kT_limit", f"must be > 0 (relative), got {self.kT_limit}")
        require(not (self.form == "product" and self.thermostat == "none"), "thermostat",
                "force AdResS (form = 'product') has no Hamiltonian: it heats without a thermostat; set"
                " thermostat = 'langevin'")
        require(not (self.fec and self.form != "symmetric"), "fec",
                "the free-energy compensation is for H-AdResS (form = 'symmetric'), got form = 'product'")
        require_at_least(self, 0, "tf_iterations")
        require_above(self, 0, "tf_time", "tf_prefactor")
        require(self.tf_smooth >= 0 and self.tf_pad >= 0, "tf_smooth", "tf_smooth and tf_pad must be >= 0")

    @property
    def n_molecules(self) -> int:
        return int(round(self.rho * self.box[0] * self.box[1] * self.box[2]))

    @property
    def all_atomistic(self) -> bool:
        """d_at covers the box: every molecule atomistic (w = 1), the full-MD reference run."""
        return self.d_at >= 0.5 * self.box[0]

    @property
    def centre(self) -> float:
        return 0.5 * self.box[0] if self.xc is None else self.xc


def ports(params) -> list:
    """AdResS couples resolutions inside one box: no interface fields."""
    return []


def cg_potential(p: Params, case_dir, where: str):
    """The CG pair potential of p (a cgtable.CGTable): the file params.cg_table beside case.toml, or
    the Morse potential; a missing or malformed table, or one too long for the box, is a ConfigError."""
    from pathlib import Path

    from .cgtable import CGTable

    if not p.cg_table:
        return CGTable.from_morse(p.cg_epsilon, p.cg_alpha, p.cg_rmin)
    try:
        table = CGTable.load(Path(case_dir) / p.cg_table)
    except (OSError, ValueError) as e:
        raise ConfigError(f"{where}: params.cg_table = {p.cg_table!r}: {e}") from None
    if min(p.box) < 3 * table.rc:
        raise ConfigError(f"{where}: params.cg_table = {p.cg_table!r} has cut-off {table.rc:g}: every side of"
                          f" params.box {list(p.box)} must be at least 3 times it")
    return table


def thermoforce_table(p: Params, case_dir, where: str):
    """The initial thermodynamic force params.tf_table (a thermoforce.ThermoForce) beside case.toml."""
    from pathlib import Path

    from .thermoforce import ThermoForce

    try:
        return ThermoForce.load(Path(case_dir) / p.tf_table, p.d_at - p.tf_pad, p.d_at + p.d_hy + p.tf_pad,
                                taper=p.tf_pad)
    except (OSError, ValueError) as e:
        raise ConfigError(f"{where}: params.tf_table = {p.tf_table!r}: {e}") from None


def check(case, domain: str) -> None:
    """`couplet check`: the run window and the table files of the domain."""
    p = case.domains[domain].params
    if case.run.t_end <= case.run.t_equil:
        raise ConfigError(f"{case.file}: run.t_end = {case.run.t_end} must exceed run.t_equil = {case.run.t_equil}")
    cg_potential(p, case.dir, str(case.file))
    if p.tf_table:
        thermoforce_table(p, case.dir, str(case.file))
