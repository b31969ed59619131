"""Parameters of the finite-difference solver program (validated at case load)."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from couplet.solvers.common.params import require, require_above, require_at_least


@dataclass
class ChannelParams:
    """problem = "channel": u_t = nu u_yy + forcing on 0 < y < L from rest (start-up Couette / Poiseuille).
    A wall whose value a peer sends (interface field `u_bottom` / `u_top`) takes it from the interface."""

    ny: int = 32
    L: float = 1.0
    nu: float = 1.0
    u_bottom: float = 0.0
    u_top: float = 1.0
    forcing: float = 0.0
    scheme: Literal["explicit", "implicit", "cn"] = "cn"
    dt: float | None = None            # default: explicit 0.4 h^2/nu; implicit run.dt_comm or t_end/100
    probe: float | None = None         # report u at this height (metric u_probe)
    bottom: Literal["wall", "particles"] = "wall"   # particles: u_bottom from a particle program's cell means
    y0: float = 0.0                    # case coordinate of the grid's y = 0 (bottom = "particles": inside the overlap)
    density: float = 1.0               # mass density: the stress sent to a peer is density nu du/dy
    particle_time: Literal["hold", "linear"] = "hold"   # bottom = "particles": the cell means within an interval
    windows: int = 3                   # bottom = "particles": exchange intervals averaged around each reported time
    times: list[float] = field(default_factory=lambda: [0.02, 0.1])   # ... at t nu / H^2 (H = y0 + L), and steady

    def __post_init__(self):
        require_at_least(self, 2, "ny")
        require_at_least(self, 0, "y0")
        require_above(self, 0, "density")
        require_at_least(self, 1, "windows")
        require(self.L > 0 and self.nu > 0, "nu", f"L and nu must be > 0, got L = {self.L}, nu = {self.nu}")
        require(self.dt is None or self.dt > 0, "dt", f"must be > 0, got {self.dt}")
        if self.scheme == "explicit" and self.dt is not None:
            limit = 0.5 * (self.L / self.ny) ** 2 / self.nu
            require(self.dt <= limit * (1 + 1e-12), "dt", f"{self.dt:g} is above the explicit diffusion limit"
                    f" h^2 / (2 nu) = {limit:.6g} (h = L / ny): the scheme is unstable there; use dt <= {limit:.6g}"
                    " or scheme = 'cn'")
        require(self.probe is None or 0 <= self.probe <= self.L, "probe", f"must lie in [0, L], got {self.probe}")


@dataclass
class CavityParams:
    """problem = "cavity": 2D incompressible Navier-Stokes on [0, L]^2, staggered grid, projection method.
    The lid (top) moves at `lid`; a side listed in `coupled` takes its wall velocity (u, v) from the peer's
    interface field `wall_<side>` instead, every exchange."""

    n: int = 32                        # cells per side
    L: float = 1.0
    nu: float = 0.01                   # Re = lid L / nu
    lid: float = 1.0
    cfl: float = 0.5                   # dt = min(cfl h / U, nu / U^2) with U = max(|lid|, 1)
    dt: float | None = None
    steady_tol: float = 1e-6           # stop early when max |du/dt| < steady_tol (0: never)
    coupled: list[str] = field(default_factory=list)

    def __post_init__(self):
        require_at_least(self, 4, "n")
        require(self.L > 0 and self.nu > 0, "nu", f"L and nu must be > 0, got L = {self.L}, nu = {self.nu}")
        require(0 < self.cfl <= 1, "cfl", f"must be in (0, 1], got {self.cfl}")
        require(self.dt is None or self.dt > 0, "dt", f"must be > 0, got {self.dt}")
        if self.dt is not None:        # explicit advection: CFL dt U / h <= 1 with U = max(|lid|, 1)
            limit = (self.L / self.n) / max(abs(self.lid), 1.0)
            require(self.dt <= limit * (1 + 1e-12), "dt", f"{self.dt:g} is above the advective CFL limit"
                    f" h / U = {limit:.6g} (h = L / n, U = max(|lid|, 1)): the explicit advection is unstable"
                    f" there; use dt <= {0.5 * limit:.6g} (cfl = 0.5)")
        require_at_least(self, 0, "steady_tol")
        sides = ("bottom", "top", "left", "right")
        bad = [s for s in self.coupled if s not in sides]
        require(not bad, "coupled", f"unknown sides {bad}; expected some of {list(sides)}")


SIDES_2D = ("left", "right", "bottom", "top")


@dataclass
class Heat2DParams:
    """problem = "heat2d": u_t = D (u_xx + u_yy) on this domain's rectangle x by y inside [0, Lx] x [0, Ly].

    Reference: u = sin(pi x/Lx) sin(pi y/Ly) exp(-D pi^2 (1/Lx^2 + 1/Ly^2) t), zero on the outer boundary.
    Sides listed in `interface` take their values from the peer every step; the others are Dirichlet 0."""

    Lx: float = 1.0
    Ly: float = 1.0
    x: tuple[float, float] = (0.0, 1.0)
    y: tuple[float, float] = (0.0, 1.0)
    nx: int = 32
    ny: int = 32
    D: float = 1.0
    scheme: Literal["explicit", "implicit"] = "explicit"
    cfl: float = 0.4                     # dt = cfl / (D (1/dx^2 + 1/dy^2)); explicit needs cfl <= 0.5
    interface: list[str] = field(default_factory=list)

    def __post_init__(self):
        require(self.nx >= 2 and self.ny >= 2, "nx", f"nx and ny must be >= 2, got {self.nx}, {self.ny}")
        require_above(self, 0, "D")
        require(self.cfl > 0 and (self.scheme == "implicit" or self.cfl <= 0.5), "cfl",
                f"must be > 0 (and <= 0.5 for the explicit scheme), got {self.cfl}")
        require(0 <= self.x[0] < self.x[1] <= self.Lx + 1e-12, "x", f"must lie in [0, Lx], got {list(self.x)}")
        require(0 <= self.y[0] < self.y[1] <= self.Ly + 1e-12, "y", f"must lie in [0, Ly], got {list(self.y)}")
        bad = [s for s in self.interface if s not in SIDES_2D]
        require(not bad, "interface", f"unknown sides {bad}; expected some of {list(SIDES_2D)}")


@dataclass
class Params:
    """1D heat equation u_t = D u_xx on this domain's part [x[0], x[1]] of [0, L].

    Physical boundaries (x = 0, L) hold the analytic Dirichlet value 0; a side
    marked "interface" takes its value from the peer domain every exchange.
    """

    problem: Literal["heat1d", "heat2d", "channel", "cavity"] = "heat1d"
    D: float = 1.0                      # diffusivity
    L: float = 1.0                      # the whole interval [0, L] (for the analytic solution and the reference)
    x: tuple[float, float] = (0.0, 1.0)  # this domain's extent
    nx: int = 64                        # cells on this domain
    left_bc: Literal["dirichlet", "interface"] = "dirichlet"
    right_bc: Literal["dirichlet", "interface"] = "dirichlet"
    scheme: Literal["explicit", "implicit"] = "explicit"
    cfl: float = 0.4                    # dt = cfl dx^2 / D (explicit stability needs cfl <= 0.5)
    dt: float | None = None             # overrides cfl when given
    channel: ChannelParams = field(default_factory=ChannelParams)   # problem = "channel"
    cavity: CavityParams = field(default_factory=CavityParams)      # problem = "cavity"
    heat2d: Heat2DParams = field(default_factory=Heat2DParams)      # problem = "heat2d"

    def __post_init__(self):
        require_above(self, 0, "D", "L")
        require(0.0 <= self.x[0] < self.x[1] <= self.L + 1e-12, "x",
                f"must satisfy 0 <= x[0] < x[1] <= L = {self.L}, got {list(self.x)}")
        require_at_least(self, 2, "nx")
        require_above(self, 0, "cfl")
        require(self.scheme == "implicit" or self.cfl <= 0.5, "cfl",
                f"explicit diffusion is unstable for cfl > 0.5, got {self.cfl}")
        require(self.dt is None or self.dt > 0, "dt", f"must be > 0, got {self.dt}")
        if self.scheme == "explicit" and self.dt is not None:
            limit = 0.5 * self.dx ** 2 / self.D
            require(self.dt <= limit * (1 + 1e-12), "dt", f"{self.dt:g} is above the explicit diffusion limit"
                    f" dx^2 / (2 D) = {limit:.6g}: the scheme is unstable there; use dt <= {0.8 * limit:.6g}"
                    " (cfl = 0.4) or scheme = 'implicit'")

    @property
    def dx(self) -> float:
        return (self.x[1] - self.x[0]) / self.nx


SUPPORTS_UNITS = True     # runs in its own units under [domains.D.units] where its ports have quantities


def fluid_properties(params: Params) -> dict:
    """The kinematic viscosity and mass density of the flow problems, in the domain's units."""
    if params.problem == "channel":
        return {"nu": params.channel.nu, "rho": params.channel.density}
    if params.problem == "cavity":
        return {"nu": params.cavity.nu}
    return {}


