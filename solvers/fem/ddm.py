"""Two-sub-domain decomposition of a rectangle: overlapping Schwarz and Robin-Robin, one side per program.

The case's mesh is the whole rectangle [X0, X1] x [Y0, Y1] with nx x ny cells; `coupling.split` (default
the mid-point) and, for Schwarz, `coupling.overlap` cut it into
    left  = [X0, split + overlap/2],   right = [split - overlap/2, X1]
on the same cells, so both sub-domain meshes are sub-meshes of the single-domain one and the converged
iteration reproduces the single-domain discrete solution.

Schwarz (Dirichlet data on the artificial boundary from the other side). Each side pushes its values on the
peer's artificial boundary (field u_<side>) and the part of the single-domain residual there that comes
from its own cells outside the peer (s_<side>). The peer adds its own reaction: the sum is the residual of
the single-domain equations at its artificial-boundary nodes. The convergence measure is the larger of the
change of the artificial-boundary data (relative to max|u|) and that residual (as a flux density, relative
to max|u| / length). With zero overlap the data never change but the residual (the flux jump) stays: the
iteration stagnates and stops with a NotConverging error instead of "converging" to a wrong solution.

Robin-Robin (Quarteroni-Valli), split at x = split, n the outward normal of side 1 (left):
    side 1:  du1/dn + gamma1 u1 = du2/dn + gamma1 u2,   side 2:  -du2/dn + gamma2 u2 = -du1/dn + gamma2 u1.
Each side sends the Robin datum of the other, computed from its own consistent flux q = rho_in - gamma u:
rho_out = -rho_in + (gamma1 + gamma2) u (field robin_<side>), with its trace and flux; the measure is the
larger of the jump of u and the imbalance of the fluxes across the interface.

multiplicative: left solves, then right with left's new data (Gauss-Seidel); additive: both at once (Jacobi).
Each iteration ends with an exchange of the two sides' measures, so both stop at the same iteration.
A steady problem: every commit is stamped t = 0, iteration 2i - 1 (the data of iteration i) and 2i (its
measure).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import skfem
from scipy.spatial import cKDTree

from couplet.interface.algorithms import ConvergenceMonitor

from .exchange import Exchange
from .expr import Expression
from .config import split_lines
from .mesh import rectangle
from .problem import BC, DirichletSolve, Discretization, ScalarFEM, laplace, load, solve_steady

OTHER = {"left": "right", "right": "left"}


@dataclass
class Split:
    """The sub-domain x-ranges (in cells) of a split rectangle."""

    x0: float
    x1: float
    nx: int
    a: float        # right end of the left sub-domain
    b: float        # left end of the right sub-domain
    ia: int         # cells of the left sub-domain
    ib: int         # first cell of the right sub-domain

    @classmethod
    def make(cls, x: tuple[float, float], nx: int, split: float | None, overlap: float) -> "Split":
        a, b, ia, ib = split_lines(x, nx, split, overlap)     # checked at load (config.check)
        return cls(x[0], x[1], nx, a, b, ia, ib)

    def extent(self, side: str) -> tuple[tuple[float, float], int]:
        return ((self.x0, self.a), self.ia) if side == "left" else ((self.b, self.x1), self.nx - self.ib)

    def artificial(self, side: str) -> str:
        """Name of the side's artificial boundary."""
        return "right" if side == "left" else "left"

    def line(self, side: str) -> float:
        """x of the side's artificial boundary."""
        return self.a if side == "left" else self.b


def physical_bcs(params, constants) -> dict[str, BC]:
    """The BCs of the whole rectangle from the parameters."""
    exprs = params.expressions()
    return {name: BC(b.kind, Expression(exprs[f"boundary.{name}.value"], constants), b.coefficient)
            for name, b in params.boundary.items()}


