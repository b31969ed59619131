"""Verlet neighbour lists: an engine option around the same pair functions as the cell loop.

At dt = 0.005 a Lennard-Jones particle moves about 0.01 sigma per step, so a list of the pairs
within rc + skin stays valid for tens of steps. `VerletList(system, rc, skin)` keeps one for a
`ParticleSystem`, on any number of ranks:

- a *build* (when some particle of any rank has moved more than skin / 2 since the last one)
  migrates the particles, receives ghosts within the system's ghost width (>= rc + skin),
  recording the routes (`GhostPlan`), sorts own and ghost rows by cell (cells >= rc + skin),
  walks the engine's half-stencil segments and keeps the pairs within rc + skin as two CSR
  lists: pairs without a shift, and pairs across a wrapped periodic face, which carry a code
  (0..26) of their image shift. Ghost-ghost pairs are never listed;
- every other step only the ghosts' positions (and velocities) are refreshed along the plan's
  routes; rows keep their order and positions are not folded back into the box, so the lists
  and shifts stay right;
- in Newton mode (`ParticleSystem(newton=True)`: ghosts above the brick along the one split
  axis) each pair across ranks is listed once and the forces on the ghosts go back to their
  owners along the plan (`Decomposition.return_ghost_sums`); otherwise a pair with a ghost is
  computed on both of its ranks, weighted 1/2 in the energy and virial, its ghost force dropped.

`make_list_loop(pair_fn)` compiles the loop over the lists around any pair function of the cell
loop (`pairs.make_pair_loop`); the cut-off test is a multiply by 0/1 (about a third of the listed
pairs are beyond rc; a branch would mispredict), so a pair function must stay finite (not
necessarily zero) for rc <= r < rc + skin. Accumulators as the cell loop's (`pairs.N_ACC`).
"""
from __future__ import annotations

import time

import numpy as np
from numba import njit

from . import pairs
from .cells import CellGrid, sort_by_cell
from .decomposition import GhostPlan

NO_SHIFT = 13


def shift_table(box) -> np.ndarray:
    """[27, 3] image shifts indexed by code = 9 (sx + 1) + 3 (sy + 1) + (sz + 1), s in {-1, 0, 1}."""
    s = np.array([[a, b, c] for a in (-1, 0, 1) for b in (-1, 0, 1) for c in (-1, 0, 1)], float)
    return s * np.asarray(box, float)


