"""The Uniface: one rank's end of one interface between two domains.

push(field, points, values) stages data; commit(t) sends everything staged,
stamped t, to every peer rank whose receive span meets this rank's send span;
fetch(field, points, t, spatial, temporal) waits until every peer it needs has
committed far enough for the temporal sampler, then samples the stored frames.
A query is answered by the sampler prepared once on the frames' points
(prepared.py), and each frame's values at the last few queries are kept, so
fetches at the same points and another time only recombine them (particles
fetching at their own positions). A query that comes back for new values on
unmoved frame points (sent once, then flagged as unchanged) gets the sampling
operator of that frame set: one sparse mat-vec per fetch from then on. commit(t, iteration=k) stamps the iterations of an
implicit coupling window; fetch(..., iteration=k) reads them. set_periodic makes
the samplers see a periodic box (geometry.PeriodicBox).
"""
from __future__ import annotations

import math
import time
from collections import OrderedDict
from typing import Any

import numpy as np

from . import record as rec
from .errors import CouplingError, CouplingTimeout, PeerFinished, SamplingError
from .frames import Frame, FrameLog
from .geometry import Box, PeriodicBox, Span, spans_meet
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
        self._last_iteration = 0
        self._periodic: PeriodicBox | None = None
        self._prev_points: dict[str, np.ndarray] = {}
        self._peers_with_prev: dict[str, set[int]] = {}
        self._log = FrameLog()
        self._peer_points: dict[tuple[int, str], np.ndarray] = {}
        self._vector: dict[str, bool] = {}
        self._peer_last = np.full(n_peers, -math.inf)
        self._peer_last_iteration = np.zeros(n_peers, dtype=np.int64)
        self._peer_forecast = np.full(n_peers, -math.inf)
        self._peer_done: dict[int, float] = {}
        self._send_spans: list[Span] = []
        self._recv_spans: list[Span] = []
        self._peer_send_spans: dict[int, list[Span]] = {}
        self._peer_recv_spans: dict[int, list[Span]] = {}
        self._cache: dict[str, OrderedDict] = {}
        self._queries: list[tuple[np.ndarray, int]] = []     # the last few distinct queries, with their ids
        self._query_count = 0
        self._arrivals = 0                  # messages received: a selection of frames holds until one comes
        self._selected: dict[tuple[str, int], _Selection] = {}
        self._closed = False
        self.seconds = {"push": 0.0, "commit": 0.0, "fetch": 0.0, "wait": 0.0}
        self.frames_sent = 0   # frames sent to peer ranks (smart send skips peers outside the spans)
        if hasattr(endpoint, "on_exit"):
            endpoint.on_exit = self.close

    # ------------------------------------------------------------------ checks
    def _where(self, op: str, field: str | None = None) -> str:
        return f"{self.uri}: {op}" + (f"({field!r})" if field is not None else "")

    def _points(self, points, op: str, field: str, finite: bool = True) -> np.ndarray:
        """points as float [N, dim]; checked finite unless `finite` is False (the caller checks)."""
        pts = np.asarray(points, dtype=float)
        if pts.ndim == 1 and pts.size == self.dim:
            pts = pts.reshape(1, self.dim)
        if pts.ndim != 2 or pts.shape[1] != self.dim:
            raise ValueError(f"{self._where(op, field)}: points must have shape (N, {self.dim}), got {pts.shape}")
        if finite and not np.isfinite(pts).all():
            raise ValueError(f"{self._where(op, field)}: points contain NaN or inf")
        return pts

    def _iteration(self, k, op: str) -> int:
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 0:
            raise ValueError(f"{self._where(op)}: iteration must be an integer >= 0, got {k!r}")
        return int(k)

    def set_periodic(self, lo, hi, periodic) -> None:
        """Sample as in the box [lo, hi) periodic along the axes where `periodic` is true: the source
        points within a sampler's radius of a periodic face get images beyond the opposite face."""
        box = PeriodicBox(tuple(lo), tuple(hi), tuple(periodic))
        if box.dim != self.dim:
            raise ValueError(f"{self._where('set_periodic')}: box has dimension {box.dim}, expected {self.dim}")
        self._periodic = box if any(box.periodic) else None
        self._cache.clear()

    @property
    def periodic(self) -> PeriodicBox | None:
        """The periodic box the samplers see (None: not periodic)."""
        return self._periodic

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

    def commit(self, t: float, iteration: int = 0) -> None:
        """Send everything pushed since the last commit, stamped t (and the coupling iteration of an
        implicit window: (t, iteration) must increase, in that order), without blocking."""
        t0 = time.perf_counter()
        t = self._time(t, self._where("commit"))
        k = self._iteration(iteration, "commit")
        if self._last_commit is not None and (t, k) <= (self._last_commit, self._last_iteration):
            last = f"{self._last_commit:g}" + (f" iteration {self._last_iteration}" if self._last_iteration else "")
            now = f"{t:g}" + (f" iteration {k}" if k else "")
            raise ValueError(f"{self._where('commit')}: time {now} must be later than the last commit {last}")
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
            self._ep.send(peer, ("frame", t, payload, k))
            self.frames_sent += 1
        self._last_commit, self._last_iteration = t, k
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
            self._arrivals += 1
            kind = msg[0]
            if kind == "frame":
                _, t, payload, k = msg
                for name, (pts, vals, vector) in payload.items():
                    key = (peer, name)
                    if pts is None:
                        pts = self._peer_points[key]
                    else:
                        self._peer_points[key] = pts
                    self._vector[name] = vector
                    self._log.add(Frame(name, t, peer, pts, vals, k))
                self._peer_last[peer] = t
                self._peer_last_iteration[peer] = k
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

    def _missing(self, horizon: float, t: float, frames_only: bool, iteration: int):
        """(needed peers, their covers, the needed peers not yet covering `horizon`) as far as received."""
        n = self._ep.remote_size
        if self._recv_spans:
            needed = [p for p in range(n) if spans_meet(self._peer_send_spans.get(p), self._recv_spans, t)]
        else:                               # no receive span: every peer may send (spans_meet)
            needed = range(n)
        covered = self._covered(frames_only or iteration > 0)
        missing = [p for p in needed if covered[p] < horizon or (   # a commit after t ends t's iterations
            iteration > 0 and covered[p] <= t and self._peer_last_iteration[p] < iteration)]
        return needed, covered, missing

    def _wait(self, horizon: float, t: float, what: str, frames_only: bool = False,
              iteration: int = 0) -> tuple[list[int], float]:
        """Block until every needed peer covers `horizon` (and, where iteration > 0, has committed that
        iteration at t or any commit after t); return the needed peers and their common cover. What has
        arrived already is not polled for again (frames arrive in order: a peer's cover only grows)."""
        t_start = time.perf_counter()
        needed, covered, missing = self._missing(horizon, t, frames_only, iteration)
        if missing:
            deadline, backoff = t_start + self.timeout, Backoff()
            while True:
                self._receive()
                needed, covered, missing = self._missing(horizon, t, frames_only, iteration)
                if not missing:
                    break
                finished = [p for p in missing if p in self._peer_done]
                if finished:
                    p = finished[0]
                    raise PeerFinished(f"{what}: domain {self.peer_domain!r} rank {p} closed interface"
                                       f" {self.name!r} after its last commit at t = {self._peer_done[p]:g}; it"
                                       f" will never commit t >= {horizon:g}"
                                       + (f" iteration {iteration}" if iteration else ""))
                if time.perf_counter() > deadline:
                    last = ", ".join(f"rank {p}: {'never' if covered[p] == -math.inf else f'{covered[p]:g}'}"
                                     for p in missing)
                    raise CouplingTimeout(f"{what}: waited {self.timeout:g} s for domain {self.peer_domain!r} to"
                                          f" commit t >= {horizon:g}" + (f" iteration {iteration}" if iteration else "")
                                          + f" on interface {self.name!r}; last commits: {last}")
                backoff.sleep(self._ep)
        self.seconds["wait"] += time.perf_counter() - t_start
        needed = list(needed)
        return needed, (min(covered[p] for p in needed) if needed else math.inf)

    def fetch(self, name: str, points, t: float, spatial: SpatialSampler, temporal: TemporalSampler,
              iteration: int = 0) -> np.ndarray:
        """Values of field `name` at points [M, dim] and time t (of the peer's commits at `iteration`);
        [M] or [M, k] as pushed."""
        t0 = time.perf_counter()
        query = self._points(points, "fetch", name, finite=False)
        qid = self._query_id(query, name)          # checks the points that are not among the last few
        t = float(t)
        if not (math.isfinite(t) and isinstance(spatial, SpatialSampler) and isinstance(temporal, TemporalSampler)):
            what = self._where("fetch", name)
            self._time(t, what)
            raise ValueError(f"{what}: expected a spatial and a temporal sampler, got {spatial!r}, {temporal!r}")
        k = iteration if type(iteration) is int and iteration >= 0 else self._iteration(iteration, "fetch")
        sel = self._select(name, t, temporal, None, k)
        try:
            idx, weights = sel.weights(temporal, t)
            out = self._recombine(name, sel, idx, weights, qid, spatial)
            if out is None:
                items = []
                for key, parts in sel.plan(idx, weights):
                    part, item = self._sample(name, key, query, qid, spatial, parts)
                    out = part if out is None else out + part
                    items.append(item)
                if None not in items:
                    sel.keep(qid, spatial, idx, items)
        except SamplingError as exc:
            raise self._sampling_error(exc, self._where("fetch", name), name, t) from None
        self.seconds["fetch"] += time.perf_counter() - t0
        return out if self._vector.get(name) else out[:, 0]

    def _sampling_error(self, exc: SamplingError, what: str, name: str, t: float) -> SamplingError:
        """A sampler's SamplingError again, naming the interface, field, time and the stamps held."""
        held = self._log.stamps(name)
        shown = (f"{held.min():g} .. {held.max():g} ({held.size} stamps)" if held.size else "none")
        return SamplingError(f"{what} from domain {self.peer_domain!r} at t = {t:g}: {exc};"
                             f" stamps held for {name!r}: {shown}")

    def _select(self, name: str, t: float, temporal: TemporalSampler, what: str | None, iteration: int = 0):
        """The _Selection of the frames a fetch at t reads. An explicit coupling's fetches between two
        exchanges read the same frames: the selection is kept until a message arrives, a frame is
        dropped or this side commits."""
        tq = t
        if temporal.lagged and self._last_commit is not None:
            tq = min(t, self._last_commit)    # explicit coupling: the peer's data up to my last exchange
        hit = self._selected.get((name, iteration))
        if hit is not None and hit.temporal is temporal and hit.tq == tq and hit.arrivals == self._arrivals \
                and hit.version == self._log.version:
            return hit
        what = what or self._where("fetch", name)
        needed, cover = self._wait(temporal.horizon(tq), tq, what, temporal.needs_frame_at_horizon, iteration)
        if not self._log.has(name):
            raise ValueError(f"{what}: unknown field {name!r}; domain {self.peer_domain!r} pushed"
                             f" {self._log.fields or 'no fields yet'}")
        lo, hi = temporal.span(tq)
        sel = _Selection(self._log, name, iteration, self._log.stamps(name, lo, min(hi, cover), iteration),
                         temporal, tq, self._arrivals, self._log.version)
        self._selected[(name, iteration)] = sel
        return sel

    def _query_id(self, query: np.ndarray, name: str) -> int:
        """A number for the query points, the same while they come back among the last few queries
        (one comparison per fetch, whatever the number of frame sets the fetch reads); new points are
        checked finite (those kept were: NaN equals nothing)."""
        queries = self._queries
        for i in range(len(queries) - 1, -1, -1):
            if _same(queries[i][0], query):
                if i != len(queries) - 1:
                    queries.append(queries.pop(i))
                return queries[-1][1]
        if not np.isfinite(query).all():
            raise ValueError(f"{self._where('fetch', name)}: points contain NaN or inf")
        self._query_count += 1
        queries.append((query.copy(), self._query_count))
        del queries[:-4]
        return self._query_count

    def _recombine(self, name: str, sel: "_Selection", idx: tuple, weights: list, qid: int,
                   spatial) -> np.ndarray | None:
        """sum_j w_j values_j at the query from each frame's values kept by an earlier fetch of this
        selection at the same points and stamps, while the cache still holds them (touched as _sample
        touches it, so the same entries stay); None when there are none."""
        items = sel.kept(qid, spatial, idx)
        if items is None:
            return None
        cache = self._cache.get(name)
        for c, ckey, entry, results, rkey, hit in items:
            if c is not cache or cache.get(ckey) is not entry or entry["op"] is not None or \
                    entry["moving"].get(qid) is not results or results.get(rkey) is not hit:
                return None
        out = None
        for (_, ckey, entry, _, _, hit), w in zip(items, weights):     # one frame per group, in stamp order
            cache.move_to_end(ckey)
            entry["moving"].move_to_end(qid)
            part = w * hit[1]
            out = part if out is None else out + part
        return out

    def _sample(self, name, key, query, qid, spatial, parts):
        """The frames' values at the query. A query goes through the sampler prepared once on the frame
        set's points, and each frame's values at the last few queries are kept, so a fetch at the same
        points and another time only recombines them (particles that fetch at their own positions).
        A query that comes back for other values on the same points (fixed query points, frames whose
        points did not move) gets the sampling operator: one mat-vec per fetch from then on.
        parts: (weight, frames, values, ids of the frames' values) per stamp of the group. Returns
        (the values, what _recombine needs to reuse them: None unless they came from one frame's
        values kept at the query)."""
        frames = parts[0][1]
        cache = self._cache.get(name)
        if cache is None:
            cache = self._cache[name] = OrderedDict()
        ckey = (key, id(spatial))
        entry = cache.get(ckey)
        if entry is None or entry["spatial"] is not spatial:
            source = frames[0].points if len(frames) == 1 else np.concatenate([f.points for f in frames])
            index = None
            if self._periodic is not None:
                source, index = self._periodic.images(source, spatial.r)
            # the entry holds the frames and the sampler, so the ids in its key stay theirs
            entry = cache[ckey] = {"spatial": spatial, "frames": frames, "source": source, "index": index,
                                   "query": None, "qid": None, "op": None, "prepared": None,
                                   "moving": OrderedDict(), "tables": {}}
            while len(cache) > 8:
                cache.popitem(last=False)
        cache.move_to_end(ckey)
        index = entry["index"]
        if entry["op"] is not None and (entry["qid"] == qid or _same(entry["query"], query)):
            entry["qid"] = qid
            vals = _blend(parts)
            return entry["op"] @ (vals if index is None else vals[index]), None
        moving = entry["moving"]      # query id -> {frame values ids: (frames, values at query)}, newest last
        results = moving.get(qid)
        w, fs, v, rkey = parts[0]
        if results is not None and entry["op"] is None and (len(parts) > 1 or rkey not in results):
            entry["op"] = spatial.operator(entry["source"], query)    # the query came back for other values
            entry["query"], entry["qid"] = query.copy(), qid
            vals = _blend(parts)
            return entry["op"] @ (vals if index is None else vals[index]), None
        if results is None:
            if entry["prepared"] is None:
                entry["prepared"] = spatial.prepare(entry["source"])
            results = moving[qid] = {}
            while len(moving) > 3:
                moving.popitem(last=False)
        moving.move_to_end(qid)
        prepared = entry["prepared"]
        if len(parts) > 1:          # several stamps on these points: one evaluation of their blend
            vals = _blend(parts)
            return prepared.evaluate_checked(query, prepared.table(vals if index is None else vals[index])), None
        hit = results.get(rkey)
        if hit is None:
            tables = entry["tables"]            # the frame's values in the evaluator's order, once
            table = tables.get(rkey)
            if table is None:
                table = tables[rkey] = (fs, prepared.table(v if index is None else v[index]))
                for old in list(tables)[:-4]:
                    del tables[old]
            hit = results[rkey] = (fs, prepared.evaluate_checked(query, table[1]))
            for old in list(results)[:-4]:
                del results[old]
        return w * hit[1], (cache, ckey, entry, results, rkey, hit)

    def fetch_points(self, name: str, t: float, temporal: TemporalSampler | None = None,
                     iteration: int = 0) -> np.ndarray:
        """Raw points [n, dim] received for `name` at the stamp `t` (all peers, in rank order)."""
        return self._raw(name, t, temporal, 0, iteration)

    def fetch_values(self, name: str, t: float, temporal: TemporalSampler | None = None,
                     iteration: int = 0) -> np.ndarray:
        """Raw values received for `name` at the stamp `t`, aligned with fetch_points."""
        vals = self._raw(name, t, temporal, 1, iteration)
        return vals if self._vector.get(name) else vals[:, 0]

    def next_commit(self, t: float, iteration: int = 0) -> tuple[float, int]:
        """Wait for the peer's first commit after (t, iteration) and return its (t, iteration): the
        receiving side of an implicit window learns so whether the peer repeats the window
        (same t, next iteration) or has moved on."""
        what = self._where("next_commit")
        t, k = self._time(t, what), self._iteration(iteration, "next_commit")
        self._wait(t, t, what, True, k + 1)
        found = self._log.next_after(t, k)
        if found is None:
            raise CouplingError(f"{what}: domain {self.peer_domain!r} committed after t = {t:g} iteration {k}"
                                f" but sent no field")
        return found

    def _raw(self, name, t, temporal, which, iteration=0):
        what = self._where("fetch_points" if which == 0 else "fetch_values", name)
        temporal = temporal or ExactTime()
        t = self._time(t, what)
        sel = self._select(name, t, temporal, what, self._iteration(iteration, "fetch_values"))
        try:
            idx, _ = temporal.weights(sel.stamps, t)
        except SamplingError as exc:
            raise self._sampling_error(exc, what, name, t) from None
        fs = sel.frames(int(idx[0]))[0]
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

    def checkpoint(self, t: float) -> dict:
        """This interface's state at the coupling time t, right after commit(t), for a coupled restart
        (waits until the peers committed t; state.py says what it holds)."""
        from .state import capture

        return capture(self, t)

    def restore(self, state: dict) -> None:
        """Continue from a checkpoint(t) state: call on the restarted job's fresh interface."""
        from .state import restore

        restore(self, state)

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


