"""Record and replay: what a rank receives on its interfaces, logged to HDF5 and served back.

Recording wraps each endpoint: every message the Uniface polls (frames, spans, forecasts, byes)
is written, in arrival order, to FOLDER/DOMAIN.rank<R>.h5 with a SHA-256 content hash:

    /<interface>            attrs domain, peer_domain, rank, size, remote_size, dim
    /<interface>/m0000042   attrs kind, peer (sending rank), sha256, and per kind:
                            frame: t, iteration, per field j: datasets "j.values", "j.points"
                                   (absent when the points did not move), attrs "j.name", "j.vector"
                            span: which, t0, t1, lo, hi;  forecast, bye: t

Replay gives a program the recorded messages instead of its peers (no peer runs, no MPMD): each
poll hands over the next message, in the recorded order; the Uniface waits for exactly the data
it needs, so the program computes bit for bit what it computed in the recorded run. Hashes are
checked as the messages are read back, and where the peer's recording exists, every message
the replayed program sends is compared with what the peer received from it: the first message
that differs raises ReplayDivergence naming the interface, message and time (messages the peer
never polled, such as its last bye, cannot be compared).

Switched on by the environment (so a third-party program that opens its interfaces with
create_unifaces records and replays unchanged): COUPLET_RECORD=FOLDER, COUPLET_REPLAY=FOLDER.
"""
from __future__ import annotations

import atexit
import dataclasses
import hashlib
import os
import pickle
from pathlib import Path
from typing import Any

import numpy as np

from .errors import CouplingError, ProtocolError
from .geometry import Box, Span

RECORD_ENV, REPLAY_ENV = "COUPLET_RECORD", "COUPLET_REPLAY"
FORMAT = "couplet-record-1"


class ReplayDivergence(CouplingError):
    """A replayed program sent something other than what its peer received in the recorded run."""


def record_file(folder: str | Path, domain: str, rank: int) -> Path:
    return Path(folder) / f"{domain}.rank{rank}.h5"


# ------------------------------------------------------------------ content hashes
def digest(msg: Any) -> str:
    """SHA-256 of a message's content (kinds, stamps, field names, array dtypes, shapes and bytes)."""
    h = hashlib.sha256()
    _encode(h, msg)
    return h.hexdigest()


def _encode(h, obj) -> None:
    if obj is None:
        h.update(b"N")
    elif isinstance(obj, (bool, np.bool_)):
        h.update(b"B1" if obj else b"B0")
    elif isinstance(obj, (int, np.integer)):
        h.update(b"I%d;" % int(obj))
    elif isinstance(obj, (float, np.floating)):
        h.update(b"F" + float(obj).hex().encode() + b";")
    elif isinstance(obj, str):
        h.update(b"S%d:" % len(obj) + obj.encode())
    elif isinstance(obj, np.ndarray):
        a = np.ascontiguousarray(obj)
        h.update(f"A{a.dtype.str}{a.shape}".encode())
        h.update(a.tobytes())
    elif isinstance(obj, (tuple, list)):
        h.update(b"T%d(" % len(obj))
        for item in obj:
            _encode(h, item)
    elif isinstance(obj, dict):
        h.update(b"D%d{" % len(obj))
        for key in sorted(obj):
            _encode(h, key)
            _encode(h, obj[key])
    elif dataclasses.is_dataclass(obj):
        h.update(type(obj).__name__.encode())
        _encode(h, tuple(getattr(obj, f.name) for f in dataclasses.fields(obj)))
    else:
        h.update(b"P" + pickle.dumps(obj))


# ------------------------------------------------------------------ writing and reading one message
def _write(group, index: int, peer: int, msg) -> None:
    g = group.create_group(f"m{index:07d}")
    kind = msg[0]
    g.attrs.update(kind=kind, peer=peer, sha256=digest(msg))
    if kind == "frame":
        _, t, payload, k = msg
        g.attrs.update(t=t, iteration=k)
        for j, (name, (pts, vals, vector)) in enumerate(payload.items()):
            g.attrs.update({f"{j}.name": name, f"{j}.vector": bool(vector)})
            g.create_dataset(f"{j}.values", data=vals)
            if pts is not None:
                g.create_dataset(f"{j}.points", data=pts)
        g.attrs["fields"] = len(payload)
    elif kind == "span":
        _, which, span = msg
        g.attrs.update(which=which, t0=span.t0, t1=span.t1, lo=np.array(span.box.lo), hi=np.array(span.box.hi))
    elif kind in ("forecast", "bye"):
        g.attrs["t"] = msg[1]
    else:
        g.attrs["pickle"] = np.void(pickle.dumps(msg))


