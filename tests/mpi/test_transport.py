"""Real mpiexec jobs of a third-party program (tests/mpi/programs/peer.py) through the launcher."""
import json
import time
from pathlib import Path

import pytest

from couplet.run.launch import run_case

PROGRAMS = Path(__file__).parent / "programs"
pytestmark = pytest.mark.mpi


def launch(tmp_path, *overrides):
    t0 = time.perf_counter()
    summary = run_case(PROGRAMS, out=tmp_path, overrides=list(overrides), quiet=True)
    return summary, time.perf_counter() - t0


def ranks(tmp_path, domain):
    return [json.loads(p.read_text()) for p in sorted((tmp_path / domain).glob("rank*.json"))]


def test_one_to_one_exchange(tmp_path):
    summary, _ = launch(tmp_path)
    assert summary["status"] == "ok", summary["error"]
    for domain in "ab":
        (result,) = ranks(tmp_path, domain)
        assert result["max_error"] < 1e-12


def test_many_to_many_with_spans(tmp_path):
    """2 + 2 ranks; each rank's span meets one peer rank, so it sends one frame per commit."""
    summary, _ = launch(tmp_path, "domains.a.ranks=2", "domains.b.ranks=2",
                        "domains.a.params.spans=true", "domains.b.params.spans=true")
    assert summary["status"] == "ok", summary["error"]
    for domain in "ab":
        results = ranks(tmp_path, domain)
        assert len(results) == 2
        for result in results:
            assert result["max_error"] < 1e-12
            assert result["frames_sent"] <= 5 + 1   # 5 commits; the first may precede the span news


def test_peer_that_never_commits_times_out_with_a_clear_message(tmp_path):
    summary, wall = launch(tmp_path, 'domains.a.params.behaviour="silent"', "domains.b.params.timeout=2")
    assert summary["status"] == "failed"
    assert "domain 'b' failed: couplet.interface.errors.CouplingTimeout" in summary["error"]
    assert "interface 'link'" in summary["error"] and "rank 0: never" in summary["error"]
    assert wall < 30   # the silent peer sleeps 60 s: the abort ended the whole job


def test_crashing_peer_ends_the_job_naming_the_domain(tmp_path):
    summary, wall = launch(tmp_path, 'domains.b.params.behaviour="crash"')
    assert summary["status"] == "failed"
    assert summary["error"].startswith("domain 'b' failed: RuntimeError: deliberate crash")
    assert summary["returncode"] != 0
    assert wall < 15


def test_peer_that_exits_early_is_reported(tmp_path):
    summary, wall = launch(tmp_path, 'domains.a.params.behaviour="early_exit"')
    assert summary["status"] == "failed"
    assert "domain 'b' failed" in summary["error"] and "will never commit" in summary["error"]
    assert wall < 15


def test_large_frame_reaches_a_slow_receiver_while_the_sender_computes(tmp_path):
    """500k points (16 MB) committed, then the sender computes 3 s without entering MPI."""
    summary, _ = launch(tmp_path, 'domains.a.params.behaviour="big"', 'domains.b.params.behaviour="big"')
    assert summary["status"] == "ok", summary["error"]
    (received,) = ranks(tmp_path, "b")
    assert received["received"] == 500_000 and received["sum"] == pytest.approx(499_999 * 500_000 / 2)
    assert received["recv_s"] < 1.0   # not stranded until the sender's next MPI call


def _processes_mentioning(text):
    found = []
    for proc in Path("/proc").iterdir():
        try:
            if proc.name.isdigit() and text in (proc / "cmdline").read_bytes().decode(errors="replace"):
                found.append(int(proc.name))
        except OSError:
            pass
    return found


def test_ctrl_c_stops_the_whole_job(tmp_path):
    import signal
    import subprocess
    import sys

    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "couplet.cli", "run", str(PROGRAMS), "--out", str(out),
                             "--set", 'domains.a.params.behaviour="silent"', "--set", "domains.b.params.timeout=60"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 30
    while len(_processes_mentioning(str(out))) < 3 and time.time() < deadline:   # mpiexec + 2 ranks
        time.sleep(0.2)
    time.sleep(2.0)
    assert _processes_mentioning(str(out)), "the job did not start"
    proc.send_signal(signal.SIGINT)
    proc.wait(timeout=20)
    assert proc.returncode == 130
    time.sleep(0.5)
    assert _processes_mentioning(str(out)) == []
    assert json.loads((out / "summary.json").read_text())["status"] == "interrupted"
