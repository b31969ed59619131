"""In-process transport: domains are threads (or plain objects) of one process.

A Hub pairs the two domains that open an interface of the same name, like the
MPI set-up does between programs, so unit tests and single-process users run
exactly the Uniface code that MPI runs, many ranks to many ranks included.
"""
from __future__ import annotations

import queue
import threading
import time
from typing import Any

from ..errors import CouplingTimeout, ProtocolError
from .base import check_dims


class Hub:
    """Meeting point of in-process endpoints, keyed by interface name."""

    def __init__(self):
        self._cond = threading.Condition()
        self._sizes: dict[str, dict[str, int]] = {}           # interface -> domain -> ranks
        self._inboxes: dict[tuple[str, str, int], queue.SimpleQueue] = {}
        self._dims: dict[str, dict[str, int]] = {}                 # interface -> domain -> dim

    def connect(self, domain: str, interface: str, rank: int = 0, size: int = 1,
                timeout: float = 60.0, dim: int | None = None) -> "InProcEndpoint":
        if not (0 <= rank < size):
            raise ValueError(f"inproc: rank {rank} outside 0..{size - 1}")
        deadline = time.monotonic() + timeout
        with self._cond:
            if dim is not None:
                dims = self._dims.setdefault(interface, {})
                check_dims(interface, {**dims, domain: dim})
                dims[domain] = dim
            sizes = self._sizes.setdefault(interface, {})
            if sizes.get(domain, size) != size:
                raise ProtocolError(f"interface {interface!r}: domain {domain!r} joined with {size} ranks,"
                                    f" earlier with {sizes[domain]}")
            if domain not in sizes and len(sizes) == 2:
                raise ProtocolError(f"interface {interface!r} already joins {sorted(sizes)}; {domain!r} cannot join")
            sizes[domain] = size
            key = (interface, domain, rank)
            if key in self._inboxes:
                raise ProtocolError(f"interface {interface!r}: domain {domain!r} rank {rank} connected twice")
            self._inboxes[key] = queue.SimpleQueue()
            self._cond.notify_all()
            while len(sizes) < 2:
                left = deadline - time.monotonic()
                if left <= 0:
                    raise CouplingTimeout(f"interface {interface!r}: domain {domain!r} waited {timeout:g} s"
                                          " for a peer domain to open it")
                self._cond.wait(left)
            peer = next(d for d in sizes if d != domain)
            return InProcEndpoint(self, domain, peer, interface, rank, size, sizes[peer])

    def _deliver(self, interface: str, domain: str, rank: int, item) -> None:
        deadline = time.monotonic() + 60.0
        key = (interface, domain, rank)
        while key not in self._inboxes:  # the peer rank has not connected yet
            with self._cond:
                self._cond.wait(0.01)
            if time.monotonic() > deadline:
                raise CouplingTimeout(f"interface {interface!r}: {domain!r} rank {rank} never connected")
        self._inboxes[key].put(item)


class InProcEndpoint:
    def __init__(self, hub: Hub, domain, peer_domain, interface, rank, size, remote_size):
        self.hub, self.domain, self.peer_domain, self.interface = hub, domain, peer_domain, interface
        self.rank, self.size, self.remote_size = rank, size, remote_size
        self._inbox = hub._inboxes[(interface, domain, rank)]

    def send(self, peer: int, msg: Any) -> None:
        self.hub._deliver(self.interface, self.peer_domain, peer, (self.rank, msg))

    def poll(self) -> list[tuple[int, Any]]:
        out = []
        while True:
            try:
                out.append(self._inbox.get_nowait())
            except queue.Empty:
                return out

    def idle(self, seconds: float) -> None:
        time.sleep(seconds)

    def close(self, timeout: float) -> None:
        pass
