"""Case loading and validation: every error names the file, the key and what was expected."""
import subprocess
import sys
from pathlib import Path

import pytest

from couplet.run.case import REPO_CASES, find_case, load_case
from couplet.interface.errors import ConfigError


def write(tmp_path, text):
    path = tmp_path / "case.toml"
    path.write_text(text)
    return path


BASE = (Path(__file__).parent / "data" / "split-heat.toml").read_text()


def test_base_case_loads_with_defaults(tmp_path):
    case = load_case(write(tmp_path, BASE))
    assert case.domains["left"].params.D == 1.0 and case.domains["left"].params.x == (0.0, 0.5)
    assert case.run.timeout > 0 and case.interfaces["split"].fields["u"].source == "left"


@pytest.mark.parametrize("change, match", [
    (("t_end = 0.01", "t_end = 0.01\ntend = 3"), r"run.tend: unknown key \(did you mean 't_end'\?\)"),
    (("t_end = 0.01", 't_end = "soon"'), r"run.t_end: expected float, found str 'soon'"),
    (("t_end = 0.01", "t_end = -1.0"), r"run.t_end: must be > 0"),
    (("nx = 8\nright", "nx = 1\nright"), r"domains.left.params.nx: must be >= 2"),
    (("nx = 8\nright", "nxx = 8\nright"), r"domains.left.params.nxx: unknown key \(did you mean 'nx'\?\)"),
    (('right_bc = "interface"', 'right_bc = "interfac"'), r"right_bc: expected one of \['dirichlet', 'interface'\]"),
    (('solver = "fdm"', 'solver = "fdmm"'), r"domains.left.solver: unknown solver 'fdmm' \(did you mean 'fdm'\?\)"),
    (('domains = ["left", "right"]', 'domains = ["left", "rihgt"]'), r"interfaces.split.domains\[1\]: unknown domain"),
    (('from = "left"', 'from = "middle"'), r"fields.u.from: expected one of the interface's domains"),
    (('spatial = { kind = "exact" }', 'spatial = { kind = "gausian", r = 1.0 }'), r"unknown sampler 'gausian' \(did you mean 'gaussian'\?\)"),
    (('spatial = { kind = "exact" }', 'spatial = { kind = "nearest", r = -1.0 }'), r"r must be a finite number > 0"),
    (('spatial = { kind = "exact" }', 'spatial = { kind = "nearest", radius = 1.0 }'), r"spatial.radius: unknown parameter"),
    (("[run]", "[runn]\n[run]"), r"runn: unknown key \(did you mean 'run'\?\)"),
])
def test_config_errors_name_file_and_key(tmp_path, change, match):
    path = write(tmp_path, BASE.replace(*change, 1))
    with pytest.raises(ConfigError, match=match) as info:
        load_case(path)
    assert str(path) in str(info.value)


def test_missing_required_value(tmp_path):
    with pytest.raises(ConfigError, match=r"run.t_end: missing required value"):
        load_case(write(tmp_path, BASE.replace("t_end = 0.01", "seed = 2")))


def test_overrides_by_dotted_key(tmp_path):
    case = load_case(write(tmp_path, BASE), ["run.t_end=0.2", "domains.left.params.D=2.5",
                                             'domains.right.params.scheme="implicit"'])
    assert case.run.t_end == 0.2 and case.domains["left"].params.D == 2.5
    assert case.domains["right"].params.scheme == "implicit"
    with pytest.raises(ConfigError, match=r"domains.left.params.Dee: unknown key"):
        load_case(write(tmp_path, BASE), ["domains.left.params.Dee=1"])
    with pytest.raises(ConfigError, match="expected dotted.key=value"):
        load_case(write(tmp_path, BASE), ["run.t_end"])


def test_unknown_case_name_suggests_a_known_one():
    with pytest.raises(ConfigError, match=r"did you mean 'heat-1d-split'"):
        load_case("heat-1d-splitt")


@pytest.mark.parametrize("name", sorted(p.parent.name for p in REPO_CASES.glob("*/case.toml")))
def test_every_shipped_case_validates(name):
    case = load_case(name)
    assert case.domains and case.run.t_end > 0


