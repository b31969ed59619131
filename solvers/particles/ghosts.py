"""Migration and ghosts of the brick decomposition, axis by axis (the `Decomposition` methods).

Ghosts are exchanged axis by axis (x, then y with the x-ghosts, then z), so edge and corner
ghosts arrive without diagonal messages. Migration is staged the same way; a particle may move
at most one brick per step. `exchange` is `start_exchange` (all but the last axis's messages
received; those sent) and `finish_exchange` (received): between the two a solver computes what
needs no ghosts. Values of ghosts (`exchange_ghost_values`) follow the same routes; in Newton
mode the sums on the ghosts go back to their owners (`add_ghost_sums`, matched by id).

A *ghost plan* (`GhostPlan`, recorded by `exchange_ghosts(p, t, plan)`) keeps which rows went to
which neighbour and which rows the ghosts landed in; until the next exchange, `refresh_ghosts`
sends only the new positions (and velocities) of the same rows, and `return_ghost_sums` the
forces on the ghosts back along the same routes (Verlet lists, verlet.py).
"""
from __future__ import annotations

import time

import numpy as np

from .packing import (_add_rows, _assign_by_id, _fold, _lower_band, _match_ids, _pack_refresh, _select_pack,
                      _unpack_append, _unpack_refresh, _value_band)

TAG_VALUES = 2                 # added to the two message tags for messages of ghost values
TAG_SUMS = 4                   # and for the sums on ghosts returned to their owners
TAG_REFRESH = 6                # and for the ghost refreshes of a ghost plan
TAG_RETURN = 8                 # and for the sums returned along a ghost plan


class DecompositionError(ValueError):
    """A box or processor grid that cannot work (the message names the parameter)."""



class GhostPlan:
    """The routes of one ghost exchange, axis by axis: the rows sent down and up, their periodic
    image shift, and the rows the ghosts from above and from below were appended to. Rows are
    those of the particle arrays; `permuted` follows a reordering of them."""

    def __init__(self):
        self.axes = []      # [d, rows_lo, rows_hi, image_lo, image_hi, from_hi_rows, from_lo_rows]

    def permuted(self, order: np.ndarray) -> None:
        """The rows after p.permute(order) (new row k = old row order[k])."""
        inv = np.empty(len(order), np.int64)
        inv[order] = np.arange(len(order))
        for entry in self.axes:
            for k in (1, 2, 5, 6):
                entry[k] = inv[entry[k]]

    @property
    def n_ghosts(self) -> int:
        return int(sum(len(e[5]) + len(e[6]) for e in self.axes))


