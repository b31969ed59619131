"""The adress-tetrahedral-liquid case through the launcher at a tiny size (real mpiexec, one rank),
its parameter checks, and the thermodynamic-force update. Full-size runs: the case itself."""
import numpy as np
import pytest

from couplet.interface.errors import ConfigError
from couplet.run.case import load_case
from couplet.run.launch import run_case
from couplet.solvers.adress.config import Params
from couplet.solvers.adress.thermoforce import ThermoForce

CONTRACT = ("density_deviation", "kT_deviation")
TINY = ["run.t_equil=2.0", "run.t_end=4.0", "domains.adress.params.box=[20.0, 10.0, 10.0]",
        "domains.adress.params.d_at=3.0", "domains.adress.params.d_hy=3.0", "domains.adress.params.gamma=2.0",
        'domains.adress.params.tf_table=""']     # the shipped table is for d_at = d_hy = 5


@pytest.mark.mpi
def test_hadress_nve_tiny(tmp_path):
    s = run_case("adress-tetrahedral-liquid", out=tmp_path, quiet=True, overrides=TINY)
    assert s["status"] == "ok", s["error"]
    m = s["metrics"]
    assert set(CONTRACT) <= set(m)
    assert m["n_molecules"] == 200 and m["steps"] == 1000
    assert m["energy_drift"] < 1e-3                 # NVE: the H-AdResS Hamiltonian is conserved
    assert m["kT"] == pytest.approx(1.0, rel=0.1)
    assert 0 < m["atom_fraction"] < 1               # the CG region does no atomistic work
    prof = np.loadtxt(tmp_path / "adress" / "profiles.txt")
    assert prof.shape == (10, 5)
    assert 0 < m["density_err"] < 0.5
    assert m["density_deviation"] == pytest.approx(np.abs(prof[:, 2] - 1).max())
    assert (tmp_path / "adress" / "profiles.png").is_file()


@pytest.mark.mpi
def test_force_adress_langevin_with_thermoforce_tiny(tmp_path):
    s = run_case("adress-tetrahedral-liquid", out=tmp_path, quiet=True, overrides=TINY + [
        'domains.adress.params.form="product"', 'domains.adress.params.thermostat="langevin"',
        "domains.adress.params.tf_iterations=1", "domains.adress.params.tf_time=1.0"])
    assert s["status"] == "ok", s["error"]
    m = s["metrics"]
    assert m["tf_iterations"] == 1 and m["energy_drift"] != m["energy_drift"]    # NaN: not NVE
    assert m["kT"] == pytest.approx(1.0, rel=0.05)
    tf = np.loadtxt(tmp_path / "adress" / "thermoforce.txt")
    outside = (tf[:, 0] < 3.0 - 2.0 + 1e-9) | (tf[:, 0] > 6.0 + 2.0 - 1e-9)   # [d_at - tf_pad, d_at + d_hy + tf_pad]
    assert np.all(tf[outside, 1] == 0.0) and np.abs(tf[~outside, 1]).max() > 0


def test_case_files_checked_at_load():
    """The shipped tables load with the case; a table for another geometry, or a missing one, is a ConfigError."""
    case = load_case("adress-tetrahedral-liquid")
    assert case.domains["adress"].params.cg_table == "cg_table.txt"
    with pytest.raises(ConfigError, match="tf_table.*another d_at"):
        load_case("adress-tetrahedral-liquid", ["domains.adress.params.d_at=3.0"])
    with pytest.raises(ConfigError, match="cg_table = 'missing.txt'"):
        load_case("adress-tetrahedral-liquid", ['domains.adress.params.cg_table="missing.txt"'])


