"""Conservation audits: what a domain measures crossing its interfaces, interval by interval.

A solver calls `ctx.audit(interface, quantity, t, out)` once per coupling interval ending at t,
with `out` the amount of the conserved `quantity` ("heat", "mass", "momentum_x", ...) that left
this domain through that interface during the interval, as this domain computes it (negative:
it came in). The driver sums the ranks and writes RUN/DOMAIN/audit.json; the launcher
(couplet.run.audit) pairs both domains of each interface and logs the imbalance, the sum of
the two sides' amounts (zero when what leaves one side enters the other), to summary.json.
"""
from __future__ import annotations

import math
from pathlib import Path

from .rundir import RunDir

AUDIT = "audit.json"


class Audit:
    """One rank's ledger: (interface, quantity) -> {t: amount out of this domain}."""

    def __init__(self):
        self.entries: dict[tuple[str, str], dict[float, float]] = {}

    def add(self, interface: str, quantity: str, t: float, out: float) -> None:
        out = float(out)
        if not math.isfinite(out):
            raise ValueError(f"audit {interface}/{quantity} at t = {t:g}: amount is {out!r}")
        book = self.entries.setdefault((interface, quantity), {})
        book[float(t)] = book.get(float(t), 0.0) + out

    def write(self, folder: Path, comm) -> None:
        """Sum the ranks' ledgers (in rank order) and let rank 0 write folder/audit.json."""
        books = comm.gather(self.entries, root=0)
        if comm.rank != 0:
            return
        total: dict[tuple[str, str], dict[float, float]] = {}
        for book in books:
            for key, by_t in book.items():
                into = total.setdefault(key, {})
                for t, out in by_t.items():
                    into[t] = into.get(t, 0.0) + out
        if not total:
            return
        data: dict[str, dict] = {}
        for (interface, quantity), by_t in sorted(total.items()):
            ts = sorted(by_t)
            data.setdefault(interface, {})[quantity] = {"t": ts, "out": [by_t[t] for t in ts]}
        RunDir.write_json(Path(folder) / AUDIT, data)
