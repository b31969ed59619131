"""The particle arrays of one rank: its own particles first, then the ghosts of this step.

`Particles` holds x, v, f ([n, 3] float64), id (int64) and type (int32) with spare capacity,
`n_local` owned particles and ghost copies (`wlocal` 1 or 0) in rows [0, n); with no ghosts present
(after `drop_ghosts`), and after a sort by cell, the own particles are rows [0, n_local).
`vt` is the velocity the pair forces see (Groot-Warren's predicted velocity); it is `v`
itself unless an integrator asks for a separate array.
"""
from __future__ import annotations

import numpy as np
from numba import njit


class Particles:
    """Per-rank particle storage with room to grow."""

    def __init__(self, capacity: int = 1024, separate_vt: bool = False):
        cap = max(int(capacity), 16)
        self.n_local = 0
        self.n = 0
        self.x = np.zeros((cap, 3))
        self.v = np.zeros((cap, 3))
        self.f = np.zeros((cap, 3))
        self.id = np.zeros(cap, np.int64)
        self.type = np.zeros(cap, np.int32)
        self.wlocal = np.zeros(cap)             # 1.0 for own particles, 0.0 for ghosts
        self.separate_vt = separate_vt
        self.vt_store = np.zeros((cap, 3)) if separate_vt else None
        self._scratch = {}

    @property
    def capacity(self) -> int:
        return self.x.shape[0]

    @property
    def vt(self):
        return self.vt_store if self.separate_vt else self.v

    def arrays(self):
        """(name, array) of every per-particle array (sorted and migrated together; `permute_rows`
        and `move_rows` list the same arrays)."""
        out = [("x", self.x), ("v", self.v), ("id", self.id), ("type", self.type)]
        if self.separate_vt:
            out.append(("vt_store", self.vt_store))
        return out

    def reserve(self, n: int) -> None:
        """Make room for n particles (locals and ghosts), keeping the first self.n."""
        if n <= self.capacity:
            return
        cap = int(max(n, 1.5 * self.capacity)) + 16
        for name in ("x", "v", "f", "id", "type", "wlocal", "vt_store"):
            old = getattr(self, name)
            if old is None:
                continue
            new = np.zeros((cap,) + old.shape[1:], old.dtype)
            new[: self.n] = old[: self.n]
            setattr(self, name, new)
        self._scratch.clear()

    def set_local(self, x, v, ids, types) -> None:
        """Replace all particles by these own particles (no ghosts)."""
        n = len(ids)
        self.n = 0
        self.reserve(n)
        self.x[:n] = x
        self.v[:n] = v
        self.id[:n] = ids
        self.type[:n] = types
        self.f[:n] = 0.0
        self.wlocal[:n] = 1.0
        if self.separate_vt:
            self.vt_store[:n] = v
        self.n_local = self.n = n

    def drop_ghosts(self) -> None:
        """Forget the ghosts; own particles are rows [0, n_local) again."""
        if self.n != self.n_local and not own_rows_first(self.wlocal, self.n_local):
            self.compact(self.wlocal[: self.n] > 0.5)
            return
        self.n = self.n_local

    def compact(self, keep: np.ndarray) -> None:
        """Keep the rows where keep[:n] is true, in order (own particles and ghosts alike)."""
        idx = np.flatnonzero(keep[: self.n])
        for name, arr in self.arrays() + [("f", self.f), ("wlocal", self.wlocal)]:
            if arr.ndim == 2:
                compact_rows(arr, idx)
            else:
                compact(arr, idx)
        self.n = len(idx)
        self.n_local = int(np.count_nonzero(self.wlocal[: self.n] > 0.5))

    def make_ghosts(self, rows: np.ndarray) -> None:
        """Own particles at these rows become ghost copies (they moved to another rank but are still near)."""
        self.n_local -= int(np.count_nonzero(self.wlocal[rows] > 0.5))
        self.wlocal[rows] = 0.0

    def remove(self, rows: np.ndarray) -> None:
        """Delete these rows (ascending), filling their places with the last rows: O(len(rows)),
        but the order changes (a sort by cell follows every exchange)."""
        k, n = len(rows), self.n
        if k == 0:
            return
        self.n_local -= int(np.count_nonzero(self.wlocal[rows] > 0.5))
        holes, survivors = fill_plan(rows, n)
        dummy = self.x[:0]
        vt = self.vt_store if self.separate_vt else dummy
        move_rows(holes, survivors, self.x, self.v, vt, self.separate_vt, self.f, self.id, self.type, self.wlocal)
        self.n = n - k

    def append(self, x, v, ids, types, local: bool, vt=None) -> None:
        """Add particles at the end: own ones (arrived by migration) or ghosts."""
        k = len(ids)
        if k == 0:
            return
        self.reserve(self.n + k)
        s = slice(self.n, self.n + k)
        self.x[s] = x
        self.v[s] = v
        self.id[s] = ids
        self.type[s] = types
        self.f[s] = 0.0
        self.wlocal[s] = 1.0 if local else 0.0
        if self.separate_vt:
            self.vt_store[s] = v if vt is None else vt
        self.n += k
        if local:
            self.n_local += k

    def append_local(self, x, v, ids, types, f=None, vt=None) -> None:
        """Add own particles at the end (forces f if given, else zero)."""
        n0 = self.n
        self.append(x, v, ids, types, local=True, vt=vt)
        if f is not None and len(ids):
            self.f[n0:self.n] = f

    def append_ghosts(self, x, v, ids, types, vt=None) -> None:
        self.append(x, v, ids, types, local=False, vt=vt)

    def permute(self, order: np.ndarray, with_forces: bool = False) -> None:
        """Reorder rows [0, n) by `order` (a permutation of range(n))."""
        src = self._permuted(with_forces)
        dst = {}
        for name, arr in src.items():
            buf = self._scratch.get(name)
            dst[name] = buf if buf is not None and buf.shape == arr.shape else np.empty_like(arr)
        self._gather(order, src, dst)
        for name in src:             # swap storage: the permuted buffer becomes the array, the old one scratch
            setattr(self, name, dst[name])
            self._scratch[name] = src[name]

    def permute_tail(self, order: np.ndarray, first_row: int) -> None:
        """Reorder rows [first_row, n) by `order` (a permutation of range(n - first_row)); forces stay."""
        src = self._permuted(False)
        tail = {name: np.empty((len(order),) + arr.shape[1:], arr.dtype) for name, arr in src.items()}
        self._gather(order + first_row, src, tail)
        for name, arr in src.items():
            arr[first_row: self.n] = tail[name]

    def _permuted(self, with_forces: bool) -> dict:
        """The arrays a permutation reorders (those of `arrays()`, wlocal, and f if asked)."""
        out = dict(self.arrays())
        out["wlocal"] = self.wlocal
        if with_forces:
            out["f"] = self.f
        return out

    @staticmethod
    def _gather(order, src, dst) -> None:
        dummy = src["x"][:0]
        permute_rows(order, src["x"], dst["x"], src["v"], dst["v"], src.get("vt_store", dummy),
                     dst.get("vt_store", dummy), "vt_store" in src, src.get("f", dummy), dst.get("f", dummy),
                     "f" in src, src["id"], dst["id"], src["type"], dst["type"], src["wlocal"], dst["wlocal"])

    def local_view(self):
        """Index of own rows (a slice when there are no ghosts)."""
        if self.n == self.n_local:
            return slice(0, self.n)
        return np.flatnonzero(self.wlocal[: self.n] > 0.5)


