"""Spatial decomposition over a domain's ranks: migration, ghost layers, periodic and Lees-Edwards images.

The bricks, their neighbours, the messages between neighbours (`NeighbourMessages`, every wait with
a timeout) and the collectives: the particle engine's one module that talks MPI. The exchanges of a
step are in ghosts.py (through this module's messages), the numba packing kernels in packing.py. The box [0, L)^3 is split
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

Lees-Edwards (flow along x, gradient along y, shear rate gdot):
the image above the box sits at (x + delta, y + Ly) with velocity v + (U, 0, 0), U = gdot Ly,
delta = U t mod Lx. Under Lees-Edwards the flow axis x may not be split.
"""
from __future__ import annotations

import time

import numpy as np

from .ghosts import DecompositionError, GhostExchange, GhostPlan

__all__ = ["Decomposition", "DecompositionError", "GhostPlan", "choose_grid"]


# ---------------------------------------------------------------- neighbour messages
# Messages between a rank and its neighbours along the axes of a brick grid, every wait with a timeout.
#
# `post(d, to_lo, to_hi, tag)` sends one float array to the lower and one to the upper neighbour along
# axis d (a rank that is its own neighbour on both sides keeps them: what it sends down arrives from
# above); `collect(posted, what)` receives the two that come back, each as soon as it is there, sized
# by probing. A send is waited for only before a collective (`wait_sends`), not at once, which would
# cost a round trip per step; a new post only releases the buffers of the sends that have completed.
# An idle rank polls briefly, then naps (a spinning core slows its sibling on a shared machine), and
# raises TimeoutError naming what it waited for after `timeout` seconds. With comm None (one rank)
# every message is a rank's own.

TAG_TO_LO, TAG_TO_HI = 301, 302
MAX_SENDS_IN_FLIGHT = 8  # this many sends kept before the completed ones are released (testing costs)
SPIN_S = 3e-4          # poll this long before napping (a neighbour in step answers within microseconds)
NAP_S = 1e-5           # then sleep this long between polls (the kernel rounds it up to some 50 us)


class NeighbourMessages:
    """Point-to-point messages of one rank with its neighbours (d, side) -> rank.

    comm: an mpi4py communicator, or None for a serial run. wait_s / wait_cpu_s count the wall and
    CPU seconds spent waiting (polling)."""

    def __init__(self, comm, rank: int, neighbours: dict, timeout: float):
        self.comm = comm
        self.rank = rank
        self.neighbours = neighbours
        self.timeout = float(timeout)
        self.wait_s = 0.0              # wall seconds waiting for neighbours
        self.wait_cpu_s = 0.0          # CPU seconds burnt while waiting (polling)
        self._sends_in_flight = []     # (requests, buffers, what) of sends not known complete yet

    def post(self, d, to_lo, to_hi, tag=0):
        """Send to the lower and upper neighbours along axis d (a brick that is its own neighbour keeps them)."""
        nlo, nhi = self.neighbours[d, 0], self.neighbours[d, 1]
        if self.comm is None or (nlo == self.rank and nhi == self.rank):
            return d, None, (to_lo, to_hi), tag     # my own images: what I send down arrives from above
        self.forget_completed_sends()
        to_lo = np.ascontiguousarray(to_lo)
        to_hi = np.ascontiguousarray(to_hi)
        sends = [self.comm.Isend(to_lo, dest=nlo, tag=TAG_TO_LO + tag),
                 self.comm.Isend(to_hi, dest=nhi, tag=TAG_TO_HI + tag)]
        return d, sends, (to_lo, to_hi), tag  # the buffers stay referenced until the sends complete

    def collect(self, posted, what):
        """The two messages of a `post` along axis d: returns (from_hi, from_lo)."""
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

        self.poll(arrived, f"{what} along {'xyz'[d]}")
        # the sends complete once the neighbours have received them: wait for that only before a
        # collective, not here, where it would cost a round trip every step
        self._sends_in_flight.append((sends, bufs, f"{what} along {'xyz'[d]} (sends)"))
        return pending[nhi, TAG_TO_LO + tag], pending[nlo, TAG_TO_HI + tag]

    def forget_completed_sends(self) -> None:
        """Once MAX_SENDS_IN_FLIGHT sends are kept, release the buffers of those that have completed,
        without waiting for the others (waiting here would hold a rank that is ahead until its
        neighbour has received); only if too many are still pending is the oldest waited for."""
        from mpi4py import MPI

        if len(self._sends_in_flight) < MAX_SENDS_IN_FLIGHT:
            return
        self._sends_in_flight = [s for s in self._sends_in_flight if not MPI.Request.Testall(s[0])]
        while len(self._sends_in_flight) > MAX_SENDS_IN_FLIGHT:
            sends, _, what = self._sends_in_flight.pop(0)
            self.poll(lambda: MPI.Request.Testall(sends), what)

    def wait_sends(self) -> None:
        """Wait for the sends of earlier exchanges (their buffers are released then). The next
        exchange and every collective call it; call it before MPI is finalised otherwise."""
        from mpi4py import MPI

        while self._sends_in_flight:
            sends, _, what = self._sends_in_flight.pop()
            self.poll(lambda: MPI.Request.Testall(sends), what)

    def poll(self, done, what):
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


# ---------------------------------------------------------------- bricks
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


class Decomposition(GhostExchange):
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
        self.messages = NeighbourMessages(self.comm, self.rank, self.neighbours, self.timeout)

    @property
    def wait_s(self) -> float:
        """Wall seconds spent waiting for neighbours (of exchange_s)."""
        return self.messages.wait_s

    @property
    def wait_cpu_s(self) -> float:
        """CPU seconds burnt while waiting (polling)."""
        return self.messages.wait_cpu_s

    def wait_sends(self) -> None:
        """Wait for the sends of earlier exchanges (their buffers are released then). Every
        collective calls it; call it before MPI is finalised otherwise."""
        self.messages.wait_sends()

    # ------------------------------------------------------------------ geometry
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
        self.messages.poll(req.Test, "any_rank")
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
