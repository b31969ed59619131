"""2D incompressible Navier-Stokes in a channel on a staggered (MAC) grid, with faces of imposed velocity.

    u_t + div(u u) = -grad p + nu lap u,  div u = 0   on [0, Lx] x [0, Ly], nx x ny square cells of width h.

Boundaries: no-slip walls at y = 0 and y = Ly, the parabolic inflow u = 4 U y (Ly - y) / Ly^2 at x = 0,
and a no-stress outflow at x = Lx (p = 0 on the outlet, du/dx = dv/dx = 0: -p + 2 nu du/dx = 0 and
nu dv/dx = 0 there). The layout and the step are those of ns2d.MACGrid (explicit conservative central
advection, backward-Euler viscosity, incremental pressure correction), on a rectangle.

Faces of imposed velocity (`impose(mask_u, mask_v, values)`): the velocity on those faces is Dirichlet
data. An obstacle is such a region with zero data (a staircase of whole cells); the hybrid run's
particle patch is one with the particle averages as data: the continuum's internal boundary (Schwarz).
The projection does not touch imposed faces (the Poisson operator D diag(open) G), so the data enter
the free region as they are; cells with no free face are decoupled (phi = 0 there). A free region that
the data enclose (no path to the outlet, e.g. the channel upstream of a region spanning its height) has a
pressure problem only when the data conserve its mass: the caller makes the data's flux match the inflow's.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla


def _second_difference(m: int, h: float, lo: str, hi: str) -> sp.csr_matrix:
    """1D second difference on m unknowns; each end 'dirichlet' (a known neighbour: -2),
    'ghost' (the wall between: u_ghost = -u, -3) or 'neumann' (u_ghost = u, -1)."""
    d = -2.0 * np.ones(m)
    end = {"dirichlet": -2.0, "ghost": -3.0, "neumann": -1.0}
    d[0], d[-1] = end[lo], end[hi]
    return (sp.diags([np.ones(m - 1), d, np.ones(m - 1)], [-1, 0, 1]) / h**2).tocsr()


def parabola(y: np.ndarray, Ly: float, u_max: float) -> np.ndarray:
    return 4.0 * u_max * y * (Ly - y) / Ly**2


class ChannelGrid:
    """The channel: u [nx + 1, ny] (u[0] the inflow, u[nx] the outlet, both rows stored), v [nx, ny + 1]
    (v[:, 0] and v[:, ny] the walls), p [nx, ny]."""

    def __init__(self, nx: int, ny: int, h: float, nu: float, dt: float, u_max: float):
        if nx < 4 or ny < 4:
            raise ValueError(f"ChannelGrid: need nx, ny >= 4 cells, got {nx} x {ny}")
        self.nx, self.ny, self.h, self.nu, self.dt = nx, ny, float(h), float(nu), float(dt)
        self.Lx, self.Ly = nx * h, ny * h
        self.xf, self.yf = np.arange(nx + 1) * h, np.arange(ny + 1) * h
        self.xc, self.yc = (np.arange(nx) + 0.5) * h, (np.arange(ny) + 0.5) * h
        self.u_max = float(u_max)
        self.inflow = parabola(self.yc, self.Ly, u_max)
        self.u = np.zeros((nx + 1, ny))
        self.u[0] = self.inflow
        self.v = np.zeros((nx, ny + 1))
        self.p = np.zeros((nx, ny))
        self.mask_u = np.zeros((nx, ny), bool)          # over the unknown u faces i = 1..nx
        self.mask_v = np.zeros((nx, ny - 1), bool)      # over the unknown v faces j = 1..ny-1
        self._u_data, self._v_data = np.zeros((nx, ny)), np.zeros((nx, ny - 1))
        self._factor()

    # --------------------------------------------------------------- imposed faces
    def face_points(self) -> tuple[np.ndarray, np.ndarray]:
        """Positions [nx, ny, 2] of the unknown u faces and [nx, ny - 1, 2] of the unknown v faces."""
        pu = np.stack(np.meshgrid(self.xf[1:], self.yc, indexing="ij"), axis=-1)
        pv = np.stack(np.meshgrid(self.xc, self.yf[1:-1], indexing="ij"), axis=-1)
        return pu, pv

    def region_masks(self, inside) -> tuple[np.ndarray, np.ndarray]:
        """Masks of the unknown faces whose points satisfy inside(x, y) (vectorised)."""
        pu, pv = self.face_points()
        return inside(pu[..., 0], pu[..., 1]), inside(pv[..., 0], pv[..., 1])

    def impose(self, mask_u: np.ndarray, mask_v: np.ndarray, u_values=0.0, v_values=0.0) -> None:
        """Make the masked faces Dirichlet with the given values (re-factorises when the masks change)."""
        mask_u, mask_v = np.asarray(mask_u, bool), np.asarray(mask_v, bool)
        changed = not (np.array_equal(mask_u, self.mask_u) and np.array_equal(mask_v, self.mask_v))
        self.mask_u, self.mask_v = mask_u.copy(), mask_v.copy()
        if changed:
            self._factor()
        self.set_values(u_values, v_values)

    def set_values(self, u_values, v_values) -> None:
        """New data on the imposed faces: full arrays [nx, ny] / [nx, ny - 1] or scalars."""
        self._u_data = np.broadcast_to(np.asarray(u_values, float), self.mask_u.shape).copy()
        self._v_data = np.broadcast_to(np.asarray(v_values, float), self.mask_v.shape).copy()
        self._apply_data(self.u, self.v)

    def _apply_data(self, u, v) -> None:
        u[1:][self.mask_u] = self._u_data[self.mask_u]
        v[:, 1:-1][self.mask_v] = self._v_data[self.mask_v]

    # --------------------------------------------------------------- operators
    def _factor(self) -> None:
        nx, ny, h, dt, nu = self.nx, self.ny, self.h, self.dt, self.nu
        Lu = (sp.kron(_second_difference(nx, h, "dirichlet", "neumann"), sp.identity(ny))
              + sp.kron(sp.identity(nx), _second_difference(ny, h, "ghost", "ghost")))
        Lv = (sp.kron(_second_difference(nx, h, "ghost", "neumann"), sp.identity(ny - 1))
              + sp.kron(sp.identity(nx), _second_difference(ny - 1, h, "dirichlet", "dirichlet")))
        Au = sp.identity(nx * ny) / dt - nu * Lu
        Av = sp.identity(nx * (ny - 1)) / dt - nu * Lv
        self._scale_u, self._scale_v = Au.diagonal().max(), Av.diagonal().max()   # an imposed row: s u = s data
        self.visc_u = spla.splu(self._dirichlet_rows(Au, self.mask_u, self._scale_u))
        self.visc_v = spla.splu(self._dirichlet_rows(Av, self.mask_v, self._scale_v))
        # pressure correction: L phi = D diag(open) G phi, phi = 0 on the outlet (a ghost -phi beyond it)
        ex = sp.diags([-np.ones(nx - 1), np.ones(nx - 1)], [0, 1], shape=(nx - 1, nx))   # interior x faces
        ey = sp.diags([-np.ones(ny - 1), np.ones(ny - 1)], [0, 1], shape=(ny - 1, ny))
        out = sp.csr_matrix(([-2.0], ([0], [nx - 1])), shape=(1, nx))                     # the outlet face
        gx = sp.kron(sp.vstack([ex, out]), sp.identity(ny)) / h       # on u faces 1..nx
        gy = sp.kron(sp.identity(nx), ey) / h                         # on v faces 1..ny-1
        open_u = (~self.mask_u).ravel().astype(float)
        open_v = (~self.mask_v).ravel().astype(float)
        # divergence of the face corrections (cell c: +1/h from its east / north face, -1/h from its west /
        # south one); the outlet face, with its half-cell gradient -2 phi / h, enters its cell only
        east = sp.csr_matrix(([-1.0], ([0], [nx - 1])), shape=(1, nx))
        dx = -sp.kron(sp.vstack([ex, east]).T, sp.identity(ny)) / h
        dy = -sp.kron(sp.identity(nx), ey.T) / h
        self._gx, self._gy = gx.tocsr(), gy.tocsr()
        lap = (dx @ sp.diags(open_u) @ gx + dy @ sp.diags(open_v) @ gy).tocsr()
        self._decoupled = np.asarray(np.abs(lap).sum(axis=1)).ravel() == 0.0
        lap = lap + sp.diags(self._decoupled.astype(float))
        self._open_u, self._open_v = open_u.reshape(nx, ny), open_v.reshape(nx, ny - 1)
        self.poisson = spla.splu(lap.tocsc())

    @staticmethod
    def _dirichlet_rows(A, mask, scale: float) -> sp.csc_matrix:
        """A with the rows of masked unknowns replaced by those of scale I (their rhs is scale data)."""
        keep = sp.diags((~mask).ravel().astype(float))
        A = keep @ A.tocsr() + sp.diags(mask.ravel().astype(float)) * scale
        return A.tocsc()

    def advection(self, u, v) -> tuple[np.ndarray, np.ndarray]:
        """Conservative central div(u u) at the unknown u faces [nx, ny] and v faces [nx, ny - 1]."""
        nx, ny, h = self.nx, self.ny, self.h
        ux = np.vstack([u, u[-1:]])                    # the outlet's ghost u[nx + 1] = u[nx]
        ue = 0.5 * (ux[2:] + ux[1:-1])
        uw = 0.5 * (ux[1:-1] + ux[:-2])
        ug = np.hstack([-u[1:, :1], u[1:], -u[1:, -1:]])       # wall ghosts below and above (no slip)
        uy = 0.5 * (ug[:, 1:] + ug[:, :-1])                     # u at (x_i, y_j), i = 1..nx, j = 0..ny
        vx = np.vstack([v, v[-1:]])                             # v beyond the outlet: dv/dx = 0
        vxi = 0.5 * (vx[:-1] + vx[1:])                          # v at x_i, i = 1..nx   [nx, ny + 1]
        fuv = uy * vxi
        adv_u = ((ue**2 - uw**2) + (fuv[:, 1:] - fuv[:, :-1])) / h
        vn = 0.5 * (v[:, 2:] + v[:, 1:-1])
        vs = 0.5 * (v[:, 1:-1] + v[:, :-2])
        vg = np.vstack([-v[:1, 1:-1], v[:, 1:-1], v[-1:, 1:-1]])   # inflow ghost (v = 0 there), outlet copy
        vxx = 0.5 * (vg[1:] + vg[:-1])                          # v at x_i, i = 0..nx  [nx + 1, ny - 1]
        uyy = 0.5 * (u[:, :-1] + u[:, 1:])                      # u at y_j, j = 1..ny-1  [nx + 1, ny - 1]
        fvu = uyy * vxx
        adv_v = ((fvu[1:] - fvu[:-1]) + (vn**2 - vs**2)) / h
        return adv_u, adv_v

    def divergence(self, u=None, v=None) -> np.ndarray:
        u = self.u if u is None else u
        v = self.v if v is None else v
        return ((u[1:] - u[:-1]) + (v[:, 1:] - v[:, :-1])) / self.h

    # --------------------------------------------------------------- time step
    def step(self) -> float:
        """One time step; returns max |change of velocity| / dt over the free faces."""
        nx, ny, h, dt, nu = self.nx, self.ny, self.h, self.dt, self.nu
        u, v, p = self.u, self.v, self.p
        adv_u, adv_v = self.advection(u, v)
        gpx = (self._gx @ p.ravel()).reshape(nx, ny)
        gpy = (self._gy @ p.ravel()).reshape(nx, ny - 1)
        bu = np.zeros((nx, ny))
        bu[0] += u[0] / h**2                                   # the inflow neighbour of the first faces
        rhs_u = u[1:] / dt - adv_u - gpx + nu * bu
        rhs_v = v[:, 1:-1] / dt - adv_v - gpy
        rhs_u[self.mask_u] = self._u_data[self.mask_u] * self._scale_u
        rhs_v[self.mask_v] = self._v_data[self.mask_v] * self._scale_v
        us, vs = u.copy(), v.copy()
        us[1:] = self.visc_u.solve(rhs_u.ravel()).reshape(nx, ny)
        vs[:, 1:-1] = self.visc_v.solve(rhs_v.ravel()).reshape(nx, ny - 1)
        div = self.divergence(us, vs) / dt
        div[self._decoupled.reshape(nx, ny)] = 0.0
        phi = self.poisson.solve(div.ravel())
        us[1:] -= dt * self._open_u * (self._gx @ phi).reshape(nx, ny)
        vs[:, 1:-1] -= dt * self._open_v * (self._gy @ phi).reshape(nx, ny - 1)
        change = max(np.max(np.abs(us - u)), np.max(np.abs(vs - v))) / dt
        self.u, self.v, self.p = us, vs, p + phi.reshape(nx, ny)
        return float(change)

    # --------------------------------------------------------------- diagnostics
    def u_at(self, x: float) -> np.ndarray:
        """u at the cell-centre heights yc on the station x (linear between face columns)."""
        return np.array([np.interp(x, self.xf, self.u[:, j]) for j in range(self.ny)])

    def flux(self) -> np.ndarray:
        """The volume flux through every face column x_i (h sum_j u): constant when div u = 0."""
        return self.h * self.u.sum(axis=1)
