"""Implicit (fixed-point) coupling, as in preCICE: accelerators, the stopping rule, checkpoints.

Within a time window the coupled solvers define a fixed-point map x -> H(x) (e.g. interface
temperature -> Dirichlet solve -> flux -> Neumann solve -> temperature). An accelerator turns the
pair (x, fx = H(x)) of each iteration into the next x; a ConvergenceMonitor says when to stop (and
raises NotConverging on divergence, stagnation or too many iterations); a Checkpoint lets a
participant repeat the window:

    acc, cp = Aitken(0.5), Checkpoint(state, ["u", "t"])
    acc.new_window(); cp.save()                   # at the start of every time window
    monitor = ConvergenceMonitor("window 3", tol, max_iterations)
    while not monitor.check(relative_residual(x, fx)):
        x = acc.update(x, fx); cp.restore()       # then fx = H(x) again

The iterations travel over the Uniface as commit(t, iteration=k) / fetch(..., iteration=k), with
next_commit telling the receiving side whether the peer repeats the window or has moved on.
x and fx are 1D arrays of any (fixed) length.
"""
from __future__ import annotations

import copy
import math
from typing import ClassVar

import numpy as np

from .errors import CouplingError

TINY = 1e-300


class NotConverging(CouplingError):
    """A coupling iteration diverged, stagnated or ran out of iterations."""


def relative_residual(x, fx) -> float:
    """||fx - x||_2 / max(||fx||_2, 1e-300): the measure a fixed-point iteration is stopped on."""
    x, fx = _pair(x, fx)
    return float(np.linalg.norm(fx - x) / max(np.linalg.norm(fx), TINY))


class ConvergenceMonitor:
    """measure_k <= tolerance stops an iteration; a measure that is not finite, grows `growth` times
    over its best value, stagnates over `stall` iterations, or max_iterations raise NotConverging
    (naming `what`, the iteration and the rule, plus `hint`)."""

    def __init__(self, what: str, tolerance: float, max_iterations: int, stall: int = 10, growth: float = 1e4,
                 hint: str = ""):
        self.what, self.tolerance, self.max_iterations = what, float(tolerance), int(max_iterations)
        self.stall, self.growth, self.hint = int(stall), float(growth), hint
        self.history: list[float] = []

    @property
    def iterations(self) -> int:
        return len(self.history)

    def check(self, measure: float) -> bool:
        """Record the measure of one more iteration; True when converged."""
        m = float(measure)
        self.history.append(m)
        k = len(self.history)
        tail = f" (tolerance {self.tolerance:g}){'; ' + self.hint if self.hint else ''}"
        if not math.isfinite(m):
            raise NotConverging(f"{self.what}: the convergence measure is {m} at iteration {k}{tail}")
        if m <= self.tolerance:
            return True
        best = min(self.history)
        if m > self.growth * best and k > 1:
            raise NotConverging(f"{self.what}: diverged: measure {m:.3e} at iteration {k}, {m / best:.1e} times"
                                f" its best value {best:.3e}{tail}")
        if k > self.stall and m >= (1.0 - 1e-3) * self.history[k - 1 - self.stall]:
            raise NotConverging(f"{self.what}: stagnated: measure {m:.3e} at iteration {k} is no smaller than"
                                f" {self.stall} iterations before ({self.history[k - 1 - self.stall]:.3e}){tail}")
        if k >= self.max_iterations:
            raise NotConverging(f"{self.what}: not converged after {k} iterations (max_iterations): measure"
                                f" {m:.3e}{tail}")
        return False


class Checkpoint:
    """Snapshot of attributes `names` of `state` (deep copies), restorable any number of times: save at
    the start of a window, restore before each repetition."""

    def __init__(self, state, names: tuple[str, ...] | list[str]):
        self.state, self.names = state, tuple(names)
        for name in self.names:
            if not hasattr(state, name):
                raise AttributeError(f"Checkpoint: {type(state).__name__} has no attribute {name!r}")
        self._saved: dict | None = None

    def save(self) -> None:
        self._saved = {n: copy.deepcopy(getattr(self.state, n)) for n in self.names}

    def restore(self) -> None:
        if self._saved is None:
            raise RuntimeError("Checkpoint.restore() before save()")
        for name, value in self._saved.items():
            setattr(self.state, name, copy.deepcopy(value))

    @property
    def saved(self) -> dict:
        if self._saved is None:
            raise RuntimeError("Checkpoint: nothing saved yet")
        return self._saved


def _omega(name: str, value) -> float:
    value = float(value)
    if not (math.isfinite(value) and 0.0 < value <= 1.0):
        raise ValueError(f"{name} must be a relaxation factor in (0, 1], got {value!r}")
    return value


def _pair(x, fx):
    x = np.asarray(x, dtype=np.float64)
    fx = np.asarray(fx, dtype=np.float64)
    if x.ndim != 1 or x.shape != fx.shape:
        raise ValueError(f"expected x and fx as 1D arrays of the same length, got shapes {x.shape} and {fx.shape}")
    return x, fx


class Accelerator:
    """Base class: the window reset and the update."""

    kind: ClassVar[str] = ""

    def new_window(self) -> None:
        """Start a new time window (forget the iterates of the last one; IQN-ILS may keep columns)."""

    def update(self, x, fx) -> np.ndarray:
        raise NotImplementedError

    def __repr__(self):
        params = ", ".join(f"{k}={v!r}" for k, v in vars(self).items() if not k.startswith("_"))
        return f"{type(self).__name__}({params})"