class _Selection:
    """The frames a fetch of one field and iteration reads with one temporal sampler at the
    (lagged) time tq, valid while `arrivals` and the log's `version` hold: the stamps, each stamp's
    frames (with the key of their points and their values), and the plan of the last fetch time."""

    __slots__ = ("temporal", "tq", "arrivals", "version", "stamps", "_log", "_name", "_iteration", "_frames",
                 "_t", "_weights", "_groups", "_kept")

    def __init__(self, log: FrameLog, name: str, iteration: int, stamps: np.ndarray, temporal, tq, arrivals,
                 version):
        self._log, self._name, self._iteration, self.stamps = log, name, iteration, stamps
        self.temporal, self.tq, self.arrivals, self.version = temporal, tq, arrivals, version
        self._frames: dict[int, tuple] = {}
        self._t, self._weights = None, None
        self._groups: dict[tuple, list] = {}
        self._kept: dict[tuple, tuple] = {}

    def frames(self, j: int) -> tuple:
        """(frames of stamp j in peer order, the key of their points, their values, the ids of those)."""
        got = self._frames.get(j)
        if got is None:
            fs = self._log.at(self._name, self.stamps[j], self._iteration)
            vals = fs[0].values if len(fs) == 1 else np.concatenate([f.values for f in fs])
            got = self._frames[j] = (fs, tuple((f.peer, id(f.points)) for f in fs), vals,
                                     tuple(id(f.values) for f in fs))
        return got

    def weights(self, temporal: TemporalSampler, t: float) -> tuple[tuple, list]:
        """(stamp indices, weights) of the temporal sampler at t, kept for the last t (the fetches of
        one step at one time weigh once)."""
        if t != self._t:
            self._t = None
            self._weights = temporal.weight_list(self.stamps, t)
            self._t = t
        return self._weights

    def plan(self, idx: tuple, weights: list) -> list:
        """[(key of the points, [(weight, frames, values, value ids) per stamp])]: the stamps grouped by
        frames on the same points, in the order of their first stamp."""
        groups = self._groups.get(idx)
        if groups is None:
            found: dict[Any, list] = {}
            for pos, j in enumerate(idx):
                found.setdefault(self.frames(j)[1], []).append(pos)
            groups = self._groups[idx] = list(found.items())
        plan = []
        for key, at in groups:
            parts = []
            for pos in at:
                fs, _, vals, ids = self.frames(idx[pos])
                parts.append((weights[pos], fs, vals, ids))
            plan.append((key, parts))
        return plan

    def keep(self, qid: int, spatial, idx: tuple, items: list) -> None:
        """Remember how a fetch of the stamps idx (one frame per group) was answered at query qid."""
        if len(self._kept) > 8:
            self._kept.clear()
        self._kept[(qid, id(spatial), idx)] = (spatial, items)

    def kept(self, qid: int, spatial, idx: tuple) -> list | None:
        got = self._kept.get((qid, id(spatial), idx))
        return None if got is None or got[0] is not spatial else got[1]