def test_params_checked():
    with pytest.raises(ValueError, match="d_hy"):
        Params(box=(20.0, 8.0, 8.0), d_at=5.0, d_hy=5.0)       # no CG region left
    with pytest.raises(ValueError, match="d_hy"):
        Params(d_hy=0.0)
    with pytest.raises(ValueError, match="box"):
        Params(box=(30.0, 5.0, 10.0))                          # thinner than 3 CG cut-offs
    with pytest.raises(ValueError, match="thermostat"):
        Params(form="product", thermostat="none")              # force AdResS has no Hamiltonian
    with pytest.raises(ValueError, match="fec"):
        Params(form="product", thermostat="langevin", fec=True)
    assert Params().n_molecules == 300


def test_thermoforce_update_and_potential(tmp_path):
    tf = ThermoForce(15.0, 4.0, 11.0)
    s = np.linspace(0.25, 14.75, 30)
    tf.update((s, 0.1 + 0.01 * s), prefactor=2.0, smooth=0.0)     # linear profile: grad rho = 0.01
    tf.save(tmp_path / "tf.txt", "test")
    back = ThermoForce.load(tmp_path / "tf.txt", 4.0, 11.0)
    np.testing.assert_allclose(back.f, tf.f)
    np.testing.assert_allclose(back.phi, tf.phi, atol=1e-7)
    with pytest.raises(ValueError, match="another d_at"):
        ThermoForce.load(tmp_path / "tf.txt", 5.0, 11.0)             # F_th nonzero where it may not act
    tapered = ThermoForce(15.0, 4.0, 11.0, taper=1.0)
    tapered.update((s, 0.1 + 0.01 * s), prefactor=2.0, smooth=0.0)
    assert tapered.f[tapered.s == 4.0] == 0.0 and tapered.f[tapered.s == 11.0] == 0.0   # continuous ends
    np.testing.assert_allclose(tapered.f[(tapered.s >= 5.0) & (tapered.s <= 10.0)], -0.02)
    inside = tf.mask
    np.testing.assert_allclose(tf.f[inside], -0.02)
    assert np.all(tf.f[~inside] == 0.0)
    f, phi = tf.forces(np.array([-6.0, 6.0, 13.0]))
    np.testing.assert_allclose(f, [0.02, -0.02, 0.0])          # along x, pointing by the sign of x - xc
    h = 1e-4                                                   # F = -dPhi/ds inside (trapezoid, linear interp)
    _, pp = tf.forces(np.array([6.0 + h]))
    _, pm = tf.forces(np.array([6.0 - h]))
    assert -(pp[0] - pm[0]) / (2 * h) == pytest.approx(-0.02, rel=1e-6)


@pytest.mark.mpi
@pytest.mark.slow
@pytest.mark.parametrize("form, thermostat, table", [("symmetric", "none", "thermoforce-hadress.txt"),
                                                     ("product", "langevin", "thermoforce-force-adress.txt"),
                                                     ("symmetric", "none", "")])
def test_full_size(tmp_path, form, thermostat, table):
    """The case at full size (a few minutes each on one core) with the shipped thermodynamic forces:
    max |rho - rho0| / rho0 < 4 % in bins of width 2 (the issue's target; this run's per-bin noise is
    about 1 %), the temperature profile within 5 %, the NVE Hamiltonian conserved. Without a
    thermodynamic force (plain H-AdResS) the atomistic slab is depleted by more than 5 % with the
    IBI CG potential (measured -10 %; the sign is that of <V_MD - V_CG> > 0 in the ramps)."""
    s = run_case("adress-tetrahedral-liquid", out=tmp_path, quiet=True, overrides=[
        f'domains.adress.params.form="{form}"', f'domains.adress.params.thermostat="{thermostat}"',
        f'domains.adress.params.tf_table="{table}"'])
    assert s["status"] == "ok", s["error"]
    m = s["metrics"]
    assert m["kT"] == pytest.approx(1.0, rel=0.03)
    assert m["kT_deviation"] < 0.05
    if thermostat == "none":
        assert m["energy_drift"] < 2e-3
    if table:
        assert m["density_deviation"] < 0.04
    else:
        assert m["at_density_excess"] < -0.05 and m["density_deviation"] > 0.10
