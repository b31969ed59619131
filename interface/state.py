"""The state of a Uniface at a coupling time, for a coupled restart.

`capture(uniface, t)`, called right after commit(t), waits until every needed peer has committed
t too (so every frame stamped <= t has arrived: a peer's messages keep their order) and returns
plain data: the frames held stamped <= t, the points each peer last sent per field, the spans of
both sides, what each peer covers, and this side's own sending state (the last commit, which
points each peer already holds). Frames a peer committed after t are left out: the restarted peer
computes and sends them again; so is a peer's goodbye (all programs restart together). Every program of the job captures at the same t (a consistent cut),
so `restore(uniface, state)` on the restarted job's fresh interfaces continues bit for bit.
"""
from __future__ import annotations

import numpy as np

from .frames import Frame


def capture(uniface, t: float) -> dict:
    """The interface's state at the coupling time t (right after commit(t))."""
    u = uniface
    t = float(t)
    if u._last_commit != t:
        raise ValueError(f"{u._where('checkpoint')}: capture the state at t = {t:g} right after commit({t:g});"
                         f" the last commit was {u._last_commit!r}")
    u.barrier(t)
    frames = [f for f in u._log.frames() if f.stamp <= t]
    latest: dict[tuple[int, str], Frame] = {}
    for f in frames:                     # the points each peer last sent per field, as of t
        key = (f.peer, f.field)
        if key not in latest or (f.stamp, f.iteration) >= (latest[key].stamp, latest[key].iteration):
            latest[key] = f
    peer_points = {k: latest[k].points if k in latest else pts for k, pts in u._peer_points.items()}
    peer_last = np.minimum(u._peer_last, t)
    peer_iteration = u._peer_last_iteration.copy()
    for p in np.flatnonzero(u._peer_last > t):
        peer_iteration[p] = max((f.iteration for f in frames if f.peer == p and f.stamp == t), default=0)
    return {
        "version": 1, "t": t, "memory": u._log.memory,
        "frames": [(f.field, f.stamp, f.peer, f.points, f.values, f.iteration) for f in frames],
        "peer_points": peer_points, "vector": dict(u._vector),
        "peer_last": peer_last, "peer_last_iteration": peer_iteration,
        "peer_forecast": np.minimum(u._peer_forecast, t),
        "send_spans": list(u._send_spans), "recv_spans": list(u._recv_spans),
        "peer_send_spans": dict(u._peer_send_spans), "peer_recv_spans": dict(u._peer_recv_spans),
        "prev_points": dict(u._prev_points), "peers_with_prev": {k: set(v) for k, v in u._peers_with_prev.items()},
        "last_commit": u._last_commit, "last_iteration": u._last_iteration, "periodic": u._periodic,
    }


def restore(uniface, state: dict) -> None:
    """Put a captured state into a freshly opened Uniface of the same interface and ranks."""
    u = uniface
    if state.get("version") != 1:
        raise ValueError(f"{u._where('restore')}: not an interface state of this version")
    if len(state["peer_last"]) != u._ep.remote_size:
        raise ValueError(f"{u._where('restore')}: the state holds {len(state['peer_last'])} peer ranks, the"
                         f" interface has {u._ep.remote_size}")
    if u._last_commit is not None or u._log.fields:
        raise ValueError(f"{u._where('restore')}: restore into a freshly opened interface, before any commit")
    u._log.set_memory(state["memory"])
    for field, stamp, peer, pts, vals, k in state["frames"]:
        u._log.add(Frame(field, stamp, peer, pts, vals, k))
    u._peer_points = dict(state["peer_points"])
    u._vector = dict(state["vector"])
    u._peer_last = np.array(state["peer_last"], dtype=float)
    u._peer_last_iteration = np.array(state["peer_last_iteration"], dtype=np.int64)
    u._peer_forecast = np.array(state["peer_forecast"], dtype=float)
    u._peer_done = {}          # every program of the job restarts: no peer has finished
    u._send_spans, u._recv_spans = list(state["send_spans"]), list(state["recv_spans"])
    u._peer_send_spans, u._peer_recv_spans = dict(state["peer_send_spans"]), dict(state["peer_recv_spans"])
    u._prev_points = dict(state["prev_points"])
    u._peers_with_prev = {k: set(v) for k, v in state["peers_with_prev"].items()}
    u._last_commit, u._last_iteration = state["last_commit"], state["last_iteration"]
    u._periodic = state["periodic"]
    u._cache.clear()
