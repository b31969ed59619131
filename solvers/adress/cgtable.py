"""A tabulated coarse-grained pair potential: U and F = -dU/dr on a uniform grid, cubic Hermite between.

    table = CGTable.load(path)          # or CGTable.from_morse(eps, alpha, r_min)
    u, f = table_eval(r, table.h, table.u, table.f)     # numba; zero at and beyond the last knot

Between knots r_k = k h the energy is the cubic Hermite interpolant of (U_k, -F_k) and the force is
exactly minus its derivative, so a molecular-dynamics run with the table conserves the energy it
reports (H-AdResS in NVE). Beyond the last knot (the cut-off) both are zero; the table should end
with U = F = 0 there. The text file has columns r U F, r starting at 0 with uniform spacing;
its header says how the table was made.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numba import njit


@njit(inline="always")
def table_eval(r, h, u, f):
    """(U(r), F(r)) of the Hermite-interpolated table; (0, 0) for r >= the last knot."""
    t = r / h
    k = int(t)
    if k >= u.shape[0] - 1:
        return 0.0, 0.0
    s = t - k
    s2 = s * s
    s3 = s2 * s
    u0, u1 = u[k], u[k + 1]
    d0, d1 = -f[k] * h, -f[k + 1] * h           # dU/ds at the two knots
    e = (2 * s3 - 3 * s2 + 1) * u0 + (s3 - 2 * s2 + s) * d0 + (-2 * s3 + 3 * s2) * u1 + (s3 - s2) * d1
    de = (6 * s2 - 6 * s) * u0 + (3 * s2 - 4 * s + 1) * d0 + (-6 * s2 + 6 * s) * u1 + (3 * s2 - 2 * s) * d1
    return e, -de / h


@njit(cache=True)
def _eval_many(r, h, u, f, out_u, out_f):
    for i in range(r.shape[0]):
        out_u[i], out_f[i] = table_eval(r[i], h, u, f)


@dataclass
class CGTable:
    h: float
    u: np.ndarray
    f: np.ndarray
    note: str = ""

    @property
    def rc(self) -> float:
        return self.h * (len(self.u) - 1)

    @property
    def r(self) -> np.ndarray:
        return np.arange(len(self.u)) * self.h

    def __call__(self, r):
        """(U, F) at the distances r (numpy)."""
        r = np.ascontiguousarray(r, float).ravel()
        out_u, out_f = np.empty_like(r), np.empty_like(r)
        _eval_many(r, self.h, self.u, self.f, out_u, out_f)
        return out_u, out_f

    @classmethod
    def from_morse(cls, eps: float, alpha: float, rmin: float, h: float = 0.005) -> "CGTable":
        """The Morse potential cut at its minimum and shifted, U = eps (1 - e^{-alpha (r - r_min)})^2 for r < r_min."""
        n = int(math.ceil(rmin / h))
        h = rmin / n
        r = np.arange(n + 1) * h
        ex = np.exp(-alpha * (r - rmin))
        return cls(h, eps * (1 - ex) ** 2, -2 * eps * alpha * (1 - ex) * ex,
                   f"Morse eps={eps:g} alpha={alpha:g} r_min=r_c={rmin:g}")

    @classmethod
    def from_potential(cls, r, u, note: str = "") -> "CGTable":
        """A table from U on a uniform grid starting at 0 (F = -dU/dr by central differences)."""
        r, u = np.asarray(r, float), np.asarray(u, float)
        h = float(r[1] - r[0])
        if abs(r[0]) > 1e-12 or not np.allclose(np.diff(r), h, rtol=1e-6, atol=1e-9):
            raise ValueError("a CG table needs a uniform r grid starting at 0")
        return cls(h, u.copy(), -np.gradient(u, h), note)

    @classmethod
    def load(cls, path) -> "CGTable":
        """Read columns r U F; a grid that is not uniform from 0 or a table not ending in 0 is a ValueError."""
        path = Path(path)
        data = np.loadtxt(path, ndmin=2)
        if data.shape[1] != 3 or len(data) < 3:
            raise ValueError(f"{path}: a CG table needs columns r U F and at least 3 rows, got shape {data.shape}")
        r, u, f = data.T
        h = float(r[1] - r[0])
        if abs(r[0]) > 1e-12 or h <= 0 or not np.allclose(np.diff(r), h, rtol=1e-6, atol=1e-9):
            raise ValueError(f"{path}: the r column must start at 0 with uniform spacing")
        if abs(u[-1]) > 1e-9 or abs(f[-1]) > 1e-9:
            raise ValueError(f"{path}: U and F must be 0 at the last r (the cut-off), got {u[-1]:g}, {f[-1]:g}")
        note = " ".join(line[1:].strip() for line in path.read_text().splitlines() if line.startswith("#"))
        return cls(h, np.ascontiguousarray(u), np.ascontiguousarray(f), note)

    def save(self, path, header: str) -> None:
        np.savetxt(path, np.column_stack([self.r, self.u, self.f]), fmt="%.10g", header=header + "\ncolumns: r U F")
