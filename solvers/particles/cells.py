"""Cell grids, the half-stencil table with periodic shifts, and the sort by cell.

A rank's grid covers its own region, plus one layer of ghost cells on every side where it
receives ghost particles (decomposed or Lees-Edwards axes). An axis that is periodic and not
split between ranks is *wrapped*: no ghosts, the stencil reaches across the boundary with a
shift vector instead. Cells are at least rc wide, so every pair within rc lies in the same or
adjacent cells.

Cells are numbered by class: first the *interior* local cells (no ghost cell among their
neighbours), then the *boundary* local cells, then the ghost cells; inside a class in the order
(cx * ny + cy) * nz + cz, so a z-run of one column is contiguous. Sorted by cell, a rank's own
particles are rows [0, n_local) and the ghosts follow; and the pairs among interior cells
can be computed before the ghosts (and the immigrants, which land in boundary cells) arrive
(`pair_loop_args(..., part="interior")`, then `part="rest"`). Cut the other way, the pairs with a
ghost (`part="ghost"`) complete the forces on the ghosts, which Newton mode sends back while the
others (`part="local"`) run. Without ghost layers every cell is interior and the numbering is the
plain one.

The stencil table lists, for every home cell, its forward neighbours (the home cell itself from
i+1 on, z+1, and the four columns (1,-1), (1,0), (1,1), (0,1) at z-1..z+1) as *segments*:
runs of consecutive cells of one class sharing one shift vector, so a strip of three z-adjacent
cells is one contiguous slice of the sorted particle arrays. A ghost home cell keeps only
segments of local cells (ghost-ghost pairs are never visited). The table is built once per grid;
the sort by cell (a counting sort, then by z inside each cell) runs every step, which keeps the
pair loop's memory access sequential and makes the particle order a function of the positions
only (so a restarted run repeats a never-stopped one bit for bit).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

COLUMNS = ((0, 0), (0, 1), (1, -1), (1, 0), (1, 1))


@dataclass
class CellGrid:
    """A grid of cells over a rank's region and its ghost layers."""

    origin: np.ndarray      # [3] corner of cell (0, 0, 0)
    width: np.ndarray       # [3] cell widths (>= rc)
    ncell: np.ndarray       # [3] cells per axis, ghost layers included
    local_lo: np.ndarray    # [3] first local cell per axis
    local_hi: np.ndarray    # [3] one past the last local cell per axis
    wrap: np.ndarray        # [3] bool: periodic axis wrapped inside this rank (no ghosts)
    length: np.ndarray      # [3] box length along wrapped axes (shift size)
    seg_ptr: np.ndarray = None
    seg_c0: np.ndarray = None
    seg_c1: np.ndarray = None
    seg_self: np.ndarray = None
    seg_shift: np.ndarray = None
    home_local: np.ndarray = None   # [n_cells] bool: the cell is a local (not ghost) cell
    cell_index: np.ndarray = None   # [n_cells] number of the cell at plain index (cx * ny + cy) * nz + cz
    n_interior: int = 0             # cells [0, n_interior) are interior, [n_interior, n_local_cells) boundary
    n_local_cells: int = 0
    parts: dict = None              # "interior", "rest", "ghost", "local": (seg_ptr, c0, c1, self, shift, home_pairs)

    @classmethod
    def build(cls, lo, hi, rc, ghost_lo, ghost_hi, wrap, length):
        """Grid over [lo, hi) with a ghost layer of one cell where ghost_lo/ghost_hi say so."""
        lo, hi = np.asarray(lo, float), np.asarray(hi, float)
        n_local = np.maximum(np.floor((hi - lo) / rc + 1e-9).astype(np.int64), 1)
        width = (hi - lo) / n_local
        glo = np.asarray(ghost_lo, bool).astype(np.int64)
        ghi = np.asarray(ghost_hi, bool).astype(np.int64)
        ncell = n_local + glo + ghi
        grid = cls(lo - glo * width, width, ncell, glo.copy(), glo + n_local,
                   np.asarray(wrap, bool), np.asarray(length, float))
        c = np.stack(np.meshgrid(*[np.arange(n) for n in ncell], indexing="ij"), -1).reshape(-1, 3)
        local = np.all((c >= grid.local_lo) & (c < grid.local_hi), axis=1)
        # a local cell next to a ghost layer is a boundary cell
        near_ghost = np.any((glo.astype(bool) & (c == grid.local_lo)) | (ghi.astype(bool) & (c == grid.local_hi - 1)),
                            axis=1)
        cell_class = np.where(local, np.where(near_ghost, 1, 0), 2)
        order = np.argsort(cell_class, kind="stable")           # plain index of each numbered cell
        grid.cell_index = np.empty(len(order), np.int64)
        grid.cell_index[order] = np.arange(len(order))
        grid.n_interior = int(np.count_nonzero(cell_class == 0))
        grid.n_local_cells = int(np.count_nonzero(local))
        grid.home_local = local[order]
        klass = cell_class[order]
        (grid.seg_ptr, grid.seg_c0, grid.seg_c1, grid.seg_self,
         grid.seg_shift) = stencil_table(grid.ncell, grid.local_lo, grid.local_hi,
                                         grid.wrap.astype(np.int64), grid.length, order, grid.cell_index, cell_class)
        # the table cut in two parts twice: pairs among interior cells and the rest; pairs with a
        # ghost and those without (a segment is a run of cells of one class)
        home = np.repeat(np.arange(grid.n_cells), np.diff(grid.seg_ptr))
        inner = (klass[home] == 0) & (klass[grid.seg_c0] == 0)
        ghostly = (klass[home] == 2) | (klass[grid.seg_c0] == 2)
        grid.parts = {}
        for name, mask, pairs_at_home in (("interior", inner, grid.home_local & (klass == 0)),
                                          ("rest", ~inner, grid.home_local & (klass != 0)),
                                          ("ghost", ghostly, np.zeros(grid.n_cells, bool)),
                                          ("local", ~ghostly, grid.home_local)):
            ptr = np.zeros(grid.n_cells + 1, np.int64)
            ptr[1:] = np.cumsum(np.bincount(home[mask], minlength=grid.n_cells))
            grid.parts[name] = (ptr, grid.seg_c0[mask].copy(), grid.seg_c1[mask].copy(), grid.seg_self[mask].copy(),
                                grid.seg_shift[mask].copy(), pairs_at_home)
        return grid

    @property
    def split(self) -> bool:
        """Whether the grid has ghost cells (then the interior pairs can run before the ghosts arrive)."""
        return self.n_local_cells < self.n_cells

    @property
    def n_cells(self) -> int:
        return int(self.ncell[0] * self.ncell[1] * self.ncell[2])    # (np.prod costs some 10 us a call)

    def keys(self, x, local):
        """Cell number of every particle (own ones clamped into the local cells); local: bools, or
        the 1/0 weights `wlocal`."""
        return cell_keys(x, local, self.origin, 1.0 / self.width, self.ncell, self.local_lo, self.local_hi,
                         self.cell_index)