class SubDomain:
    """One side of the split: its FEM space, operator with the artificial boundary, and couplings."""

    def __init__(self, params, side: str, split: Split, artificial_bc: BC):
        self.p, self.side, self.split = params, side, split
        c = params.problem
        self.source = Expression(params.expressions()["source"], c)
        xr, n = split.extent(side)
        m = params.mesh
        self.fem = ScalarFEM(rectangle(m.kind, xr, n, m.y, m.ny), m.kind, params.order, params.kappa)
        bcs = physical_bcs(params, c)
        self.art = split.artificial(side)
        bcs[self.art] = artificial_bc
        self.disc = Discretization(self.fem, bcs, self.source)
        self.solver = DirichletSolve(self.disc.A0, self.disc.fixed)
        self.F0 = self.disc.load(0.0) if artificial_bc.kind == "dirichlet" else None
        fem = self.fem
        # own artificial boundary: supplied DOFs, and the interior ones (not fixed by another boundary)
        self.gamma_dofs = self.disc.supplied_dofs(self.art)
        self.gamma_pts = fem.points(self.gamma_dofs)
        fixed_other = np.concatenate([d for nm, d in self.disc.dirichlet.items() if nm != self.art] or [np.zeros(0, int)])
        self.gamma_inner = ~np.isin(self.gamma_dofs, fixed_other)
        self.weights = np.asarray(fem.boundary_mass(self.art).sum(axis=1)).ravel()[self.gamma_dofs]
        self.length = min(split.x1 - split.x0, m.y[1] - m.y[0])

    # ---------------------------------------------------------------- Schwarz pieces
    def peer_line_dofs(self) -> np.ndarray:
        """My DOFs on the peer's artificial boundary line (all of them, corners included)."""
        x = self.split.line(OTHER[self.side])
        return np.flatnonzero(np.abs(self.fem.doflocs[0] - x) < 1e-9 * max(1.0, abs(x)))

    def outside_peer_operator(self):
        """Stiffness and source load over my cells that lie outside the peer's sub-domain."""
        fem = self.fem
        cx = fem.mesh.p[0, fem.mesh.t].mean(axis=0)
        cells = np.flatnonzero(cx < self.split.b) if self.side == "left" else np.flatnonzero(cx > self.split.a)
        basis = skfem.CellBasis(fem.mesh, fem.elem, elements=cells, intorder=2 * fem.order + 1)
        K = fem.kappa * skfem.asm(laplace, basis)
        F = skfem.asm(load, basis, g=self.source(basis.global_coordinates().view(np.ndarray), 0.0))
        return K.tocsr(), F

    def solve_dirichlet(self, g: np.ndarray) -> np.ndarray:
        return self.solver(self.F0, self.disc.dirichlet_values(0.0, {self.art: g}))

    def reaction(self, u: np.ndarray) -> np.ndarray:
        return (self.disc.A0 @ u - self.F0)[self.gamma_dofs]

    # ---------------------------------------------------------------- Robin pieces
    def solve_robin(self, rho: np.ndarray) -> np.ndarray:
        return self.solver(self.disc.load(0.0, {self.art: rho}), self.disc.dirichlet_values(0.0))


def single_domain(params) -> tuple[ScalarFEM, np.ndarray]:
    """The reference: the same problem on the whole rectangle, one program."""
    c, m = params.problem, params.mesh
    fem = ScalarFEM(rectangle(m.kind, m.x, m.nx, m.y, m.ny), m.kind, params.order, params.kappa)
    disc = Discretization(fem, physical_bcs(params, c), Expression(params.expressions()["source"], c))
    u, _ = solve_steady(disc)
    return fem, u


def compare(sub: SubDomain, u: np.ndarray, ref_fem: ScalarFEM, ref_u: np.ndarray) -> float:
    """max |u - u_single| over the sub-domain's DOFs (which are DOFs of the single-domain mesh)."""
    dist, idx = cKDTree(ref_fem.doflocs.T).query(sub.fem.doflocs.T)
    if dist.max() > 1e-9:
        raise RuntimeError("sub-domain DOFs are not DOFs of the single-domain mesh")
    return float(np.max(np.abs(u - ref_u[idx])))


