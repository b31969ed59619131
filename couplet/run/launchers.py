"""How the job starts: the MPICH wheel's `mpiexec` (default), a system `mpiexec`, or Slurm's `srun`.

    mpiexec [-hostfile FILE | -hosts H1,H2] -n R1 python PROG_A RUN/case.json --domain a --out RUN : -n R2 ...
    srun --ntasks=R1+R2 [--nodelist=FILE|H1,H2] --multi-prog RUN/multi-prog.conf

Chosen by `couplet run/check --launcher`, `--mpiexec`, `--hostfile`, `--hosts`, or the environment
(COUPLET_LAUNCHER = mpiexec | srun, COUPLET_MPIEXEC, COUPLET_HOSTFILE, COUPLET_HOSTS); options win.
Slurm's multi-program file gives each domain its task range, in the case's domain order, the
order `mpiexec`'s colon-separated programs have, so world ranks and domains match either way.
"""
from __future__ import annotations

import os
import shlex
import shutil
import sys
from dataclasses import dataclass
from pathlib import Path

from couplet.interface.errors import ConfigError

KINDS = ("mpiexec", "srun")
ENV = {"kind": "COUPLET_LAUNCHER", "mpiexec": "COUPLET_MPIEXEC", "hostfile": "COUPLET_HOSTFILE",
       "hosts": "COUPLET_HOSTS"}


@dataclass(frozen=True)
class Launcher:
    kind: str = "mpiexec"
    mpiexec: str | None = None     # a system mpiexec (default: the wheel's, beside this Python)
    hostfile: str | None = None    # one host per line (mpiexec -hostfile; srun --nodelist=FILE)
    hosts: str | None = None       # comma-separated host names (mpiexec -hosts; srun --nodelist)

    @classmethod
    def choose(cls, kind=None, mpiexec=None, hostfile=None, hosts=None, env=None) -> "Launcher":
        """The launcher from the options, else from the environment, else the wheel's mpiexec."""
        env = os.environ if env is None else env
        given = {"kind": kind, "mpiexec": mpiexec, "hostfile": hostfile, "hosts": hosts}
        values = {k: v if v is not None else (env.get(ENV[k]) or None) for k, v in given.items()}
        source = {k: (f"--{'launcher' if k == 'kind' else k}" if given[k] is not None else ENV[k]) for k in given}
        values["kind"] = values["kind"] or "mpiexec"
        if values["kind"] not in KINDS:
            raise ConfigError(f"{source['kind']} = {values['kind']!r}: expected one of {list(KINDS)}")
        if values["hostfile"] is not None:
            path = Path(values["hostfile"])
            if not path.is_file():
                raise ConfigError(f"{source['hostfile']} = {values['hostfile']!r}: no such file")
            values["hostfile"] = str(path.resolve())
        if values["hostfile"] and values["hosts"]:
            raise ConfigError(f"{source['hostfile']} and {source['hosts']}: give one of them, not both")
        if values["kind"] == "srun" and values["mpiexec"]:
            raise ConfigError(f"{source['mpiexec']}: a system mpiexec does not apply with the srun launcher")
        return cls(**values)

    def executable(self) -> str:
        if self.kind == "srun":
            return shutil.which("srun") or "srun"
        if self.mpiexec:
            return self.mpiexec
        here = Path(sys.executable).parent / "mpiexec"
        found = str(here) if here.exists() else shutil.which("mpiexec")
        if not found:
            raise FileNotFoundError("mpiexec not found: install the 'mpich' wheel (pip install mpich) or an MPI")
        return found

    def command(self, programs: list[tuple[int, list[str]]], multi_prog: Path | str) -> list[str]:
        """The job's command line for [(ranks, argv)] per domain (srun reads them from `multi_prog`)."""
        if self.kind == "srun":
            cmd = [self.executable(), f"--ntasks={sum(r for r, _ in programs)}"]
            if self.hostfile or self.hosts:
                cmd.append(f"--nodelist={self.hostfile or self.hosts}")
            return cmd + ["--multi-prog", str(multi_prog)]
        cmd = [self.executable()]
        if self.hostfile:
            cmd += ["-hostfile", self.hostfile]
        elif self.hosts:
            cmd += ["-hosts", self.hosts]
        for i, (ranks, argv) in enumerate(programs):
            cmd += ([":"] if i else []) + ["-n", str(ranks), *argv]
        return cmd


def multi_prog_text(programs: list[tuple[int, list[str]]], names: list[str]) -> str:
    """Slurm's --multi-prog configuration: one line `FIRST-LAST PROGRAM ARGS` per domain."""
    lines, first = ["# couplet: one line per domain, task ranges in the case's domain order"], 0
    for name, (ranks, argv) in zip(names, programs):
        tasks = str(first) if ranks == 1 else f"{first}-{first + ranks - 1}"
        lines.append(f"{tasks} {shlex.join(argv)}")
        first += ranks
    return "\n".join(lines) + "\n"


def job_script(case_arg: str, total_ranks: int, out: str, name: str, launcher: Launcher,
               overrides: list[str]) -> str:
    """The lines of a Slurm batch script that runs the case inside its allocation with srun."""
    opts = "".join(f" --set {shlex.quote(o)}" for o in overrides)
    nodelist = launcher.hostfile or launcher.hosts
    return "\n".join([
        "#!/bin/bash",
        f"#SBATCH --job-name={name}",
        f"#SBATCH --ntasks={total_ranks}",
        *([f"#SBATCH --nodelist={nodelist}"] if nodelist else []),
        f"couplet run {shlex.quote(case_arg)} --launcher srun --out {shlex.quote(out)}{opts}",
    ]) + "\n"