def _blend(parts) -> np.ndarray:
    """sum_j w_j values_j of one group's stamps."""
    out = 0.0
    for w, _, vals, _ in parts:
        out = out + w * vals
    return out


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    """a and b hold the same points (the first point compared first: moved points differ there)."""
    if a is b:
        return True
    if a.shape != b.shape:
        return False
    return a.size == 0 or (a[0, 0] == b[0, 0] and bool((a == b).all()))


def _connect(scheme, domain, names, timeout, hub, rank, size, dims=None) -> dict[str, Endpoint]:
    """Endpoints of the named interfaces; `dims` (name -> dim) must match the peer's at open.
    COUPLET_RECORD / COUPLET_REPLAY in the environment record them or replay a recording (record.py)."""
    dims = dims or {}
    record, replay = rec.from_environment()
    if replay:                   # no peers: the recorded messages stand in for them
        if hub is None:
            from .transport import mpi

            comm = mpi.split_by_domain(domain, timeout)
            rank, size = comm.rank, comm.size
        return rec.replay_endpoints(replay, domain, names, dims, rank, size)
    if record:
        return rec.recording(record, domain, _open(scheme, domain, names, timeout, hub, rank, size, dims), dims)
    return _open(scheme, domain, names, timeout, hub, rank, size, dims)


def _open(scheme, domain, names, timeout, hub, rank, size, dims) -> dict[str, Endpoint]:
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
