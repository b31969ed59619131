"""Run a case through the command line in a subprocess, as a user would, for the case tests."""
import json
import subprocess
import sys


def couplet_run(case: str, out, *overrides: str, strict: bool = False, timeout: float = 900) -> dict:
    """`couplet run CASE --out OUT [--set O ...] [--strict]`; returns the run's summary.json.

    A failing run raises CalledProcessError (with the run's output attached)."""
    args = [sys.executable, "-m", "couplet.cli", "run", case, "--out", str(out)]
    for o in overrides:
        args += ["--set", o]
    if strict:
        args.append("--strict")
    subprocess.run(args, check=True, capture_output=True, timeout=timeout)
    return json.loads((out / "summary.json").read_text())
