"""The Uniface: one rank's end of one interface between two domains.

push(field, points, values) stages data; commit(t) sends everything staged,
stamped t, to every peer rank whose receive span meets this rank's send span;
fetch(field, points, t, spatial, temporal) waits until every peer it needs has
committed far enough for the temporal sampler, then samples the stored frames.
The sampling operator of a frame set is cached, so frames whose points did not
move (sent once, then flagged as unchanged) cost one sparse mat-vec each.
"""
from __future__ import annotations

import contextlib
import math
import time
from collections import OrderedDict
from typing import Any

import numpy as np

from .errors import CouplingError, CouplingTimeout, PeerFinished, SamplingError
from .frames import Frame, FrameLog
from .geometry import Box, Span, spans_meet
from .spatial import SpatialSampler
from .temporal import Exact as ExactTime
from .temporal import TemporalSampler
from .transport.base import Backoff, Endpoint


def parse_uri(uri: str) -> tuple[str, str, str]:
    """'mpi://DOMAIN/INTERFACE' -> ('mpi', DOMAIN, INTERFACE)."""
    scheme, sep, rest = str(uri).partition("://")
    domain, _, name = rest.partition("/")
    if not sep or scheme not in ("mpi", "inproc") or not domain or not name or "/" in name:
        raise ValueError(f"Uniface: uri must look like 'mpi://DOMAIN/INTERFACE' (or 'inproc://...'), got {uri!r}")
    return scheme, domain, name


