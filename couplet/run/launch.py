"""The launcher: turn a case into one `mpiexec` MPMD job, watch it, write summary.json.

    mpiexec -n R1 python -m couplet.solvers.A RUN/case.json --domain a --out RUN
          : -n R2 python -m couplet.solvers.B RUN/case.json --domain b --out RUN

RUN/case.json is the resolved case (Case.resolved()): each program reads its
own domain's part. Each domain writes RUN/<domain>/progress.json while it runs
and result.json when it ends; a rank that dies writes
RUN/<domain>/failed.rank<R>.txt before aborting the job (the layout is
couplet.solvers.common.rundir.RunDir). The launcher merges these into
RUN/summary.json and never leaves processes behind (the job runs in its own
process group).
"""
from __future__ import annotations

import logging
import math
import os
import signal
import subprocess
import sys
import time
from datetime import datetime
from pathlib import Path

from couplet.interface.record import RECORD_ENV, REPLAY_ENV
from couplet.solvers.common.rundir import RunDir

from .audit import interface_audits
from .case import Case, load_case
from .launchers import Launcher, multi_prog_text
from .processes import domain_pids, who_died

log = logging.getLogger("couplet.launch")


def mpiexec() -> str:
    """The mpiexec beside this Python (the mpich wheel puts it there), else the one on PATH."""
    return Launcher().executable()


def programs(case: Case, config: Path, run_dir: Path) -> list[tuple[int, list[str]]]:
    """Per domain, in the case's order: (ranks, `python PROGRAM CONFIG --domain D --out RUN`)."""
    return [(dom.ranks, [sys.executable, *dom.program(case.dir), str(config), "--domain", name, "--out", str(run_dir)])
            for name, dom in case.domains.items()]


def build_command(case: Case, config: Path, run_dir: Path, launcher: Launcher | None = None) -> list[str]:
    """The job's command line: mpiexec MPMD (`-n RANKS python PROGRAM ...` per domain) or srun --multi-prog."""
    launcher = launcher or Launcher()
    return launcher.command(programs(case, config, run_dir), RunDir(run_dir).multi_prog_file)


def default_out(case: Case) -> Path:
    return Path("runs") / f"{case.name}-{datetime.now().strftime('%Y%m%d-%H%M%S-%f')}"


def write_resolved(case: Case, path: Path) -> Path:
    """Write the resolved case (what every program of the job reads) to `path`."""
    RunDir.write_json(Path(path), case.resolved(), indent=1)
    return Path(path)


def _progress_line(case: Case, run: RunDir, t0: float) -> str:
    parts = []
    for name in case.domains:
        info = run.read_json(run.progress_file(name))
        if not info:
            parts.append(f"{name}: starting")
            continue
        frac = info["t"] / info["t_end"] if info["t_end"] else 0.0
        running = max(info["wall_s"] - info["startup_s"], 1e-9)
        rate = info["steps"] / running
        eta = running * (1 - frac) / frac if frac > 0 else math.inf
        parts.append(f"{name}: t={info['t']:.4g}/{info['t_end']:.4g} ({100 * frac:.0f}%) {rate:.0f} steps/s"
                     f" ETA {eta:.0f}s")
    return f"[{time.perf_counter() - t0:6.1f}s] " + " | ".join(parts)


def _stop(proc: subprocess.Popen) -> None:
    """Terminate the whole job (its own process group), escalating to SIGKILL."""
    for sig, wait in ((signal.SIGTERM, 3.0), (signal.SIGKILL, 3.0)):
        if proc.poll() is not None:
            sig = signal.SIGKILL  # mpiexec is gone: make sure none of its ranks outlive it
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            return
        try:
            proc.wait(wait)
        except subprocess.TimeoutExpired:
            pass


