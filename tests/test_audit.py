"""Conservation audits: each side's amount per interval, paired by the launcher into summary.json."""
import json
from types import SimpleNamespace

import pytest

from couplet.run.audit import interface_audits
from couplet.solvers.common.audit import Audit
from couplet.solvers.common.rundir import RunDir


class OneRank:
    rank = 0

    @staticmethod
    def gather(obj, root=0):
        return [obj, {("i", "heat"): {1.0: 0.5}}]       # a second rank's ledger beside this one's


def _case(*interfaces):
    return SimpleNamespace(domains={"a": None, "b": None},
                           interfaces={n: SimpleNamespace(domains=["a", "b"]) for n in interfaces})


def _book(tmp_path, domain, data):
    (tmp_path / domain).mkdir(exist_ok=True)
    (tmp_path / domain / "audit.json").write_text(json.dumps(data))


def test_the_ledger_sums_ranks_and_intervals(tmp_path):
    audit = Audit()
    audit.add("i", "heat", 1.0, 0.25)
    audit.add("i", "heat", 1.0, 0.25)
    audit.add("i", "heat", 2.0, -1.0)
    audit.write(tmp_path, OneRank())
    assert json.loads((tmp_path / "audit.json").read_text()) == {"i": {"heat": {"t": [1.0, 2.0], "out": [1.0, -1.0]}}}
    with pytest.raises(ValueError, match=r"audit i/heat at t = 3: amount is nan"):
        audit.add("i", "heat", 3.0, float("nan"))


def test_the_imbalance_is_the_sum_of_both_sides(tmp_path):
    _book(tmp_path, "a", {"i": {"heat": {"t": [1.0, 2.0], "out": [1.0, 2.0]}, "mass": {"t": [1.0], "out": [1.0]}}})
    _book(tmp_path, "b", {"i": {"heat": {"t": [1.0, 2.0], "out": [-1.0, -1.5]}}})
    audits, metrics, problems = interface_audits(_case("i"), RunDir(tmp_path))
    heat = audits["i"]["heat"]
    assert heat["intervals"] == 2 and heat["max_imbalance"] == 0.5 and heat["total_imbalance"] == 0.5
    assert heat["max_flux"] == 2.0 and heat["relative"] == 0.25
    assert metrics == {"audit_i_heat": 0.5}
    assert problems == ["audit of 'mass' across interface 'i': only one side measured it (not 'b')"]


def test_sides_that_audited_different_intervals_are_not_paired(tmp_path):
    _book(tmp_path, "a", {"i": {"heat": {"t": [1.0, 2.0], "out": [1.0, 2.0]}}})
    _book(tmp_path, "b", {"i": {"heat": {"t": [1.0, 3.0], "out": [-1.0, -2.0]}}})
    audits, metrics, problems = interface_audits(_case("i"), RunDir(tmp_path))
    assert audits == {} and metrics == {}
    assert "the sides audited different intervals" in problems[0]

# Run through the launcher: tests/test_heat_cases.py (heat-1d-split's heat balances exactly) and
# tests/test_restart.py (lagged ghosts break it), so no extra job runs here.
