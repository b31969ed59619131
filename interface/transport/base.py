"""The transport protocol seen by the Uniface: one endpoint per interface and rank."""
from __future__ import annotations

import time
from typing import Any, Protocol

from ..errors import ProtocolError


class Endpoint(Protocol):
    """Connection of one rank of one domain to all ranks of the peer domain of an interface."""

    domain: str        # this side's domain name
    peer_domain: str   # the other side's domain name
    interface: str
    rank: int          # this rank within its domain
    size: int          # ranks of this domain
    remote_size: int   # ranks of the peer domain

    def send(self, peer: int, msg: Any) -> None:
        """Queue `msg` for peer rank `peer` without blocking (messages to a peer stay in order)."""

    def poll(self) -> list[tuple[int, Any]]:
        """All messages received so far, as (peer rank, msg), without blocking; progresses sends."""

    def idle(self, seconds: float) -> None:
        """Wait about `seconds` without spinning, keeping sends progressing."""

    def close(self, timeout: float) -> None:
        """Complete outstanding sends (up to `timeout` s) and release the connection."""


class Backoff:
    """How an idle rank waits: yield the core for the first `spin` seconds (a peer that is about
    to answer costs no sleep latency), then sleep intervals growing to `cap`: idle ranks must not
    spin on 2 cores."""

    def __init__(self, spin: float = 2e-4, start: float = 5e-5, cap: float = 1e-3):
        self.spin, self.start, self.cap = spin, start, cap
        self.reset()

    def reset(self) -> None:
        self.delay, self.t0 = self.start, time.perf_counter()

    def sleep(self, endpoint: Endpoint) -> None:
        if time.perf_counter() - self.t0 < self.spin:
            endpoint.idle(0.0)
            return
        endpoint.idle(self.delay)
        self.delay = min(self.cap, self.delay * 1.5)


def check_dims(interface: str, dims: dict[str, int]) -> None:
    """Both domains of an interface must open it with one dimension (domain -> dim as each opened it)."""
    if len(set(dims.values())) > 1:
        said = " and ".join(f"domain {d!r} dim = {n}" for d, n in sorted(dims.items()))
        raise ProtocolError(f"interface {interface!r} opened with different dimensions: {said}")