class Uniface:
    """One rank's end of the interface `uri` = 'mpi://DOMAIN/INTERFACE'."""

    def __init__(self, uri: str, dim: int = 3, timeout: float = 60.0, *, hub=None, rank: int = 0,
                 size: int = 1, endpoint: Endpoint | None = None):
        scheme, domain, name = parse_uri(uri)
        if not (isinstance(dim, int) and dim >= 1):
            raise ValueError(f"Uniface {uri}: dim must be an integer >= 1, got {dim!r}")
        if not (timeout > 0):
            raise ValueError(f"Uniface {uri}: timeout must be > 0 seconds, got {timeout!r}")
        if endpoint is None:
            endpoint = _connect(scheme, domain, [name], timeout, hub, rank, size, {name: dim})[name]
        self.uri, self.domain, self.name, self.dim, self.timeout = uri, domain, name, dim, float(timeout)
        self._ep = endpoint
        self.peer_domain = endpoint.peer_domain
        n_peers = endpoint.remote_size
        self._staged: dict[str, list[tuple[np.ndarray, np.ndarray, bool]]] = {}
        self._last_commit: float | None = None
        self._prev_points: dict[str, np.ndarray] = {}
        self._peers_with_prev: dict[str, set[int]] = {}
        self._log = FrameLog()
        self._peer_points: dict[tuple[int, str], np.ndarray] = {}
        self._vector: dict[str, bool] = {}
        self._peer_last = np.full(n_peers, -math.inf)
        self._peer_forecast = np.full(n_peers, -math.inf)
        self._peer_done: dict[int, float] = {}
        self._send_spans: list[Span] = []
        self._recv_spans: list[Span] = []
        self._peer_send_spans: dict[int, list[Span]] = {}
        self._peer_recv_spans: dict[int, list[Span]] = {}
        self._cache: dict[str, OrderedDict] = {}
        self._closed = False
        self.seconds = {"push": 0.0, "commit": 0.0, "fetch": 0.0, "wait": 0.0}
        self.frames_sent = 0   # frames sent to peer ranks (smart send skips peers outside the spans)
        if hasattr(endpoint, "on_exit"):
            endpoint.on_exit = self.close

    # ------------------------------------------------------------------ checks
    def _where(self, op: str, field: str | None = None) -> str:
        return f"{self.uri}: {op}" + (f"({field!r})" if field is not None else "")

    def _points(self, points, op: str, field: str) -> np.ndarray:
        pts = np.asarray(points, dtype=float)
        if pts.ndim == 1 and pts.size == self.dim:
            pts = pts.reshape(1, self.dim)
        if pts.ndim != 2 or pts.shape[1] != self.dim:
            raise ValueError(f"{self._where(op, field)}: points must have shape (N, {self.dim}), got {pts.shape}")
        if not np.isfinite(pts).all():
            raise ValueError(f"{self._where(op, field)}: points contain NaN or inf")
        return pts

    @staticmethod
    def _time(t, what: str) -> float:
        t = float(t)
        if not math.isfinite(t):
            raise ValueError(f"{what}: time must be finite, got {t!r}")
        return t

    # ------------------------------------------------------------------ sending
    def push(self, name: str, points, values) -> None:
        """Stage values [N] or [N, k] at points [N, dim] (or one point) for the next commit."""
        t0 = time.perf_counter()
        if not isinstance(name, str) or not name:
            raise ValueError(f"{self._where('push')}: field name must be a non-empty string, got {name!r}")
        pts = self._points(points, "push", name)
        vals = np.asarray(values, dtype=float)
        if vals.ndim == 0:
            vals = vals.reshape(1)
        vector = vals.ndim == 2
        if vals.ndim > 2 or vals.shape[0] != len(pts):
            raise ValueError(f"{self._where('push', name)}: values must have shape ({len(pts)},) or ({len(pts)}, k)"
                             f" to match {len(pts)} points, got {vals.shape}")
        if not np.isfinite(vals).all():
            bad = int(np.flatnonzero(~np.isfinite(vals.reshape(len(pts), -1)).all(axis=1))[0])
            raise ValueError(f"{self._where('push', name)}: value at point {bad} {pts[bad].tolist()} is NaN or inf")
        vals = vals.reshape(len(pts), -1)
        staged = self._staged.setdefault(name, [])
        if staged and (staged[0][2] != vector or staged[0][1].shape[1] != vals.shape[1]):
            raise ValueError(f"{self._where('push', name)}: values of shape {vals.shape[1:]} do not match earlier"
                             f" pushes of this field since the last commit")
        staged.append((pts, vals, vector))
        self.seconds["push"] += time.perf_counter() - t0

    def commit(self, t: float) -> None:
        """Send everything pushed since the last commit, stamped t, without blocking."""
        t0 = time.perf_counter()
        t = self._time(t, self._where("commit"))
        if self._last_commit is not None and t <= self._last_commit:
            raise ValueError(f"{self._where('commit')}: time {t:g} must be later than the last commit {self._last_commit:g}")
        self._receive()
        fields = {}
        for name, parts in self._staged.items():
            pts = parts[0][0] if len(parts) == 1 else np.concatenate([p[0] for p in parts])
            vals = parts[0][1] if len(parts) == 1 else np.concatenate([p[1] for p in parts])
            prev = self._prev_points.get(name)
            same = prev is not None and prev.shape == pts.shape and np.array_equal(prev, pts)
            if not same:
                pts = np.array(pts)  # own copy: the caller may reuse its buffer
                pts.setflags(write=False)
                self._prev_points[name] = pts
                self._peers_with_prev[name] = set()
            fields[name] = (self._prev_points[name], np.array(vals), parts[0][2])
        self._staged = {}
        for peer in range(self._ep.remote_size):
            if not spans_meet(self._send_spans, self._peer_recv_spans.get(peer), t):
                for name in fields:
                    self._peers_with_prev[name].discard(peer)
                continue
            payload = {}
            for name, (pts, vals, vector) in fields.items():
                known = peer in self._peers_with_prev[name]
                payload[name] = (None if known else pts, vals, vector)
                self._peers_with_prev[name].add(peer)
            self._ep.send(peer, ("frame", t, payload))
            self.frames_sent += 1
        self._last_commit = t
        self.seconds["commit"] += time.perf_counter() - t0

    def forecast(self, t: float) -> None:
        """Promise the peers that no frame stamped before t will follow (lets them stop waiting)."""
        t = self._time(t, self._where("forecast"))
        for peer in range(self._ep.remote_size):
            self._ep.send(peer, ("forecast", t))

    def announce_send_span(self, t0: float, t1: float, box) -> None:
        """Say where this rank will push data during [t0, t1]; peers outside it will not wait for it."""
        self._announce("send", t0, t1, box)

    def announce_recv_span(self, t0: float, t1: float, box) -> None:
        """Say where this rank will fetch during [t0, t1]; peers whose sends miss it send nothing here."""
        self._announce("recv", t0, t1, box)

    def _announce(self, which: str, t0, t1, box) -> None:
        box = box if isinstance(box, Box) else Box(*box)
        if box.dim != self.dim:
            raise ValueError(f"{self._where('announce_' + which + '_span')}: box has dimension {box.dim}, expected {self.dim}")
        span = Span(float(t0), float(t1), box)
        (self._send_spans if which == "send" else self._recv_spans).append(span)
        for peer in range(self._ep.remote_size):
            self._ep.send(peer, ("span", which, span))

    # ------------------------------------------------------------------ receiving
    def _receive(self) -> None:
        for peer, msg in self._ep.poll():
            kind = msg[0]
            if kind == "frame":
                _, t, payload = msg
                for name, (pts, vals, vector) in payload.items():
                    key = (peer, name)
                    if pts is None:
                        pts = self._peer_points[key]
                    else:
                        self._peer_points[key] = pts
                    self._vector[name] = vector
                    self._log.add(Frame(name, t, peer, pts, vals))
                self._peer_last[peer] = t
            elif kind == "span":
                _, which, span = msg
                spans = self._peer_send_spans if which == "send" else self._peer_recv_spans
                spans.setdefault(peer, []).append(span)
            elif kind == "forecast":
                self._peer_forecast[peer] = max(self._peer_forecast[peer], msg[1])
            elif kind == "bye":
                self._peer_done[peer] = msg[1]
            else:
                raise CouplingError(f"{self.uri}: unknown message {kind!r} from {self.peer_domain!r} rank {peer}")

    def _covered(self, frames_only: bool = False) -> np.ndarray:
        """Per peer, the latest time up to which all its frames have arrived (a forecast t' covers
        everything before t', unless the caller needs real frames)."""
        if frames_only:
            return self._peer_last
        return np.maximum(self._peer_last, np.nextafter(self._peer_forecast, -math.inf))

    def _wait(self, horizon: float, t: float, what: str, frames_only: bool = False) -> tuple[list[int], float]:
        """Block until every needed peer covers `horizon`; return the needed peers and their common cover."""
        t_start = time.perf_counter()
        deadline, backoff = t_start + self.timeout, Backoff()
        while True:
            self._receive()
            needed = [p for p in range(self._ep.remote_size)
                      if spans_meet(self._peer_send_spans.get(p), self._recv_spans, t)]
            covered = self._covered(frames_only)
            missing = [p for p in needed if covered[p] < horizon]
            if not missing:
                self.seconds["wait"] += time.perf_counter() - t_start
                return needed, (min(covered[p] for p in needed) if needed else math.inf)
            finished = [p for p in missing if p in self._peer_done]
            if finished:
                p = finished[0]
                raise PeerFinished(f"{what}: domain {self.peer_domain!r} rank {p} closed interface {self.name!r}"
                                   f" after its last commit at t = {self._peer_done[p]:g}; it will never commit"
                                   f" t >= {horizon:g}")
            if time.perf_counter() > deadline:
                last = ", ".join(f"rank {p}: {'never' if covered[p] == -math.inf else f'{covered[p]:g}'}"
                                 for p in missing)
                raise CouplingTimeout(f"{what}: waited {self.timeout:g} s for domain {self.peer_domain!r} to commit"
                                      f" t >= {horizon:g} on interface {self.name!r}; last commits: {last}")
            backoff.sleep(self._ep)

    def fetch(self, name: str, points, t: float, spatial: SpatialSampler, temporal: TemporalSampler) -> np.ndarray:
        """Values of field `name` at points [M, dim] and time t; [M] or [M, k] as pushed."""
        t0 = time.perf_counter()
        what = self._where("fetch", name)
        query = self._points(points, "fetch", name)
        t = self._time(t, what)
        if not isinstance(spatial, SpatialSampler) or not isinstance(temporal, TemporalSampler):
            raise ValueError(f"{what}: expected a spatial and a temporal sampler, got {spatial!r}, {temporal!r}")
        stamps, frames = self._select(name, t, temporal, what)
        with self._sampling_context(what, name, t):
            idx, weights = temporal.weights(stamps, t)
            groups: dict[Any, list] = {}
            for j, w in zip(idx, weights):
                fs = frames(stamps[j])
                key = tuple((f.peer, id(f.points)) for f in fs)
                groups.setdefault(key, [fs, 0.0])
                group = groups[key]
                vals = fs[0].values if len(fs) == 1 else np.concatenate([f.values for f in fs])
                group[1] = group[1] + w * vals
            out = None
            for key, (fs, vals) in groups.items():
                part = self._operator(name, key, fs, query, spatial) @ vals
                out = part if out is None else out + part
        self.seconds["fetch"] += time.perf_counter() - t0
        return out if self._vector.get(name) else out[:, 0]

    @contextlib.contextmanager
    def _sampling_context(self, what: str, name: str, t: float):
        """Re-raise a sampler's SamplingError naming the interface, field, time and the stamps held."""
        try:
            yield
        except SamplingError as exc:
            held = self._log.stamps(name)
            shown = (f"{held.min():g} .. {held.max():g} ({held.size} stamps)" if held.size else "none")
            raise SamplingError(f"{what} from domain {self.peer_domain!r} at t = {t:g}: {exc};"
                                f" stamps held for {name!r}: {shown}") from None

    def _select(self, name: str, t: float, temporal: TemporalSampler, what: str):
        needed, cover = self._wait(temporal.horizon(t), t, what, temporal.needs_frame_at_horizon)
        if name not in self._log.fields:
            raise ValueError(f"{what}: unknown field {name!r}; domain {self.peer_domain!r} pushed"
                             f" {self._log.fields or 'no fields yet'}")
        lo, hi = temporal.span(t)
        return self._log.stamps(name, lo, min(hi, cover)), lambda s: self._log.at(name, s)

    def _operator(self, name, key, frames, query, spatial):
        """The sampling operator from the frames' points to the query, cached per (points, sampler)."""
        cache = self._cache.setdefault(name, OrderedDict())
        ckey = (key, id(spatial))
        hit = cache.get(ckey)
        if hit is not None:
            cspatial, cquery, op, _ = hit
            if cspatial is spatial and (cquery is query or (cquery.shape == query.shape
                                                            and np.array_equal(cquery, query))):
                cache.move_to_end(ckey)
                return op
        source = frames[0].points if len(frames) == 1 else np.concatenate([f.points for f in frames])
        op = spatial.operator(source, query)
        # the entry holds the frames and the sampler, so the ids in its key stay theirs
        cache[ckey] = (spatial, query.copy(), op, frames)
        cache.move_to_end(ckey)
        while len(cache) > 8:
            cache.popitem(last=False)
        return op

    def fetch_points(self, name: str, t: float, temporal: TemporalSampler | None = None) -> np.ndarray:
        """Raw points [n, dim] received for `name` at the stamp `t` (all peers, in rank order)."""
        return self._raw(name, t, temporal, 0)

    def fetch_values(self, name: str, t: float, temporal: TemporalSampler | None = None) -> np.ndarray:
        """Raw values received for `name` at the stamp `t`, aligned with fetch_points."""
        vals = self._raw(name, t, temporal, 1)
        return vals if self._vector.get(name) else vals[:, 0]

    def _raw(self, name, t, temporal, which):
        what = self._where("fetch_points" if which == 0 else "fetch_values", name)
        temporal = temporal or ExactTime()
        t = self._time(t, what)
        stamps, frames = self._select(name, t, temporal, what)
        with self._sampling_context(what, name, t):
            idx, _ = temporal.weights(stamps, t)
        fs = frames(stamps[idx[0]])
        return np.concatenate([f.points if which == 0 else f.values for f in fs])

    # ------------------------------------------------------------------ control
    def barrier(self, t: float) -> None:
        """Wait until every needed peer has committed t (with the interface timeout)."""
        self._wait(self._time(t, self._where("barrier")), t, self._where("barrier"))

    def set_memory(self, n: int | None) -> None:
        """Keep at most the latest n stamps per field (None: unlimited)."""
        if n is not None and (not isinstance(n, int) or n < 1):
            raise ValueError(f"{self._where('set_memory')}: n must be an integer >= 1 or None, got {n!r}")
        self._log.set_memory(n)

    def forget(self, t: float, keep_latest: bool = False) -> None:
        """Drop received frames stamped <= t."""
        self._log.forget(self._time(t, self._where("forget")), keep_latest)

    @property
    def coupling_seconds(self) -> float:
        """Wall time spent inside this interface (push + commit + fetch, waits included)."""
        s = self.seconds
        return s["push"] + s["commit"] + s["fetch"]

    def close(self) -> None:
        """Tell the peers no further commits will come, and complete outstanding sends."""
        if self._closed:
            return
        self._closed = True
        last = -math.inf if self._last_commit is None else self._last_commit
        for peer in range(self._ep.remote_size):
            self._ep.send(peer, ("bye", last))
        self._ep.close(self.timeout)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _connect(scheme, domain, names, timeout, hub, rank, size, dims=None) -> dict[str, Endpoint]:
    """Endpoints of the named interfaces; `dims` (name -> dim) must match the peer's at open."""
    dims = dims or {}
    if scheme == "inproc" or hub is not None:
        if hub is None:
            raise ValueError("inproc:// interfaces need hub=Hub() (couplet.interface.transport.inproc.Hub)")
        return {n: hub.connect(domain, n, rank, size, timeout, dims.get(n)) for n in names}
    from .transport import mpi

    return mpi.open_endpoints(domain, names, timeout, dims)


def create_unifaces(domain: str, names: list[str], dim: int | dict[str, int] = 3, timeout: float = 60.0, *,
                    hub=None, rank: int = 0, size: int = 1) -> dict[str, Uniface]:
    """Open all interfaces of this domain at once: {name: Uniface}. With MPI, call once per program.

    `dim` is one dimension for all interfaces or a dict name -> dimension."""
    names = list(names)
    dims = dim if isinstance(dim, dict) else {n: dim for n in names}
    if len(set(names)) != len(names):
        raise ValueError(f"create_unifaces({domain!r}): interface names repeat: {names}")
    scheme = "inproc" if hub is not None else "mpi"
    endpoints = _connect(scheme, domain, names, timeout, hub, rank, size, dims)
    return {n: Uniface(f"{scheme}://{domain}/{n}", dims[n], timeout, endpoint=endpoints[n]) for n in names}


def split_by_domain(domain: str, timeout: float = 60.0):
    """MPI communicator of this domain's own ranks (collective over all ranks of the job)."""
    from .transport import mpi

    return mpi.split_by_domain(domain, timeout)
