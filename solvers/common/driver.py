"""The entry point every solver program runs under `mpiexec`.

    python -m couplet.solvers.NAME RUN/case.json --domain DOMAIN [--out RUN]

`main(run, params_cls)` reads the resolved case the launcher wrote (a case.toml is refused with
a message saying how to get a resolved one), builds this domain's `params_cls` and the samplers
of its own interfaces, joins the domain's MPI communicator, opens its interfaces, calls
`run(ctx)` and writes RUN/DOMAIN/result.json (steps, wall, start-up and coupling time, the CPU
seconds of all the domain's ranks, metrics, and the warnings the solver raised through `ctx.warn`).
Any exception is logged to the domain's log and aborts the whole job, so no peer is left
waiting; the rank first records RUN/DOMAIN/failed.rank<R>.txt so the launcher names the domain.
"""
from __future__ import annotations

import argparse
import functools
import logging
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from .audit import Audit
from .checkpoint import Checkpoints, Stopped
from .resolved import FieldConfig, InterfaceConfig, ResolvedCase, RunConfig
from .rundir import RunDir
from .units import Units, scale_unifaces


def own_unifaces(case: ResolvedCase, domain: str, params_cls, params, interfaces: dict, unifaces: dict):
    """(units, unifaces seen in them): the domain's own units and its interfaces converting to case
    units by its ports' quantities (the unifaces themselves where it has none)."""
    import importlib

    units = case.units(domain)
    if units.identity:
        return units, unifaces
    config = importlib.import_module(params_cls.__module__) if params_cls is not None else None
    ports = list(config.ports(params)) if config is not None and hasattr(config, "ports") else []
    return units, scale_unifaces(unifaces, units, domain, ports, lambda name: interfaces[name].fields)


@dataclass
class Context:
    """Everything a solver's run(ctx) needs to know about its place in the job."""

    case: ResolvedCase
    domain: str
    params: Any                  # the solver's validated Params
    interfaces: dict[str, InterfaceConfig]   # this domain's interfaces, samplers built
    out: Path                    # RUN/DOMAIN: this domain's output folder
    comm: Any                    # MPI communicator of this domain's own ranks
    unifaces: dict               # interface name -> Uniface, for every interface of this domain
    log: logging.Logger
    t_launch: float = field(default_factory=time.time)   # wall clock when the job was launched
    units: Units = field(default_factory=Units)   # the domain's own units (the run and unifaces are in them)
    t_started: float | None = None
    steps: int = 0
    warnings: list = field(default_factory=list)   # messages for summary.json (rank 0's)
    ledger: Audit = field(default_factory=Audit)    # conservation audit (audit.py), written at the end
    checkpoints: Any = None      # coupled checkpoints and restart (checkpoint.Checkpoints)
    _last_progress: float = 0.0

    def __post_init__(self):
        if self.checkpoints is None:
            self.checkpoints = Checkpoints(self)

    @property
    def rank(self) -> int:
        return self.comm.rank

    @property
    def size(self) -> int:
        return self.comm.size

    @property
    def run(self) -> RunConfig:
        """The [run] table in this domain's own time unit (the case's where it has none)."""
        return self.case.run if self.units.identity else self.units.run(self.case.run)

    def fields(self, interface: str) -> dict[str, FieldConfig]:
        """The fields of one of this domain's interfaces with their configured samplers."""
        return self.interfaces[interface].fields

    def split_fields(self) -> tuple[list, dict]:
        """The interface fields this domain pushes, as [(uniface, field)], and those it fetches,
        as {field: (uniface, FieldConfig)}, over all its interfaces (checked against the solver's
        ports at load; new code finds its fields with couplet.solvers.common.ports.wire)."""
        sends, receives = [], {}
        for name, uniface in self.unifaces.items():
            for field_name, cfg in self.fields(name).items():
                if cfg.source == self.domain:
                    sends.append((uniface, field_name))
                else:
                    receives[field_name] = (uniface, cfg)
        return sends, receives

    def peer_params(self, domain: str):
        """The Params of another domain when it runs this same solver (for checks that coupled
        peers agree), validated with this program's Params class; None when it runs another."""
        if domain == self.domain:
            return self.params
        if self.case.domain(domain).solver != self.case.domain(self.domain).solver:
            return None
        return self.case.params(domain, type(self.params))

    def audit(self, interface: str, quantity: str, t: float, out: float) -> None:
        """`out` of `quantity` left this domain through `interface` in the interval ending at t
        (negative: it came in); the launcher pairs both sides into summary.json's audits."""
        self.ledger.add(interface, quantity, t, out)

    def warn(self, message: str) -> None:
        """A problem the run survives but the user must see: logged, kept for result.json."""
        self.log.warning("%s", message)
        if message not in self.warnings:
            self.warnings.append(message)

    def started(self) -> None:
        """Mark the end of start-up (imports, compilation, set-up): the first step begins now."""
        if self.t_started is None:
            self.t_started = time.time()

    def progress(self, t: float, steps: int, force: bool = False) -> None:
        """Report simulated time and step count (rate-limited; rank 0 writes progress.json)."""
        self.started()
        self.steps = steps
        now = time.time()
        if self.rank != 0 or (not force and now - self._last_progress < 0.5):
            return
        self._last_progress = now
        info = {"t": float(t), "t_end": self.run.t_end, "steps": steps,
                "wall_s": now - self.t_launch, "startup_s": self.t_started - self.t_launch}
        RunDir.write_json(self.out / RunDir.PROGRESS, info)


