"""`couplet replay RUN --domain D`: re-run one program of a recorded run alone, against the recording.

A run made with `run.record = true` holds RUN/record/DOMAIN.rank<R>.h5: every message each rank
received (couplet.interface.record). Replay starts domain D's program by itself (its own ranks,
no MPMD job, no peer) with COUPLET_REPLAY pointing there, writes its output to RUN/replay/D/ and
compares it with the recorded run's: result.json's steps and metrics (but timings: names ending in
_s, _per_s, _share), and every dataset of every HDF5 file the domain wrote, bit for bit. What the program sends is compared with what its peers
received as it runs (a difference stops it, naming the message).
"""
from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np

from couplet.interface.errors import ConfigError
from couplet.interface.record import RECORD_ENV, REPLAY_ENV, record_file
from couplet.solvers.common.rundir import RunDir

from .case import DomainConfig
from .launchers import Launcher


def replay(run_path: str | Path, domain: str, out: str | Path | None = None, launcher: Launcher | None = None,
           timeout: float | None = None) -> dict:
    """Replay `domain` of the recorded run; return {"identical", "differences", "returncode", "out", ...}."""
    run = RunDir(run_path)
    case = run.read_json(run.case_file)
    if case is None:
        raise ConfigError(f"{run.case_file}: no resolved case here (is {run.path} the folder of a run?)")
    if domain not in case["domains"]:
        raise ConfigError(f"couplet replay --domain {domain!r}: the run's domains are {sorted(case['domains'])}")
    dom = case["domains"][domain]
    missing = [r for r in range(dom["ranks"]) if not record_file(run.record_dir, domain, r).exists()]
    if missing:
        raise ConfigError(f"{run.record_dir}: no recording of domain {domain!r} rank(s) {missing}"
                          f" (run the case with --set run.record=true)")
    target = RunDir(out if out is not None else run.path / "replay")
    target.path.mkdir(parents=True, exist_ok=True)
    target.clear_reports()
    program = DomainConfig(dom["solver"], dom["ranks"]).program(Path(case["case_dir"]))
    argv = [sys.executable, *program, str(run.case_file.resolve()), "--domain", domain, "--out", str(target.path.resolve())]
    launcher = launcher or Launcher.choose()
    cmd = launcher.command([(dom["ranks"], argv)], target.multi_prog_file)
    env = dict(os.environ, NUMBA_NUM_THREADS="1", OMP_NUM_THREADS="1", PYTHONUNBUFFERED="1",
               **target.launch_environment())
    env.pop(RECORD_ENV, None)
    env[REPLAY_ENV] = str(run.record_dir.resolve())
    t0 = time.perf_counter()
    with open(target.job_log, "w") as log:
        proc = subprocess.run(cmd, stdout=log, stderr=subprocess.STDOUT, env=env,
                              timeout=timeout or 10 * case["run"]["timeout"])
    wall = time.perf_counter() - t0
    failures = target.failures()
    result = {"domain": domain, "out": str(target.path), "returncode": proc.returncode, "wall_s": wall,
              "command": cmd}
    if proc.returncode != 0 or failures:
        text = next(iter(failures.values()), "") or target.job_log.read_text(errors="replace")
        reason = text.strip().splitlines()[-1] if text.strip() else f"exit code {proc.returncode}"
        return {**result, "identical": False, "differences": [f"the replay failed: {reason}"]}
    return {**result, **compare(run.domain(domain), target.domain(domain))}


def compare(recorded: Path, replayed: Path) -> dict:
    """Differences between two outputs of one domain: metrics, steps, and every HDF5 dataset's bytes."""
    diffs, checked = [], []
    a, b = RunDir.read_json(recorded / RunDir.RESULT) or {}, RunDir.read_json(replayed / RunDir.RESULT) or {}
    if a.get("steps") != b.get("steps"):
        diffs.append(f"result.json steps: recorded {a.get('steps')!r}, replayed {b.get('steps')!r}")
    ma, mb = a.get("metrics", {}), b.get("metrics", {})
    timings = sorted(k for k in set(ma) | set(mb) if _is_timing(k))
    for key in sorted((set(ma) | set(mb)) - set(timings)):
        if ma.get(key) != mb.get(key):
            diffs.append(f"result.json metric {key}: recorded {ma.get(key)!r}, replayed {mb.get(key)!r}")
    for path in sorted(recorded.glob("*.h5")):
        other = replayed / path.name
        if not other.exists():
            diffs.append(f"{path.name}: not written by the replay")
            continue
        with h5py.File(path, "r") as fa, h5py.File(other, "r") as fb:
            names = _datasets(fa)
            if names != _datasets(fb):
                diffs.append(f"{path.name}: datasets differ: {sorted(set(names) ^ set(_datasets(fb)))}")
            for name in sorted(set(names) & set(_datasets(fb))):
                x, y = np.asarray(fa[name][()]), np.asarray(fb[name][()])
                if x.dtype != y.dtype or x.shape != y.shape or x.tobytes() != y.tobytes():
                    diffs.append(f"{path.name}:{name}: not bit-identical")
                checked.append(f"{path.name}:{name}")
    return {"identical": not diffs, "differences": diffs, "datasets_compared": checked, "timings_skipped": timings}


TIMING_SUFFIXES = ("_s", "_per_s", "_share")    # seconds, rates and shares of time: not physics


def _is_timing(metric: str) -> bool:
    return metric.endswith(TIMING_SUFFIXES)


def _datasets(f) -> list[str]:
    names = []
    f.visititems(lambda name, obj: names.append(name) if isinstance(obj, h5py.Dataset) else None)
    return names
