"""The run folder (solvers/common/rundir.py): how a launched job reports its failures."""
import os
import time

from couplet.solvers.common.rundir import RunDir


def test_failures_name_the_earliest_complete_failure_file(tmp_path):
    """A rank killed while writing its failure file (by another rank's abort) must not hide the cause."""
    run = RunDir(tmp_path)
    empty = run.failure_file("b", 1)
    empty.parent.mkdir(parents=True)
    empty.write_text("")                         # created, never written: the rank was killed
    time.sleep(0.01)
    run.record_failure("a", 0, "Traceback ...\nConfigError: box: too small\n")
    os.utime(empty, ns=(0, 0))                   # even if it looks older than the real one
    assert run.failures() == {"a": "Traceback ...\nConfigError: box: too small\n"}
    assert not list(tmp_path.glob("*/.*.tmp"))   # written through a temporary file, then renamed


def test_clear_reports_removes_only_what_a_previous_job_reported(tmp_path):
    run = RunDir(tmp_path)
    for path in (run.progress_file("a"), run.result_file("a"), run.failure_file("b", 2), run.log_file("a", 0),
                 run.case_file):
        RunDir.write_json(path, {"x": 1})
    run.clear_reports()
    assert sorted(str(p.relative_to(tmp_path)) for p in tmp_path.rglob("*") if p.is_file()) == \
        ["a/log.rank0.txt", "case.json"]
    assert run.read_json(run.case_file) == {"x": 1} and run.read_json(run.result_file("a")) is None


def test_launch_time_comes_from_the_launchers_environment(monkeypatch):
    env = RunDir.launch_environment()
    assert abs(float(next(iter(env.values()))) - time.time()) < 5
    monkeypatch.setattr(os, "environ", {**os.environ, **env})
    assert RunDir.launch_time(default=0.0) == float(next(iter(env.values())))
    monkeypatch.setattr(os, "environ", {k: v for k, v in os.environ.items() if k not in env})
    assert RunDir.launch_time(default=12.5) == 12.5
