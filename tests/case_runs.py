"""Helpers of the case tests: run a case through the command line as a user would; shared checks."""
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


def run_checked(case: str, out, *overrides: str) -> dict:
    """`run_case` in process; the run must end ok with every check of the case's [metrics] passed.
    Returns the metrics."""
    from couplet.run.launch import run_case

    summary = run_case(case, out=out, overrides=list(overrides), quiet=True)
    assert summary["status"] == "ok", summary["error"]
    failed = {k: c for k, c in summary["checks"].items() if not c["pass"]}
    assert not failed, failed
    return summary["metrics"]


def assert_reduced_hybrid(m: dict, out) -> None:
    """The reduced hybrid Couette checks (DPD and MD): mean error within 10 % of U at each sampled time
    (one realisation: the cell means' noise is 0.03-0.05 of U), steady cells within 5 %, density near the
    truncation line flat to 5 %, no particle gained or lost, the profile plot written."""
    assert m["max_mean_error"] < 0.10
    assert m["mean_error_steady"] < 0.05
    assert m["density_flatness"] < 0.05
    assert m["mass_mismatch"] == 0
    assert (out / "fdm" / "profiles.png").stat().st_size > 1000
