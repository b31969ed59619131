"""Stability guards: every check of particles.health and of the solvers drives its failure here."""
import logging

import numpy as np
import pytest

from couplet.solvers.common.resolved import RunConfig
from couplet.solvers.dpd.config import Params
from couplet.solvers.dpd.solver import run_dpd
from couplet.solvers.particles.health import MAX_CELL_FRACTION, StabilityError, TemperatureBand, check_motion


def _particles(n=50, seed=0):
    g = np.random.default_rng(seed)
    return g.random((n, 3)), g.normal(size=(n, 3)), g.normal(size=(n, 3))


@pytest.mark.parametrize("array", [0, 1, 2])
def test_non_finite_particle_data_stops_the_run(array):
    data = list(_particles())
    data[array][7, 1] = np.nan if array != 2 else np.inf
    with pytest.raises(StabilityError, match="non-finite .* at step 12: .*use dt = 0.01"):
        check_motion(*data, 50, 0.01, 1.0, 12, "use dt = 0.01")


def test_a_step_longer_than_a_fraction_of_a_cell_stops_the_run():
    x, v, f = _particles()
    v[3] = (30.0, 0.0, 0.0)
    dt_ok = 0.99 * MAX_CELL_FRACTION / 30.0
    assert check_motion(x, v, f, 50, dt_ok, 1.0, 5, "fix") == pytest.approx(30.0 * dt_ok)
    with pytest.raises(StabilityError, match="moved 0.6 in one step at step 5"):
        check_motion(x, v, f, 50, 0.02, 1.0, 5, "fix")
    assert check_motion(x, v, f, 3, 0.02, 1.0, 5, "fix") < 0.5      # only rows [0, n) count


def test_temperature_band_warns_once_after_the_relaxation_window():
    band = TemperatureBand(1.0, 0.05, 1e9, window=4)
    assert band.limit == pytest.approx(0.05, abs=1e-4)
    assert all(band.add(2.0, s, "fix") is None for s in range(4))       # the relaxation is not judged
    assert all(band.add(1.04, s, "fix") is None for s in range(4, 8))
    msg = [band.add(1.2, s, "lower dt") for s in range(8, 20)]
    assert sum(m is not None for m in msg) == 1
    warning = next(m for m in msg if m)
    assert "+" in warning and "5% band" in warning and "lower dt" in warning


def test_dpd_time_step_limit_is_the_standard_step_for_the_standard_fluid():
    assert Params().dt_safe == pytest.approx(0.04, rel=0.01)
    assert Params(gamma=9.0).dt_safe == pytest.approx(0.02, rel=0.01)
    assert Params(a=100.0).dt_safe == pytest.approx(0.02, rel=0.01)
    assert Params(a_matrix=[[25.0]], gamma_wall=18.0).dt_safe == pytest.approx(0.01, rel=0.01)


def test_dpd_at_three_times_the_safe_step_stops_naming_dt(tmp_path):
    P = Params(box=(5.0, 5.0, 5.0), dt=0.12, plots=False, rdf_samples=0)
    with pytest.raises(StabilityError, match=r"at step 10.*domains\.dpd\.params\.dt = 0\.12: use at most 0\.04"):
        run_dpd(P, RunConfig(t_end=4.8, t_equil=0.0, seed=1), out=tmp_path)


def test_dpd_running_hot_warns_naming_dt(tmp_path, caplog):
    """dt = 0.08: steps short enough for the cells, but kT 10-15% above the thermostat's."""
    P = Params(box=(6.0, 6.0, 6.0), dt=0.08, plots=False, rdf_samples=0)
    with caplog.at_level(logging.WARNING):
        m = run_dpd(P, RunConfig(t_end=20.0, t_equil=0.0, seed=2), out=tmp_path)
    assert m["kT"] > 1.1
    warned = [r.getMessage() for r in caplog.records if "band" in r.getMessage()]
    assert len(warned) == 1 and "domains.dpd.params.dt = 0.08: use at most 0.04" in warned[0]


def test_dpd_at_the_standard_step_runs_without_a_warning(tmp_path, caplog):
    P = Params(box=(6.0, 6.0, 6.0), plots=False, rdf_samples=0)
    with caplog.at_level(logging.WARNING):
        m = run_dpd(P, RunConfig(t_end=16.0, t_equil=4.0, seed=2), out=tmp_path)
    assert abs(m["kT"] - 1.028) < 0.03
    assert not [r for r in caplog.records if r.levelno >= logging.WARNING]


class _FakeSPH:
    """The parts of an SPH system the health check reads: 10 fluid rows, number density d."""

    def __init__(self, rho_over_rho0, vmax=1.0):
        from types import SimpleNamespace

        n = 10
        v = np.zeros((n, 3))
        v[0, 0] = vmax
        self.p = SimpleNamespace(n=n, v=v)
        self.fluid = SimpleNamespace(c=10.0, rho0=2.0, mass=0.5)
        self.d = np.full(n, 4.0)                     # rho = mass d = rho0
        self.d[3] *= rho_over_rho0
        self.decomp = SimpleNamespace(allmax=float)
        self.t, self.dt, self.step_count = 0.5, 1e-3, 500

    def fluid_rows(self, mode=None):
        return np.arange(self.p.n)


