"""Output of an SPH domain with the engine's writers: particles.h5 (snapshots: id, x, v, type),
fields.h5 (velocity profiles at the measurement times, sampled series), profile.png."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from couplet.solvers.common.output import SnapshotWriter, write_fields
from couplet.solvers.common.plots import save, subplots


def gather_snapshot(system, step: int):
    """(step, t, id, type, x [n,3], v [n,3]) of all own particles of all ranks, on rank 0 (None elsewhere)."""
    rows = system.local_rows()
    x = system.p.x[rows] + system.origin
    ids, types, x, v = system.decomp.gather_rows(system.p.id[rows], system.p.type[rows], x, system.p.v[rows])
    if ids is None:
        return None
    order = np.argsort(ids)
    return step, system.t, ids[order], types[order], x[order], v[order]


def write(out: Path, rec, metrics: dict) -> None:
    out = Path(out)
    snaps = [s for s in rec.snapshots if s is not None]
    if snaps:
        writer = SnapshotWriter(out)
        for step, t, ids, types, x, v in snaps:
            writer.write(step, t, ids, x, v, type=types)
    groups = {f"profile{k}": ("y", yc, {"u": u, "u_analytic": ua, "time": np.full(len(yc), t)})
              for k, (t, yc, u, ua) in enumerate(rec.profiles)}
    if rec.series:
        series = np.array(rec.series, float)
        groups["series"] = ("t", series[:, 0], {f"value{k}": series[:, k] for k in range(1, series.shape[1])})
    attrs = {k: v for k, v in metrics.items() if isinstance(v, (int, float))}
    write_fields(out, groups, attrs)
    if rec.profiles:
        _plot_profiles(out / "profile.png", rec.profiles)


def _plot_profiles(path: Path, profiles) -> None:
    fig, ax = subplots(figsize=(4.5, 3.5))
    for t, y, u, ua in profiles:
        ax.plot(u, y, "o", ms=3, label=f"SPH t={t:.3g}")
        ax.plot(ua, y, "k-", lw=0.8)
    ax.set_xlabel("u_x")
    ax.set_ylabel("y")
    ax.legend(fontsize=7)
    save(fig, path, dpi=110)