def _arguments(argv):
    parser = argparse.ArgumentParser(description="couplet solver program (normally started by `couplet run`)")
    parser.add_argument("config", help="the resolved case RUN/case.json (`couplet check CASE --resolve FILE`"
                                       " writes one)")
    parser.add_argument("--domain", required=True, help="name of this program's domain in the case")
    parser.add_argument("--out", default=None, help="run folder (default: the folder of CONFIG)")
    return parser.parse_args(argv)


def main(run: Callable[[Context], dict], params_cls=None, argv: list[str] | None = None) -> None:
    """Run one solver program: set up, call run(ctx) -> metrics, write result.json.

    `params_cls` is the solver's Params dataclass (None: ctx.params is the domain's plain table);
    `argv` defaults to sys.argv[1:]."""
    from couplet.interface import create_unifaces, split_by_domain
    from couplet.interface.transport.mpi import MPI, install_abort_hook

    t_launch = RunDir.launch_time(default=time.time())
    args = _arguments(sys.argv[1:] if argv is None else argv)
    install_abort_hook(args.domain)          # from here on an uncaught exception aborts the whole job
    case = ResolvedCase.read(args.config)
    run_dir = RunDir(args.out or Path(args.config).parent)
    install_abort_hook(args.domain, on_failure=functools.partial(run_dir.record_failure, args.domain))
    params, interfaces = case.params(args.domain, params_cls), case.interfaces_of(args.domain)
    out = run_dir.domain(args.domain)
    comm = split_by_domain(args.domain, case.run.timeout)
    out.mkdir(parents=True, exist_ok=True)
    log = _logger(args.domain, run_dir.log_file(args.domain, comm.rank), comm.rank)
    unifaces = create_unifaces(args.domain, list(interfaces), {n: i.dim for n, i in interfaces.items()},
                               case.run.timeout)
    units, own = own_unifaces(case, args.domain, params_cls, params, interfaces, unifaces)
    ctx = Context(case, args.domain, params, interfaces, out, comm, own, log, t_launch, units)
    log.info("domain %s: %d ranks, interfaces %s", args.domain, comm.size, sorted(unifaces))
    stopped = None
    try:
        metrics = run(ctx) or {}
    except Stopped as stop:      # run.stop_at: the checkpoint just written continues the job
        metrics, stopped = {}, stop.t
        log.info("domain %s: %s", args.domain, stop)
    except Exception:
        log.exception("domain %s rank %d failed", args.domain, comm.rank)
        raise
    except SystemExit as exc:   # `raise SystemExit(3)`: a failure like any other, ending the job
        if exc.code in (None, 0):
            raise
        raise RuntimeError(f"domain {args.domain!r} exited with code {exc.code!r} inside run(ctx)") from exc
    for uniface in unifaces.values():
        uniface.close()
    wall = time.time() - t_launch
    coupling = sum(u.coupling_seconds for u in unifaces.values())
    coupling = comm.allreduce(coupling, op=MPI.MAX)
    cpu = comm.allreduce(time.process_time())       # the domain's core-seconds, all ranks
    ctx.ledger.write(out, comm)
    if comm.rank == 0:
        ctx.progress(ctx.run.t_end if stopped is None else stopped, ctx.steps, force=True)
        result = {"solver": case.domains[args.domain].solver, "ranks": comm.size, "steps": ctx.steps,
                  "wall_s": wall, "startup_s": (ctx.t_started or time.time()) - t_launch,
                  "coupling_s": coupling, "cpu_s": cpu, "metrics": {k: _plain(v) for k, v in metrics.items()},
                  "warnings": ctx.warnings, **({"stopped_at": stopped} if stopped is not None else {})}
        RunDir.write_json(run_dir.result_file(args.domain), result, indent=1)
    log.info("domain %s done in %.2f s", args.domain, wall)


def _plain(value):
    try:
        return float(value)
    except (TypeError, ValueError):
        return value


def _logger(domain: str, path: Path, rank: int) -> logging.Logger:
    log = logging.getLogger(f"couplet.{domain}")
    log.setLevel(logging.INFO if rank == 0 else logging.WARNING)
    handler = logging.FileHandler(path, mode="w")
    handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(message)s"))
    log.addHandler(handler)
    return log
