"""The adress-tetrahedral-liquid case through the launcher at a tiny size (real mpiexec, one rank),
its parameter checks, and the thermodynamic-force update. Full-size runs: the case itself."""
import numpy as np
import pytest

from couplet.run.launch import run_case
from couplet.solvers.adress.config import Params
from couplet.solvers.adress.thermoforce import ThermoForce

CONTRACT = ("density_deviation", "kT_deviation")
TINY = ["run.t_equil=2.0", "run.t_end=4.0", "domains.adress.params.box=[20.0, 10.0, 10.0]",
        "domains.adress.params.d_at=3.0", "domains.adress.params.d_hy=3.0", "domains.adress.params.gamma=2.0"]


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
    outside = (tf[:, 0] < 3.0 - 1.0 - 1e-9) | (tf[:, 0] > 7.0 + 1.0 + 1e-9)
    assert np.all(tf[outside, 1] == 0.0) and np.abs(tf[~outside, 1]).max() > 0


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


def test_thermoforce_update_and_potential():
    tf = ThermoForce(15.0, 4.0, 11.0)
    s = np.linspace(0.25, 14.75, 30)
    tf.update((s, 0.1 + 0.01 * s), prefactor=2.0, smooth=0.0)     # linear profile: grad rho = 0.01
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
@pytest.mark.parametrize("form, thermostat", [("symmetric", "none"), ("product", "langevin")])
def test_full_size(tmp_path, form, thermostat):
    """The case at full size (about 2 min each on one core): the temperature profile within 5 %
    (Langevin, and NVE after the Langevin start) and the density within 10 % in every bin of width 2
    (this short run's bin noise is a few %); the NVE Hamiltonian conserved."""
    s = run_case("adress-tetrahedral-liquid", out=tmp_path, quiet=True, overrides=[
        f'domains.adress.params.form="{form}"', f'domains.adress.params.thermostat="{thermostat}"'])
    assert s["status"] == "ok", s["error"]
    m = s["metrics"]
    assert m["kT"] == pytest.approx(1.0, rel=0.02)
    assert m["kT_deviation"] < 0.05 and m["density_deviation"] < 0.10
    if thermostat == "none":
        assert m["energy_drift"] < 2e-3