@njit(cache=True)
def build_lists(cell_start, seg_ptr, seg_c0, seg_c1, seg_self, seg_shift, seg_xy, home_local, x, n, rcs2,
                cap0, cap1):
    """Half lists of the pairs within sqrt(rcs2): (start0, nbr0, start1, nbr1, code1, n0, n1).

    The engine sorts each cell by z and a segment is a strip of z-consecutive cells, so its rows
    are sorted by z: only the window z_i +- rcs is scanned (as i rises through its cell, the window
    of every strip only moves up: two pointers per strip), and a strip
    whose column (seg_xy: x_lo, x_hi, y_lo, y_hi of its image) is farther than rcs in x-y is skipped. Inside
    the window the candidates are kept branch-free (store, then advance by the test). The rows of
    a ghost home cell (home_local false) are not paired among themselves.
    n0 > cap0 or n1 > cap1 means the arrays were too small (call again with larger caps)."""
    rcs = np.sqrt(rcs2)
    start0 = np.zeros(n + 1, np.uint64)     # unsigned indices: numba then emits no negative-index
    start1 = np.zeros(n + 1, np.uint64)     # wrap-around code in the kernels (about 20% of a force pass)
    nbr0 = np.empty(cap0, np.uint32)
    nbr1 = np.empty(cap1, np.uint32)
    code1 = np.empty(cap1, np.uint8)
    k0 = 0
    k1 = 0
    full = False
    ncell = seg_ptr.shape[0] - 1
    wlo = np.zeros(64, np.int64)          # per strip of the home cell: the z window [wlo, whi)
    whi = np.zeros(64, np.int64)
    for h in range(ncell):
        s0 = seg_ptr[h]
        ns = seg_ptr[h + 1] - s0
        for q in range(ns):
            s = s0 + q
            wlo[q] = cell_start[h + 1] if seg_self[s] else cell_start[seg_c0[s]]
            whi[q] = wlo[q]
        jh = cell_start[h]                 # end of the home-cell window of the current i
        for i in range(cell_start[h], cell_start[h + 1]):
            start0[i] = k0
            start1[i] = k1
            if full:
                continue
            xi = x[i, 0]
            yi = x[i, 1]
            zi = x[i, 2]
            # the home cell above i, up to zi + rcs (rows sorted by z: the windows only move up)
            jh = max(jh, i + 1)
            while home_local[h] and jh < cell_start[h + 1] and x[jh, 2] < zi + rcs:
                jh += 1
            if k0 + jh - i > cap0:
                full = True
                continue
            for j in range(np.uint64(i + 1), np.uint64(jh)):
                dx = xi - x[j, 0]
                dy = yi - x[j, 1]
                dz = zi - x[j, 2]
                nbr0[k0] = j
                k0 += dx * dx + dy * dy + dz * dz < rcs2
            for q in range(ns):
                s = s0 + q
                sx = seg_shift[s, 0]
                sy = seg_shift[s, 1]
                sz = seg_shift[s, 2]
                hi = cell_start[seg_c1[s] + 1]
                j0 = wlo[q]
                while j0 < hi and x[j0, 2] + sz < zi - rcs:
                    j0 += 1
                wlo[q] = j0
                j1 = max(whi[q], j0)
                while j1 < hi and x[j1, 2] + sz < zi + rcs:
                    j1 += 1
                whi[q] = j1
                ex = max(seg_xy[s, 0] - xi, xi - seg_xy[s, 1], 0.0)
                ey = max(seg_xy[s, 2] - yi, yi - seg_xy[s, 3], 0.0)
                if ex * ex + ey * ey >= rcs2:
                    continue
                if sx != 0.0 or sy != 0.0 or sz != 0.0:
                    if k1 + j1 - j0 > cap1:
                        full = True
                        break
                    cx = 0 if sx < 0.0 else (2 if sx > 0.0 else 1)
                    cy = 0 if sy < 0.0 else (2 if sy > 0.0 else 1)
                    cz = 0 if sz < 0.0 else (2 if sz > 0.0 else 1)
                    code = 9 * cx + 3 * cy + cz
                    for j in range(np.uint64(j0), np.uint64(j1)):
                        dx = xi - x[j, 0] - sx
                        dy = yi - x[j, 1] - sy
                        dz = zi - x[j, 2] - sz
                        nbr1[k1] = j
                        code1[k1] = code
                        k1 += dx * dx + dy * dy + dz * dz < rcs2
                else:
                    if k0 + j1 - j0 > cap0:
                        full = True
                        break
                    for j in range(np.uint64(j0), np.uint64(j1)):
                        dx = xi - x[j, 0]
                        dy = yi - x[j, 1]
                        dz = zi - x[j, 2]
                        nbr0[k0] = j
                        k0 += dx * dx + dy * dy + dz * dz < rcs2
    start0[n] = k0
    start1[n] = k1
    if full:                     # report sizes that surely fit: every candidate of the window
        return start0, nbr0, start1, nbr1, code1, max(2 * cap0, k0 + 1), max(2 * cap1, k1 + 1)
    return start0, nbr0, start1, nbr1, code1, k0, k1


@njit(cache=True)
def max_displacement2(x, x0, n):
    m = 0.0
    for i in range(n):
        dx = x[i, 0] - x0[i, 0]
        dy = x[i, 1] - x0[i, 1]
        dz = x[i, 2] - x0[i, 2]
        m = max(m, dx * dx + dy * dy + dz * dz)
    return m


