"""Transient channel flow u_t = nu u_yy + f(t) on [0, L] by Chebyshev collocation, Dirichlet walls.

Time stepping on the interior points, with wall values and forcing held over a step:
  "exp": exact exponential integrator, u_I(t+dt) = u* + expm(A dt) (u_I - u*), A = nu D2_II,
         u* = -A^{-1} (nu D2_IB u_B + f): exact for piecewise-constant wall data and forcing, so the only
         error is the spatial one and convergence in n is exponential;
  "cn":  Crank-Nicolson (second order in dt), for time-varying data.
"""
from __future__ import annotations

import numpy as np
import scipy.linalg as sla

from .cheb import cheb, interpolate


class ChebyshevChannel:
    def __init__(self, n: int, L: float, nu: float, dt: float, scheme: str = "exp"):
        if scheme not in ("exp", "cn"):
            raise ValueError(f"ChebyshevChannel: scheme must be 'exp' or 'cn', got {scheme!r}")
        D, x = cheb(n)
        self.y = (1.0 + x[::-1]) * (L / 2.0)            # ascending: y_0 = 0 (bottom) .. y_n = L (top)
        D = D[::-1, ::-1] * (2.0 / L)                    # d/dy on the ascending points
        self.D1 = D
        D2 = D @ D
        self.n, self.L, self.nu, self.dt, self.scheme = n, L, nu, dt, scheme
        inner = slice(1, n)
        self.A = nu * D2[inner, inner]
        self.B = nu * D2[inner][:, [0, n]]              # couples to the two wall values
        if scheme == "exp":
            self.E = sla.expm(self.A * dt)
            self.lu = sla.lu_factor(self.A)
        else:
            m = n - 1
            self.lhs = sla.lu_factor(np.eye(m) - 0.5 * dt * self.A)
            self.rhs = np.eye(m) + 0.5 * dt * self.A

    def step(self, u: np.ndarray, walls: tuple[float, float], forcing: float,
             walls_old: tuple[float, float] | None = None, forcing_old: float | None = None) -> np.ndarray:
        """Advance the profile u [n+1] by dt with wall values (bottom, top) and forcing at the new level."""
        ub = np.asarray(walls, dtype=float)
        b = self.B @ ub + forcing
        out = np.empty_like(u)
        if self.scheme == "exp":
            ustar = -sla.lu_solve(self.lu, b)
            out[1:-1] = ustar + self.E @ (u[1:-1] - ustar)
        else:
            ub0 = ub if walls_old is None else np.asarray(walls_old, dtype=float)
            f0 = forcing if forcing_old is None else forcing_old
            b0 = self.B @ ub0 + f0
            out[1:-1] = sla.lu_solve(self.lhs, self.rhs @ u[1:-1] + 0.5 * self.dt * (b + b0))
        out[0], out[-1] = ub
        return out

    def shear(self, u: np.ndarray) -> np.ndarray:
        """du/dy at every point (wall shear stress / (rho nu) at the ends)."""
        return self.D1 @ u

    def at(self, u: np.ndarray, y) -> np.ndarray:
        """The spectral interpolant of u at heights y."""
        return interpolate(u, self.y, y)

    # the discretisation interface of couplet.solvers.common.channel
    def wall_shear(self, u: np.ndarray) -> tuple[float, float]:
        s = self.shear(u)
        return float(s[0]), float(s[-1])

    def at_point(self, u: np.ndarray, y: float) -> float:
        return float(self.at(u, y)[0])

    def max_error(self, u: np.ndarray, exact) -> float:
        """max |u - exact| of the interpolant at 201 equispaced heights."""
        yq = np.linspace(0.0, self.L, 201)
        return float(np.max(np.abs(self.at(u, yq) - exact(yq))))
