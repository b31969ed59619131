"""Analytic references shared by solvers (which never import each other): the start-up channel
series, and the steady multi-layer Couette and Poiseuille profiles (layers of different viscosity).

Start-up channel flow: u_t = nu u_yy + f on 0 < y < L, u(y, 0) = 0, walls u(0) = U0, u(L) = U1.

u = U0 + (U1 - U0) y/L + f/(2 nu) y (L - y) + sum_n b_n sin(n pi y/L) exp(-n^2 pi^2 nu t / L^2) with
b_n = -(2/(n pi)) [U0 (1 - (-1)^n) - (U1 - U0) (-1)^n] - (2 f L^2 / nu) (1 - (-1)^n) / (n pi)^3.
Couette (U0 = 0, U1 = U, f = 0): b_n = 2 U (-1)^n / (n pi); for nu = L = U = 1, u(0.9, 0.01) = 0.47950.
"""
from __future__ import annotations

import numpy as np


def startup_channel(y, t: float, L: float = 1.0, nu: float = 1.0, u_bottom: float = 0.0, u_top: float = 1.0,
                    forcing: float = 0.0, tol: float = 1e-17) -> np.ndarray:
    y = np.asarray(y, dtype=float)
    steady = u_bottom + (u_top - u_bottom) * y / L + forcing / (2 * nu) * y * (L - y)
    if t <= 0:
        return np.where((y > 0) & (y < L), 0.0, steady)
    decay = np.pi**2 * nu * t / L**2
    # enough terms that exp(-n^2 decay) < tol relative to the first
    n_max = int(np.ceil(np.sqrt(max(-np.log(tol), 1.0) / decay))) + 2
    n = np.arange(1, n_max + 1)
    sign = (-1.0) ** n
    b = (-(2 / (n * np.pi)) * (u_bottom * (1 - sign) - (u_top - u_bottom) * sign)
         - (2 * forcing * L**2 / nu) * (1 - sign) / (n * np.pi) ** 3)
    modes = np.sin(np.outer(y, n) * np.pi / L) * (b * np.exp(-n**2 * decay))
    return steady + modes.sum(axis=-1).reshape(y.shape)


def _layers(h, eta):
    h, eta = np.atleast_1d(np.asarray(h, dtype=float)), np.atleast_1d(np.asarray(eta, dtype=float))
    if h.shape != eta.shape or h.ndim != 1 or not (np.all(h > 0) and np.all(eta > 0)):
        raise ValueError(f"layers: expected equal numbers of thicknesses and viscosities, all > 0; got h = {h},"
                         f" eta = {eta}")
    return h, eta, np.concatenate([[0.0], np.cumsum(h)])


def _layer_of(y, edges):
    """Index of the layer holding each y (an interface belongs to the layer below; y outside: clipped)."""
    return np.clip(np.searchsorted(edges, y, side="left") - 1, 0, len(edges) - 2)


def multilayer_couette(y, h, eta, u_top: float = 1.0, u_bottom: float = 0.0) -> np.ndarray:
    """Steady Couette flow through layers of thickness h_i and dynamic viscosity eta_i stacked from the
    wall at y = 0 (u_bottom) to the wall at y = sum h (u_top): one shear stress
    tau = (u_top - u_bottom) / sum(h_i / eta_i) through every layer, a piecewise linear profile whose
    slope in layer i is tau / eta_i."""
    h, eta, edges = _layers(h, eta)
    y = np.asarray(y, dtype=float)
    tau = (u_top - u_bottom) / np.sum(h / eta)
    at_edges = u_bottom + tau * np.concatenate([[0.0], np.cumsum(h / eta)])
    i = _layer_of(y, edges)
    return at_edges[i] + tau / eta[i] * (y - edges[i])


def multilayer_channel_coefficients(h, eta, forcing=0.0, u_bottom: float = 0.0, u_top: float = 0.0) -> np.ndarray:
    """[n, 3]: (c2, c1, c0) of u = c2 s^2 + c1 s + c0 in each layer (s = y - the layer's bottom) for the
    steady channel eta_i u'' + f_i = 0 (f_i the body force per unit volume in layer i, e.g. rho g):
    c2 = -f_i / (2 eta_i); c1, c0 from the 2n conditions u(0) = u_bottom, u(H) = u_top and, at every
    interface, continuity of u and of the shear stress eta du/dy (a 2n x 2n linear system)."""
    h, eta, _ = _layers(h, eta)
    n = len(h)
    f = np.broadcast_to(np.asarray(forcing, dtype=float), (n,))
    c2 = -f / (2.0 * eta)
    A, b = np.zeros((2 * n, 2 * n)), np.zeros(2 * n)        # unknowns: c1_0, c0_0, c1_1, c0_1, ...
    A[0, 1], b[0] = 1.0, u_bottom                           # u_0(0) = u_bottom
    A[1, 2 * n - 2], A[1, 2 * n - 1], b[1] = h[-1], 1.0, u_top - c2[-1] * h[-1] ** 2
    for i in range(n - 1):                                  # layer i's top meets layer i + 1's bottom
        r = 2 + 2 * i
        A[r, 2 * i], A[r, 2 * i + 1], A[r, 2 * i + 3], b[r] = h[i], 1.0, -1.0, -c2[i] * h[i] ** 2
        A[r + 1, 2 * i], A[r + 1, 2 * i + 2] = eta[i], -eta[i + 1]
        b[r + 1] = -eta[i] * 2.0 * c2[i] * h[i]
    sol = np.linalg.solve(A, b)
    return np.column_stack([c2, sol[0::2], sol[1::2]])


def multilayer_channel(y, h, eta, forcing=0.0, u_bottom: float = 0.0, u_top: float = 0.0) -> np.ndarray:
    """Steady multi-layer Poiseuille (and Couette) flow: piecewise parabolas (multilayer_channel_coefficients)."""
    h, eta, edges = _layers(h, eta)
    c = multilayer_channel_coefficients(h, eta, forcing, u_bottom, u_top)
    y = np.asarray(y, dtype=float)
    i = _layer_of(y, edges)
    s = y - edges[i]
    return c[i, 0] * s * s + c[i, 1] * s + c[i, 2]