def make_list_loop(pair_fn, virial: bool = True):
    """Compile the loop over Verlet lists around `pair_fn` (cached on disk per pair function).

    loop(x, n_own, n, start0, nbr0, start1, nbr1, code1, shifts, rc2, data, par, f, acc): forces
    of the listed pairs within rc added to f (rows [0, n)); the diagonal of the virial and the
    energy weighted 0.5 (w_i + w_j) into acc as the cell loop does, w = 1 for rows below n_own
    and 0 for those above (own rows come first: n_own = n_local, or n in Newton mode) (the off-diagonal components
    and the pair count are not summed: MD's pressure needs the trace, and every flop here counts
    on the steps that measure); virial=False skips them."""

    @njit(fastmath=True)
    def list_loop(x, n_own, n, start0, nbr0, start1, nbr1, code1, shifts, rc2, data, par, f, acc):
        vxx = vyy = vzz = en = 0.0
        for i in range(n):
            xi = x[i, 0]
            yi = x[i, 1]
            zi = x[i, 2]
            wi = 1.0 if i < n_own else 0.0
            fxi = 0.0
            fyi = 0.0
            fzi = 0.0
            for pas in range(2):
                k0 = start0[i] if pas == 0 else start1[i]
                k1 = start0[i + 1] if pas == 0 else start1[i + 1]
                for k in range(k0, k1):
                    if pas == 0:
                        j = nbr0[k]
                        dx = xi - x[j, 0]
                        dy = yi - x[j, 1]
                        dz = zi - x[j, 2]
                    else:
                        j = nbr1[k]
                        c = code1[k]
                        dx = xi - x[j, 0] - shifts[c, 0]
                        dy = yi - x[j, 1] - shifts[c, 1]
                        dz = zi - x[j, 2] - shifts[c, 2]
                    r2 = dx * dx + dy * dy + dz * dz
                    inside = 1.0 if r2 < rc2 else 0.0
                    fx, fy, fz, e = pair_fn(i, j, dx, dy, dz, r2, data, par)
                    fx *= inside
                    fy *= inside
                    fz *= inside
                    fxi += fx
                    fyi += fy
                    fzi += fz
                    f[j, 0] -= fx
                    f[j, 1] -= fy
                    f[j, 2] -= fz
                    if virial:
                        w = 0.5 * (wi + (1.0 if j < n_own else 0.0))     # (a compare, not a load)
                        vxx += w * dx * fx
                        vyy += w * dy * fy
                        vzz += w * dz * fz
                        en += w * inside * e
            f[i, 0] += fxi
            f[i, 1] += fyi
            f[i, 2] += fzi
        acc[pairs.VXX] += vxx
        acc[pairs.VYY] += vyy
        acc[pairs.VZZ] += vzz
        acc[pairs.ENERGY] += en

    list_loop._cache = pairs._PairLoopCache(list_loop.py_func,
                                            f"list:{pairs._source_digest(pair_fn)}:virial={virial}")
    return list_loop


