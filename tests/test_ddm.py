"""Overlapping Schwarz and Robin-Robin on two FEM programs: in-process twins, plus one real mpiexec run."""
import pytest

from couplet.interface.errors import ConfigError
from couplet.interface.algorithms import NotConverging
from couplet.run.twin import run_inprocess


def both(**kw):
    out = []
    for d in ("left", "right"):
        for k, v in kw.items():
            out.append(f"domains.{d}.params.coupling.{k}={v!r}".replace("'", '"'))
    return out


def schwarz(tmp_path, **kw):
    r = run_inprocess("schwarz-poisson-2d", tmp_path, both(**kw))
    assert r["left"]["iterations"] == r["right"]["iterations"]
    return r["left"]["iterations"], max(d["max_diff_vs_single_domain"] for d in r.values())


@pytest.mark.parametrize("method", ["multiplicative", "additive"])
def test_schwarz_matches_single_domain_and_iterations_fall_with_overlap(tmp_path, method):
    its = []
    for overlap in (0.125, 0.25, 0.5):
        n, diff = schwarz(tmp_path, method=method, overlap=overlap)
        assert diff < 1e-8
        its.append(n)
    assert its[0] > its[1] > its[2]
    assert its[0] / its[2] > 2.5            # iterations ~ 1 / overlap


def test_additive_schwarz_needs_more_iterations_than_multiplicative(tmp_path):
    mult, _ = schwarz(tmp_path, method="multiplicative", overlap=0.25)
    add, _ = schwarz(tmp_path, method="additive", overlap=0.25)
    assert 1.5 * mult < add < 2.5 * mult


@pytest.mark.parametrize("method", ["multiplicative", "additive"])
def test_zero_overlap_stops_with_a_message_naming_case_and_iteration(tmp_path, method):
    with pytest.raises(NotConverging, match=r"case schwarz-poisson-2d: domain \w+: .*overlap 0: stagnated: .*"
                                            r"iteration 11.*use coupling.overlap > 0"):
        run_inprocess("schwarz-poisson-2d", tmp_path, both(method=method, overlap=0.0))


def test_schwarz_settings_must_agree_and_fit_the_mesh(tmp_path):
    with pytest.raises(ConfigError, match=r"coupling.overlap: 0.(5|25) differs from domain"):
        run_inprocess("schwarz-poisson-2d", tmp_path, ["domains.left.params.coupling.overlap=0.5"])
    with pytest.raises(ConfigError, match="not on a mesh line"):
        run_inprocess("schwarz-poisson-2d", tmp_path, both(overlap=0.0625))


def test_robin_robin_matches_single_domain_and_depends_on_gamma(tmp_path):
    its = {}
    for g in (3.0, 10.0, 30.0):
        r = run_inprocess("robin-robin-poisson", tmp_path, both(gamma1=g, gamma2=g))
        assert max(d["max_diff_vs_single_domain"] for d in r.values()) < 1e-8
        its[g] = r["left"]["iterations"]
    assert its[10.0] < its[3.0] and its[10.0] < its[30.0]     # an optimal gamma in between
    r = run_inprocess("robin-robin-poisson", tmp_path, both(gamma1=0.0, gamma2=10.0))   # one side Neumann
    assert r["left"]["max_diff_vs_single_domain"] < 1e-8


def test_robin_robin_with_zero_gammas_stops_with_a_message(tmp_path):
    with pytest.raises(NotConverging, match=r"case robin-robin-poisson: .*gamma1 = 0, gamma2 = 0: stagnated"
                                            r".*iteration 11.*gamma1 \+ gamma2 > 0"):
        run_inprocess("robin-robin-poisson", tmp_path, both(gamma1=0.0, gamma2=0.0))


@pytest.mark.mpi
@pytest.mark.parametrize("case", ["schwarz-poisson-2d", "robin-robin-poisson"])
def test_ddm_cases_through_the_launcher(tmp_path, case):
    from couplet.run.launch import run_case

    summary = run_case(case, out=tmp_path, quiet=True)
    assert summary["status"] == "ok", summary.get("error")
    assert all(c["pass"] for c in summary["checks"].values())
    assert summary["metrics"]["max_diff_vs_single_domain"] < 1e-8


@pytest.mark.mpi
def test_diverging_case_through_the_launcher_names_case_and_iterations(tmp_path):
    from couplet.run.launch import run_case

    summary = run_case("robin-robin-poisson", out=tmp_path, quiet=True,
                       overrides=both(gamma1=0.0, gamma2=0.0))
    assert summary["status"] != "ok"
    # the failing domain's log holds the reason (the summary's error quotes it when the failure file won the race
    # against MPI_Abort of the job)
    logs = " ".join(p.read_text() for p in tmp_path.glob("*/log.rank0.txt"))
    assert "case robin-robin-poisson" in logs and "iteration 11" in logs, summary["error"]
    assert "failed" in summary["error"]


@pytest.mark.parametrize("case", ["schwarz-poisson-2d", "robin-robin-poisson"])
def test_split_solution_converges_at_order_2_in_l2_for_p1(tmp_path, case):
    import numpy as np

    errs = []
    for nx in (16, 32, 64):
        ov = [f"domains.{d}.params.mesh.{k}={v}" for d in ("left", "right") for k, v in (("nx", nx), ("ny", nx // 2))]
        r = run_inprocess(case, tmp_path, ov)
        errs.append(np.sqrt(sum(d["l2_error"] ** 2 for d in r.values())))
    assert np.log2(errs[1] / errs[2]) == pytest.approx(2.0, abs=0.1)
