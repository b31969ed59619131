"""SPH through the launcher with real mpiexec: a two-rank fine program coupled to a one-rank coarse one
gives the one-rank results (rank independence of the SPH passes, the ghost densities, the coupling)."""
import pytest

from couplet.run.launch import run_case
from couplet.run.twin import run_inprocess

pytestmark = pytest.mark.mpi

SHORT = ["run.t_end=0.0025", "problem.times=[0.0025]", "domains.fine.params.snapshots=0",
         "domains.coarse.params.snapshots=0"]


def test_two_rank_fine_domain_matches_one_rank(tmp_path):
    ref = run_inprocess("sph-couette-transient", tmp_path / "twin", SHORT)
    summary = run_case("sph-couette-transient", out=tmp_path / "mpi", overrides=SHORT + ["domains.fine.ranks=2"],
                       quiet=True)
    assert summary["status"] == "ok", summary["error"]
    m = summary["metrics"]
    assert m["l2_error_fine_t1"] == pytest.approx(ref["fine"]["l2_error_fine_t1"], rel=1e-6)
    assert m["l2_error_coarse_t1"] == pytest.approx(ref["coarse"]["l2_error_coarse_t1"], rel=1e-6)
    assert m["n_fluid_fine"] == ref["fine"]["n_fluid_fine"] and m["count_mismatch"] == 0
    assert summary["domains"]["fine"]["ranks"] == 2
