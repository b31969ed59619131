"""Spatial decomposition over a domain's ranks: migration, ghost layers, periodic and Lees-Edwards images.

The one module of the particle engine that talks MPI (DESIGN rule 1). The box [0, L)^3 is split
into a px x py x pz grid of bricks; rank (cx, cy, cz) owns lo <= x < hi with lo = L c / p, the
same arithmetic on every rank. Per axis:

- periodic and not split (p = 1): *wrapped*; positions are folded into the box and the cell
  stencil reaches across with shift vectors (no ghosts, no messages);
- split (p > 1), or the Lees-Edwards gradient axis: ghost layers of width rc on both sides,
  received from the neighbour bricks (a brick that is its own neighbour copies);
- not periodic (walls): like a split axis inside the box, nothing beyond the box faces.

*Newton mode* (`newton=True`, taken where exactly one axis has ghost layers, it is split and
Lees-Edwards is off): the ghost layer is kept on the upper side only, so each pair across a face
is computed once, by the rank below it, and `add_ghost_sums` returns the forces on the ghosts to
their owners. That halves the ghosts and the cross-rank pairs, for pair forces that are equal and
opposite (DPD, LJ), not for quantities every particle must sum over all its neighbours (SPH
densities).

Ghosts are exchanged axis by axis (x, then y with the x-ghosts, then z), so edge and corner
ghosts arrive without diagonal messages. Migration is staged the same way; a particle may move
at most one brick per step. Lees-Edwards (flow along x, gradient along y, shear rate gdot):
the image above the box sits at (x + delta, y + Ly) with velocity v + (U, 0, 0), U = gdot Ly,
delta = U t mod Lx. Under Lees-Edwards the flow axis x may not be split.

A *ghost plan* (`GhostPlan`, recorded by `exchange_ghosts(p, t, plan)`) keeps which rows went to
which neighbour and which rows the ghosts landed in; until the next exchange, `refresh_ghosts`
sends only the new positions (and velocities) of the same rows, and `return_ghost_sums` the
forces on the ghosts back along the same routes (Verlet lists, verlet.py).

`exchange` is `start_exchange` (all but the last axis's messages received; those sent) and
`finish_exchange` (received): between the two a solver computes what needs no ghosts. A send is
waited for only before a collective (`wait_sends`), not at once, which would cost a round trip per
step; the next message only releases the buffers of the sends that have completed. Every wait has
a timeout; an idle rank polls briefly, then naps (a spinning core slows its sibling on a shared
machine).
"""
from __future__ import annotations

import time

import numpy as np
from numba import njit

from .cells import CellGrid

TAG_TO_LO, TAG_TO_HI = 301, 302
TAG_VALUES = 2                 # added to the two tags above for messages of ghost values
TAG_SUMS = 4                   # and for the sums on ghosts returned to their owners
TAG_REFRESH = 6                # and for the ghost refreshes of a ghost plan
TAG_RETURN = 8                 # and for the sums returned along a ghost plan
MAX_SENDS_IN_FLIGHT = 8  # this many sends kept before the completed ones are released (testing costs)
SPIN_S = 3e-4          # poll this long before napping (a neighbour in step answers within microseconds)
NAP_S = 1e-5           # then sleep this long between polls (the kernel rounds it up to some 50 us)


class DecompositionError(ValueError):
    """A box or processor grid that cannot work (the message names the parameter)."""