class VerletList:
    """Verlet lists of a ParticleSystem's own and ghost rows, the ghosts kept between builds."""

    def __init__(self, system, rc: float, skin: float):
        dec = system.dec
        self.system = system
        self.rc = float(rc)
        self.skin = float(skin)
        rcs = self.rc + self.skin
        if skin <= 0:
            raise ValueError(f"skin: must be > 0 for Verlet lists, got {skin:g}")
        if np.any(dec.box[dec.wrap] < 2.0 * rcs):
            raise ValueError(f"skin: the box {list(dec.box)} is smaller than 2 (rc + skin) = {2 * rcs:g}")
        if np.any(~dec.wrap) and dec.rc < rcs - 1e-12:
            raise ValueError(f"skin: the ghost layer {dec.rc:g} is thinner than rc + skin = {rcs:g}")
        g = self.grid = CellGrid.build(dec.lo, dec.hi, rcs, dec.ghost_lo, dec.ghost_hi, dec.wrap, dec.box)
        self.shifts = shift_table(dec.box)
        plain = np.empty(g.n_cells, np.int64)           # plain index (cx * ny + cy) * nz + cz of each cell
        plain[g.cell_index] = np.arange(g.n_cells)
        cx = plain[g.seg_c0] // (g.ncell[1] * g.ncell[2])
        cy = (plain[g.seg_c0] // g.ncell[2]) % g.ncell[1]
        x0 = g.origin[0] + cx * g.width[0] + g.seg_shift[:, 0]
        y0 = g.origin[1] + cy * g.width[1] + g.seg_shift[:, 1]
        self.seg_xy = np.stack([x0, x0 + g.width[0], y0, y0 + g.width[1]], 1)   # column bounds of each strip
        self.x0 = np.zeros((0, 3))
        self.builds = 0
        self.cap = (16, 16)
        self.lists = None
        self.plan = None

    def needs_build(self) -> bool:
        """Whether a particle of any rank moved more than skin / 2 since the last build (collective)."""
        p = self.system.p
        mine = (self.lists is None or self.x0.shape[0] != p.n_local
                or max_displacement2(p.x, self.x0, p.n_local) > 0.25 * self.skin * self.skin)
        return self.system.dec.any_rank(mine)

    def update(self, t: float, velocities: bool = True) -> bool:
        """Build the lists if needed, else refresh the ghosts' positions (and velocities); returns
        whether it built (the rows are reordered then)."""
        if self.needs_build():
            self.build(t)
            return True
        self.system.dec.refresh_ghosts(self.system.p, self.plan, velocities)
        return False

    def build(self, t: float) -> None:
        """Migrate, receive ghosts along a new plan, sort own and ghost rows by cell, build the lists."""
        system = self.system
        p, dec, g = system.p, system.dec, self.grid
        p.drop_ghosts()
        dec.migrate(p, t)
        plan = GhostPlan()
        dec.exchange_ghosts(p, t, plan)
        n = p.n
        keys = g.keys(p.x[:n], p.wlocal[:n])
        order, start = sort_by_cell(keys, p.x[:n, 2].copy(), g.n_cells)
        p.permute(order)
        plan.permuted(order)
        self.plan = plan
        x = p.x
        rcs2 = (self.rc + self.skin) ** 2
        cap0, cap1 = self.cap
        if cap0 < n:             # first build: half the neighbours within rc + skin, with room to spare
            rho = p.n_local / max(float(np.prod(dec.hi - dec.lo)), 1e-300)
            per = 2.0 / 3.0 * np.pi * (self.rc + self.skin) ** 3 * rho
            cap0 = cap1 = int(1.5 * per * n) + 4096
        while True:
            out = build_lists(start, g.seg_ptr, g.seg_c0, g.seg_c1, g.seg_self, g.seg_shift, self.seg_xy,
                              g.home_local, x, n, rcs2, cap0, cap1)
            k0, k1 = out[5], out[6]
            if k0 <= cap0 and k1 <= cap1:
                break
            cap0, cap1 = max(cap0, int(1.3 * k0) + 1024), max(cap1, int(1.3 * k1) + 1024)
        self.cap = (cap0, cap1)
        self.lists = out[:5]
        self.x0 = p.x[: p.n_local].copy()
        self.builds += 1

    def pairs(self, loop, data, par, acc=None) -> np.ndarray:
        """Forces of the listed pairs into p.f (zeroed here; in Newton mode the ghosts' forces
        added to their owners); returns the accumulators."""
        system = self.system
        p = system.p
        if acc is None:
            acc = np.zeros(pairs.N_ACC)
        p.f[: p.n] = 0.0
        t_start = time.perf_counter()
        n_own = p.n if system.dec.newton else p.n_local
        loop(p.x, n_own, p.n, *self.lists, self.shifts, self.rc * self.rc, data, par, p.f, acc)
        system.pair_s += time.perf_counter() - t_start
        if system.dec.newton:
            system.dec.return_ghost_sums(p, self.plan, p.f)
        return acc

    @property
    def n_pairs(self) -> int:
        start0, _, start1, _, _ = self.lists
        return int(start0[-1] + start1[-1])