PARTICLE_PORT = "u_particle*"     # a hybrid channel's bottom data (particles/coupling_params.py)


def ports(params: Params) -> list:
    """What each problem sends and receives (the sides that take a peer's values follow the params)."""
    from couplet.solvers.common.ports import Port

    if params.problem == "channel":
        if params.channel.bottom == "particles":     # the continuum part of a hybrid case (particle_channel.py)
            return [Port("u_continuum", "send", "u at the grid points (the particle region's constraint data)",
                         quantity="velocity"),
                    Port("tau_continuum", "send", "shear stress density nu du/dy at the grid points",
                         quantity="stress"),
                    Port(PARTICLE_PORT, "receive", "the particle program's cell means of v_x: [mean, standard"
                         " error (-1: none, the t = 0 snapshot), samples] per cell", components=3, required=True,
                         quantity=("velocity", "velocity", "count"))]
        from couplet.solvers.common.channel import channel_ports

        return channel_ports()
    if params.problem == "cavity":
        c = params.cavity
        return [Port("velocity", "send", "(u, v) at the cell centres", components=2, quantity="velocity")] + [
            Port(f"wall_{side}", "receive", f"(u, v) on the {side} wall at its normal- then tangential-value"
                 " points (MACGrid.wall_points), each exchange", components=2, required=True, quantity="velocity")
            for side in c.coupled]
    # u_<side> names the side it feeds: a domain whose right side is an interface receives u_right and
    # sends u_left (for its peer's left side); a plain "u" serves either way. Exact names, no pattern:
    # a misspelled field is refused at load.
    sides = heat_sides(params)
    out = [Port("u", "send", "u at the interior nodes")]
    out += [Port(f"u_{OPPOSITE[s]}", "send", f"u at the interior nodes, for the peer's {OPPOSITE[s]} side")
            for s in sides]
    if sides:
        out.append(Port("u", "receive", f"u of the peer's interior nodes; feeds the interface side (of {sides})"
                                        " its points cover"))
        out += [Port(f"u_{s}", "receive", f"u of the peer's interior nodes for the {s} side") for s in sides]
    return out


