"""The two 1D heat cases, run through the launcher as real mpiexec jobs."""
import json

import pytest

from couplet.run.launch import run_case

pytestmark = pytest.mark.mpi


def test_default_case_split_equals_single_domain(tmp_path):
    summary = run_case("heat-1d-split", out=tmp_path, quiet=True)
    assert summary["status"] == "ok", summary["error"]
    assert summary["metrics"]["max_diff_vs_single_domain"] < 1e-12
    assert summary["metrics"]["l2_error_vs_analytic"] < 2e-4
    assert all(c["pass"] for c in summary["checks"].values())
    heat = summary["audits"]["split"]["heat"]     # the heat through the split face, from both sides
    assert heat["max_imbalance"] == 0.0 and heat["intervals"] == 512 and heat["max_flux"] > 1e-6
    written = json.loads((tmp_path / "summary.json").read_text())   # the schema README.md documents
    assert set(written) >= {"case", "status", "wall_s", "domains", "metrics", "config"}
    for dom in written["domains"].values():
        assert set(dom) >= {"solver", "ranks", "steps", "wall_s", "startup_s", "coupling_s"}
        assert dom["steps"] == 512
    assert written["config"]["domains"]["left"]["params"]["nx"] == 33


def test_overrides_reach_the_solvers(tmp_path):
    """Half the diffusivity and a longer run: still the single-domain scheme, still accurate."""
    summary = run_case("heat-1d-split", out=tmp_path, quiet=True,
                       overrides=["run.t_end=0.1", "domains.left.params.D=0.5", "domains.right.params.D=0.5"])
    assert summary["status"] == "ok", summary["error"]
    assert summary["domains"]["left"]["steps"] == 512   # dt = 0.4 dx^2 / 0.5 over twice the time
    assert summary["metrics"]["max_diff_vs_single_domain"] < 1e-12
    assert summary["metrics"]["l2_error_vs_analytic"] < 2e-4


def test_schwarz_overlap_error_falls_with_the_communication_interval(tmp_path):
    errors = []
    for dt_comm in (0.004, 0.001):
        summary = run_case("heat-1d-schwarz-overlap", out=tmp_path / str(dt_comm), quiet=True,
                           overrides=[f"run.dt_comm={dt_comm}", "run.t_end=0.04"])
        assert summary["status"] == "ok", summary["error"]
        errors.append(summary["metrics"]["l2_error_vs_analytic"])
    assert errors[1] < errors[0] / 2.5   # first order in dt_comm: 4x smaller interval, about 4x smaller error
    assert errors[1] < 3e-3


def test_sweep_writes_table_and_plot(tmp_path):
    import subprocess
    import sys

    done = subprocess.run([sys.executable, "-m", "couplet.cli", "sweep", "heat-1d-schwarz-overlap",
                           "--vary", "run.dt_comm=0.004,0.002", "--set", "run.t_end=0.02", "--out", str(tmp_path)],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    result = json.loads((tmp_path / "sweep.json").read_text())
    assert result["metric"] == "l2_error_vs_analytic" and [r["value"] for r in result["rows"]] == [0.004, 0.002]
    errors = [r["metrics"]["l2_error_vs_analytic"] for r in result["rows"]]
    assert errors[1] < errors[0]
    assert (tmp_path / "sweep.png").stat().st_size > 1000
    for row in result["rows"]:   # the cost plotted is compute time after start-up, not the wall time
        assert 0 < row["compute_s"] < row["wall_s"]
    page = (tmp_path / "sweep.html").read_text()
    for link in ("run.dt_comm=0.004/report.html", "run.dt_comm=0.002/report.html"):
        assert f'href="{link}"' in page and (tmp_path / link).is_file()


def test_2d_split_equals_single_domain(tmp_path):
    summary = run_case("heat-2d-split", out=tmp_path, quiet=True, overrides=["run.t_end=0.005"])
    assert summary["status"] == "ok", summary["error"]
    assert summary["metrics"]["max_diff_vs_single_domain"] < 1e-12
    assert summary["metrics"]["l2_error_vs_analytic"] < 1e-4