def _exchange_measure(link: Exchange, side: str, m: float, i: int) -> float:
    """Both sides' measures of iteration i (commit 2i): the larger."""
    link.push_scalar(f"measure_{side}", m)
    link.commit(0.0, 2 * i)
    return max(m, link.scalar(f"measure_{OTHER[side]}", 0.0, 2 * i))


def schwarz(sub: SubDomain, link: Exchange, method: str, monitor: ConvergenceMonitor) -> np.ndarray:
    """Overlapping Schwarz iteration of this side; returns the converged sub-domain solution."""
    side, peer = sub.side, OTHER[sub.side]
    first = side == "left" or method == "additive"
    q_dofs = sub.peer_line_dofs()
    q_pts = sub.fem.points(q_dofs)
    K_out, F_out = sub.outside_peer_operator()
    g = np.zeros(sub.gamma_dofs.size)
    dg = g.copy()
    s_peer = None
    i = 0

    def receive():
        return (link.fetch(f"u_{peer}", sub.gamma_pts, 0.0, 2 * i - 1),
                link.fetch(f"s_{peer}", sub.gamma_pts, 0.0, 2 * i - 1))

    while True:
        i += 1
        if not first:
            g_new, s_peer = receive()
            dg, g = g_new - g, g_new
        u = sub.solve_dirichlet(g)
        link.push(f"u_{side}", q_pts, u[q_dofs])
        link.push(f"s_{side}", q_pts, (K_out @ u - F_out)[q_dofs])
        link.commit(0.0, 2 * i - 1)
        if first:
            g_new, s_peer = receive()
            dg = g_new - g
        inner = sub.gamma_inner
        resid = (sub.reaction(u) + s_peer)[inner] / sub.weights[inner]
        scale = max(float(np.max(np.abs(u))), 1e-300)
        m = max(float(np.max(np.abs(dg), initial=0.0)) / scale,
                float(np.max(np.abs(resid), initial=0.0)) * sub.length / scale)
        if monitor.check(_exchange_measure(link, side, m, i)):
            return u
        if first:
            g = g_new


def robin(sub: SubDomain, link: Exchange, method: str, gammas: tuple[float, float],
          monitor: ConvergenceMonitor) -> np.ndarray:
    """Robin-Robin iteration of this side; returns the converged sub-domain solution."""
    side, peer = sub.side, OTHER[sub.side]
    first = side == "left" or method == "additive"
    gamma = gammas[0] if side == "left" else gammas[1]
    total = gammas[0] + gammas[1]
    dofs, pts = sub.gamma_dofs, sub.gamma_pts
    rho = np.zeros(dofs.size)
    peer_u = peer_q = None
    i = 0

    def receive():
        return tuple(link.fetch(f"{f}_{peer}", pts, 0.0, 2 * i - 1) for f in ("robin", "trace", "flux"))

    while True:
        i += 1
        if not first:
            rho, peer_u, peer_q = receive()
        u = sub.solve_robin(rho)
        trace = u[dofs]
        q = rho - gamma * trace
        link.push(f"robin_{side}", pts, -rho + total * trace)
        link.push(f"trace_{side}", pts, trace)
        link.push(f"flux_{side}", pts, q)
        link.commit(0.0, 2 * i - 1)
        if first:
            rho_next, peer_u, peer_q = receive()
        inner = sub.gamma_inner
        scale = max(float(np.max(np.abs(u))), 1e-300)
        m = max(float(np.max(np.abs(trace - peer_u)[inner], initial=0.0)) / scale,
                float(np.max(np.abs(q + peer_q)[inner], initial=0.0)) * sub.length / scale)
        if monitor.check(_exchange_measure(link, side, m, i)):
            return u
        if first:
            rho = rho_next
