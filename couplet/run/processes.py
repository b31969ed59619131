"""Which domain a process of the job runs, so a rank killed by a signal can be named.

A rank that dies by a signal leaves no traceback; mpiexec (MPICH's hydra) only logs its PID and
exit string. While the job runs the launcher reads, from /proc, the PIDs of mpiexec's descendants
whose command line carries `--domain NAME`; afterwards it matches the PID of mpiexec.log's
"BAD TERMINATION" record against them. Where /proc does not exist the map stays empty and the
launcher falls back to naming the domains that wrote no result.
"""
from __future__ import annotations

import re
from pathlib import Path

PROC = Path("/proc")


def domain_pids(root: int) -> dict[int, str]:
    """PID -> domain of the descendants of process `root` (mpiexec) started as `... --domain NAME ...`.

    Descendants, not the session: MPICH's process manager starts each rank in a session of its own."""
    parent, args = {}, {}
    if not PROC.is_dir():
        return {}
    for entry in PROC.iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            parent[int(entry.name)] = int(stat[stat.rindex(")") + 2:].split()[1])   # state ppid ...
            args[int(entry.name)] = (entry / "cmdline").read_bytes().split(b"\0")
        except (OSError, ValueError, IndexError):
            continue
    found = {}
    for pid, argv in args.items():
        if pid == root or b"--domain" not in argv[:-1]:
            continue
        up, seen = parent.get(pid), 0
        while up not in (None, 0, 1, root) and seen < 8:
            up, seen = parent.get(up), seen + 1
        if up == root:
            found[pid] = argv[argv.index(b"--domain") + 1].decode(errors="replace")
    return found


def who_died(job_log: str, pids: dict[int, str]) -> str | None:
    """'domain NAME (pid P) died: EXIT STRING' from mpiexec's log, or None if it names no known PID."""
    for match in re.finditer(r"PID (\d+) RUNNING AT", job_log):
        pid = int(match.group(1))
        if pid in pids:
            exit_string = re.search(r"EXIT STRING: (.+)", job_log[match.end():])
            code = re.search(r"EXIT CODE: (\d+)", job_log[match.end():])
            how = exit_string.group(1).strip() if exit_string else f"exit code {code.group(1) if code else '?'}"
            return f"domain {pids[pid]!r} (pid {pid}) died: {how}"
    return None