@njit(cache=True)
def fill_plan(rows, n):
    """Deleting `rows` (ascending) of [0, n): the holes below n - k and the rows of the tail
    [n - k, n) that move into them, in order."""
    k = rows.shape[0]
    gone = np.zeros(k, np.bool_)
    n_holes = 0
    for r in rows:
        if r >= n - k:
            gone[r - (n - k)] = True
        else:
            n_holes += 1
    holes = rows[:n_holes]
    survivors = np.empty(n_holes, np.int64)
    m = 0
    for q in range(k):
        if not gone[q]:
            survivors[m] = n - k + q
            m += 1
    return holes, survivors


@njit(cache=True)
def move_rows(dst, src, x, v, vt, has_vt, f, ids, types, w):
    """Row dst[m] of every particle array <- row src[m], in place (`permute_rows` with listed
    destination rows: one kernel for both made the every-step permute 10-20 % slower, measured)."""
    for m in range(dst.shape[0]):
        a, b = dst[m], src[m]
        for d in range(3):
            x[a, d] = x[b, d]
            v[a, d] = v[b, d]
            f[a, d] = f[b, d]
            if has_vt:
                vt[a, d] = vt[b, d]
        ids[a] = ids[b]
        types[a] = types[b]
        w[a] = w[b]


@njit(cache=True)
def own_rows_first(wlocal, n_local):
    """Whether rows [0, n_local) are all own particles (then the ghosts are the rows after them)."""
    for i in range(n_local):
        if wlocal[i] < 0.5:
            return False
    return True


@njit(cache=True)
def compact_rows(arr, idx):
    """arr[k] = arr[idx[k]] in place (idx ascending, so no row is overwritten before it is read)."""
    for k in range(idx.shape[0]):
        o = idx[k]
        for d in range(arr.shape[1]):
            arr[k, d] = arr[o, d]


@njit(cache=True)
def compact(arr, idx):
    for k in range(idx.shape[0]):
        arr[k] = arr[idx[k]]


@njit(cache=True)
def permute_rows(order, x, x2, v, v2, vt, vt2, has_vt, f, f2, has_f, ids, ids2, types, types2, w, w2):
    """Row k of every second array <- row order[k] of the first, in one pass."""
    for k in range(order.shape[0]):
        o = order[k]
        for d in range(3):
            x2[k, d] = x[o, d]
            v2[k, d] = v[o, d]
            if has_vt:
                vt2[k, d] = vt[o, d]
            if has_f:
                f2[k, d] = f[o, d]
        ids2[k] = ids[o]
        types2[k] = types[o]
        w2[k] = w[o]
