"""Spatial decomposition over a domain's ranks: migration, ghost layers, periodic and Lees-Edwards images.

The bricks, their neighbours and the collectives; the exchanges of a step are in ghosts.py, the
messages (with timeouts) in messages.py, the numba packing kernels in packing.py. These are the
particle engine's only modules that talk MPI. The box [0, L)^3 is split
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

import numpy as np

from .ghosts import DecompositionError, GhostExchange, GhostPlan
from .messages import NeighbourMessages

__all__ = ["Decomposition", "DecompositionError", "GhostPlan", "choose_grid"]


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