OPPOSITE = {"left": "right", "right": "left", "bottom": "top", "top": "bottom"}


def heat_sides(params: Params) -> list[str]:
    """The sides of a heat1d / heat2d domain that take their values from a peer."""
    if params.problem == "heat2d":
        return list(params.heat2d.interface)
    return [s for s, bc in (("left", params.left_bc), ("right", params.right_bc)) if bc == "interface"]


def heat1d_schedule(p: Params, run, file: str, dt_key: str):
    """dt = params.dt, else cfl dx^2 / D, shrunk so that dt_comm (else t_end) is whole steps."""
    from couplet.solvers.common.schedule import Schedule

    dt = p.dt if p.dt is not None else p.cfl * p.dx**2 / p.D
    return Schedule.make(run.t_end, dt, run.dt_comm, fit="window", where=file, dt_key=dt_key)


def heat2d_schedule(h: Params, run, file: str, dt_key: str):
    """dt = cfl / (D (1/dx^2 + 1/dy^2)) of the heat2d table, shrunk to divide t_end (no dt_comm)."""
    from couplet.solvers.common.schedule import Schedule

    h = h.heat2d if isinstance(h, Params) else h
    dx, dy = (h.x[1] - h.x[0]) / h.nx, (h.y[1] - h.y[0]) / h.ny
    return Schedule.make(run.t_end, h.cfl / (h.D * (1 / dx**2 + 1 / dy**2)), None, fit="end",
                         where=file, dt_key=dt_key)


