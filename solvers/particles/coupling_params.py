"""Parameters and ports of a particle domain's hybrid coupling (DPD and MD; no numba here).

A particle region bounded in y has two sides, each a `wall` (the solver's own wall) or a
`truncation` (the domain ends inside the fluid: specular reflection, the boundary pressure force
and a constraint layer of width `layer` that takes its target from a peer domain). Each truncated
side names the field that feeds its target (`<side>_target`: a continuum's velocity, one component,
or a peer particle domain's pushed cell means, [mean, sem, samples], of which the mean is taken) and,
for the stress constraint (flux), its stress field (`<side>_stress`). A region truncated on both
sides (the Triple-Decker's middle layer) is configuration: bottom = top = "truncation".

Every domain pushes its cell means of v_x over each dt_comm to every field named like `u_particle*`
it sends (a continuum's Dirichlet data, or a peer particle domain's target).
The runtime is solvers/particles/hybrid.py.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from couplet.interface.errors import ConfigError
from couplet.solvers.common.params import require, require_above, require_at_least

SIDES = ("bottom", "top")
SEND_PORT = "u_particle*"
BLOCKS = 10            # blocks of an interval for the standard error of a cell mean


@dataclass
class CouplingParams:
    """The hybrid mode (constraint != "none"): each truncated side's layer [line - layer, line) (top)
    or [line, line + layer) (bottom) is constrained to its target field's velocity (or stress), and
    cell averages of v_x over each dt_comm go to the peers. Case coordinates: y_case = 0 at the
    bottom wall's surface or the bottom truncation line."""

    constraint: Literal["none", "relaxation", "maxwell_buffer", "flux", "least_constraint"] = "none"
    eps: float = 0.02                   # relaxation rate per step (O'Connell & Thompson); 0 < eps <= 1
    layer: float = 1.0                  # width of each constraint layer next to its truncation line
    sublayers: int = 4                  # slabs of a layer, each driven to the target velocity at its centre
    bin: float = 1.0                    # width of the cells whose mean velocity is sent
    t_equil: float = 100.0              # equilibration at rest before the coupled time 0 (the adaptive force iterates)
    target_time: Literal["linear", "hold"] = "linear"   # the peers' data within an interval
    maxwell_reset: Literal["all", "tangential"] = "all"  # maxwell_buffer: reset v (all) or v_x, v_z only
    modes_every: int = 0                # opt-in: sample the transverse modes in the cells every this many steps (0: off)
    modes: list[int] = (1, 2)           # their wave numbers n: k = (0, 0, 2 pi n / L_z)
    modes_lag: float = 10.0             # the longest lag of their ACFs (slab_modes.h5)
    bottom: Literal["wall", "truncation"] = "wall"
    top: Literal["wall", "truncation"] = "truncation"
    top_target: str = "u_continuum"            # the field feeding the top layer's target velocity
    top_stress: str = "tau_continuum"          # the field feeding the top line's shear stress (flux)
    bottom_target: str = "u_continuum_bottom"
    bottom_stress: str = "tau_continuum_bottom"

    def __post_init__(self):
        require(0.0 < self.eps <= 1.0, "eps",
                f"must be in (0, 1] (eps > 1 overshoots the target every step), got {self.eps}")
        require_above(self, 0, "layer", "bin")
        require_at_least(self, 1, "sublayers")
        require_at_least(self, 0, "t_equil")
        require(self.modes_every >= 0, "modes_every", f"must be >= 0 (0: no mode sampling), got {self.modes_every}")
        require(len(self.modes) > 0 and all(int(n) == n and n > 0 for n in self.modes), "modes",
                f"must be positive whole wave numbers, got {list(self.modes)}")
        require_above(self, 0, "modes_lag")
        if self.hybrid:
            require(self.truncated, "top", "the hybrid mode needs at least one side 'truncation' (bottom, top)")
            names = [n for s in self.truncated for n in (self.target_field(s), self.stress_field(s))]
            require(len(set(names)) == len(names), "top_target",
                    f"the target and stress fields of the truncated sides must differ, got {names}")

    @property
    def hybrid(self) -> bool:
        return self.constraint != "none"

    @property
    def truncated(self) -> list[str]:
        """The truncated sides, bottom first."""
        return [s for s in SIDES if getattr(self, s) == "truncation"]

    @property
    def needs_stress(self) -> bool:
        return self.constraint == "flux"

    def target_field(self, side: str) -> str:
        return getattr(self, f"{side}_target")

    def stress_field(self, side: str) -> str:
        return getattr(self, f"{side}_stress")

    def min_region(self, rc: float) -> float:
        """The thinnest particle region this coupling works in: rc (the boundary force's reach) plus
        the constraint layer, per truncated side."""
        return len(self.truncated) * (rc + self.layer)

    def require_region(self, region, rc: float) -> None:
        """The particle region (y_lo, y_hi) at least min_region(rc) thick, else a ValueError on `box`."""
        thick = region[1] - region[0]
        require(thick >= self.min_region(rc), "box",
                f"the particle region ({thick:g} thick: box[1] less a wall_thickness per wall side) must be"
                f" at least rc + coupling.layer = {rc + self.layer:g} per truncated side {self.truncated}"
                f" (the boundary force and the constraint layer)")


