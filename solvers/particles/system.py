"""One rank's particle system: its brick, its particles, its cell grid, and the per-step refresh.

    system = ParticleSystem(comm, box, periodic, rc, shear_rate=None)
    system.set_particles(x, v, ids, types)     # global arrays; every rank keeps what it owns
    system.refresh(t)                          # fold/migrate, ghosts, sort by cell
    system.pair(loop, data, par)               # forces into system.p.f, returns the accumulators
    system.refresh_pairs(t, pair_pass)         # both, the interior pairs while the ghosts travel

A step of a solver: `p.drop_ghosts()`, move own particles, `refresh(t)` and pair loops (or
`refresh_pairs`), kick. With Verlet lists (`verlet.VerletList(system, rc, skin)`, ghost width
>= rc + skin) a step is instead `update(t)` (a build, or the ghosts refreshed) and `pairs(...)`.

`ghost` (default rc) is the width of the ghost layer: wider than the pair cut-off where a solver
needs more of its neighbours' particles (bond partners, a Verlet skin); `set_cutoff` changes the
pair cut-off of the cell loop up to that width.

With `newton=True` (pair forces equal and opposite) and ghosts along one split axis only, a pair
across ranks is computed once and the forces on ghosts go back to their owners
(`Decomposition.add_ghost_sums`); pair loops then weigh every pair fully (`pair_weights`).
"""
from __future__ import annotations

import time

import numpy as np

from . import pairs
from .cells import CellGrid, sort_by_cell
from .decomposition import Decomposition, DecompositionError
from .state import Particles