def _read(g) -> tuple[int, Any]:
    a = g.attrs
    kind = str(a["kind"])
    if kind == "frame":
        payload = {}
        for j in range(int(a["fields"])):
            pts = g[f"{j}.points"][()] if f"{j}.points" in g else None
            payload[str(a[f"{j}.name"])] = (pts, g[f"{j}.values"][()], bool(a[f"{j}.vector"]))
        msg = ("frame", float(a["t"]), payload, int(a["iteration"]))
    elif kind == "span":
        box = Box(tuple(a["lo"].tolist()), tuple(a["hi"].tolist()))
        msg = ("span", str(a["which"]), Span(float(a["t0"]), float(a["t1"]), box))
    elif kind in ("forecast", "bye"):
        msg = (kind, float(a["t"]))
    else:
        msg = pickle.loads(a["pickle"].tobytes())
    if digest(msg) != a["sha256"]:
        raise CouplingError(f"recording {g.file.filename}: {g.name} does not match its content hash")
    return int(a["peer"]), msg


# ------------------------------------------------------------------ recording
class _RecordFile:
    """One rank's recording file, open while any of its interfaces is."""

    def __init__(self, path: Path, domain: str, rank: int):
        import h5py

        path.parent.mkdir(parents=True, exist_ok=True)
        self.file = h5py.File(path, "w")
        self.file.attrs.update(format=FORMAT, domain=domain, rank=rank)
        self.users = 0
        atexit.register(self.close)

    def close(self) -> None:
        if self.file.id.valid:
            self.file.close()


class RecordingEndpoint:
    """An endpoint that writes every message it hands to the Uniface (the rest is the wrapped one's)."""

    def __init__(self, inner, record: _RecordFile, dim: int | None):
        self._inner, self._record, self._count = inner, record, 0
        self._group = record.file.create_group(inner.interface)
        self._group.attrs.update(domain=inner.domain, peer_domain=inner.peer_domain, rank=inner.rank,
                                 size=inner.size, remote_size=inner.remote_size, dim=-1 if dim is None else dim)
        record.users += 1

    def __getattr__(self, name):          # domain, peer_domain, interface, rank, size, remote_size, ...
        return getattr(self._inner, name)

    @property
    def on_exit(self):
        return getattr(self._inner, "on_exit", None)

    @on_exit.setter
    def on_exit(self, value):
        self._inner.on_exit = value

    def send(self, peer: int, msg) -> None:
        self._inner.send(peer, msg)

    def poll(self):
        out = self._inner.poll()
        for peer, msg in out:
            _write(self._group, self._count, peer, msg)
            self._count += 1
        return out

    def idle(self, seconds: float) -> None:
        self._inner.idle(seconds)

    def close(self, timeout: float) -> None:
        self._inner.close(timeout)
        if self._group is not None:
            self._group.attrs["messages"] = self._count
            self._group = None
            self._record.users -= 1
            if self._record.users == 0:
                self._record.close()


def recording(folder, domain: str, endpoints: dict, dims: dict[str, int]) -> dict:
    """Wrap this rank's endpoints so that what they receive goes to FOLDER/DOMAIN.rank<R>.h5."""
    if not endpoints:
        return endpoints
    rank = next(iter(endpoints.values())).rank
    record = _RecordFile(record_file(folder, domain, rank), domain, rank)
    return {n: RecordingEndpoint(ep, record, dims.get(n)) for n, ep in endpoints.items()}


