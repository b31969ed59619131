"""The resolved case (RUN/case.json): what the launcher writes is what every program rebuilds.

A program builds only its own Params and its own interfaces' samplers from the file; they must
equal what the run layer validated from case.toml, for every case of the repository.
"""
import json
import subprocess
import sys

import pytest

from couplet.cli import main as cli
from couplet.interface.errors import ConfigError
from couplet.run.case import REPO_CASES, load_case, solver_params_class
from couplet.run.twin import run_inprocess
from couplet.solvers.common.params import as_dict
from couplet.solvers.common.resolved import ResolvedCase

CASES = sorted(p.parent.name for p in REPO_CASES.glob("*/case.toml"))

CAVITY = """
[run]
t_end = 0.5
[domains.cavity]
solver = "fdm"
[domains.cavity.params]
problem = "cavity"
cavity = { n = 8 }
"""


def plain(params) -> str:
    return json.dumps(as_dict(params))


@pytest.mark.parametrize("name", CASES)
def test_every_program_rebuilds_the_validated_case(name):
    case = load_case(name)
    resolved = ResolvedCase.from_data(json.loads(json.dumps(case.resolved())))
    assert (resolved.name, resolved.file, resolved.run) == (case.name, case.file, case.run)
    for domain, dom in case.domains.items():
        params = resolved.params(domain, solver_params_class(dom.module))
        # the same class and the same values, int and float told apart (a default tuple read back as a list
        # is the same value)
        assert type(params) is type(dom.params) and plain(params) == plain(dom.params)
        rebuilt = resolved.interfaces_of(domain)
        assert sorted(rebuilt) == sorted(case.interfaces_of(domain))
        for iname, iface in rebuilt.items():
            want = case.interfaces[iname]
            assert (iface.domains, iface.dim, sorted(iface.fields)) == (want.domains, want.dim, sorted(want.fields))
            for fname, f in iface.fields.items():
                g = want.fields[fname]
                assert f.source == g.source
                for mine, theirs in ((f.spatial, g.spatial), (f.temporal, g.temporal)):
                    assert type(mine) is type(theirs) and vars(mine) == vars(theirs)


def test_a_program_refuses_a_case_file_and_says_how_to_resolve_it(tmp_path):
    (tmp_path / "case.toml").write_text(CAVITY)
    with pytest.raises(ConfigError, match=r"couplet check CASE --resolve RUN/case.json"):
        ResolvedCase.read(tmp_path / "case.toml")
    (tmp_path / "other.json").write_text("{}")
    with pytest.raises(ConfigError, match="not a resolved case"):
        ResolvedCase.read(tmp_path / "other.json")


@pytest.mark.mpi
def test_a_program_started_by_hand_on_a_resolved_case_matches_the_in_process_run(tmp_path, capsys):
    """`couplet check CASE --resolve FILE`, then the printed mpiexec line, by hand."""
    (tmp_path / "case.toml").write_text(CAVITY)
    config = tmp_path / "run" / "case.json"
    assert cli(["check", str(tmp_path / "case.toml"), "--resolve", str(config)]) == 0
    command = capsys.readouterr().out.splitlines()[-1].split()
    assert command[-5:] == [str(config), "--domain", "cavity", "--out", str(config.parent)]
    job = subprocess.run(command, capture_output=True, text=True, timeout=120)
    assert job.returncode == 0, job.stdout + job.stderr
    result = json.loads((tmp_path / "run" / "cavity" / "result.json").read_text())
    twin = run_inprocess(load_case(tmp_path / "case.toml"), tmp_path / "twin")["cavity"]
    assert result["metrics"] == pytest.approx(twin, rel=0, abs=0) and result["steps"] > 0

    refused = subprocess.run([sys.executable, "-m", "couplet.solvers.fdm", str(tmp_path / "case.toml"),
                              "--domain", "cavity"], capture_output=True, text=True, timeout=120)
    assert refused.returncode != 0 and "--resolve" in refused.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["case.toml", "run", "twin"]   # nothing written
