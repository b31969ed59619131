"""The DPD cases at full size through the launcher, checked against their [metrics] (opt-in: --runslow).

dpd-equilibrium also runs at dt = 0.01 (LAMMPS: kT = 1.008, p = 23.71) and with Shardlow at
dt = 0.01 (small-dt literature pressure 23.64), and on 2 ranks.
"""
import pytest
from case_runs import run_checked as checked

pytestmark = [pytest.mark.mpi, pytest.mark.slow]


@pytest.mark.parametrize("name", ["dpd-equilibrium", "dpd-poiseuille-periodic", "dpd-couette-walls", "dpd-correlations"])
def test_case_meets_its_metrics(tmp_path, name):
    checked(tmp_path, name)


def test_equilibrium_two_ranks(tmp_path):
    checked(tmp_path, "dpd-equilibrium", "domains.dpd.ranks=2")


def test_equilibrium_small_dt_against_lammps(tmp_path):
    m = checked(tmp_path, "dpd-equilibrium", "domains.dpd.params.dt=0.01", "domains.dpd.params.sample_every=40",
                "metrics.kT.value=1.008", "metrics.pressure.value=23.71")
    assert m["kT_err"] < 0.002 and m["pressure_err"] < 0.01


def test_equilibrium_shardlow_small_dt_literature_pressure(tmp_path):
    checked(tmp_path, "dpd-equilibrium", 'domains.dpd.params.integrator="shardlow"',
            "domains.dpd.params.dt=0.01", "domains.dpd.params.sample_every=40", "run.t_end=100",
            "metrics.kT.value=1.0", "metrics.kT.atol=0.006", "metrics.pressure.value=23.64",
            "metrics.pressure.atol=0.05")


@pytest.mark.parametrize("rate,t_end", [(0.2, 2020.0), (0.1, 4020.0)])
def test_shear_correlations_at_two_rates(tmp_path, rate, t_end):
    """gdot = 0.2 (the case) and 0.1 (origins every 10, so twice the length for the same origins): C_T2 and
    C_L against the sheared theory, kT (README: T2_deviation 0.115 and 0.091, L_deviation 0.102 and 0.102)."""
    m = checked(tmp_path, "dpd-shear-correlations", f"domains.dpd.params.shear_rate={rate}", f"run.t_end={t_end}")
    assert m["shear_origins"] > 390
