"""Coupled checkpoints and restart: the solver's state and its interfaces' state, at one coupling time.

    [run]
    checkpoint_every = 0.025   # coupled time between checkpoints
    stop_at = 0.025            # optional: end the job after the checkpoint at this time
    restart = "runs/first"     # a later job: continue from that run's checkpoints

A solver asks `ctx.checkpoints.due(t)` right after it committed the coupling time t on every
interface; when it is due, `ctx.checkpoints.write(t, arrays, scalars)` writes
RUN/DOMAIN/checkpoint.rank<R>.h5: the solver's arrays and scalars, each interface's state at t
(Uniface.checkpoint: frames held, spans, what the peers cover; couplet.interface.state), the audit
ledger and the step count. Every program of the job checkpoints at the same coupling times, so the
files form a consistent cut. After the checkpoint at run.stop_at, write raises Stopped: the driver
closes the interfaces and the domain reports `stopped_at` instead of metrics. A job with
run.restart calls `ctx.checkpoints.load()` before its first exchange: it restores the interfaces
and returns (t, arrays, scalars), or None without restart; the solver continues from there.
Solvers covered: fdm (heat1d; channel with bottom = "particles") and the hybrid DPD program.
Others have no coupled checkpoint yet.
"""
from __future__ import annotations

import json
import pickle
from pathlib import Path

import numpy as np

from couplet.interface.errors import ConfigError

from .output import load_checkpoint, save_checkpoint

EPS = 1e-9     # relative slack when a time is compared with a checkpoint time


class Stopped(Exception):
    """The job ends here on purpose (run.stop_at): the checkpoint just written continues it."""

    def __init__(self, t: float):
        super().__init__(f"stopped after the checkpoint at t = {t:g} (run.stop_at)")
        self.t = t


def checkpoint_file(folder: Path, rank: int) -> Path:
    return Path(folder) / f"checkpoint.rank{rank}.h5"


class Checkpoints:
    """When to checkpoint, what goes in, and the restart of one rank of one domain."""

    def __init__(self, ctx):
        self.ctx = ctx
        run = ctx.run
        self.every, self.stop_at, self.restart = run.checkpoint_every, run.stop_at, run.restart
        self._next = self.every
        self.written: list[float] = []

    def due(self, t: float) -> bool:
        """True when the coupling time t reached the next checkpoint time."""
        return self.every is not None and t >= self._next * (1 - EPS)

    def write(self, t: float, arrays: dict, scalars: dict) -> None:
        """The checkpoint at coupling time t (every interface committed t just before)."""
        ctx = self.ctx
        states = {f"interface.{n}": np.frombuffer(pickle.dumps(u.checkpoint(t)), np.uint8)
                  for n, u in ctx.unifaces.items()}
        clash = sorted(set(arrays) & set(states))
        if clash:
            raise ValueError(f"checkpoint: array names {clash} are reserved for the interfaces")
        meta = {"t": t, "steps": ctx.steps, "solver": scalars,
                "ledger": [[i, q, sorted(b.items())] for (i, q), b in ctx.ledger.entries.items()]}
        save_checkpoint(checkpoint_file(ctx.out, ctx.rank), {**arrays, **states}, meta)
        self.written.append(t)
        while self._next <= t * (1 + EPS):
            self._next += self.every
        if self.stop_at is not None and t >= self.stop_at * (1 - EPS):
            raise Stopped(t)

    def load(self):
        """(t, arrays, scalars) of the run to continue, interfaces restored; None without run.restart."""
        if self.restart is None:
            return None
        ctx = self.ctx
        path = checkpoint_file(Path(self.restart) / ctx.domain, ctx.rank)
        if not path.exists():
            raise ConfigError(f"{ctx.case.file}: run.restart = {self.restart!r}: no checkpoint {path}"
                              f" (that run needs run.checkpoint_every, and as many ranks)")
        arrays, meta = load_checkpoint(path)
        for name, u in ctx.unifaces.items():
            key = f"interface.{name}"
            if key not in arrays:
                raise ConfigError(f"{path}: no state of interface {name!r} (it holds {sorted(arrays)})")
            u.restore(pickle.loads(arrays.pop(key).tobytes()))
        for interface, quantity, book in meta["ledger"]:
            for t, out in book:
                ctx.ledger.add(interface, quantity, t, out)
        ctx.steps = meta["steps"]
        t = float(meta["t"])
        while self.every is not None and self._next <= t * (1 + EPS):
            self._next += self.every
        return t, arrays, meta["solver"]


RUN_FEATURES = {"checkpoint_every": "coupled checkpoint", "restart": "coupled checkpoint",
                "dt_comm_tol": "adaptive communication interval"}


def check_run_features(case) -> None:
    """At load: couplet's solvers that lack a coupled checkpoint or an adaptive interval refuse those
    run keys, naming the domain (a third-party program is trusted to use ctx.checkpoints itself)."""
    for key, what in RUN_FEATURES.items():
        if getattr(case.run, key) is None:
            continue
        for name, dom in case.domains.items():
            own = not dom.solver.endswith(".py") and "." not in dom.solver
            heat1d = dom.solver == "fdm" and getattr(dom.params, "problem", None) == "heat1d"
            hybrid = key != "dt_comm_tol" and _hybrid_pair(dom)
            if own and not (heat1d or hybrid):
                raise ConfigError(f"{case.file}: run.{key}: domain {name!r} ({dom.solver}) has no {what};"
                                  f" supported: the fdm solver's heat1d problem"
                                  + ("" if key == "dt_comm_tol" else ", the hybrid DPD program and its fdm channel"))


def _hybrid_pair(dom) -> bool:
    """A hybrid DPD domain, or an fdm channel taking particle data: both checkpoint their coupled state."""
    p = dom.params
    if dom.solver == "dpd":
        return getattr(getattr(p, "coupling", None), "hybrid", False)
    return dom.solver == "fdm" and getattr(getattr(p, "channel", None), "bottom", None) == "particles"


def describe(path: Path) -> dict:
    """What a checkpoint file holds (for a person): time, steps, arrays, interfaces."""
    arrays, meta = load_checkpoint(path)
    return {"t": meta["t"], "steps": meta["steps"], "scalars": json.loads(json.dumps(meta["solver"])),
            "arrays": sorted(k for k in arrays if not k.startswith("interface.")),
            "interfaces": sorted(k.partition(".")[2] for k in arrays if k.startswith("interface."))}
