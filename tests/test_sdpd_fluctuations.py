"""The SDPD fluctuation case (cases/sdpd-correlations): reduced size in-process, full size opt-in."""
import h5py
import pytest
from case_runs import run_checked

from couplet.interface.errors import ConfigError
from couplet.run.case import load_case
from couplet.run.twin import run_inprocess
from couplet.solvers.sph.modes import reference


def test_sdpd_correlations_case_small(tmp_path):
    """500 particles, t = 20..140 (4800 steps): nu, c_T, Gamma_T, zeta and the equal-time variance from the
    Fourier modes of the SDPD fluid, against its inputs (nu = 1, c_T = sqrt(c^2 + kT/m) = 4.005, zeta = 0).

    TOLERANCES (this size): the statistical errors here are about 9 % (nu at k1), 7 % (nu at k2), 2.5 % (c_T),
    0.05 (variance), 0.35 (zeta); the full case's offsets (README) plus 3 errors."""
    m = run_inprocess("sdpd-correlations", tmp_path, ["run.t_end=140", "domains.sph.params.modes_blocks=10"])["sph"]
    ref = reference(load_case("sdpd-correlations").domains["sph"].params.problem, 0.125)
    assert m["c_T_input"] == pytest.approx(ref["c_T"]) and m["nu_input"] == 1.0
    assert m["nu_fit"] == pytest.approx(NU_K1, rel=0.3) and m["nu_k2"] == pytest.approx(NU_K2, rel=0.2)
    assert m["nu_fit_err"] < 0.15 and m["nu_k2_err"] < 0.1
    assert m["c_T_fit"] == pytest.approx(C_K1, rel=0.08) and m["c_T_k2"] == pytest.approx(C_K2, rel=0.06)
    assert abs(m["zeta_fit"]) < 1.2 and m["zeta_fit_err"] < 0.5
    assert abs(m["variance_error"]) < 0.18 and m["variance_error_err"] < 0.08
    assert m["temperature_rel_error"] < 0.02 and m["modes_share"] < 0.1
    with h5py.File(tmp_path / "sph" / "modes.h5") as f:
        assert f["series"].shape == (1200, 2, 4) and f["k1/T_acf"][0] == pytest.approx(1.0)
        assert f["k1"].attrs["nu"] == m["nu_fit"] and f["k1"].attrs["zeta"] == m["zeta_fit"]
    assert (tmp_path / "sph" / "modes.png").stat().st_size > 10000


# the full case's values (README.md): the reduced run is checked against them
NU_K1, NU_K2, C_K1, C_K2 = 1.14, 1.01, 4.12, 4.14


def test_modes_need_a_periodic_3d_sdpd_box():
    with pytest.raises(ConfigError, match="modes_every"):
        load_case("sph-couette-transient-single", ["domains.sph.params.modes_every=5"])
    with pytest.raises(ConfigError, match="modes_every"):
        load_case("sdpd-correlations", ["problem.kT=0.0"])
    with pytest.raises(ConfigError, match="modes_k"):
        load_case("sdpd-correlations", ["domains.sph.params.modes_k=[[0, 0, 0]]"])


@pytest.mark.slow
def test_sdpd_correlations_full_case_meets_its_metrics(tmp_path):
    run_checked("sdpd-correlations", tmp_path)
