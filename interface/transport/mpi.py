"""MPI transport: one communicator per interface, joining the rank groups of its two domains.

The only module of the library that imports mpi4py. Start-up does two
collectives over MPI_COMM_WORLD, once per process: every rank states its
domain (split_by_domain), then the interface names it opens
(open_endpoints). Each interface then gets a communicator created by the
ranks of its two domains only. Messages are pickled and sent with isend;
receivers probe without blocking, and idle waits sleep instead of spinning.
An uncaught exception in any rank aborts the whole job (MPICH would otherwise
leave the peers blocked forever). Large sends progress in a background
thread while the sender computes, so a slow receiver is never stranded on a
rendezvous that waits for the sender's next MPI call.
"""
from __future__ import annotations

import atexit
import sys
import threading
import time
import traceback
from typing import Any, Callable

from mpi4py import MPI

from ..errors import CouplingTimeout, ProtocolError
from .base import Backoff, check_dims

TAG = 77
_setup: dict[str, Any] = {}  # per-process MPI world set-up (MPI itself is per process)
_open: list["MpiEndpoint"] = []
_lock = threading.Lock()          # serialises this module's MPI calls between the caller and the progress thread
_sends_pending = threading.Event()
_progress: dict[str, threading.Thread] = {}


def _progress_loop() -> None:
    """While any send is pending, enter MPI every millisecond so it completes without the caller."""
    while True:
        _sends_pending.wait()
        time.sleep(1e-3)
        with _lock:
            for endpoint in _open:
                endpoint._progress()
            if not any(endpoint._pending for endpoint in _open):
                _sends_pending.clear()


def _start_progress_thread() -> None:
    if "thread" not in _progress and MPI.Query_thread() >= MPI.THREAD_MULTIPLE:
        _progress["thread"] = threading.Thread(target=_progress_loop, name="couplet-mpi-progress", daemon=True)
        _progress["thread"].start()


def _wait_all_ranks(what: str, timeout: float) -> None:
    """Non-blocking world barrier with a timeout, sleeping while it waits."""
    world, req, delay = MPI.COMM_WORLD, MPI.COMM_WORLD.Ibarrier(), 1e-4
    deadline = time.monotonic() + timeout
    while not req.Test():
        if time.monotonic() > deadline:
            raise CouplingTimeout(f"{what}: not every rank of the {world.size}-rank job reached it within"
                                  f" {timeout:g} s (a program exited early or never opened its interfaces)")
        time.sleep(delay)
        delay = min(2e-3, delay * 2)


def install_abort_hook(domain: str, on_failure: Callable[[int, str], None] | None = None) -> None:
    """Make an uncaught exception in this rank abort the whole MPI job (once per process).

    Before aborting, the hook prints the traceback and calls `on_failure(rank, traceback_text)`
    (rank within the domain once split_by_domain ran, else in MPI_COMM_WORLD), e.g. to record
    why the rank died where a launcher looks. Called again, it only replaces `on_failure`."""
    if on_failure is not None:
        _setup["on_failure"] = on_failure
    if _setup.get("hook"):
        return
    _setup["hook"] = True
    previous = sys.excepthook

    def hook(tp, value, tb, text=None):
        rank = MPI.COMM_WORLD.rank
        text = text or "".join(traceback.format_exception(tp, value, tb))
        sys.stderr.write(f"[couplet] domain {domain!r} world rank {rank}: uncaught {tp.__name__}, aborting the job\n{text}")
        sys.stderr.flush()
        report = _setup.get("on_failure")
        if report is not None:
            try:
                report(_setup["comm"].rank if "comm" in _setup else rank, text)
            except Exception:  # noqa: BLE001 -- reporting must never keep the job from aborting
                pass
        _setup["aborting"] = True
        if tp is KeyboardInterrupt:
            previous(tp, value, tb)
        MPI.COMM_WORLD.Abort(1)

    sys.excepthook = hook
    exit_ = sys.exit

    def exit_or_abort(code=None):
        """sys.exit with a non-zero code once the interfaces are open ends the whole job, as an
        uncaught exception does (the peers would otherwise wait for this rank until they time out)."""
        if code not in (None, 0) and _setup.get("opened"):
            stack = "".join(traceback.format_stack(sys._getframe(1)))
            hook(SystemExit, SystemExit(code), None,
                 f"{stack}SystemExit: domain {domain!r} exited with code {code!r} after opening its interfaces\n")
        exit_(code)

    sys.exit = exit_or_abort


