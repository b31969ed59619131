"""Parameters of the FEM solver program (validated at case load; errors name the file and key).

One program serves a single domain (role "none") and every sub-domain role of the classical domain
decomposition cases: "dirichlet" / "neumann" (partitioned heat, Dirichlet-Neumann), "schwarz"
(overlapping Schwarz; the mesh then describes the whole rectangle) and "robin" (Robin-Robin).
Data are expressions of x, y, t and the constants in `problem` (e.g. "1 + x**2 + alpha*y**2 + beta*t").
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from couplet.solvers.common.params import require, require_above, require_at_least

from .expr import Expression, ExpressionError
from .mesh import BOUNDARIES


@dataclass
class MeshParams:
    kind: Literal["line", "tri", "quad"] = "tri"
    x: tuple[float, float] = (0.0, 1.0)
    y: tuple[float, float] = (0.0, 1.0)
    nx: int = 8                          # cells along x
    ny: int = 8                          # cells along y (2D)
    refine: int = 0                      # uniform refinements: nx, ny times 2**refine (mesh sweeps)

    def __post_init__(self):
        require_at_least(self, 0, "refine")
        # applied here once, so the resolved config records the cells actually used
        self.nx, self.ny, self.refine = self.nx * 2**self.refine, self.ny * 2**self.refine, 0
        require(self.x[1] > self.x[0], "x", f"must satisfy x[0] < x[1], got {list(self.x)}")
        require(self.y[1] > self.y[0], "y", f"must satisfy y[0] < y[1], got {list(self.y)}")
        require_at_least(self, 1, "nx", "ny")


@dataclass
class BoundaryParams:
    kind: Literal["dirichlet", "neumann", "robin", "interface"] = "dirichlet"
    value: str | float = "exact"         # g: u = g, kappa du/dn = g or kappa du/dn + a u = g; "exact" (dirichlet)
    coefficient: float = 0.0             # a of a robin condition

    def __post_init__(self):
        require(self.kind == "dirichlet" or self.value != "exact" or self.kind == "interface", "value",
                f"a {self.kind} boundary needs an expression for its flux data g (\"exact\" only means the exact"
                " solution on dirichlet boundaries)")
        require(self.kind != "robin" or self.coefficient >= 0, "coefficient", f"must be >= 0, got {self.coefficient}")


@dataclass
class TimeParams:
    scheme: Literal["euler", "cn"] = "euler"     # implicit Euler or Crank-Nicolson
    dt: float | None = None                      # default: run.dt_comm, else t_end / 10

    def __post_init__(self):
        require(self.dt is None or self.dt > 0, "dt", f"must be > 0, got {self.dt}")


@dataclass
class CouplingParams:
    role: Literal["none", "dirichlet", "neumann", "schwarz", "robin"] = "none"
    interface: str | None = None                 # the case interface (default: this domain's only one)
    side: Literal["left", "right"] = "left"      # schwarz / robin: which sub-domain this is (left = 1)
    method: Literal["multiplicative", "additive"] = "multiplicative"   # schwarz, robin
    overlap: float = 0.25                        # schwarz: overlap width (a multiple of the cell width)
    split: float | None = None                   # schwarz, robin: x of the split / centre of the overlap
                                                 # (default: mid-point); the mesh is the whole rectangle
    gamma1: float = 1.0                          # robin: coefficients of the transmission conditions
    gamma2: float = 1.0
    acceleration: Literal["fixed", "aitken", "iqn-ils"] = "iqn-ils"   # dirichlet-neumann
    relaxation: float = 0.5                      # fixed relaxation factor / Aitken's first factor
    reuse: int = 8                               # IQN-ILS: past windows kept
    tolerance: float = 1e-10                     # relative convergence tolerance
    max_iterations: int = 100

    def __post_init__(self):
        require_at_least(self, 0, "overlap", "gamma1", "gamma2")
        require(0 < self.relaxation <= 1, "relaxation", f"must be in (0, 1], got {self.relaxation}")
        require_at_least(self, 0, "reuse")
        require(0 < self.tolerance < 1, "tolerance", f"must be in (0, 1), got {self.tolerance}")
        require_at_least(self, 1, "max_iterations")


@dataclass
class Params:
    """-div(kappa grad u) = f (poisson) or u_t - div(kappa grad u) = f (heat) on a line or rectangle."""

    equation: Literal["poisson", "heat"] = "poisson"
    order: int = 1                               # 1: P1/Q1, 2: P2/Q2
    kappa: float = 1.0
    mesh: MeshParams = field(default_factory=MeshParams)
    boundary: dict[str, BoundaryParams] = field(default_factory=dict)   # by name: left right bottom top
    source: str | float = 0.0                    # f
    exact: str | None = None                     # exact solution, for errors and "exact" boundary data
    initial: str | float = "exact"               # heat: u(x, 0)
    problem: dict[str, float] = field(default_factory=dict)   # named constants of the expressions
    time: TimeParams = field(default_factory=TimeParams)
    coupling: CouplingParams = field(default_factory=CouplingParams)

    def __post_init__(self):
        require(self.order in (1, 2) and not isinstance(self.order, bool), "order",
                f"must be 1 or 2, got {self.order!r}")
        require_above(self, 0, "kappa")
        names = BOUNDARIES[self.mesh.kind]
        from .expr import _hint
        for name in self.boundary:
            require(name in names, "boundary", f"unknown boundary {name!r}{_hint(name, names)};"
                    f" a {self.mesh.kind} mesh has {list(names)}")
        for name in names:   # unnamed boundaries: u = exact (or 0 without an exact solution)
            if name not in self.boundary:
                self.boundary[name] = BoundaryParams("dirichlet", "exact" if self.exact is not None else 0.0)
        used: set[str] = set()
        for key, text in self.expressions().items():
            try:
                used |= Expression(text, self.problem).names
            except ExpressionError as exc:
                require(False, key.split(".")[0], f"{key}: {exc}")
        unused = sorted(set(self.problem) - used)
        require(not unused, "problem", f"constants {unused} are used by no expression"
                f"{_hint(unused[0], ['alpha', 'beta'] + sorted(used)) if unused else ''}")
        needs_exact = [k for k, v in self.expressions(exact=False).items() if v == "exact"]
        require(self.exact is not None or not needs_exact, "exact",
                f"{', '.join(needs_exact)} use \"exact\" but no exact solution is given")
        c = self.coupling
        coupled = [n for n, b in self.boundary.items() if b.kind == "interface"]
        if c.role == "none":
            require(not coupled, "boundary", f"boundaries {coupled} are 'interface' but coupling.role is 'none'")
        elif c.role in ("schwarz", "robin"):
            require(not coupled, "boundary", f"with coupling.role {c.role!r} the boundaries are those of the whole"
                    f" rectangle; the artificial ones are made from coupling.split and coupling.overlap, found"
                    f" 'interface' boundaries {coupled}")
        else:
            require(len(coupled) == 1, "boundary", f"coupling.role {c.role!r} needs exactly one boundary of kind"
                    f" 'interface', found {coupled}")
        if c.role in ("dirichlet", "neumann"):
            require(self.equation == "heat" and self.time.scheme == "euler", "equation",
                    "the Dirichlet-Neumann coupling runs the heat equation with implicit Euler")
        if c.role in ("schwarz", "robin"):
            require(self.equation == "poisson", "equation", f"coupling.role {c.role!r} solves the poisson equation")

    def expressions(self, exact: bool = True) -> dict[str, str]:
        """Every expression of the parameters by key, "exact" placeholders resolved when exact=True."""
        out = {"source": str(self.source)}
        if self.exact is not None:
            out["exact"] = self.exact
        if self.equation == "heat":
            out["initial"] = str(self.initial)
        for name, b in self.boundary.items():
            if b.kind != "interface":
                out[f"boundary.{name}.value"] = str(b.value)
        if exact:
            out = {k: (self.exact if v == "exact" else v) for k, v in out.items()}
            out = {k: v for k, v in out.items() if v is not None}
        return out


OTHER_SIDE = {"left": "right", "right": "left"}
ROLE_FIELDS = {"schwarz": (("u_", "values on the other side's artificial boundary"),
                           ("s_", "part of the single-domain residual on the other side's artificial boundary")),
               "robin": (("robin_", "Robin datum for the other side, on the interface"),
                         ("trace_", "u on the interface (for the convergence measure)"),
                         ("flux_", "consistent outward flux du/dn on the interface"))}


def ports(params: Params) -> list:
    """The fields of the coupling role: none alone; Schwarz u_/s_<side>, Robin robin_/trace_/flux_<side>
    (each side sends its own and receives the peer's); Dirichlet-Neumann heat_flux and temperature."""
    from couplet.solvers.common.ports import Port

    c = params.coupling
    if c.role in ROLE_FIELDS:
        mine, peer = c.side, OTHER_SIDE[c.side]
        return ([Port(f"{pre}{mine}", "send", f"this ({mine}) side's {what}", required=True)
                 for pre, what in ROLE_FIELDS[c.role]]
                + [Port(f"{pre}{peer}", "receive", f"the {peer} side's {what}", required=True)
                   for pre, what in ROLE_FIELDS[c.role]])
    flux = "outward heat flux kappa du/dn of the Dirichlet side on the interface (its trace points)"
    temp = "interface temperature of the Neumann side (its trace points)"
    if c.role == "dirichlet":
        return [Port("heat_flux", "send", flux, required=True), Port("temperature", "receive", temp, required=True)]
    if c.role == "neumann":
        return [Port("temperature", "send", temp, required=True), Port("heat_flux", "receive", flux, required=True)]
    return []


def coupling_interface(file: str, domain: str, params: Params, interfaces) -> str:
    """The interface a coupled FEM domain couples through (of its `interfaces`): coupling.interface,
    else its only one."""
    from couplet.interface.errors import ConfigError

    where = f"{file}: domains.{domain}.params.coupling.interface"
    mine = sorted(interfaces)
    name = params.coupling.interface
    if name is None:
        if len(mine) != 1:
            raise ConfigError(f"{where}: this domain has interfaces {mine}; name the one to couple through")
        return mine[0]
    if name not in mine:
        raise ConfigError(f"{where}: {name!r} is not an interface of this domain; it has {mine}")
    return name


def check(case, domain: str) -> None:
    """At load, what the program would refuse: ranks, the coupling interface, a peer that is not a FEM
    domain of a matching role or disagrees on the shared settings, the Dirichlet-Neumann window."""
    from couplet.solvers.common.params import as_dict
    from couplet.interface.errors import ConfigError

    dom = case.domains[domain]
    mine, where = dom.params, f"{case.file}: domains.{domain}"
    if dom.ranks != 1:
        raise ConfigError(f"{where}.ranks: the FEM solver runs on 1 rank, got {dom.ranks}")
    if mine.coupling.role == "none":
        return
    iface = case.interfaces[coupling_interface(case.file, domain, mine, case.interfaces_of(domain))]
    peer = next(d for d in iface.domains if d != domain)
    theirs = case.domains[peer].params
    if not isinstance(theirs, Params):
        raise ConfigError(f"{where}: the peer domain {peer!r} is not a FEM domain")
    roles = {mine.coupling.role, theirs.coupling.role}
    if roles not in ({"dirichlet", "neumann"}, {"schwarz"}, {"robin"}):
        raise ConfigError(f"{where}.params.coupling.role: {mine.coupling.role!r} cannot couple with peer"
                          f" {peer!r} of role {theirs.coupling.role!r}")
    if mine.coupling.role in ("schwarz", "robin") and mine.coupling.side == theirs.coupling.side:
        raise ConfigError(f"{where}.params.coupling.side: both {domain!r} and {peer!r} are the"
                          f" {mine.coupling.side!r} side")
    shared = ["problem", "coupling.tolerance", "coupling.max_iterations", "coupling.acceleration"]
    if mine.coupling.role in ("schwarz", "robin"):
        shared += ["order", "kappa", "mesh", "boundary", "source", "exact", "coupling.method", "coupling.split",
                   "coupling.overlap", "coupling.gamma1", "coupling.gamma2"]
    for key in shared:
        a, b = as_dict(_get(mine, key)), as_dict(_get(theirs, key))
        if a != b:
            raise ConfigError(f"{where}.params.{key}: {a!r} differs from domain {peer!r}'s {b!r};"
                              " both sides of the coupling need the same value")
    if mine.coupling.role in ("dirichlet", "neumann"):
        dn_schedule(mine, case.run, case.file, f"domains.{domain}.params.time.dt")
    else:
        c = mine.coupling
        try:
            split_lines(mine.mesh.x, mine.mesh.nx, c.split, c.overlap if c.role == "schwarz" else 0.0)
        except ValueError as exc:
            raise ConfigError(f"{where}.params.coupling: {exc}") from None


def split_lines(x: tuple[float, float], nx: int, split: float | None, overlap: float):
    """(a, b, ia, ib) of a split 1D mesh: the left sub-domain [x0, a] ends at cell ia, the right [b, x1]
    starts at cell ib (a - b = overlap, centred on split, else on the middle); ValueError unless both
    keep cells and a, b lie on mesh lines."""
    x0, x1 = x
    h = (x1 - x0) / nx
    s = 0.5 * (x0 + x1) if split is None else split
    a, b = s + 0.5 * overlap, s - 0.5 * overlap
    if not (x0 < b <= a < x1):
        raise ValueError(f"the sub-domains [{x0:g}, {a:g}] and [{b:g}, {x1:g}] must lie inside [{x0:g}, {x1:g}]"
                         " and each keep some cells (check coupling.split and coupling.overlap)")
    ia, ib = (a - x0) / h, (b - x0) / h
    for name, v, end in (("right end of the left", ia, a), ("left end of the right", ib, b)):
        if abs(v - round(v)) > 1e-6:
            raise ValueError(f"the {name} sub-domain, x = {end:g}, is not on a mesh line (cell width {h:g});"
                             " coupling.split +- coupling.overlap/2 must be multiples of the cell width")
    return a, b, int(round(ia)), int(round(ib))


def dn_schedule(p: Params, run, file: str, dt_key: str):
    """Dirichlet-Neumann: one implicit Euler step per coupling window run.dt_comm, which divides t_end."""
    from couplet.interface.errors import ConfigError
    from couplet.solvers.common.schedule import Schedule

    window = run.dt_comm
    if window is None:
        raise ConfigError(f"{file}: run.dt_comm: the partitioned heat case needs the coupling window")
    dt = p.time.dt or window
    if abs(dt - window) > 1e-12 * window:
        raise ConfigError(f"{file}: {dt_key} = {dt:g}: one implicit Euler step per coupling window,"
                          f" so dt must equal run.dt_comm = {window:g}")
    return Schedule.make(run.t_end, window, window, fit="given", where=file, dt_key=dt_key)


def single_schedule(p: Params, run, file: str, dt_key: str):
    """A single heat domain: dt = time.dt, else run.dt_comm, else t_end / 10, shrunk to divide t_end."""
    from couplet.solvers.common.schedule import Schedule

    return Schedule.make(run.t_end, p.time.dt or run.dt_comm or run.t_end / 10, None, fit="end",
                         where=file, dt_key=dt_key)


def _get(obj, dotted: str):
    for part in dotted.split("."):
        obj = getattr(obj, part)
    return obj
