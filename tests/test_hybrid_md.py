"""The hybrid MD + FDM coupling: the LJ boundary pressure force, the measured viscosity, the Couette case."""

import numpy as np
import pytest
from case_runs import assert_reduced_hybrid, couplet_run

from couplet.interface.errors import ConfigError
from couplet.run.case import load_case
from couplet.solvers.md.hybrid import lj_truncation_force
from couplet.solvers.md.viscosity import bulk_rdf, reverse_poiseuille
from couplet.solvers.particles.boundaries import boundary_pressure_force, virial_excess_pressure

RHO, T = 0.81, 1.1          # Nie, Chen, E & Robbins, J. Fluid Mech. 500, 55 (2004)


def test_lj_boundary_pressure_force_integrates_to_the_excess_pressure():
    """int_0^rc n F_w(h) dh = p - n kT with the g(r) of a short periodic LJ run (rho 0.81, T 1.1, DPD
    thermostat): within 3 % of the same run's virial pressure less n kT (the rest: g(r) binned at
    0.01 sigma across the steep LJ core), within 0.5 % of the virial integral of the same g; F_w is
    repulsive next to the line and attractive further off (the LJ tail)."""
    r, g, p, kT = bulk_rdf(RHO, T, t_equil=5.0, t_run=5.0)
    r = np.concatenate([[0.0], r, [2.5]])
    g = np.concatenate([[0.0], g, [g[-1]]])
    fr = lj_truncation_force(r, 2.5)
    h = np.linspace(0.0, 2.5, 501)
    fw = boundary_pressure_force(h, r, g, RHO, fr)
    integral = np.trapezoid(RHO * fw, h)
    assert kT == pytest.approx(T, rel=0.05)
    assert integral == pytest.approx(p - RHO * kT, rel=0.03)
    assert integral == pytest.approx(virial_excess_pressure(r, g, RHO, fr), rel=5e-3)
    assert fw[0] > 0 and fw.min() < 0


@pytest.mark.slow
@pytest.mark.timeout(3600)
def test_lj_viscosity_near_nie_et_al():
    """Reverse Poiseuille with a weak DPD thermostat (gamma 0.1, whose own viscosity is about 0.03):
    eta within 10 % of the 2.14 Nie et al. used for LJ at rho 0.81, T 1.1 (a reference value; the
    hybrid case uses this project's measurement with its thermostat, gamma 1: README)."""
    eta, err, _, _ = reverse_poiseuille(RHO, T, gamma=0.1, t_run=200.0, seed=3)
    assert err < 0.1 * eta
    assert eta == pytest.approx(2.14, rel=0.10)


REDUCED = ["domains.md.params.box=[8.0, 9.0, 8.0]", "domains.fdm.params.channel.y0=3.0",
           "domains.fdm.params.channel.L=10.0", "domains.fdm.params.channel.ny=40", "run.t_end=57.6",
           "domains.fdm.params.channel.windows=3"]


def _run(tmp_path, *overrides):
    return couplet_run("hybrid-couette-md-fdm", tmp_path, *REDUCED, *overrides)["metrics"]


def test_hybrid_couette_md_reduced(tmp_path):
    """L_p = 6, H = 13, 8 x 8 area (311 LJ atoms), t nu/H^2 = 0.95, least constraint: mean error within
    10 % of U = 2 at each time (one realisation: the cell means' noise is about 0.03-0.05 of U),
    density near the line flat to 5 %, no atom gained or lost; the MD's steady cells within 5 %."""
    m = _run(tmp_path, "coupling.constraint=least_constraint")
    assert_reduced_hybrid(m, tmp_path)


@pytest.mark.slow
@pytest.mark.timeout(3600)
@pytest.mark.parametrize("method", ["flux", "least_constraint", "maxwell_buffer", "relaxation"])
def test_hybrid_couette_md_full(tmp_path, method):
    """Full size (H = 28, 810 atoms, t nu/H^2 = 1): the case's own checks."""
    m = couplet_run("hybrid-couette-md-fdm", tmp_path, f"coupling.constraint={method}", timeout=3600)["metrics"]
    assert m["max_mean_error"] < 0.05 and m["density_flatness"] < 0.05 and m["mass_mismatch"] == 0


def test_md_hybrid_refusals_at_check():
    """At load (`couplet check`): a region thinner than rc + layer, a wall thinner than the reach, a
    thermostat other than DPD, a relaxation time longer than dt_comm, a step beyond the stable one; the case itself loads."""
    load_case("hybrid-couette-md-fdm")
    for override, message in (("domains.md.params.box=[10.0, 6.0, 10.0]", "rc \\+ coupling.layer"),
                              ("domains.md.params.wall_thickness=2.0", "pair reach"),
                              ("domains.md.params.thermostat=langevin", "DPD thermostat"),
                              ("coupling.eps=0.002", "relaxation time"),
                              ("domains.md.params.dt=0.03", "stable to dt = 0.015")):
        with pytest.raises(ConfigError, match=message):
            load_case("hybrid-couette-md-fdm", [override])
