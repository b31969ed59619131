"""In-process twin of a case run: every domain's run(ctx) in its own thread, coupled through a Hub.

The same protocol as `couplet run` without MPI or start-up cost, for fast tests of coupled solvers:

    results = run_inprocess("partitioned-heat", tmp_path, ["domains.dirichlet.params.order=1"])
    results["dirichlet"]["max_error"]

Each domain must run on one rank. A domain that raises closes its interfaces, so its peer stops with
PeerFinished instead of waiting for the timeout; the first error is re-raised. Each program gets its
Context the way `couplet run` gives it one: from the resolved case (RUN/case.json's data), building
only its own Params and interfaces.
"""
from __future__ import annotations

import functools
import importlib
import json
import logging
import threading
from pathlib import Path

from couplet.interface import Hub, create_unifaces
from couplet.interface.errors import PeerFinished
from couplet.solvers.common.driver import Context, own_unifaces
from couplet.solvers.common.resolved import ResolvedCase

from .case import Case, from_dict, load_case, solver_params_class


class _OneRank:
    rank, size = 0, 1

    def allreduce(self, value, op=None):
        return value

    def bcast(self, value, root=0):
        return value

    def gather(self, value, root=0):
        return [value]

    def Barrier(self):
        pass


def context(case: Case, domain: str, out, unifaces: dict, comm=None, log=None) -> Context:
    """The Context a program of `domain` gets under `couplet run`, built from the resolved case.

    `out` is the domain's output folder; `unifaces` its open interfaces; `comm` defaults to one rank."""
    resolved = ResolvedCase.from_data(json.loads(json.dumps(case.resolved())))   # as RUN/case.json has it
    params_cls = solver_params_class(case.domains[domain].module)
    params = resolved.params(domain, params_cls)
    interfaces = resolved.interfaces_of(domain)
    units, own = own_unifaces(resolved, domain, params_cls, params, interfaces, unifaces)
    return Context(resolved, domain, params, interfaces, Path(out), comm if comm is not None else _OneRank(),
                   own, log or logging.getLogger(f"couplet.twin.{domain}"), units=units)


def run_in_threads(jobs: dict, timeout: float) -> dict:
    """Run each job (name -> callable) in its own thread, as the peers of one Hub, and wait for all:
    returns name -> the job's return value. The first failure is re-raised, one that is not a
    PeerFinished first (that only echoes another job's end); a job still running after `timeout`
    is a TimeoutError."""
    results: dict = {}
    errors: dict[str, BaseException] = {}

    def worker(name: str) -> None:
        try:
            results[name] = jobs[name]()
        except BaseException as exc:  # noqa: BLE001 -- re-raised below, in the caller's thread
            errors[name] = exc

    threads = [threading.Thread(target=worker, args=(n,), name=f"twin-{n}", daemon=True) for n in jobs]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout)
    if errors:
        raise sorted(errors.values(), key=lambda exc: isinstance(exc, PeerFinished))[0]
    alive = [t.name for t in threads if t.is_alive()]
    if alive:
        raise TimeoutError(f"threads {alive} still running after {timeout:g} s")
    return results


def run_inprocess(case, out, overrides: list[str] | None = None) -> dict[str, dict]:
    """Run all domains of `case` (name, path or Case) in threads; returns domain -> metrics."""
    case = case if isinstance(case, Case) else load_case(case, overrides)
    out = Path(out)
    hub = Hub()

    def domain(name: str) -> dict:
        dom = case.domains[name]
        interfaces = case.interfaces_of(name)
        unifaces = {}
        try:
            unifaces = create_unifaces(name, list(interfaces), {n: i.dim for n, i in interfaces.items()},
                                       case.run.timeout, hub=hub)
            (out / name).mkdir(parents=True, exist_ok=True)
            ctx = context(case, name, out / name, unifaces)
            run = importlib.import_module(f"{dom.module}.solver").run
            metrics = run(ctx) or {}
            ctx.ledger.write(out / name, ctx.comm)        # RUN/DOMAIN/audit.json, as under couplet run
            return metrics
        finally:
            for u in unifaces.values():
                try:
                    u.close()
                except Exception:  # noqa: BLE001
                    pass

    return run_in_threads({n: functools.partial(domain, n) for n in case.domains}, case.run.timeout * 2)


def peer_case(folder: Path, run: dict, domain: str, solver: dict, peer: str, interface: str, dim: int,
              peer_sends: str, program_sends: str) -> Case:
    """A case of one program (`domain`, its [domains] table `solver`) and a scripted third-party peer
    joined by one interface: the peer sends `peer_sends` (nearest point), the program sends
    `program_sends` (exact points), both with exact time stamps. For run_beside_peer."""
    exact = {"kind": "exact"}
    raw = {"run": run, "domains": {domain: solver, peer: {"solver": f"{peer}.py"}},
           "interfaces": {interface: {"domains": [domain, peer], "dim": dim, "fields": {
               peer_sends: {"from": peer, "spatial": {"kind": "nearest", "r": 1e-6}, "temporal": exact},
               program_sends: {"from": domain, "spatial": exact, "temporal": exact}}}}}
    (folder / f"{peer}.py").write_text("# stands for the scripted peer of the test\n")
    return from_dict(raw, interface, f"{interface}.toml", case_dir=folder)


def run_beside_peer(case: Case, domain: str, out, run, peer: str, sends: dict, times, reads: dict,
                    timeout: float = 20.0) -> tuple[dict, dict]:
    """Run one program's `run(ctx)` here while a scripted peer domain plays the other end of its one
    interface in a thread: the peer pushes sends = {field: (points, values)} and commits at each of
    `times`, then reads the raw values of reads = {field: t} (tests of a program against known data).
    Returns (the program's metrics, the peer's reads)."""
    (name, iface), = case.interfaces_of(domain).items()
    hub, got = Hub(), {}

    def script():
        uni = create_unifaces(peer, [name], iface.dim, timeout, hub=hub)[name]
        for t in times:
            for field, (points, values) in sends.items():
                uni.push(field, points, values)
            uni.commit(t)
        for field, t in reads.items():
            got[field] = uni.fetch_values(field, t)
        uni.close()

    thread = threading.Thread(target=script, daemon=True)
    thread.start()
    unifaces = create_unifaces(domain, [name], iface.dim, timeout, hub=hub)
    Path(out).mkdir(parents=True, exist_ok=True)
    try:
        metrics = run(context(case, domain, out, unifaces))
    finally:
        unifaces[name].close()
    thread.join(timeout)
    return metrics, got