class FixedRelaxation(Accelerator):
    """x_next = x + omega (fx - x): constant under-relaxation (omega = 1: plain fixed-point iteration)."""

    kind = "fixed"

    def __init__(self, omega: float = 0.5):
        self.omega = _omega("FixedRelaxation: omega", omega)

    def update(self, x, fx):
        x, fx = _pair(x, fx)
        return x + self.omega * (fx - x)


class Aitken(Accelerator):
    """Dynamic Aitken under-relaxation (Irons-Tuck form, as preCICE).

    With residuals r_k = fx_k - x_k: omega_k = -omega_{k-1} r_{k-1}.(r_k - r_{k-1}) / |r_k - r_{k-1}|^2,
    x_{k+1} = x_k + omega_k r_k. The first iteration of every window uses omega0; the current factor is
    `omega` (kept when r_k = r_{k-1}).
    """

    kind = "aitken"

    def __init__(self, omega0: float = 0.5):
        self.omega0 = _omega("Aitken: omega0", omega0)
        self.omega = self.omega0
        self._r = None

    def new_window(self):
        self._r = None
        self.omega = self.omega0

    def update(self, x, fx):
        x, fx = _pair(x, fx)
        r = fx - x
        if self._r is None:
            self.omega = self.omega0
        else:
            dr = r - self._r
            den = float(dr @ dr)
            if den > 0.0:
                self.omega = -self.omega * float(self._r @ dr) / den
        self._r = r
        return x + self.omega * r


class IQNILS(Accelerator):
    """Interface quasi-Newton with an inverse Jacobian from least squares (IQN-ILS, Degroote et al.).

    Columns: differences of residuals r = fx - x (V) and of solver outputs fx (W) between iterations.
    The update x_next = fx + W a, with a minimising |V a + r|_2, solved by QR. Before each solve the
    columns are orthogonalised newest first and a column whose part orthogonal to the newer ones is
    below `filter` times its norm is deleted (preCICE's QR2 filter). Columns of the last `reuse`
    windows are kept and used from the first iteration of a new window; without any column the step
    is constant under-relaxation with omega0. For a linear map on R^n this converges in at most
    n + 1 iterations.
    """

    kind = "iqn-ils"

    def __init__(self, omega0: float = 0.1, reuse: int = 0, filter: float = 1e-10):
        self.omega0 = _omega("IQNILS: omega0", omega0)
        if int(reuse) != reuse or reuse < 0:
            raise ValueError(f"IQNILS: reuse must be a whole number of windows >= 0, got {reuse!r}")
        self.reuse = int(reuse)
        self.filter = float(filter)
        if not (0.0 < self.filter < 1.0):
            raise ValueError(f"IQNILS: filter must be in (0, 1), got {filter!r}")
        self._past: list[tuple[list, list]] = []   # (V columns, W columns) of earlier windows, newest first
        self._v: list[np.ndarray] = []             # this window's columns, newest first
        self._w: list[np.ndarray] = []
        self._last = None                          # (r, fx) of the previous iteration of this window

    def new_window(self):
        if self.reuse and self._v:
            self._past.insert(0, (self._v, self._w))
        del self._past[self.reuse:]
        self._v, self._w, self._last = [], [], None

    def columns(self) -> int:
        """Number of columns the next update can use."""
        return len(self._v) + sum(len(v) for v, _ in self._past)

    def update(self, x, fx):
        x, fx = _pair(x, fx)
        r = fx - x
        if self._v and len(self._v[0]) != len(x) or self._past and len(self._past[0][0][0]) != len(x):
            self._past, self._v, self._w, self._last = [], [], [], None  # the interface changed size
        if self._last is not None and len(self._last[0]) == len(x):
            self._v.insert(0, r - self._last[0])
            self._w.insert(0, fx - self._last[1])
        self._last = (r, fx.copy())
        self._filter(len(x))
        lists = [(self._v, self._w)] + self._past
        vs = [v for vv, _ in lists for v in vv]
        if not vs:
            return x + self.omega0 * r
        ws = [w for _, ww in lists for w in ww]
        q, rr = np.linalg.qr(np.stack(vs, axis=1))
        a = _back_substitute(rr, -(q.T @ r))
        return fx + np.stack(ws, axis=1) @ a

    def _filter(self, n: int) -> None:
        """Delete (near-)dependent columns, newest kept first; at most n columns survive."""
        basis: list[np.ndarray] = []
        for vv, ww in [(self._v, self._w)] + self._past:
            keep = []
            for j, v in enumerate(vv):
                norm = np.linalg.norm(v)
                u = v.copy()
                for _ in range(2):  # Gram-Schmidt twice: orthogonal to round-off
                    for b in basis:
                        u -= (b @ u) * b
                rest = np.linalg.norm(u)
                if len(basis) < n and norm > 0 and rest > self.filter * norm:
                    basis.append(u / rest)
                    keep.append(j)
            if len(keep) < len(vv):
                vv[:] = [vv[j] for j in keep]
                ww[:] = [ww[j] for j in keep]
        self._past = [(vv, ww) for vv, ww in self._past if vv]


def _back_substitute(r: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Solve the upper-triangular system r a = b."""
    from scipy.linalg import solve_triangular

    return solve_triangular(r, b, lower=False)


ALGORITHMS: dict[str, type[Accelerator]] = {"fixed": FixedRelaxation, "aitken": Aitken, "iqn-ils": IQNILS}