def coupling_ports(c: CouplingParams) -> list:
    """The hybrid mode's ports: cell means sent to every `u_particle*` field; per truncated side its
    target velocity (required) and its stress (required for the flux constraint)."""
    from couplet.solvers.common.ports import Port

    if not c.hybrid:
        return []
    means = ("velocity", "velocity", "count")           # how units convert them (solvers/common/units.py)
    out = [Port(SEND_PORT, "send", "cell means of v_x over each dt_comm: [mean, standard error"
                " (-1 for the t = 0 snapshot), samples] at the cell centres", components=3, quantity=means)]
    for side in c.truncated:
        out.append(Port(c.target_field(side), "receive", f"the target velocity at the {side} constraint layer's"
                        " edges: a continuum's u, or a peer particle domain's cell means (the mean taken)",
                        required=True, quantity=means))
        out.append(Port(c.stress_field(side), "receive", f"the shear stress at the {side} truncation line"
                        " (the flux constraint)", required=c.needs_stress, quantity="stress"))
    return out


def check_schedule(c, dt: float, dt_comm: float | None, t_end: float, file="case", domain="dpd",
                   program="hybrid DPD") -> int:
    """N_t = dt_comm / dt, checked: a whole number (>= BLOCKS), dividing t_end, and at least the
    relaxation constraint's relaxation time dt / eps. `c`: the domain's CouplingParams."""
    if dt_comm is None:
        raise ConfigError(f"{file}: run.dt_comm: the {program} mode exchanges every dt_comm; none given")
    n_t = round(dt_comm / dt)
    if n_t < BLOCKS or abs(n_t * dt - dt_comm) > 1e-9 * dt_comm:
        raise ConfigError(f"{file}: run.dt_comm = {dt_comm:g} must be a whole number (>= {BLOCKS}) of"
                          f" {program.split()[-1]} steps dt = {dt:g}")
    windows = t_end / dt_comm
    if abs(windows - round(windows)) > 1e-9 * windows:
        raise ConfigError(f"{file}: run.dt_comm = {dt_comm:g} must divide run.t_end = {t_end:g}")
    if c.constraint == "relaxation" and 1.0 / c.eps > n_t:
        raise ConfigError(f"{file}: domains.{domain}.params.coupling.eps = {c.eps:g}: the relaxation time dt/eps ="
                          f" {dt / c.eps:g} is longer than run.dt_comm = {dt_comm:g}: the layer would never"
                          f" reach its target velocity within an interval; use eps >= {1.0 / n_t:.3g}")
    if c.modes_every > 0:      # the slab modes' ACFs need lags shorter than a tenth of the samples
        samples = round(windows) * n_t // c.modes_every
        lag = round(c.modes_lag / (c.modes_every * dt))
        if lag >= samples // BLOCKS:
            raise ConfigError(f"{file}: domains.{domain}.params.coupling.modes_lag = {c.modes_lag:g}: {lag} sample lags"
                              f" need more than {BLOCKS} x {lag} samples, and run.t_end = {t_end:g} gives {samples}"
                              f" (every {c.modes_every} steps); use modes_lag < "
                              f"{(samples // BLOCKS) * c.modes_every * dt:g} or a longer run")
    return n_t
