"""A third-party program that uses the coupling library couplet.interface alone (for the MPI tests).

Started by the launcher as `python peer.py RUN/case.json --domain D --out RUN`.
It reads its parameters (a plain table) from the resolved case as plain JSON
and, if a rank dies, leaves the traceback in RUN/D/failed.rank<R>.txt, where
the launcher looks for the failing domain. The parameters choose a behaviour:
exchange data many-to-many, never commit, crash, die by a signal, exit(3),
exit early, or send one large frame. Rank r of each domain owns the slab r < x < r + 1 (n points).
"""
import json
import os
import signal
import sys
import time
from pathlib import Path

import numpy as np

from couplet.interface import Box, create_unifaces, spatial, split_by_domain, temporal
from couplet.interface.transport.mpi import install_abort_hook

config, domain = sys.argv[1], sys.argv[sys.argv.index("--domain") + 1]
out = Path(sys.argv[sys.argv.index("--out") + 1]) / domain


def record_failure(rank, text):   # written whole, then renamed: never seen half-written
    out.mkdir(parents=True, exist_ok=True)
    (out / f".failed.rank{rank}.tmp").write_text(text)
    (out / f".failed.rank{rank}.tmp").replace(out / f"failed.rank{rank}.txt")


install_abort_hook(domain, on_failure=record_failure)
case = json.loads(Path(config).read_text())
p = case["domains"][domain]["params"]
peer = next(d for d in case["domains"] if d != domain)
comm = split_by_domain(domain)
link = create_unifaces(domain, ["link"], dim=p.get("dim", 3), timeout=p.get("timeout", 20.0))["link"]
rank, n = comm.rank, p.get("n", 100)
rng = np.random.default_rng(rank + 17 * len(domain))
pts = np.c_[rank + 0.01 + 0.98 * rng.random(n), rng.random(n), rng.random(n)]
behaviour = p["behaviour"]


def field(x, t):
    return x @ np.array([1.0, 2.0, 3.0]) + t


if behaviour == "crash":
    raise RuntimeError("deliberate crash after opening the interface")
if behaviour == "killed":          # dies by a signal: no traceback, no failed.rank file
    os.kill(os.getpid(), signal.SIGKILL)
if behaviour == "exit3":           # catches its error and exits non-zero: must end the job too
    try:
        raise RuntimeError("an error the program handles itself")
    except RuntimeError:
        sys.exit(3)
if behaviour == "early_exit":
    link.push(domain, pts, field(pts, 0.0))
    link.commit(0.0)
    sys.exit(0)
if behaviour == "big":
    big = p.get("big", 500_000)
    if domain == "a":
        link.push("a", np.c_[np.arange(big), np.zeros((big, 2))], np.arange(big, dtype=float))
        link.commit(0.0)
        time.sleep(p.get("compute_s", 3.0))     # compute without entering MPI
        got = link.fetch("ack", [0.0, 0.0, 0.0], 0.0, spatial.Exact(), temporal.Exact())
        result = {"ack": float(got[0])}
    else:
        time.sleep(1.0)                          # a slow receiver
        t0 = time.perf_counter()
        vals = link.fetch_values("a", 0.0)
        result = {"received": int(len(vals)), "sum": float(vals.sum()), "recv_s": time.perf_counter() - t0}
        link.push("ack", [0.0, 0.0, 0.0], [float(len(vals))])
        link.commit(0.0)
    out.mkdir(parents=True, exist_ok=True)
    (out / f"rank{rank}.json").write_text(json.dumps(result))
    sys.exit(0)

if p.get("spans"):
    box = Box((rank, 0.0, 0.0), (rank + 0.995, 1.0, 1.0))  # slabs of different ranks do not meet
    link.announce_send_span(0.0, 1e9, box)
    link.announce_recv_span(0.0, 1e9, box)
errors = []
for step in range(p.get("steps", 5)):
    t = float(step)
    if behaviour != "silent" or domain == "b":
        link.push(domain, pts, field(pts, t))
        link.commit(t)
    if behaviour == "silent" and domain == "a":
        time.sleep(60)  # alive but never commits: the peer must time out
    got = link.fetch(peer, pts, t, spatial.LinearFit(0.6 if p.get("spans") else 2.5), temporal.Exact())
    errors.append(float(np.max(np.abs(got - field(pts, t)))))
out.mkdir(parents=True, exist_ok=True)
(out / f"rank{rank}.json").write_text(json.dumps({"max_error": max(errors), "frames_sent": link.frames_sent}))