def choose_grid(size: int, box, rc: float, lees_edwards: bool = False):
    """Processor grid with product `size`, bricks at least 2 rc wide, smallest ghost surface."""
    box = np.asarray(box, float)
    best, best_cost = None, None
    # on a tie the split goes along x, then y: cells are numbered with z fastest, so ghost layers
    # across x or y leave the z-runs of the stencil whole
    for px in range(size, 0, -1):
        if size % px:
            continue
        for py in range(size // px, 0, -1):
            if (size // px) % py:
                continue
            pz = size // px // py
            p = np.array([px, py, pz])
            if lees_edwards and px > 1:
                continue
            brick = box / p
            if np.any(brick < 2 * rc - 1e-12):
                continue
            cost = float(np.sum((p > 1) * np.prod(brick) / brick))   # ghost-face area per brick
            if best_cost is None or cost < best_cost - 1e-12:
                best, best_cost = p, cost
    if best is None:
        raise DecompositionError(
            f"box: {list(box)} cannot be split over {size} ranks with every brick at least 2 rc = {2 * rc:g}"
            " wide" + (" (Lees-Edwards: x is not split)" if lees_edwards else "")
            + "; use fewer ranks or a larger box")
    return tuple(int(v) for v in best)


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


class Decomposition:
    """This rank's brick, its neighbours, and the exchanges of a step.

    comm: an mpi4py communicator of the domain's ranks, or None for a serial run.
    periodic: per axis; lees_edwards: shear rate (None: off), flow x, gradient y.
    """

    def __init__(self, comm, box, periodic, rc, shear_rate=None, grid=None, timeout: float = 120.0,
                 newton: bool = False):
        self.comm = comm if (comm is not None and comm.size > 1) else None
        self.size = 1 if self.comm is None else self.comm.size
        self.rank = 0 if self.comm is None else self.comm.rank
        self.box = np.asarray(box, float)
        self.periodic = np.asarray(periodic, bool)
        self.rc = float(rc)
        self.shear_rate = shear_rate
        self.le = shear_rate is not None
        self.timeout = float(timeout)
        self.exchange_s = 0.0          # wall seconds spent in exchange() and the ghost sums (packing, messages, waits)
        self.wait_s = 0.0              # of which waiting for neighbours
        self.wait_cpu_s = 0.0          # CPU seconds burnt while waiting (polling)
        self._sends_in_flight = []     # (requests, buffers, what) of sends not known complete yet
        self._plan = None              # the GhostPlan an exchange_ghosts is recording
        if self.le and not (self.periodic[0] and self.periodic[1]):
            raise DecompositionError("lees_edwards: needs periodic x and y")
        if np.any(self.box < 2 * self.rc):
            raise DecompositionError(f"box: every side must be at least 2 rc = {2 * self.rc:g}, got {list(self.box)}")
        dims = tuple(grid) if grid is not None else choose_grid(self.size, self.box, self.rc, self.le)
        if int(np.prod(dims)) != self.size:
            raise DecompositionError(f"grid: {list(dims)} has {int(np.prod(dims))} bricks for {self.size} ranks")
        if self.le and dims[0] > 1:
            raise DecompositionError("grid: under Lees-Edwards the flow axis x cannot be split")
        self.dims = np.array(dims, np.int64)
        brick = self.box / self.dims
        if np.any(brick < 2 * self.rc - 1e-12):
            raise DecompositionError(f"box: the {list(self.dims)} rank grid gives bricks {list(brick)}, "
                                     f"smaller than 2 rc = {2 * self.rc:g}; use fewer ranks or a larger box")
        r = self.rank
        self.coords = np.array([r // (dims[1] * dims[2]), (r // dims[2]) % dims[1], r % dims[2]], np.int64)
        self.lo = self.box * self.coords / self.dims
        self.hi = self.box * (self.coords + 1) / self.dims
        self.hi[self.coords == self.dims - 1] = self.box[self.coords == self.dims - 1]
        self.wrap = self.periodic & (self.dims == 1)
        if self.le:
            self.wrap[1] = False
        ghost_axis = ~self.wrap
        first, last = self.coords == 0, self.coords == self.dims - 1
        self.ghost_lo = ghost_axis & (self.periodic | ~first)     # a ghost layer below / above the brick
        self.ghost_hi = ghost_axis & (self.periodic | ~last)
        self.band_lo = self.ghost_lo.copy()      # send the band within rc of the lower / upper face
        self.band_hi = self.ghost_hi.copy()
        ghost_axes = np.flatnonzero(self.ghost_lo | self.ghost_hi)
        self.newton_axis = None
        if newton and not self.le and len(ghost_axes) == 1 and self.dims[ghost_axes[0]] > 1:
            a = self.newton_axis = int(ghost_axes[0])
            self.ghost_lo[a] = False             # the rank below computes the pairs across the lower face
            self.band_hi[a] = False
        self.neighbours = {}
        for d in range(3):
            for side, step in ((0, -1), (1, 1)):
                c = self.coords.copy()
                c[d] = (c[d] + step) % self.dims[d]
                self.neighbours[d, side] = int((c[0] * dims[1] + c[1]) * dims[2] + c[2])

    # ------------------------------------------------------------------ geometry
    def cell_grid(self) -> CellGrid:
        return CellGrid.build(self.lo, self.hi, self.rc, self.ghost_lo, self.ghost_hi, self.wrap, self.box)

    @property
    def newton(self) -> bool:
        return self.newton_axis is not None

    def _ghost_route(self, d) -> bool:
        """Whether ghosts come in or go out across a face along d."""
        return bool(self.ghost_lo[d] or self.ghost_hi[d] or self.band_lo[d] or self.band_hi[d])

    def le_offset(self, t: float) -> float:
        """Lees-Edwards displacement of the image above the box at time t (0 when off)."""
        if not self.le:
            return 0.0
        return float(np.fmod(self.shear_rate * self.box[1] * t, self.box[0]))

    @property
    def le_velocity(self) -> float:
        return self.shear_rate * self.box[1] if self.le else 0.0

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
        return self._post(d, to_lo, to_hi)

    def _receive_axis(self, p, pending) -> None:
        """Append what arrived along the pending axis: immigrants as own particles, the rest as ghosts."""
        d = pending[0]
        tol = 1e-9 * self.box[d]
        landed = []
        for buf in self._collect(pending, "particle exchange"):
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
                got_hi, got_lo = self._collect(self._post(d, bufs[0], bufs[1], TAG_REFRESH), "ghost refresh")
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
                got_hi, got_lo = self._collect(self._post(d, arr[from_lo], arr[from_hi], TAG_RETURN),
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
            for buf in self._collect(self._post(d, bufs[0], bufs[1], TAG_VALUES), "ghost values"):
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
        posted = self._post(a, up[:0], up, TAG_SUMS)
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
        _, from_lo = self._collect(posted, "ghost forces")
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

    # ------------------------------------------------------------------ messages
    def _post(self, d, to_lo, to_hi, tag=0):
        """Send to the lower and upper neighbours along axis d (a brick that is its own neighbour keeps them)."""
        nlo, nhi = self.neighbours[d, 0], self.neighbours[d, 1]
        if self.comm is None or (nlo == self.rank and nhi == self.rank):
            return d, None, (to_lo, to_hi), tag     # my own images: what I send down arrives from above
        self._forget_completed_sends()
        to_lo = np.ascontiguousarray(to_lo)
        to_hi = np.ascontiguousarray(to_hi)
        sends = [self.comm.Isend(to_lo, dest=nlo, tag=TAG_TO_LO + tag),
                 self.comm.Isend(to_hi, dest=nhi, tag=TAG_TO_HI + tag)]
        return d, sends, (to_lo, to_hi), tag  # the buffers stay referenced until the sends complete

    def _collect(self, posted, what):
        """The two messages of a `_post` along axis d: returns (from_hi, from_lo)."""
        d, sends, bufs, tag = posted
        if sends is None:
            return bufs
        from mpi4py import MPI

        comm, cols = self.comm, bufs[0].shape[1]
        nlo, nhi = self.neighbours[d, 0], self.neighbours[d, 1]
        # receive each message as soon as it is there, sized by probing (one message per direction)
        pending = {(nhi, TAG_TO_LO + tag): None, (nlo, TAG_TO_HI + tag): None}
        status = MPI.Status()

        def arrived():
            for (src, tg), buf in pending.items():
                if buf is None and comm.Iprobe(source=src, tag=tg, status=status):
                    buf = np.empty((status.Get_count(MPI.DOUBLE) // max(cols, 1), cols))
                    comm.Recv(buf, source=src, tag=tg)
                    pending[src, tg] = buf
            return all(v is not None for v in pending.values())

        self._poll(arrived, f"{what} along {'xyz'[d]}")
        # the sends complete once the neighbours have received them: wait for that only before a
        # collective, not here, where it would cost a round trip every step
        self._sends_in_flight.append((sends, bufs, f"{what} along {'xyz'[d]} (sends)"))
        return pending[nhi, TAG_TO_LO + tag], pending[nlo, TAG_TO_HI + tag]

    def _forget_completed_sends(self) -> None:
        """Once MAX_SENDS_IN_FLIGHT sends are kept, release the buffers of those that have completed,
        without waiting for the others (waiting here would hold a rank that is ahead until its
        neighbour has received); only if too many are still pending is the oldest waited for."""
        from mpi4py import MPI

        if len(self._sends_in_flight) < MAX_SENDS_IN_FLIGHT:
            return
        self._sends_in_flight = [s for s in self._sends_in_flight if not MPI.Request.Testall(s[0])]
        while len(self._sends_in_flight) > MAX_SENDS_IN_FLIGHT:
            sends, _, what = self._sends_in_flight.pop(0)
            self._poll(lambda: MPI.Request.Testall(sends), what)

    def wait_sends(self) -> None:
        """Wait for the sends of earlier exchanges (their buffers are released then). The next
        exchange and every collective call it; call it before MPI is finalised otherwise."""
        from mpi4py import MPI

        while self._sends_in_flight:
            sends, _, what = self._sends_in_flight.pop()
            self._poll(lambda: MPI.Request.Testall(sends), what)

    def _poll(self, done, what):
        """Call done() until it is true: spin briefly, then sleep in short naps (a spinning
        core slows its neighbour on a shared machine); time out with a message."""
        if done():
            return
        t_wait, c_wait = time.perf_counter(), time.process_time()
        start = time.monotonic()
        nap = NAP_S
        try:
            while not done():
                now = time.monotonic()
                if now - start < SPIN_S:
                    continue
                if now - start > self.timeout:
                    raise TimeoutError(f"{what}: a neighbour rank did not answer within {self.timeout:g} s")
                time.sleep(nap)
                if now - start > 0.05:
                    nap = min(2 * nap, 5e-3)
        finally:
            self.wait_s += time.perf_counter() - t_wait
            self.wait_cpu_s += time.process_time() - c_wait

    # ------------------------------------------------------------------ collectives
    def allreduce(self, values):
        """Sum of a float array over the ranks."""
        values = np.asarray(values, float)
        if self.comm is None:
            return values.copy()
        self.wait_sends()
        out = np.empty_like(values)
        self.comm.Allreduce(values, out)
        return out

    def allmax(self, value: float) -> float:
        if self.comm is None:
            return float(value)
        from mpi4py import MPI

        self.wait_sends()
        return float(self.comm.allreduce(float(value), op=MPI.MAX))

    def any_rank(self, flag: bool) -> bool:
        """Whether flag is true on any rank: a non-blocking allreduce waited for by polling with
        naps (a blocking one spins, which takes the core a busier neighbour needs)."""
        if self.comm is None:
            return bool(flag)
        from mpi4py import MPI

        mine, out = np.array([1.0 if flag else 0.0]), np.zeros(1)
        req = self.comm.Iallreduce(mine, out, op=MPI.MAX)
        self._poll(req.Test, "any_rank")
        return bool(out[0] > 0.5)

    def gather_rows(self, *arrays):
        """Rows of every rank stacked on rank 0 (None elsewhere), one result per array."""
        if self.comm is None:
            return tuple(np.asarray(a) for a in arrays)
        self.wait_sends()
        parts = self.comm.gather(tuple(np.asarray(a) for a in arrays), root=0)
        if self.rank != 0:
            return tuple(None for _ in arrays)
        return tuple(np.concatenate([p[k] for p in parts]) for k in range(len(arrays)))

    def bcast(self, obj):
        if self.comm is None:
            return obj
        self.wait_sends()
        return self.comm.bcast(obj, root=0)

    def owns(self, x) -> np.ndarray:
        """Which of these (in-box) positions belong to this brick."""
        x = np.asarray(x, float)
        c = np.floor(x / self.box * self.dims).astype(np.int64)
        c = np.clip(c, 0, self.dims - 1)
        # exact ownership by the bounds (the floor above can be off by one at a face)
        lo = self.box * c / self.dims
        c = np.where(x < lo, c - 1, c)
        hi = self.box * (c + 1) / self.dims
        c = np.where((x >= hi) & (c < self.dims - 1), c + 1, c)
        return np.all(c == self.coords, axis=1)


@njit(cache=True)
def _select_pack(x, v, vt, has_vt, ids, types, wlocal, n, d, lo, hi, rc, split, send_lo, send_hi, band_lo_on,
                 band_hi_on, stay_lo, stay_hi, image_lo, image_hi, box, le, delta, U):
    """The messages down and up along axis d, rows [x v (vt) id type emigrant] in the receiver's
    image (emigrants first, then the ghost band); the emigrants that leave (ascending) and those
    that stay as ghosts (still within rc of the face they crossed, where that face has a ghost
    layer: stay_lo / stay_hi)."""
    code = np.zeros(n, np.int8)        # 1 go down, 2 go up, 3 band down, 4 band up
    ngo_lo = ngo_hi = nb_lo = nb_hi = n_stay = 0
    for i in range(n):
        y = x[i, d]
        if split and wlocal[i] > 0.5:
            if send_lo and y < lo:
                code[i] = 1
                ngo_lo += 1
                n_stay += stay_lo and y >= lo - rc
                continue
            if send_hi and y >= hi:
                code[i] = 2
                ngo_hi += 1
                n_stay += stay_hi and y < hi + rc
                continue
        if band_lo_on and y < lo + rc:
            code[i] = 3
            nb_lo += 1
        elif band_hi_on and y >= hi - rc:
            code[i] = 4
            nb_hi += 1
    rows_lo = np.empty(ngo_lo + nb_lo, np.int64)
    rows_hi = np.empty(ngo_hi + nb_hi, np.int64)
    leave = np.empty(ngo_lo + ngo_hi - n_stay, np.int64)
    stay = np.empty(n_stay, np.int64)
    a, b, c, e, q, r = 0, ngo_lo, 0, ngo_hi, 0, 0
    for i in range(n):
        k = code[i]
        if k == 1 or k == 2:
            if k == 1:
                rows_lo[a] = i
                a += 1
                near = stay_lo and x[i, d] >= lo - rc
            else:
                rows_hi[c] = i
                c += 1
                near = stay_hi and x[i, d] < hi + rc
            if near:
                stay[r] = i
                r += 1
            else:
                leave[q] = i
                q += 1
        elif k == 3:
            rows_lo[b] = i
            b += 1
        elif k == 4:
            rows_hi[e] = i
            e += 1
    cols = 12 if has_vt else 9
    c_id = 9 if has_vt else 6
    out = (np.empty((rows_lo.shape[0], cols)), np.empty((rows_hi.shape[0], cols)))
    for side in range(2):
        rows, buf = (rows_lo, out[0]) if side == 0 else (rows_hi, out[1])
        n_go = ngo_lo if side == 0 else ngo_hi
        sign = image_lo if side == 0 else image_hi
        for k in range(rows.shape[0]):
            i = rows[k]
            for t in range(3):
                buf[k, t] = x[i, t]
                buf[k, 3 + t] = v[i, t]
            if has_vt:
                for t in range(3):
                    buf[k, 6 + t] = vt[i, t]
            buf[k, c_id] = ids[i]
            buf[k, c_id + 1] = types[i]
            buf[k, c_id + 2] = 1.0 if k < n_go else 0.0
        if sign != 0.0:       # crossing the box face: the periodic image (and the Lees-Edwards shift)
            for k in range(rows.shape[0]):
                y = buf[k, d] + sign * box[d]
                if k < n_go and y >= box[d]:
                    y = np.nextafter(box[d], 0.0)      # an emigrant just below 0 rounded to L
                buf[k, d] = y
                if le:
                    buf[k, 0] = _sheared_x(buf[k, 0], sign, delta, box[0])
                    buf[k, 3] += sign * U
                    if has_vt:
                        buf[k, 6] += sign * U
    return out[0], out[1], leave, stay, rows_lo, rows_hi


@njit(cache=True)
def _pack_refresh(x, v, rows, cols, d, shift):
    """[x v] (or [x]) of these rows, x shifted by `shift` along d (the receiver's image)."""
    buf = np.empty((rows.shape[0], cols))
    for k in range(rows.shape[0]):
        i = rows[k]
        for t in range(3):
            buf[k, t] = x[i, t]
        buf[k, d] += shift
        if cols == 6:
            for t in range(3):
                buf[k, 3 + t] = v[i, t]
    return buf


@njit(cache=True)
def _unpack_refresh(buf, x, v, rows, cols):
    for k in range(rows.shape[0]):
        i = rows[k]
        for t in range(3):
            x[i, t] = buf[k, t]
        if cols == 6:
            for t in range(3):
                v[i, t] = buf[k, 3 + t]


@njit(inline="always")
def _sheared_x(x0, sign, delta, lx):
    """Flow coordinate of a Lees-Edwards image across y (sign +1 up, -1 down), folded into [0, lx)."""
    xs = x0 + sign * delta
    xs -= lx * np.floor(xs / lx)
    if xs >= lx:
        xs -= lx
    return xs


@njit(cache=True)
def _value_band(x, wlocal, n, d, lo, hi, rc, band_lo_on, band_hi_on):
    """Rows within rc of the lower / upper face along d that are own or came along an axis before d."""
    lo_rows, hi_rows = [], []
    for i in range(n):
        if wlocal[i] < 0.5:
            came = -1                            # the last axis along which the ghost lies outside
            for a in range(3):
                if x[i, a] < lo[a] or x[i, a] >= hi[a]:
                    came = a
            if came >= d:
                continue
        y = x[i, d]
        if band_lo_on and y < lo[d] + rc:
            lo_rows.append(i)
        elif band_hi_on and y >= hi[d] - rc:
            hi_rows.append(i)
    return np.array(lo_rows, np.int64), np.array(hi_rows, np.int64)


@njit(cache=True)
def _assign_by_id(rows, ids_sorted, buf, vals):
    """vals[rows[k]] = buf[m, 1:] for every k with ids_sorted[k] == buf[m, 0] (ids_sorted ascending)."""
    for m in range(buf.shape[0]):
        pid = np.int64(buf[m, 0])
        k = np.searchsorted(ids_sorted, pid)
        while k < ids_sorted.shape[0] and ids_sorted[k] == pid:
            for c in range(vals.shape[1]):
                vals[rows[k], c] = buf[m, 1 + c]
            k += 1


@njit(cache=True)
def _lower_band(x, n, d, top):
    """Rows [0, n) with x[:, d] < top."""
    count = 0
    for i in range(n):
        count += x[i, d] < top
    rows = np.empty(count, np.int64)
    k = 0
    for i in range(n):
        if x[i, d] < top:
            rows[k] = i
            k += 1
    return rows


@njit(cache=True)
def _match_ids(ids, rows, buf):
    """For every buf[m, 0], the one of `rows` with that id (ids unique among them), through an
    open-addressing hash table; None if one is missing."""
    size = 4
    while size < 2 * rows.shape[0]:
        size *= 2
    shift = np.uint64(64 - int(np.log2(size)))
    table = np.full(size, -1, np.int64)
    for r in rows:
        h = np.int64((np.uint64(ids[r]) * np.uint64(0x9E3779B97F4A7C15)) >> shift)
        while table[h] >= 0:
            h = (h + 1) & (size - 1)
        table[h] = r
    out = np.empty(buf.shape[0], np.int64)
    for m in range(buf.shape[0]):
        pid = np.int64(buf[m, 0])
        h = np.int64((np.uint64(pid) * np.uint64(0x9E3779B97F4A7C15)) >> shift)
        while table[h] >= 0 and ids[table[h]] != pid:
            h = (h + 1) & (size - 1)
        if table[h] < 0:
            return None
        out[m] = table[h]
    return out


@njit(cache=True)
def _add_rows(vals, rows, buf, col):
    """vals[rows[m]] += buf[m, col:col + k] (k columns of vals)."""
    for m in range(rows.shape[0]):
        for c in range(vals.shape[1]):
            vals[rows[m], c] += buf[m, col + c]


@njit(cache=True)
def _unpack_append(buf, has_vt, x, v, vt, ids, types, f, wlocal, n0, d, lo, hi):
    """Rows of a `_select_pack` message into the particle arrays from row n0 on; returns the number of
    immigrants (flagged rows, first in the block), or -1 if one lies outside [lo, hi) along d."""
    c = 9 if has_vt else 6
    n_mig = 0
    for k in range(buf.shape[0]):
        i = n0 + k
        for q in range(3):
            x[i, q] = buf[k, q]
            v[i, q] = buf[k, 3 + q]
            f[i, q] = 0.0
        if has_vt:
            for q in range(3):
                vt[i, q] = buf[k, 6 + q]
        ids[i] = np.int64(buf[k, c])
        types[i] = np.int32(buf[k, c + 1])
        immigrant = buf[k, c + 2] > 0.5
        wlocal[i] = 1.0 if immigrant else 0.0
        if immigrant:
            n_mig += 1
            if not lo <= x[i, d] < hi:
                return -1
    return n_mig


@njit(cache=True)
def _fold(x, v, vt, has_vt, axes, box, le, delta, U):
    """Fold positions into [0, L_d) along the axes marked (with the Lees-Edwards shift across y if le)."""
    for i in range(x.shape[0]):
        for d in range(3):
            if not axes[d]:
                continue
            L = box[d]
            y = x[i, d]
            if 0.0 <= y < L:
                continue
            sign = 1.0 if y < 0.0 else -1.0
            y += sign * L
            if y >= L:
                y = np.nextafter(L, 0.0)           # a position just below 0 rounded to L
            x[i, d] = y
            if le and d == 1:
                x[i, 0] = _sheared_x(x[i, 0], sign, delta, box[0])
                v[i, 0] += sign * U
                if has_vt:
                    vt[i, 0] += sign * U