@njit(cache=True)
def stencil_table(ncell, local_lo, local_hi, wrap, length, order, cell_index, cell_class):
    """Segments of every numbered home cell (order: plain index of each numbered cell)."""
    nx, ny, nz = ncell[0], ncell[1], ncell[2]
    ntot = nx * ny * nz
    cap = ntot * 12 + 1
    ptr = np.zeros(ntot + 1, np.int64)
    c0 = np.empty(cap, np.int64)
    c1 = np.empty(cap, np.int64)
    selfseg = np.zeros(cap, np.bool_)
    shift = np.zeros((cap, 3))
    cols = np.array([[0, 0], [0, 1], [1, -1], [1, 0], [1, 1]])
    nseg = 0
    for h in range(ntot):
        raw = order[h]
        cx, cy, cz = raw // (ny * nz), (raw // nz) % ny, raw % nz
        home_local = (local_lo[0] <= cx < local_hi[0] and local_lo[1] <= cy < local_hi[1]
                      and local_lo[2] <= cz < local_hi[2])
        for col in range(5):
            tx, sx, okx = _wrap_axis(cx + cols[col, 0], nx, wrap[0], length[0])
            ty, sy, oky = _wrap_axis(cy + cols[col, 1], ny, wrap[1], length[1])
            if not (okx and oky):
                continue
            col_local = local_lo[0] <= tx < local_hi[0] and local_lo[1] <= ty < local_hi[1]
            dz0 = 0 if col == 0 else -1
            open_run = False
            for dz in range(dz0, 2):
                tz, sz, okz = _wrap_axis(cz + dz, nz, wrap[2], length[2])
                if not okz:
                    open_run = False
                    continue
                target_local = col_local and local_lo[2] <= tz < local_hi[2]
                if not (home_local or target_local):
                    open_run = False
                    continue
                if col == 0 and dz == 0 and not home_local:
                    open_run = False      # ghost-ghost pairs inside a ghost cell
                    continue
                traw = (tx * ny + ty) * nz + tz
                c = cell_index[traw]
                if (open_run and c == c1[nseg - 1] + 1 and cell_class[traw] == cell_class[order[c1[nseg - 1]]]
                        and shift[nseg - 1, 0] == sx and shift[nseg - 1, 1] == sy and shift[nseg - 1, 2] == sz):
                    c1[nseg - 1] = c
                else:
                    c0[nseg] = c
                    c1[nseg] = c
                    shift[nseg, 0] = sx
                    shift[nseg, 1] = sy
                    shift[nseg, 2] = sz
                    selfseg[nseg] = col == 0 and dz == 0
                    nseg += 1
                    open_run = True
        ptr[h + 1] = nseg
    return ptr, c0[:nseg].copy(), c1[:nseg].copy(), selfseg[:nseg].copy(), shift[:nseg].copy()


