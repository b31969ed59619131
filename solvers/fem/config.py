"""Parameters of the FEM solver program (validated at case load; errors name the file and key).

One program serves a single domain (role "none") and every sub-domain role of the classical domain
decomposition cases: "dirichlet" / "neumann" (partitioned heat, Dirichlet-Neumann), "schwarz"
(overlapping Schwarz; the mesh then describes the whole rectangle) and "robin" (Robin-Robin).
Data are expressions of x, y, t and the constants in `problem` (e.g. "1 + x**2 + alpha*y**2 + beta*t").
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from couplet.solvers.common.params import require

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
        require(self.refine >= 0, "refine", f"must be >= 0, got {self.refine}")
        # applied here once, so the resolved config records the cells actually used
        self.nx, self.ny, self.refine = self.nx * 2**self.refine, self.ny * 2**self.refine, 0
        require(self.x[1] > self.x[0], "x", f"must satisfy x[0] < x[1], got {list(self.x)}")
        require(self.y[1] > self.y[0], "y", f"must satisfy y[0] < y[1], got {list(self.y)}")
        require(self.nx >= 1, "nx", f"must be >= 1, got {self.nx}")
        require(self.ny >= 1, "ny", f"must be >= 1, got {self.ny}")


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
        require(self.overlap >= 0, "overlap", f"must be >= 0, got {self.overlap}")
        require(self.gamma1 >= 0, "gamma1", f"must be >= 0, got {self.gamma1}")
        require(self.gamma2 >= 0, "gamma2", f"must be >= 0, got {self.gamma2}")
        require(0 < self.relaxation <= 1, "relaxation", f"must be in (0, 1], got {self.relaxation}")
        require(self.reuse >= 0, "reuse", f"must be >= 0, got {self.reuse}")
        require(0 < self.tolerance < 1, "tolerance", f"must be in (0, 1), got {self.tolerance}")
        require(self.max_iterations >= 1, "max_iterations", f"must be >= 1, got {self.max_iterations}")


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
        require(self.kappa > 0, "kappa", f"must be > 0, got {self.kappa}")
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
