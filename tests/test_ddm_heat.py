"""Partitioned heat (Dirichlet-Neumann, implicit coupling): exactness for P2, and the accelerators' ranking."""
import pytest

from couplet.interface.errors import ConfigError
from couplet.interface.algorithms import NotConverging
from couplet.run.case import load_case
from couplet.run.twin import run_inprocess

pytest.importorskip("couplet.interface.algorithms")


def both(**kw):
    return [f"domains.{d}.params.{k}={v!r}".replace("'", '"') for d in ("dirichlet", "neumann") for k, v in kw.items()]


def heat(tmp_path, **kw):
    r = run_inprocess("partitioned-heat", tmp_path, both(**kw))
    assert r["dirichlet"]["mean_iterations"] == r["neumann"]["mean_iterations"]
    assert r["dirichlet"]["windows"] == r["neumann"]["windows"] == 10
    return r


@pytest.mark.parametrize("kind", ["tri", "quad"])
def test_p2_implicit_euler_reproduces_the_manufactured_solution_to_round_off(tmp_path, kind):
    r = heat(tmp_path, **{"mesh.kind": kind})
    assert max(d["max_error"] for d in r.values()) < 1e-11
    assert max(d["l2_error"] for d in r.values()) < 1e-11


def test_p1_has_a_discretisation_error_that_p2_does_not(tmp_path):
    r = heat(tmp_path, order=1)
    assert min(d["l2_error"] for d in r.values()) > 1e-3     # P1 cannot represent alpha y^2


def test_iqn_ils_beats_aitken_beats_fixed_relaxation(tmp_path):
    its = {}
    for acc in ("fixed", "aitken", "iqn-ils"):
        r = heat(tmp_path / acc, **{"coupling.acceleration": acc})
        assert r["dirichlet"]["max_error"] < 1e-11
        its[acc] = r["dirichlet"]["mean_iterations"]
    assert its["iqn-ils"] < its["aitken"] < its["fixed"]


def test_other_alpha_beta_through_the_contract_keys(tmp_path):
    r = heat(tmp_path, **{"problem.alpha": 0.5, "problem.beta": -2.0})
    assert r["neumann"]["max_error"] < 1e-11


def test_non_converging_window_stops_with_case_window_and_iteration(tmp_path):
    with pytest.raises(NotConverging, match=r"case partitioned-heat: .*fixed, window 1 .*not converged after 3"
                                            r" iterations"):
        run_inprocess("partitioned-heat", tmp_path, both(**{"coupling.acceleration": "fixed",
                                                             "coupling.max_iterations": 3}))


def test_mismatched_participants_are_config_errors(tmp_path):
    with pytest.raises(ConfigError, match=r"coupling.acceleration: '(aitken|iqn-ils)' differs"):
        run_inprocess("partitioned-heat", tmp_path, ['domains.dirichlet.params.coupling.acceleration="aitken"'])
    with pytest.raises(ConfigError, match="dt must equal run.dt_comm"):
        run_inprocess("partitioned-heat", tmp_path, both(**{"time.dt": 0.05}))


@pytest.mark.mpi
def test_partitioned_heat_through_the_launcher(tmp_path):
    from couplet.run.launch import run_case

    summary = run_case("partitioned-heat", out=tmp_path, quiet=True)
    assert summary["status"] == "ok", summary.get("error")
    assert all(c["pass"] for c in summary["checks"].values())
    assert summary["metrics"]["max_error"] < 1e-11


def test_the_dirichlet_neumann_heat_flux_balances_to_round_off_and_matches_the_exact_flux(tmp_path):
    """Heat out of the Dirichlet side per window: -dt int kappa du/dx dy = -0.1 * 2 * 1 (u = 1 + x^2 + ...);
    the Neumann side takes it in through its own boundary mass matrix."""
    import json

    from couplet.run.audit import interface_audits
    from couplet.solvers.common.rundir import RunDir

    heat(tmp_path)
    book = json.loads((tmp_path / "dirichlet" / "audit.json").read_text())["gamma"]["heat"]
    assert book["out"] == pytest.approx([-0.2] * 10, abs=1e-12)
    audits, metrics, problems = interface_audits(load_case("partitioned-heat"), RunDir(tmp_path))
    assert problems == [] and audits["gamma"]["heat"]["intervals"] == 10
    assert audits["gamma"]["heat"]["max_imbalance"] < 1e-15
