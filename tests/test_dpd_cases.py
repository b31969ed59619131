"""The DPD cases at a tiny size, in-process (the full cases run in tests/mpi/test_dpd_cases_full.py)."""
import h5py
import numpy as np
import pytest

from couplet.run.case import load_case
from couplet.solvers.dpd.solver import run_dpd


def run_small(name, tmp_path, *overrides):
    case = load_case(name, ["domains.dpd.params.plots=true", *overrides])
    return run_dpd(case.domains["dpd"].params, case.run, out=tmp_path)


def test_equilibrium_case_small(tmp_path):
    """648 particles, t = 24: kT and p against LAMMPS at dt = 0.04 (1.028, 23.84); g(r) written and plotted."""
    m = run_small("dpd-equilibrium", tmp_path, "run.t_end=24", "run.t_equil=2",
                  "domains.dpd.params.box=[6.0, 6.0, 6.0]", "domains.dpd.params.rdf_samples=3")
    assert m["kT"] == pytest.approx(1.028, abs=max(0.015, 4 * m["kT_err"]))
    assert m["pressure"] == pytest.approx(23.84, abs=max(0.2, 4 * m["pressure_err"]))
    assert m["momentum_max"] < 1e-12
    with h5py.File(tmp_path / "fields.h5") as f:
        r, g = f["rdf/r"][()], f["rdf/g"][()]
    peak = r[np.argmax(g)]
    assert 0.7 < peak < 1.0 and 1.05 < g.max() < 1.4      # soft DPD fluid: one weak first shell
    assert np.all(g[r < 0.1] < 0.5) and abs(g[r > 2.0].mean() - 1.0) < 0.05
    for png in ("rdf.png", "thermo.png", "profiles.png"):
        assert (tmp_path / png).stat().st_size > 1000
    assert "step,kT,pressure" in (tmp_path / "thermo.csv").read_text().splitlines()[0]


def test_poiseuille_case_small(tmp_path):
    """Reverse Poiseuille in a 6 x 12 x 6 box: the viscosity of the standard fluid (about 0.85-0.9)."""
    m = run_small("dpd-poiseuille-periodic", tmp_path, "run.t_end=60", "run.t_equil=6",
                  "domains.dpd.params.box=[6.0, 12.0, 6.0]", "domains.dpd.params.body_force=0.05",
                  "domains.dpd.params.profile_bins=24")
    assert 0.78 < m["viscosity"] < 0.98 and m["viscosity_err"] < 0.05
    with h5py.File(tmp_path / "fields.h5") as f:
        y, u = f["profiles/y"][()], f["profiles/vx"][()]
    assert u[y < 6].mean() > 0.3 and u[y > 6].mean() < -0.3     # the two opposite parabolas


def test_couette_case_small(tmp_path):
    """Walls at -1 and +1 with a channel of 6: linear profile, no slip, flat density after adaptation."""
    m = run_small("dpd-couette-walls", tmp_path, "run.t_end=90", "run.t_equil=50",
                  "domains.dpd.params.box=[6.0, 8.0, 6.0]", "domains.dpd.params.profile_bins=12")
    # tiny channel, short run: looser than the full case (2 %, 3 %, 3 %); seeds 1-3 give <= 0.026, 0.037, 0.028
    assert m["density_flatness"] < 0.035
    assert m["couette_deviation"] < 0.05 and m["slip"] < 0.05
    assert m["wall_force_iterations"] >= 5


def test_walls_without_adaptive_force_leave_a_density_peak(tmp_path):
    """The reference the adaptive force is measured against: frozen walls alone are not flat."""
    m = run_small("dpd-couette-walls", tmp_path, "run.t_end=20", "run.t_equil=4",
                  "domains.dpd.params.box=[6.0, 8.0, 6.0]", 'domains.dpd.params.wall_force="none"',
                  "domains.dpd.params.profile_bins=12", "domains.dpd.params.plots=false")
    assert m["wall_slab_flatness"] > 0.1


def test_correlations_case_small(tmp_path):
    """480 particles (10 x 4 x 4), t = 10..250: nu, c_T, the equal-time variance from the Fourier modes.

    The full case (t = 8000) finds nu 9 % below the reverse-Poiseuille 0.292, c_T 1.3 % above the directly
    measured sqrt(dp/drho) = 4.013 and the variance 1.8 % high (dt = 0.04). At this size the statistical
    errors are about 19 % (nu at k1), 9 % (nu at k2), 0.8 % (c_T), 6 % (variance): the tolerances are
    those offsets plus 3 errors."""
    m = run_small("dpd-correlations", tmp_path, "run.t_end=250", "run.t_equil=10", "domains.dpd.params.blocks=10",
                  "domains.dpd.params.box=[10.0, 4.0, 4.0]", "domains.dpd.params.modes_k=[[1, 0, 0], [2, 0, 0]]")
    assert m["nu_fit"] == pytest.approx(0.292 * 0.91, rel=0.6) and m["nu_k2"] == pytest.approx(0.292 * 0.91, rel=0.3)
    assert m["nu_fit_err"] < 0.1 and m["nu_k2_err"] < 0.05
    assert m["c_T_fit"] == pytest.approx(4.013 * 1.013, rel=0.025) and m["c_T_k2"] == pytest.approx(4.013, rel=0.03)
    assert abs(m["variance_error"] - 0.018) < 0.18 and m["variance_error_err"] < 0.1
    assert m["modes_share"] < 0.2
    with h5py.File(tmp_path / "modes.h5") as f:
        assert f["series"].shape == (1200, 2, 4) and f["k1/T_acf"][0] == pytest.approx(1.0)
        assert f["k1"].attrs["nu"] == m["nu_fit"]
    assert (tmp_path / "modes.png").stat().st_size > 10000


def test_shear_correlations_case_small(tmp_path):
    """10 x 10 x 3 (900 particles), gdot = 0.5 (origins every 2), t = 10..110: the Lees-Edwards ACFs are
    written and follow exp(-nu alpha) to this size's noise (about 0.1 a lag from 50 origins)."""
    m = run_small("dpd-shear-correlations", tmp_path, "run.t_end=110", "run.t_equil=10",
                  "domains.dpd.params.box=[10.0, 10.0, 3.0]", "domains.dpd.params.shear_rate=0.5",
                  "domains.dpd.params.modes_max_lag=8.0", "domains.dpd.params.blocks=5")
    assert m["shear_origins"] == 46 and m["T2_deviation"] < 0.3
    # C_L against the sheared sound theory, within 5 of its block errors (about 0.1 a lag here)
    assert m["L_deviation"] < 5 * max(m[f"L_err_k{q}"] for q in (1, 2, 3)) < 0.8
    with h5py.File(tmp_path / "modes.h5") as f:
        assert f["k1/T2_acf"][0] == pytest.approx(1.0) and f.attrs["shear_rate"] == 0.5
        assert f["k1/L_theory"][0] == pytest.approx(1.0)
    assert (tmp_path / "modes.png").stat().st_size > 10000
