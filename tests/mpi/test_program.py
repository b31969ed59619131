"""The third-party program contract through real `couplet run` jobs: the README's example program
(examples/heat-ftcs/ftcs.py) as a domain, --strict, and the failures a program can cause."""
import json
import time
from pathlib import Path

import pytest

from couplet.cli import main as couplet
from couplet.run.launch import run_case

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "examples" / "heat-ftcs"
PROGRAMS = Path(__file__).parent / "programs"
pytestmark = pytest.mark.mpi


def test_example_program_runs_as_a_domain_with_progress_and_metrics(tmp_path, capsys):
    # a fifth of the case's time: the analytic-error bound of t = 0.05 does not hold yet at t = 0.01
    short = ["--set", "run.t_end=0.01", "--set", "metrics.l2_error_vs_analytic.max=3e-4",
             "--set", "metrics.l2_error_right_vs_analytic.max=3e-4"]
    assert couplet(["run", str(EXAMPLE), "--out", str(tmp_path), "--strict", *short]) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    right = json.loads((tmp_path / "right" / "result.json").read_text())
    assert right["solver"] == "ftcs.py" and right["steps"] == 103   # ceil(0.01 / (0.4 dx^2))
    assert right["metrics"]["l2_error_right_vs_analytic"] < 3e-4
    progress = json.loads((tmp_path / "right" / "progress.json").read_text())
    assert progress["t"] == pytest.approx(0.01) and progress["steps"] == 103
    # the left (couplet's FDM) compares its nodes with one single-domain run: the third-party right
    # half reproduces the explicit scheme to the last bit, as couplet's own FDM program does
    assert summary["metrics"]["max_diff_vs_single_domain"] == 0.0
    assert couplet(["report", str(tmp_path)]) == 0
    page = (tmp_path / "report.html").read_text()
    assert "<td>ftcs.py</td><td>1</td><td>103</td>" in page and '<span class="pass">pass</span>' in page
    assert summary["config"]["domains"]["right"]["params"] == {"D": 1.0, "x": [0.5, 1.0], "nx": 32,
                                                               "cfl": 0.4, "L": 1.0}


def test_strict_names_a_failing_check_and_a_metric_nobody_reports(tmp_path, capsys):
    code = couplet(["run", str(EXAMPLE), "--out", str(tmp_path), "--strict", "--set", "run.t_end=0.001",
                    "--set", "metrics.dt.max=1e-6", "--set", "metrics.dt.value=1.0",
                    "--set", "metrics.no_such_metric.max=1.0"])
    err = capsys.readouterr().err
    assert code == 3
    assert f"dt = {0.001 / 11!r} failed" in err   # 11 steps and "no_such_metric missing" in err
    assert "error: metric 'no_such_metric' is listed in [metrics]" in err
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["status"] == "ok"
    assert summary["checks"]["dt"] == {"max": 1e-6, "reference": 1.0, "value": 0.001 / 11, "pass": False}
    assert summary["check_errors"] == [f"metric 'no_such_metric' is listed in [metrics] of {EXAMPLE / 'case.toml'}"
                                       " but no domain reported it"]
    # without --strict the exit status stays about completion
    assert couplet(["run", str(EXAMPLE), "--out", str(tmp_path), "--set", "run.t_end=0.001",
                    "--set", "metrics.dt.max=1e-6"]) == 0


def launch(tmp_path, *overrides):
    t0 = time.perf_counter()
    summary = run_case(PROGRAMS, out=tmp_path, overrides=list(overrides), quiet=True)
    return summary, time.perf_counter() - t0


def test_peer_killed_by_a_signal_is_named(tmp_path):
    summary, wall = launch(tmp_path, 'domains.a.params.behaviour="silent"', 'domains.b.params.behaviour="killed"')
    assert summary["status"] == "failed"
    assert summary["error"].startswith("domain 'b' (pid ") and "died: Killed (signal 9)" in summary["error"]
    assert wall < 20   # the silent peer sleeps 60 s


def test_sys_exit_3_after_opening_ends_the_whole_job(tmp_path):
    summary, wall = launch(tmp_path, 'domains.a.params.behaviour="silent"', 'domains.b.params.behaviour="exit3"')
    assert summary["status"] == "failed"
    assert summary["error"] == "domain 'b' failed: SystemExit: domain 'b' exited with code 3 after opening its interfaces"
    assert wall < 20   # the silent peer sleeps 60 s: the exit ended it


def test_two_programs_opening_one_interface_with_different_dims_fail_at_open(tmp_path):
    summary, wall = launch(tmp_path, "domains.a.params.dim=2")
    assert summary["status"] == "failed"
    assert ("ProtocolError: interface 'link' opened with different dimensions: domain 'a' dim = 2 and"
            " domain 'b' dim = 3") in summary["error"]
    assert wall < 15