class _Ctx:
    def __init__(self):
        self.warnings = []

    def warn(self, message):
        self.warnings.append(message)


def test_sph_density_guard_warns_then_stops_naming_c():
    from couplet.solvers.sph.solver import DENSITY_STOP, DENSITY_WARN, _check_health

    ctx, warned = _Ctx(), set()
    _check_health(_FakeSPH(1.0 + 0.5 * DENSITY_WARN), ctx, "case: domains.sph", warned)
    assert ctx.warnings == []
    for _ in range(2):       # once per run
        _check_health(_FakeSPH(1.0 + 2 * DENSITY_WARN), ctx, "case: domains.sph", warned)
    assert len(ctx.warnings) == 1 and "6% off rho0 = 2 at step 500" in ctx.warnings[0]
    assert "raise c (now 10) to about 24.5" in ctx.warnings[0]
    with pytest.raises(StabilityError, match=r"30% off rho0.*raise c \(now 10\) to about 54.8"):
        _check_health(_FakeSPH(1.0 - 1.5 * DENSITY_STOP), ctx, "case: domains.sph", warned)


def test_sph_velocity_guard_stops_a_run_past_the_time_step_limit(tmp_path):
    from couplet.run.twin import run_inprocess

    with pytest.raises(StabilityError, match=r"velocities blew up at step \d+ .*reduce dt \(now 0.0004\)"):
        run_inprocess("sph-couette-transient-single", tmp_path,
                      ["domains.sph.params.dt=4e-4", "domains.sph.params.check_dt=false", "run.t_end=0.04",
                       "problem.times=[0.04]"])


def test_summary_carries_the_warnings_and_the_cpu_seconds(tmp_path):
    from couplet.run.launch import run_case

    s = run_case("dpd-equilibrium", out=tmp_path, quiet=True, overrides=[
        "domains.dpd.params.box=[6.0, 6.0, 6.0]", "domains.dpd.params.dt=0.08", "domains.dpd.params.rdf_samples=0",
        "domains.dpd.params.plots=false", "run.t_end=20.0", "run.t_equil=0.0"])
    assert s["status"] == "ok", s["error"]
    assert len(s["warnings"]) == 1 and s["warnings"][0].startswith("dpd: kT = ")
    assert "use at most 0.04" in s["warnings"][0]
    assert 0 < s["domains"]["dpd"]["cpu_s"] == s["cpu_s"]
    # the LAMMPS reference holds for dt = 0.04: not a fail, not a pass; momentum is still judged
    assert s["checks"]["kT"]["pass"] is None and s["checks"]["pressure"]["pass"] is None
    assert s["checks"]["kT"]["note"] == "not applicable to the overridden run (--set domains.dpd.params.dt=0.08)"
    assert s["checks"]["momentum_max"]["pass"] is True


def test_md_step_too_long_for_the_cells_stops_naming_dt(tmp_path):
    from couplet.run.launch import run_case

    s = run_case("lj-fluid", out=tmp_path, quiet=True, overrides=[
        "run.t_end=3.0", "run.t_equil=1.0", "domains.md.params.box=[8.0, 8.0, 8.0]", "domains.md.params.dt=0.03",
        "domains.md.params.drift_steps=20"])
    assert s["status"] == "failed"
    assert "StabilityError: a particle moved" in s["error"]
    assert "domains.md.params.dt = 0.03: use at most 0.005" in s["error"]


def test_explicit_heat_refuses_a_step_above_its_diffusion_limit():
    from couplet.run.case import load_case
    from couplet.interface.errors import ConfigError

    load_case("heat-1d-split", ["domains.left.params.dt=0.0001"])        # below the limit: accepted
    with pytest.raises(ConfigError, match=r"domains\.left\.params\.dt: 0.0002 is above the explicit diffusion"
                                          r" limit dx\^2 / \(2 D\) = 0\.00012207.*use dt <= 9\.76563e-05"):
        load_case("heat-1d-split", ["domains.left.params.dt=0.0002"])


def test_explicit_channel_and_cavity_refuse_a_step_above_their_limits():
    """Checked at validation (the case loader names the file and the key around these messages)."""
    from couplet.solvers.fdm.config import CavityParams, ChannelParams

    ChannelParams(ny=20, L=1.0, nu=1.0, scheme="explicit", dt=1.25e-3)
    with pytest.raises(ValueError, match=r"dt: 0.002 is above the explicit diffusion limit h\^2 / \(2 nu\) = 0.00125"):
        ChannelParams(ny=20, L=1.0, nu=1.0, scheme="explicit", dt=2e-3)
    ChannelParams(ny=20, L=1.0, nu=1.0, scheme="cn", dt=2e-3)          # implicit: any step
    CavityParams(n=32, lid=1.0, dt=0.03)
    with pytest.raises(ValueError, match=r"dt: 0.04 is above the advective CFL limit h / U = 0.03125"):
        CavityParams(n=32, lid=1.0, dt=0.04)