# ------------------------------------------------------------------ replay
class ReplayEndpoint:
    """Serves one interface's recorded messages; checks what the program sends against the peer's."""

    def __init__(self, group, expected: dict[int, list[tuple[str, str, float]]] | None):
        a = group.attrs
        self._group, self._names = group, sorted(k for k in group if k.startswith("m"))
        self.domain, self.peer_domain, self.interface = str(a["domain"]), str(a["peer_domain"]), group.name[1:]
        self.rank, self.size, self.remote_size = int(a["rank"]), int(a["size"]), int(a["remote_size"])
        self._next = 0
        self._expected = expected     # peer rank -> [(kind, sha256, t)] it received from this rank
        self._sent = {p: 0 for p in range(self.remote_size)}
        self.checked = 0              # sends compared with the peer's recording
        self.unchecked = 0            # sends the peer never polled in the recorded run

    def send(self, peer: int, msg) -> None:
        if self._expected is None:
            return
        n = self._sent[peer]
        self._sent[peer] += 1
        want = self._expected.get(peer, [])
        t = msg[1] if len(msg) > 1 and isinstance(msg[1], float) else None
        at = f"interface {self.interface!r}: message {n} to {self.peer_domain!r} rank {peer}" + (
            f" ({msg[0]}, t = {t:g})" if t is not None else f" ({msg[0]})")
        if n >= len(want):     # sent after the peer's last poll (its closing bye): nothing to compare
            self.unchecked += 1
            return
        kind, sha, _ = want[n]
        if kind != msg[0] or sha != digest(msg):
            raise ReplayDivergence(f"replay diverged: {at} differs from what the peer received in the"
                                   f" recorded run (a {kind} there)")
        self.checked += 1

    def poll(self):
        if self._next >= len(self._names):
            return []
        g = self._group[self._names[self._next]]
        self._next += 1
        return [_read(g)]

    def idle(self, seconds: float) -> None:
        if self._next >= len(self._names):
            raise CouplingError(f"replay of interface {self.interface!r}: the program waits for data from"
                                f" {self.peer_domain!r} after the last of the {len(self._names)} recorded"
                                f" messages (it asks for more than the recorded run did)")

    def close(self, timeout: float) -> None:
        pass


def _expected_sends(folder: Path, peer_domain: str, interface: str, rank: int, remote_size: int):
    """What each peer rank received from `rank` on `interface` in the recorded run (None: not recorded)."""
    import h5py

    out = {}
    for peer in range(remote_size):
        path = record_file(folder, peer_domain, peer)
        if not path.exists():
            return None
        with h5py.File(path, "r") as f:
            if interface not in f:
                return None
            group = f[interface]
            out[peer] = [(str(g.attrs["kind"]), str(g.attrs["sha256"]), float(g.attrs.get("t", np.nan)))
                         for g in (group[k] for k in sorted(group) if k.startswith("m")) if int(g.attrs["peer"]) == rank]
    return out


def replay_endpoints(folder, domain: str, names: list[str], dims: dict[str, int], rank: int,
                     size: int) -> dict[str, ReplayEndpoint]:
    """This rank's interfaces served from the recording FOLDER/DOMAIN.rank<R>.h5."""
    import h5py

    folder = Path(folder)
    path = record_file(folder, domain, rank)
    if not path.exists():
        raise ProtocolError(f"replay: no recording {path} (record the run with run.record = true, and replay"
                            f" with as many ranks as it had)")
    f = h5py.File(path, "r")
    atexit.register(f.close)
    endpoints = {}
    for name in names:
        if name not in f:
            raise ProtocolError(f"replay: interface {name!r} is not in the recording {path}"
                                f" (it holds {sorted(f)})")
        a = f[name].attrs
        if int(a["size"]) != size:
            raise ProtocolError(f"replay: domain {domain!r} ran with {int(a['size'])} ranks in the recording"
                                f" {path}, now with {size}")
        if name in dims and int(a["dim"]) not in (-1, dims[name]):
            raise ProtocolError(f"replay: interface {name!r} was recorded with dim = {int(a['dim'])},"
                                f" now opened with dim = {dims[name]}")
        expected = _expected_sends(folder, str(a["peer_domain"]), name, rank, int(a["remote_size"]))
        endpoints[name] = ReplayEndpoint(f[name], expected)
    return endpoints


def from_environment() -> tuple[str | None, str | None]:
    """(record folder, replay folder) the environment asks for (COUPLET_RECORD, COUPLET_REPLAY)."""
    record, replay = os.environ.get(RECORD_ENV) or None, os.environ.get(REPLAY_ENV) or None
    if record and replay:
        raise ProtocolError(f"{RECORD_ENV} and {REPLAY_ENV} are both set: record or replay, not both")
    return record, replay