def test_couplet_check_cli(tmp_path):
    ok = subprocess.run([sys.executable, "-m", "couplet.cli", "check", "heat-1d-split"], capture_output=True, text=True)
    assert ok.returncode == 0 and "mpiexec" in ok.stdout
    bad = subprocess.run([sys.executable, "-m", "couplet.cli", "check", str(write(tmp_path, BASE)),
                          "--set", "domains.left.ranks=0"], capture_output=True, text=True)
    assert bad.returncode == 2 and "domains.left.ranks: must be >= 1" in bad.stderr


def test_case_wide_tables_need_a_solver_that_declares_them(tmp_path):
    with pytest.raises(ConfigError, match=r"problem: no domain of this case has a .problem. table"):
        load_case(write(tmp_path, BASE + "\n[problem]\nalpha = 3.0\n"))


def test_case_wide_tables_reach_every_domain_taking_them():
    case = load_case("partitioned-heat", ['coupling.acceleration="aitken"', "problem.alpha=2.0",
                                          "domains.neumann.params.order=1"])
    for name, dom in case.domains.items():
        assert dom.params.coupling.acceleration == "aitken" and dom.params.problem["alpha"] == 2.0
        assert dom.params.coupling.role == name            # the domain's own values win
    assert case.domains["neumann"].params.order == 1 and case.domains["dirichlet"].params.order == 2
    with pytest.raises(ConfigError, match=r"coupling.acceleraton: unknown key \(did you mean 'acceleration'\?\)"):
        load_case("partitioned-heat", ['coupling.acceleraton="aitken"'])


def test_mesh_refinement_reaches_every_fem_domain():
    base = load_case("schwarz-poisson-2d")
    fine = load_case("schwarz-poisson-2d", ["mesh.refine=2"])
    for name in base.domains:
        m0, m2 = base.domains[name].params.mesh, fine.domains[name].params.mesh
        assert (m2.nx, m2.ny) == (4 * m0.nx, 4 * m0.ny) and m2.refine == 0   # recorded as the cells used
    with pytest.raises(ConfigError, match=r"refine: must be >= 0"):
        load_case("schwarz-poisson-2d", ["mesh.refine=-1"])


def test_a_check_does_not_judge_a_run_that_overrides_what_its_reference_holds_for():
    from couplet.run.case import MetricCheck

    check = MetricCheck(value=1.028, atol=0.006, holds_for=["domains.dpd.params.dt", "domains.dpd.params.a_matrix"])
    assert check.overridden_by(["run.t_end=4", "domains.dpd.params.box=[6.0, 6.0, 6.0]"]) is None
    assert check.overridden_by(["run.t_end=4", "domains.dpd.params.dt=0.02"]) == "domains.dpd.params.dt=0.02"
    assert check.overridden_by(["domains.dpd.params={dt = 0.02}"]) == "domains.dpd.params={dt = 0.02}"   # above
    assert check.overridden_by(["domains.dpd.params.a_matrix.0=1"]) is not None                        # inside
    assert check.overridden_by(["domains.dpd.params.dtx=1"]) is None
    case = load_case("dpd-equilibrium", ["domains.dpd.params.gamma=9.0"])
    assert case.metrics["kT"].overridden_by(case.overrides) == "domains.dpd.params.gamma=9.0"
    assert case.metrics["momentum_max"].overridden_by(case.overrides) is None


def test_holds_for_must_name_keys_of_the_case(tmp_path):
    case = tmp_path / "case.toml"
    case.write_text(BASE + '\n[metrics.max_error]\nmax = 1.0\nholds_for = ["domains.left.params.DD"]\n')
    with pytest.raises(ConfigError, match=r"metrics\.max_error\.holds_for: 'domains\.left\.params\.DD' is not a key"):
        load_case(case)


def test_a_case_folder_without_case_toml_is_named(tmp_path):
    """A folder that exists but holds no case.toml says so, instead of 'no such case'."""
    (tmp_path / "half-built").mkdir()
    with pytest.raises(ConfigError, match=r"the folder .*half-built has no case.toml"):
        find_case(tmp_path / "half-built")
