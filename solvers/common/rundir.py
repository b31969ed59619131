"""The run folder of one job: the one home of what the launcher and the solver programs write where.

    RUN/case.json                   the resolved case the launcher wrote; every program reads it
    RUN/summary.json                the launcher's summary of the job
    RUN/mpiexec.log                 stdout and stderr of the whole job
    RUN/multi-prog.conf             Slurm's multi-program file, when the job starts with srun
    RUN/DOMAIN/progress.json        rank 0 while it runs: t, t_end, steps, wall_s, startup_s
    RUN/DOMAIN/result.json          rank 0 at the end: steps, wall, start-up and coupling time, metrics
    RUN/DOMAIN/failed.rank<R>.txt   the traceback of a rank that died, written before it aborts the job
    RUN/DOMAIN/log.rank<R>.txt      each rank's log
    RUN/record/DOMAIN.rank<R>.h5    with run.record = true: every message the rank received
                                    (couplet.interface.record; `couplet replay RUN --domain D`)

The launcher also puts COUPLET_LAUNCH_TIME (its time.time() when it started mpiexec) into the
job's environment, so a program's start-up time counts its imports. The solver programs write
here through the driver (couplet.solvers.common.driver); the launcher (couplet.run.launch)
reads. A third-party program that wants its failures named writes failed.rank<R>.txt the same way.
"""
from __future__ import annotations

import json
import os
import time
from pathlib import Path

LAUNCH_TIME_ENV = "COUPLET_LAUNCH_TIME"


class _RunFile:
    """A file or folder at the top of the run folder: `RunDir(RUN).case_file` is RUN/case.json."""

    def __init__(self, name: str):
        self.name = name

    def __get__(self, run, owner=None):
        return self if run is None else run.path / self.name


class RunDir:
    """Paths and atomic reads and writes of one run folder."""

    PROGRESS, RESULT = "progress.json", "result.json"

    def __init__(self, path: str | Path):
        self.path = Path(path)

    def __repr__(self) -> str:
        return f"RunDir({str(self.path)!r})"

    # --- the layout ---
    case_file = _RunFile("case.json")
    summary_file = _RunFile("summary.json")
    job_log = _RunFile("mpiexec.log")
    multi_prog_file = _RunFile("multi-prog.conf")
    record_dir = _RunFile("record")

    def domain(self, name: str) -> Path:
        """RUN/DOMAIN: one domain's output folder (snapshots, plots, checkpoints go here too)."""
        return self.path / name

    def progress_file(self, domain: str) -> Path:
        return self.domain(domain) / self.PROGRESS

    def result_file(self, domain: str) -> Path:
        return self.domain(domain) / self.RESULT

    def failure_file(self, domain: str, rank: int) -> Path:
        return self.domain(domain) / f"failed.rank{rank}.txt"

    def log_file(self, domain: str, rank: int) -> Path:
        return self.domain(domain) / f"log.rank{rank}.txt"

    # --- reading and writing ---
    def clear_reports(self) -> None:
        """Remove what a previous job in this folder reported (progress, results, failures)."""
        for pattern in (self.PROGRESS, self.RESULT, "failed.rank*.txt"):
            for stale in self.path.glob(f"*/{pattern}"):
                stale.unlink()

    @staticmethod
    def write_text(path: Path, text: str) -> None:
        """Write whole, then rename: a reader never sees a half-written file, and a rank killed while
        writing (another rank's abort) leaves none behind to be taken for a report."""
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.tmp")
        tmp.write_text(text)
        os.replace(tmp, path)

    @classmethod
    def write_json(cls, path: Path, data: dict, **dump) -> None:
        cls.write_text(path, json.dumps(data, **dump))

    @staticmethod
    def read_json(path: Path) -> dict | None:
        """The file's data, or None while it does not exist (yet) or cannot be read."""
        try:
            return json.loads(path.read_text())
        except (OSError, json.JSONDecodeError):
            return None

    def record_failure(self, domain: str, rank: int, text: str) -> None:
        """Write a dying rank's traceback; never raises (reporting must not mask the failure)."""
        try:
            self.write_text(self.failure_file(domain, rank), text)
        except OSError:
            pass

    def failures(self) -> dict[str, str]:
        """domain -> failure text found in this folder, the earliest failure first."""
        found: dict[str, str] = {}
        paths = sorted(self.path.glob("*/failed.rank*.txt"), key=lambda p: p.stat().st_mtime_ns)
        for path in paths:   # earliest first: the root cause before the peers it took down
            text = path.read_text()
            if text.strip():
                found.setdefault(path.parent.name, text)
        return found

    # --- the launch time, passed through the environment ---
    @staticmethod
    def launch_environment() -> dict[str, str]:
        """The variables the launcher adds to the job's environment just before it starts mpiexec."""
        return {LAUNCH_TIME_ENV: repr(time.time())}

    @staticmethod
    def launch_time(default: float) -> float:
        """time.time() when the launcher started the job (so start-up includes imports), else `default`."""
        launched = os.environ.get(LAUNCH_TIME_ENV)
        return float(launched) if launched else default