class ParticleSystem:
    def __init__(self, comm, box, periodic, rc, shear_rate=None, grid=None, separate_vt=False,
                 timeout: float = 120.0, newton: bool = False, ghost: float | None = None):
        self.dec = Decomposition(comm, box, periodic, rc if ghost is None else max(ghost, rc),
                                 shear_rate=shear_rate, grid=grid, timeout=timeout, newton=newton)
        self.box = self.dec.box
        self.p = Particles(1024, separate_vt=separate_vt)
        self.set_cutoff(rc)
        self._no_pvir = np.zeros((1, 6))
        self._ones = np.ones(0)
        self.sort_s = 0.0                  # wall seconds spent sorting, and in the pair passes
        self.pair_s = 0.0

    @property
    def rank(self) -> int:
        return self.dec.rank

    def set_cutoff(self, rc: float) -> None:
        """The pair cut-off of the cell loop (its grid is rebuilt), at most the ghost width."""
        if rc > self.dec.rc + 1e-12:
            raise ValueError(f"rc: the cut-off {rc:g} exceeds the ghost layer {self.dec.rc:g} this system was built for")
        self.rc = float(rc)
        d = self.dec
        self.grid = CellGrid.build(d.lo, d.hi, self.rc, d.ghost_lo, d.ghost_hi, d.wrap, d.box)
        self.cell_start = np.zeros(self.grid.n_cells + 1, np.int64)

    def pair_weights(self):
        """The per-row weights pair loops give the virial and energy of a pair, 0.5 (w_i + w_j):
        1 for own rows and 0 for ghosts (a pair with a ghost is computed on both ranks), or 1 for
        all rows in Newton mode (computed once)."""
        if not self.dec.newton:
            return self.p.wlocal
        if len(self._ones) < self.p.capacity:
            self._ones = np.ones(self.p.capacity)
        return self._ones

    def set_particles(self, x, v, ids, types) -> None:
        """Own the particles of the global arrays that lie in this brick (positions inside the box)."""
        x = np.asarray(x, float)
        mine = self.dec.owns(x)
        self.p.set_local(x[mine], np.asarray(v, float)[mine], np.asarray(ids)[mine], np.asarray(types)[mine])

    def refresh(self, t: float) -> None:
        """Fold and migrate own particles, receive ghosts, sort everything by cell."""
        p = self.p
        p.drop_ghosts()
        self.dec.exchange(p, t)
        self.sort()

    def sort(self, first_row: int = 0) -> None:
        """Sort the rows by cell; with first_row > 0 only rows [first_row, n), the rows before it
        being the interior cells' particles, already sorted (`refresh_pairs`)."""
        t_start = time.perf_counter()
        p = self.p
        n = p.n
        keys = self.grid.keys(p.x[first_row:n], p.wlocal[first_row:n])
        if first_row == 0:
            order, self.cell_start = sort_by_cell(keys, p.x[:n, 2], self.grid.n_cells)
            p.permute(order)
        else:
            c0 = self.grid.n_interior
            if len(keys) and keys.min() < c0:
                raise DecompositionError("dt: a particle moved more than one cell (rc) in one step;"
                                         " reduce dt")
            order, start = sort_by_cell(keys - c0, p.x[first_row:n, 2], self.grid.n_cells - c0)
            p.permute_tail(order, first_row)
            self.cell_start[c0:] = start + first_row
        self.sort_s += time.perf_counter() - t_start

    def pair(self, loop, data, par, acc=None, zero=True, pvir=None):
        """Run a pair loop over the current cells; forces land in p.f (ghost rows discarded, or
        in Newton mode added to their owners).

        pvir: [>= n, 6] per-particle virial shares for loops compiled with per_particle=True.
        zero=False adds to p.f; in Newton mode that is not allowed (the ghost rows' sums are
        returned to their owners after every loop).
        """
        p = self.p
        if acc is None:
            acc = np.zeros(pairs.N_ACC)

        def pair_pass(grid_args):
            loop(*grid_args, p.x, self.pair_weights(), self.rc * self.rc, data, par, p.f, acc,
                 self._no_pvir if pvir is None else pvir)

        if zero:
            self.pairs_now(pair_pass, tuple if pvir is None else (lambda: [pvir]))
        elif self.dec.newton:
            raise ValueError("pair(zero=False): not in Newton mode, where the ghost rows are returned after every loop")
        else:
            self._timed(pair_pass, pairs.pair_loop_args(self.grid, self.cell_start))
        return acc

    def pairs_now(self, pair_pass, ghost_sums=tuple) -> None:
        """The pair forces over all current cells (p.f zeroed here): pair_pass as for
        `refresh_pairs`. In Newton mode first the pairs with a ghost, then the others while the
        ghost rows of p.f and of the arrays ghost_sums() returns travel to their owners."""
        p = self.p
        p.f[: p.n] = 0.0
        if not self.dec.newton:
            self._timed(pair_pass, pairs.pair_loop_args(self.grid, self.cell_start))
            return
        self._timed(pair_pass, pairs.pair_loop_args(self.grid, self.cell_start, "ghost"))
        sums = self.dec.start_ghost_sums(p, [p.f, *ghost_sums()])
        self._timed(pair_pass, pairs.pair_loop_args(self.grid, self.cell_start, "local"))
        self.dec.finish_ghost_sums(p, sums)

    def refresh_pairs(self, t: float, pair_pass, ghost_sums=tuple) -> None:
        """`refresh(t)` and the pair forces (p.f zeroed here), with messages in flight while pairs
        that do not need them run.

        pair_pass(grid_args) runs the solver's pair loop over `grid_args` (as `pair_loop_args`
        gives them), reading the particle arrays from p when called (appending ghosts may
        reallocate them). With ghosts on both sides, once over the interior cells while the
        ghosts travel, then over the rest once they and the immigrants are in. In Newton mode
        (`pairs_now`) the ghosts are in first, and the sums on them (p.f and the arrays
        ghost_sums() returns, such as per-particle virials) travel back while the pairs without
        ghosts run: measured on 2 ranks, one sort of everything beats the overlap with a second
        sort of the boundary rows there. Without ghosts, one pass. Own particles are rows
        [0, n_local) after it, as after `refresh`.
        """
        p = self.p
        if self.dec.newton or not self.grid.split:
            self.refresh(t)
            self.pairs_now(pair_pass, ghost_sums)
            return
        p.drop_ghosts()
        pending = self.dec.start_exchange(p, t)
        self.sort()                        # own particles (and the ghosts of earlier axes)
        p.f[: p.n] = 0.0
        self._timed(pair_pass, pairs.pair_loop_args(self.grid, self.cell_start, "interior"))
        first = int(self.cell_start[self.grid.n_interior])    # rows of boundary and ghost cells
        self.dec.finish_exchange(p, pending)
        self.sort(first)
        p.f[first: p.n] = 0.0              # the interior pass touched interior rows only
        self._timed(pair_pass, pairs.pair_loop_args(self.grid, self.cell_start, "rest"))

    def _timed(self, pair_pass, grid_args):
        t_start = time.perf_counter()
        pair_pass(grid_args)
        self.pair_s += time.perf_counter() - t_start

    def local_rows(self):
        return self.p.local_view()

    def gather(self, *names):
        """Own particles of every rank on rank 0, sorted by id: arrays named from x, v, f, id, type."""
        p = self.p
        rows = p.local_view()
        got = self.dec.gather_rows(*[getattr(p, name)[rows] for name in ("id",) + tuple(names)])
        if got[0] is None:
            return None
        order = np.argsort(got[0], kind="stable")
        return {name: arr[order] for name, arr in zip(("id",) + tuple(names), got)}
