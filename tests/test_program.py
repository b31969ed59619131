"""The program contract at `couplet check` time, and the clear errors of bad input (no MPI job)."""
import threading
from pathlib import Path

import numpy as np
import pytest

from couplet.cli import strict_failures
from couplet.interface import ProtocolError, SamplingError, create_unifaces, spatial, temporal
from couplet.interface.errors import ConfigError
from couplet.interface.transport.inproc import Hub
from couplet.run.case import load_case
from couplet.run.processes import who_died

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "heat-ftcs"
PROGRAMS = ROOT / "tests" / "mpi" / "programs"


def test_a_scripts_params_are_validated_at_check_with_did_you_mean():
    case = load_case(EXAMPLE)
    assert type(case.domains["right"].params).__name__ == "Params"
    assert case.resolved()["domains"]["right"]["params"]["L"] == 1.0      # defaults filled in
    with pytest.raises(ConfigError, match=r"domains\.right\.params\.clf: unknown key \(did you mean 'cfl'\?\)"):
        load_case(EXAMPLE, ["domains.right.params.clf=0.4"])
    with pytest.raises(ConfigError, match=r"domains\.right\.params\.cfl: must be in \(0, 0\.5\]"):
        load_case(EXAMPLE, ["domains.right.params.cfl=0.6"])
    with pytest.raises(ConfigError, match=r"domains\.right\.params\.nx: expected int, found str"):
        load_case(EXAMPLE, ['domains.right.params.nx="32"'])


def test_a_raw_interface_program_is_not_imported_and_keeps_its_plain_table():
    case = load_case(PROGRAMS, ["domains.a.params.anything=1"])   # peer.py declares no Params
    assert case.domains["a"].params == {"behaviour": "exchange", "timeout": 20.0, "anything": 1}


def test_a_script_declaring_params_must_not_start_at_import(tmp_path):
    (tmp_path / "prog.py").write_text("from dataclasses import dataclass\n\n@dataclass\nclass Params:\n"
                                      "    n: int = 1\n\nraise SystemExit('started at import')\n")
    (tmp_path / "case.toml").write_text('[run]\nt_end = 1.0\n[domains.a]\nsolver = "prog.py"\n')
    with pytest.raises(ConfigError, match=r"domains\.a\.solver: program .*prog\.py' defines Params but starts"
                                          r" at import: put its start under `if __name__ == \"__main__\":`"):
        load_case(tmp_path)


@pytest.mark.parametrize("override, key, what", [
    ("domains.left.params.tag=2025-01-01", "domains.left.params.tag", "a TOML date/time value (2025-01-01)"),
    ("domains.left.params.D=nan", "domains.left.params.D", "expected a finite number, found nan"),
    ("run.t_end=inf", "run.t_end", "expected a finite number, found inf"),
    ("run.t_end=-inf", "run.t_end", "expected a finite number, found -inf"),
])
def test_dates_nan_and_inf_are_refused_naming_the_key(override, key, what):
    with pytest.raises(ConfigError, match=f"{key}: {what}".replace("(", r"\(").replace(")", r"\)")):
        load_case("heat-1d-split", [override])


def test_a_date_in_the_case_file_is_refused_naming_the_key(tmp_path):
    text = (ROOT / "cases" / "heat-1d-split" / "case.toml").read_text()
    (tmp_path / "case.toml").write_text(text.replace("seed = 1", "seed = 1\nstarted = 2025-01-01T10:00:00"))
    with pytest.raises(ConfigError, match=r"case\.toml: run\.started: a TOML date/time value"):
        load_case(tmp_path)


def _pair(dims=(1, 1), timeout=2.0):
    hub, out = Hub(), {}

    def open_(domain, dim):
        try:
            out[domain] = create_unifaces(domain, ["link"], dim, timeout=timeout, hub=hub)["link"]
        except Exception as exc:   # noqa: BLE001 -- collected for the test to check
            out[domain] = exc
    threads = [threading.Thread(target=open_, args=(d, n)) for d, n in zip("ab", dims)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    return out


def test_different_dims_of_one_interface_are_caught_at_open():
    out = _pair((1, 3), timeout=0.3)   # the peer of the refused domain times out waiting
    errors = [e for e in out.values() if isinstance(e, ProtocolError)]
    assert errors and str(errors[0]) == ("interface 'link' opened with different dimensions:"
                                         " domain 'a' dim = 1 and domain 'b' dim = 3")


def test_a_temporal_miss_says_which_stamps_are_held():
    out = _pair()
    for t in (0.0, 1.0, 2.0):
        out["a"].push("u", [[0.0], [1.0]], [1.0, 2.0])
        out["a"].commit(t)
    with pytest.raises(SamplingError) as info:
        out["b"].fetch("u", [[0.0]], 1.5, spatial.Exact(), temporal.Exact())
    assert str(info.value).startswith("inproc://b/link: fetch('u') from domain 'a' at t = 1.5: temporal Exact:")
    assert str(info.value).endswith("stamps held for 'u': 0 .. 2 (3 stamps)")
    assert out["b"].fetch("u", [[0.0]], 1.0, spatial.Exact(), temporal.Exact())[0] == 1.0


def test_an_empty_support_names_interface_field_and_time():
    out = _pair()
    out["a"].push("u", [[0.0], [1.0]], [1.0, 2.0])
    out["a"].commit(0.0)
    with pytest.raises(SamplingError, match=r"^inproc://b/link: fetch\('u'\) from domain 'a' at t = 0: .*no source"
                                            r" point within the support of query point 0 at \[5\.0\]"):
        out["b"].fetch("u", np.array([[5.0]]), 0.0, spatial.MovingAverage(0.5), temporal.Exact())


def test_who_died_matches_the_pid_of_mpiexecs_report():
    log = ("=   BAD TERMINATION OF ONE OF YOUR APPLICATION PROCESSES\n=   PID 4242 RUNNING AT vm\n"
           "=   EXIT CODE: 9\nYOUR APPLICATION TERMINATED WITH THE EXIT STRING: Killed (signal 9)\n")
    assert who_died(log, {4241: "a", 4242: "b"}) == "domain 'b' (pid 4242) died: Killed (signal 9)"
    assert who_died(log, {1: "a"}) is None


def test_strict_failures_name_failing_and_missing_metrics():
    summary = {"checks": {"err": {"value": 0.2, "pass": False}, "ok": {"value": 0.0, "pass": True},
                          "gone": {"value": None, "pass": False},
                          "overridden": {"value": 5.0, "pass": None, "note": "not applicable"}}}
    assert strict_failures(summary) == ["err = 0.2 failed", "gone missing"]


def test_the_readme_shows_the_tested_example_program_in_full():
    readme = (ROOT / "README.md").read_text()
    assert f"```python\n{(EXAMPLE / 'ftcs.py').read_text()}```" in readme