class GhostExchange:
    """Migration, ghost layers, ghost values and sums of a `Decomposition` (its geometry: box, dims,
    coords, lo/hi, periodic, wrap, ghost_lo/hi, band_lo/hi, newton_axis, le; its `messages`)."""

    # ------------------------------------------------------------------ migration and ghosts
    def migrate(self, p, t: float) -> None:
        """Fold positions and move particles that left this brick to their owner (no ghosts)."""
        self.exchange(p, t, ghosts=False)

    def exchange_ghosts(self, p, t: float, plan: GhostPlan | None = None) -> None:
        """Append ghost copies of the particles within rc of this brick's faces (after `migrate`);
        with a plan, record the routes in it (for `refresh_ghosts` and `return_ghost_sums`)."""
        if plan is not None and self.le:
            raise DecompositionError("ghost plans: not under Lees-Edwards (the image shift changes in time)")
        self._plan = plan
        try:
            self.exchange(p, t, migrate=False)
        finally:
            self._plan = None

    def exchange(self, p, t: float, migrate: bool = True, ghosts: bool = True) -> None:
        """Fold positions, move particles that left this brick to their owner, receive ghosts.

        Call with no ghosts present (`migrate` and `exchange_ghosts` do the two halves apart).
        Axis by axis, one message per direction carries both the
        emigrants (which become the receiver's own particles) and the ghost band (own particles
        and earlier ghosts within rc of the face). An emigrant that is still within rc of the
        face it crossed stays here as a ghost, so the receiver does not send it back. Wrapped
        axes are folded first, so every ghost image is consistent.
        """
        self.finish_exchange(p, self.start_exchange(p, t, migrate, ghosts))

    def start_exchange(self, p, t: float, migrate: bool = True, ghosts: bool = True):
        """The first part of `exchange`: everything up to the messages of the last axis, which are
        sent but not received. Work that needs no ghosts and no immigrants (the interior pairs) can
        run before `finish_exchange(p, pending)` receives them."""
        t_start = time.perf_counter()
        try:
            delta, U = self.le_offset(t), self.le_velocity
            fold = (self.dims == 1) & self.periodic
            if migrate and fold.any():
                _fold(p.x[: p.n], p.v[: p.n], p.vt[: p.n], p.separate_vt, fold, self.box, self.le, delta, U)
            axes = [d for d in range(3)
                    if (self.dims[d] > 1 and migrate) or (ghosts and self._ghost_route(d))]
            pending = None
            for d in axes:
                if pending is not None:
                    self._receive_axis(p, pending)
                pending = self._send_axis(p, d, migrate, ghosts, delta, U)
            return pending
        finally:
            self.exchange_s += time.perf_counter() - t_start

    def finish_exchange(self, p, pending) -> None:
        """Receive what `start_exchange` left in flight: immigrants and ghosts appended to p."""
        if pending is None:
            return
        t_start = time.perf_counter()
        try:
            self._receive_axis(p, pending)
        finally:
            self.exchange_s += time.perf_counter() - t_start

    def _send_axis(self, p, d, migrate, ghosts, delta, U):
        """Select, pack and send along axis d the emigrants and the ghost band; drop the emigrants."""
        split = self.dims[d] > 1 and migrate
        # a brick on the box face of a non-periodic axis sends nothing across that face
        send_lo = bool(self.periodic[d] or self.coords[d] > 0)
        send_hi = bool(self.periodic[d] or self.coords[d] < self.dims[d] - 1)
        # crossing the box face: periodic image (and the Lees-Edwards shift on the gradient axis)
        image_lo = 1.0 if self.periodic[d] and self.coords[d] == 0 else 0.0
        image_hi = -1.0 if self.periodic[d] and self.coords[d] == self.dims[d] - 1 else 0.0
        to_lo, to_hi, leave, stay, rows_lo, rows_hi = _select_pack(
            p.x, p.v, p.vt, p.separate_vt, p.id, p.type, p.wlocal, p.n, d, self.lo[d], self.hi[d], self.rc,
            split, send_lo, send_hi, bool(ghosts and self.band_lo[d]), bool(ghosts and self.band_hi[d]),
            bool(ghosts and self.ghost_lo[d]), bool(ghosts and self.ghost_hi[d]),
            image_lo, image_hi, self.box, self.le and d == 1, delta, U)
        p.make_ghosts(stay)                       # emigrants still within rc stay here as ghosts
        p.remove(leave)
        if self._plan is not None:      # (ghosts only: nothing left or stayed)
            self._plan.axes.append([d, rows_lo, rows_hi, image_lo, image_hi, None, None])
        return self.messages.post(d, to_lo, to_hi)

    def _receive_axis(self, p, pending) -> None:
        """Append what arrived along the pending axis: immigrants as own particles, the rest as ghosts."""
        d = pending[0]
        tol = 1e-9 * self.box[d]
        landed = []
        for buf in self.messages.collect(pending, "particle exchange"):
            landed.append(np.arange(p.n, p.n + len(buf), dtype=np.int64))
            if len(buf) == 0:
                continue
            p.reserve(p.n + len(buf))
            n_mig = _unpack_append(buf, p.separate_vt, p.x, p.v, p.vt, p.id, p.type, p.f, p.wlocal, p.n, d,
                                   self.lo[d] - tol, self.hi[d] + tol)
            if n_mig < 0:
                raise DecompositionError(
                    f"dt: a particle moved more than one brick ({self.box[d] / self.dims[d]:g} wide) along"
                    f" axis {'xyz'[d]} in one step; reduce dt or use fewer ranks")
            p.n += len(buf)
            p.n_local += n_mig
        if self._plan is not None:
            self._plan.axes[-1][5:7] = landed

    def refresh_ghosts(self, p, plan: GhostPlan, velocities: bool = True) -> None:
        """Give the ghost rows of the plan their owners' current positions (and velocities), along
        the plan's routes axis by axis (a ghost of an earlier axis is sent on as it was received)."""
        t_start = time.perf_counter()
        try:
            cols = 6 if velocities else 3
            for d, rows_lo, rows_hi, image_lo, image_hi, from_hi, from_lo in plan.axes:
                bufs = [_pack_refresh(p.x, p.v, rows, cols, d, sign * self.box[d])
                        for rows, sign in ((rows_lo, image_lo), (rows_hi, image_hi))]
                got_hi, got_lo = self.messages.collect(self.messages.post(d, bufs[0], bufs[1], TAG_REFRESH), "ghost refresh")
                for rows, got in ((from_hi, got_hi), (from_lo, got_lo)):
                    if len(got) != len(rows):
                        raise DecompositionError("ghost refresh: a neighbour sent another number of rows than"
                                                 " at the exchange that made the plan")
                    _unpack_refresh(got, p.x, p.v, rows, cols)
        finally:
            self.exchange_s += time.perf_counter() - t_start

    def return_ghost_sums(self, p, plan: GhostPlan, arr: np.ndarray) -> None:
        """Add the ghost rows of arr ([n, k] floats with the rows of p, forces) to their owners'
        rows, along the plan's routes backwards (Newton's third law across ranks with a plan)."""
        t_start = time.perf_counter()
        try:
            for d, rows_lo, rows_hi, _, _, from_hi, from_lo in reversed(plan.axes):
                got_hi, got_lo = self.messages.collect(self.messages.post(d, arr[from_lo], arr[from_hi], TAG_RETURN),
                                               "ghost sums")
                _add_rows(arr, rows_lo, got_lo, 0)
                _add_rows(arr, rows_hi, got_hi, 0)
        finally:
            self.exchange_s += time.perf_counter() - t_start

    def exchange_ghost_values(self, p, values: np.ndarray) -> None:
        """Give every ghost row of p its owner's value: values [n] or [n, k] (floats, rows of p).

        For quantities only the owner knows completely (an SPH density after the first pair pass).
        Along the routes of the ghost exchange, axis by axis: a brick sends (id, value) of its rows
        in the band of each face, own particles and the ghosts of earlier axes (whose values are
        final by then: a ghost came along the last axis it lies outside the brick); the receiver
        writes them into its ghost rows of the same id (every periodic image of a particle).
        """
        n = p.n
        vals = values[:n].reshape(n, -1)
        if not np.shares_memory(vals, values):
            raise ValueError("exchange_ghost_values: values must be a contiguous array with the rows of p")
        ghosts = np.flatnonzero(p.wlocal[:n] < 0.5)
        ghosts = ghosts[np.argsort(p.id[ghosts], kind="stable")]        # ghost rows by id
        for d in range(3):
            if not self._ghost_route(d):
                continue
            rows_lo, rows_hi = _value_band(p.x, p.wlocal, n, d, self.lo, self.hi, self.rc,
                                           bool(self.band_lo[d]), bool(self.band_hi[d]))
            bufs = [np.concatenate([p.id[rows, None].astype(np.float64), vals[rows]], axis=1)
                    for rows in (rows_lo, rows_hi)]
            for buf in self.messages.collect(self.messages.post(d, bufs[0], bufs[1], TAG_VALUES), "ghost values"):
                _assign_by_id(ghosts, p.id[ghosts], buf, vals)

    def add_ghost_sums(self, p, arrays) -> None:
        """Newton mode: add the ghost rows of each array ([n, k] floats with the rows of p: forces,
        per-particle virials) to their owners' rows (the ghost rows keep their values).

        Ghosts are the rows from n_local on (as after a sort). Each lies above the brick along the
        Newton axis, is owned by the upper neighbour and lies within rc of that owner's lower
        face: the sums go up as (id, values), and a brick adds what comes from below to its own
        rows of the same id in its lower band. `start_ghost_sums` and `finish_ghost_sums` are
        the two halves (work that does not touch the ghost rows can run between them)."""
        self.finish_ghost_sums(p, self.start_ghost_sums(p, arrays))

    def start_ghost_sums(self, p, arrays):
        """Send the ghost rows' sums up (Newton mode; None otherwise): returns what
        `finish_ghost_sums` needs."""
        a = self.newton_axis
        if a is None:
            return None
        t_start = time.perf_counter()
        n0, n = p.n_local, p.n
        cols = [arr[:n].reshape(n, -1) for arr in arrays]
        if not all(np.may_share_memory(c, arr) for c, arr in zip(cols, arrays)):
            raise ValueError("add_ghost_sums: arrays must be contiguous arrays with the rows of p")
        up = np.concatenate([p.id[n0:n, None].astype(np.float64)] + [c[n0:] for c in cols], axis=1)
        posted = self.messages.post(a, up[:0], up, TAG_SUMS)
        self.exchange_s += time.perf_counter() - t_start
        return posted, cols

    def finish_ghost_sums(self, p, started) -> None:
        """Add the sums that came from below to their rows."""
        if started is None:
            return
        t_start = time.perf_counter()
        try:
            self._add_sums_from_below(p, *started)
        finally:
            self.exchange_s += time.perf_counter() - t_start

    def _add_sums_from_below(self, p, posted, cols) -> None:
        a = self.newton_axis
        _, from_lo = self.messages.collect(posted, "ghost forces")
        if len(from_lo) == 0:
            return
        # (a little wider than rc: an immigrant kept as a ghost below was tested in the image there)
        top = self.lo[a] + self.rc + 1e-9 * self.box[a]
        rows = _match_ids(p.id, _lower_band(p.x, p.n_local, a, top), from_lo)
        if rows is None:
            raise DecompositionError("ghost sums: a ghost's owner does not have it within rc of its lower"
                                     f" face along {'xyz'[a]}")
        col = 1
        for c in cols:
            _add_rows(c, rows, from_lo, col)
            col += c.shape[1]