def channel_schedule(c: ChannelParams, run, file: str, dt_key: str):
    """dt = channel.dt, else 0.4 h^2 / nu (explicit) or run.dt_comm or t_end / 100; shrunk to divide
    dt_comm when there is one, else it must divide t_end."""
    from couplet.solvers.common.schedule import Schedule

    dt = c.dt or (0.4 * (c.L / c.ny) ** 2 / c.nu if c.scheme == "explicit" else (run.dt_comm or run.t_end / 100))
    return Schedule.make(run.t_end, dt, run.dt_comm, fit="window" if run.dt_comm is not None else "given",
                         where=file, dt_key=dt_key)


def cavity_schedule(c: CavityParams, run, file: str, dt_key: str):
    """dt = cavity.dt, else min(cfl h / U, nu / U^2); shrunk to divide dt_comm when there is one,
    else the run ends at the first step at or after t_end."""
    from couplet.solvers.common.schedule import Schedule

    U = max(abs(c.lid), 1.0)
    dt = c.dt or min(c.cfl * (c.L / c.n) / U, c.nu / U**2)
    return Schedule.make(run.t_end, dt, run.dt_comm, fit="window" if run.dt_comm is not None else "at_least",
                         where=file, dt_key=dt_key)


def check(case, domain: str) -> None:
    """What the program would refuse after launch, at load: rank counts, schedules, dims (an explicit dt
    above the stability limit is refused by the Params themselves)."""
    from couplet.interface.errors import ConfigError

    dom = case.domains[domain]
    p, where = dom.params, f"{case.file}: domains.{domain}"
    if p.problem in ("heat1d", "heat2d") and dom.ranks != 1:
        raise ConfigError(f"{where}.ranks: the {p.problem} FDM solver runs on 1 rank, got {dom.ranks}")
    if p.problem in ("heat1d", "heat2d"):
        fed = [f for iface in case.interfaces.values() if domain in iface.domains
               for f, cfg in iface.fields.items() if cfg.source != domain]
        sides = heat_sides(p)
        if len(fed) < len(sides):
            raise ConfigError(f"{where}.params: the interface sides {sides} take their values from a peer, but"
                              f" {len(fed)} interface field(s) feed this domain ({fed}); add a field"
                              f" u_<side> with from = the peer for each side")
    if p.problem == "heat1d":
        heat1d_schedule(p, case.run, case.file, f"domains.{domain}.params.dt")
        if case.run.dt_comm_tol is not None:      # the adaptive interval: the peers' latest data, extrapolated
            for name, iface in case.interfaces.items():
                for fname, fc in iface.fields.items():
                    if domain in iface.domains and fc.source != domain and not fc.temporal.lagged:
                        raise ConfigError(f"{case.file}: interfaces.{name}.fields.{fname}.temporal: run.dt_comm_tol"
                                          f" (an adaptive interval) needs a sampler that reads the peer's latest"
                                          f" data (kind = \"extrapolate\" or \"hold\"), got {fc.temporal!r}")
    elif p.problem == "heat2d":
        if case.run.dt_comm is not None:
            raise ConfigError(f"{case.file}: run.dt_comm: heat2d exchanges every step; remove run.dt_comm")
        heat2d_schedule(p, case.run, case.file, f"domains.{domain}.params.heat2d.cfl")
    elif p.problem == "channel":
        if p.channel.bottom != "particles":    # particle_channel.py keeps its own schedule
            channel_schedule(p.channel, case.run, case.file, f"domains.{domain}.params.channel.dt")
    else:
        cavity_schedule(p.cavity, case.run, case.file, f"domains.{domain}.params.cavity.dt")
        for name, iface in case.interfaces.items():
            if domain in iface.domains and iface.dim != 2:
                raise ConfigError(f"{case.file}: interfaces.{name}.dim: the cavity couples in 2D, got {iface.dim}")