def run_case(case: Case | str | Path | None = None, out: str | Path | None = None,
             overrides: list[str] | None = None, quiet: bool = False, launcher: Launcher | None = None) -> dict:
    """Run a case as one MPMD job and return (and write) its summary."""
    if not isinstance(case, Case):
        case = load_case(case, overrides)
    elif overrides:
        raise ValueError("run_case: pass overrides with a case name or path, not with a loaded Case")
    run = RunDir(Path(out) if out is not None else default_out(case))
    run.path.mkdir(parents=True, exist_ok=True)
    run.clear_reports()
    config = write_resolved(case, run.case_file)
    launcher = launcher or Launcher.choose()
    cmd = build_command(case, config.resolve(), run.path.resolve(), launcher)
    if launcher.kind == "srun":
        run.write_text(run.multi_prog_file, multi_prog_text(programs(case, config.resolve(), run.path.resolve()),
                                                            list(case.domains)))
    env = dict(os.environ, NUMBA_NUM_THREADS="1", OMP_NUM_THREADS="1", PYTHONUNBUFFERED="1")
    say = (lambda *a, **kw: None) if quiet else (lambda msg, **kw: print(msg, file=sys.stderr, **kw))
    say(" ".join(cmd))
    t0 = time.perf_counter()
    env.update(run.launch_environment())
    env.pop(REPLAY_ENV, None)
    if case.run.record:
        env[RECORD_ENV] = str(run.record_dir.resolve())
    status, error = "ok", None
    with open(run.job_log, "w") as job_log:
        proc = subprocess.Popen(cmd, stdout=job_log, stderr=subprocess.STDOUT, env=env, start_new_session=True)
        pids, ranks = {}, sum(d.ranks for d in case.domains.values())
        try:
            last = 0.0
            tty = sys.stderr.isatty()
            while proc.poll() is None:
                time.sleep(0.2)
                if len(pids) < ranks:   # until every rank is seen: which PID runs which domain
                    pids.update(domain_pids(proc.pid))
                now = time.perf_counter()
                if now - last > (0.5 if tty else 5.0):
                    last = now
                    say(_progress_line(case, run, t0), end="\r" if tty else "\n")
            if tty:
                say("")
        except KeyboardInterrupt:
            _stop(proc)
            status, error = "interrupted", "interrupted by the user (Ctrl-C); the job was stopped"
        finally:
            _stop(proc)
    wall = time.perf_counter() - t0
    domains, metrics, warnings = {}, {}, []
    for name, dom in case.domains.items():
        result = run.read_json(run.result_file(name))
        entry = {"solver": dom.solver, "ranks": dom.ranks}
        if result:
            entry.update({k: result[k] for k in ("steps", "wall_s", "startup_s", "coupling_s", "cpu_s", "stopped_at")
                          if k in result})
            warnings += [f"{name}: {w}" for w in result.get("warnings", [])]
            entry["metrics"] = result.get("metrics", {})
            for key, value in entry["metrics"].items():   # same-named metrics: the largest (errors) wins
                metrics[key] = value if key not in metrics else max(metrics[key], value)
        domains[name] = entry
    audits, audit_metrics, audit_problems = interface_audits(case, run)
    metrics.update(audit_metrics)
    warnings += audit_problems
    rc = proc.returncode
    if status == "ok":
        failed = run.failures()
        if failed:
            name, text = next(iter(failed.items()))
            reason = text.strip().splitlines()[-1] if text.strip() else "unknown error"
            status, error = "failed", f"domain {name!r} failed: {reason}"
        elif rc != 0:
            silent = [n for n in case.domains if "steps" not in domains[n]]
            status = "failed"
            died = who_died(run.job_log.read_text(errors="replace"), pids)
            error = (f"{died} (see {run.job_log})" if died else
                     f"mpiexec exited with code {rc}; domain(s) {silent} wrote no result (see {run.job_log})")
    checks = {}
    for key, check in case.metrics.items():
        value = metrics.get(key)
        # the measured value is "value"; a check's own `value = X` (with rtol/atol) is its "reference"
        tolerances = {("reference" if k == "value" else k): v for k, v in vars(check).items()
                      if v not in (None, 0.0, [])}
        checks[key] = {**tolerances, "value": value, "pass": value is not None and check.passes(value)}
        changed = check.overridden_by(case.overrides)
        if changed:                  # the reference does not hold for this run: neither pass nor fail
            checks[key].update({"pass": None, "note": f"not applicable to the overridden run (--set {changed})"})
    if status == "ok" and all("stopped_at" in d for d in domains.values()):
        status = "stopped"       # run.stop_at: ended after a checkpoint; continue it with run.restart
    missing = [f"metric {k!r} is listed in [metrics] of {case.file} but no domain reported it"
               for k in case.metrics if k not in metrics] if status == "ok" else []
    cpu = sum(d.get("cpu_s", 0.0) for d in domains.values())
    summary = {"case": case.name, "status": status, "wall_s": wall, "cpu_s": cpu, "warnings": warnings,
               "domains": domains, "metrics": metrics,
               "audits": audits, "checks": checks, "check_errors": missing, "error": error, "command": cmd, "returncode": rc, "config": case.resolved()}
    run.write_json(run.summary_file, summary, indent=1, default=str)
    summary["out"] = str(run.path)
    return summary
