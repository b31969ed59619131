"""Messages between a rank and its neighbours along the axes of a brick grid, every wait with a timeout.

`post(d, to_lo, to_hi, tag)` sends one float array to the lower and one to the upper neighbour along
axis d (a rank that is its own neighbour on both sides keeps them: what it sends down arrives from
above); `collect(posted, what)` receives the two that come back, each as soon as it is there, sized
by probing. A send is waited for only before a collective (`wait_sends`), not at once, which would
cost a round trip per step; a new post only releases the buffers of the sends that have completed.
An idle rank polls briefly, then naps (a spinning core slows its sibling on a shared machine), and
raises TimeoutError naming what it waited for after `timeout` seconds. With comm None (one rank)
every message is a rank's own.

Used by the decomposition (decomposition.py, ghosts.py); one of the engine's MPI modules.
"""
from __future__ import annotations

import time

import numpy as np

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