def split_by_domain(domain: str, timeout: float = 60.0):
    """Communicator of this domain's own ranks (collective over MPI_COMM_WORLD, once per process)."""
    if not isinstance(domain, str) or not domain or "/" in domain:
        raise ValueError(f"split_by_domain: domain must be a non-empty name without '/', got {domain!r}")
    if "comm" in _setup:
        if _setup["domain"] != domain:
            raise ProtocolError(f"split_by_domain({domain!r}): this process already joined domain {_setup['domain']!r}")
        return _setup["comm"]
    install_abort_hook(domain)
    world = MPI.COMM_WORLD
    _wait_all_ranks(f"split_by_domain({domain!r})", timeout)
    names = world.allgather(domain)
    domains = sorted(set(names))
    comm = world.Split(domains.index(domain), world.rank)
    _setup.update(domain=domain, comm=comm,
                  table={d: [r for r, n in enumerate(names) if n == d] for d in domains})
    return comm


def open_endpoints(domain: str, interfaces: list[str], timeout: float = 60.0,
                   dims: dict[str, int] | None = None) -> dict[str, "MpiEndpoint"]:
    """Connect this rank to the peer domain of each named interface (once per process).

    `dims` (interface -> dimension) is compared between the two domains of each interface: a
    mismatch is a ProtocolError at open naming the interface and both dimensions."""
    comm = split_by_domain(domain, timeout)
    if _setup.get("opened"):
        raise ProtocolError("create_unifaces / Uniface may open interfaces once per program: pass all names at once")
    _setup["opened"] = True
    world = MPI.COMM_WORLD
    _wait_all_ranks(f"opening interfaces {interfaces} of domain {domain!r}", timeout)
    opened = world.allgather((domain, sorted(set(interfaces)), dict(dims or {})))
    by_name: dict[str, set[str]] = {}
    dim_of: dict[str, dict[str, int]] = {}
    for dom, names, dom_dims in opened:
        for name in names:
            by_name.setdefault(name, set()).add(dom)
            if name in dom_dims:
                dim_of.setdefault(name, {})[dom] = dom_dims[name]
    table = _setup["table"]
    endpoints = {}
    for tag, name in enumerate(sorted(by_name)):  # one global order: no cyclic waits
        doms = sorted(by_name[name])
        if domain not in doms:
            continue
        if len(doms) != 2:
            raise ProtocolError(f"interface {name!r} must join exactly two domains; opened by {doms}")
        peer = doms[1] if doms[0] == domain else doms[0]
        check_dims(name, dim_of.get(name, {}))
        # An intra-communicator of the two domains (first domain's ranks, then the second's), created by
        # their ranks only. Not an inter-communicator: with the MPICH wheel, sends on an
        # inter-communicator do not progress from a helper thread (measured), which strands large frames.
        members = table[doms[0]] + table[doms[1]]
        pair = world.Create_group(world.Get_group().Incl(members), 1000 + tag)
        offset = 0 if peer == doms[0] else len(table[doms[0]])
        endpoints[name] = MpiEndpoint(pair, domain, peer, name, comm.rank, comm.size, len(table[peer]), offset)
    return endpoints


class MpiEndpoint:
    def __init__(self, pair, domain: str, peer_domain: str, interface: str, rank: int, size: int,
                 remote_size: int, peer_offset: int):
        self.comm, self.domain, self.peer_domain, self.interface = pair, domain, peer_domain, interface
        self.rank, self.size, self.remote_size, self._offset = rank, size, remote_size, peer_offset
        self._pending: list = []
        self._closed = False
        self.on_exit = None  # set by the Uniface: says goodbye to the peers at exit
        _open.append(self)

    def _progress(self) -> None:
        if self._pending:
            self._pending = [req for req in self._pending if not req.Test()]

    def send(self, peer: int, msg: Any) -> None:
        with _lock:
            self._pending.append(self.comm.isend(msg, dest=self._offset + peer, tag=TAG))
            self._progress()
            if self._pending:
                _start_progress_thread()
                _sends_pending.set()

    def poll(self) -> list[tuple[int, Any]]:
        out, status = [], MPI.Status()
        with _lock:
            self._progress()
            while True:
                message = self.comm.improbe(source=MPI.ANY_SOURCE, tag=TAG, status=status)
                if message is None:
                    return out
                out.append((status.Get_source() - self._offset, message.recv()))

    def idle(self, seconds: float) -> None:
        with _lock:
            self._progress()
        time.sleep(seconds)

    def close(self, timeout: float) -> None:
        if self._closed:
            return
        self._closed = True
        deadline, backoff = time.monotonic() + timeout, Backoff()
        self.idle(0.0)
        while self._pending and time.monotonic() < deadline:
            backoff.sleep(self)
        if self._pending:
            sys.stderr.write(f"[couplet] interface {self.interface!r}: {len(self._pending)} sends to domain"
                             f" {self.peer_domain!r} still incomplete after {timeout:g} s\n")


@atexit.register
def _drain() -> None:
    """Let queued frames reach their peers before MPI finalises (runs before mpi4py's finalize)."""
    if _setup.get("aborting"):
        return
    for endpoint in _open:
        if endpoint.on_exit is not None and not endpoint._closed:
            endpoint.on_exit()
        endpoint.close(timeout=30.0)