@njit(inline="always")
def _wrap_axis(c, n, wrap, length):
    """(cell, shift of the image, exists) for a neighbour coordinate c on an axis of n cells."""
    if c < 0:
        if wrap:
            return c + n, -length, True
        return c, 0.0, False
    if c >= n:
        if wrap:
            return c - n, length, True
        return c, 0.0, False
    return c, 0.0, True


@njit(cache=True)
def cell_keys(x, local, origin, inv_w, ncell, local_lo, local_hi, cell_index):
    n = x.shape[0]
    keys = np.empty(n, np.int64)
    for i in range(n):
        key = 0
        for d in range(3):
            k = int(np.floor((x[i, d] - origin[d]) * inv_w[d]))
            if local[i] > 0.5:
                k = min(max(k, local_lo[d]), local_hi[d] - 1)
            else:
                k = min(max(k, 0), ncell[d] - 1)
            key = key * ncell[d] + k
        keys[i] = cell_index[key]
    return keys


@njit(cache=True)
def sort_by_cell(keys, z, n_cells):
    """Permutation sorting particles by cell, then by z inside a cell; and the cell starts."""
    n = keys.shape[0]
    start = np.zeros(n_cells + 1, np.int64)
    for i in range(n):
        start[keys[i] + 1] += 1
    for c in range(n_cells):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    order = np.empty(n, np.int64)
    for i in range(n):
        k = keys[i]
        order[fill[k]] = i
        fill[k] += 1
    for c in range(n_cells):            # insertion sort by z inside each cell (a few particles)
        for a in range(start[c] + 1, start[c + 1]):
            o = order[a]
            zo = z[o]
            b = a - 1
            while b >= start[c] and z[order[b]] > zo:
                order[b + 1] = order[b]
                b -= 1
            order[b + 1] = o
    return order, start


def half_stencil_pairs_np(x, box, rc):
    """Brute-force reference: all pairs i < j within rc under the minimum image (periodic box)."""
    box = np.asarray(box, float)
    d = x[:, None, :] - x[None, :, :]
    d -= box * np.round(d / box)
    r2 = (d ** 2).sum(-1)
    i, j = np.nonzero(np.triu(r2 < rc * rc, 1))
    return i, j, d[i, j]
