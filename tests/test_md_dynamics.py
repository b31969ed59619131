"""MD dynamics in process (one rank): NVE energy conservation, thermostats, the cells/Verlet twin of
the rank-independence test, energy and pressure on a small box, configuration, observables."""
import numpy as np
import pytest

from couplet.solvers.common.params import Where, parse
from couplet.interface.errors import ConfigError
from couplet.solvers.md.config import Params
from couplet.solvers.md.initial import fcc_lattice, random_walk_chains
from couplet.solvers.md.integrate import langevin_key, normals_array
from couplet.solvers.md.observables import chain_conformations, drift_per_1000, unwrap_chains
from couplet.solvers.md.simulation import Simulation

# Thol et al. 2015 (cut and shifted at 2.5, rho = 0.75, T = 1), as in Allen & Tildesley's examples
E_REF, P_REF = -2.9286, 0.9897


def lj(**kw):
    base = dict(box=(8.0, 8.0, 8.0), rho=0.75, T=1.0, dt=0.005, thermostat="langevin")
    base.update(kw)
    return Params(**base)


def series(sim, steps, kind, dt, every=10):
    out = {"kT": [], "pressure": [], "etot": [], "pe": [], "t": []}

    def on(s):
        if s.step % every == 0:
            for k, v in s.sample(kind).items():
                out[k].append(v)
            out["t"].append(s.t)

    sim.integrate(steps, kind, dt, on)
    return {k: np.asarray(v) for k, v in out.items()}


@pytest.fixture(scope="module")
def equilibrated():
    """An LJ fluid (384 particles) equilibrated with Langevin for 5 tau."""
    sim = Simulation(lj(), seed=5)
    sim.integrate(1000, "langevin", 0.005)
    return sim


def copy_state(sim, params):
    new = Simulation(params, seed=5)
    got = sim.md.gather("x", "v")
    new.md.set_particles(got["x"], got["v"], got["id"])
    new.set_potential()
    return new


def test_nve_energy_drift_is_bounded_and_fluctuation_scales_as_dt_squared(equilibrated):
    fluct = {}
    for dt in (0.005, 0.0025):
        sim = copy_state(equilibrated, lj(dt=dt))
        s = series(sim, int(round(5.0 / dt)), "none", dt, every=int(round(0.025 / dt)))
        fluct[dt] = np.std(s["etot"])
        if dt == 0.005:
            drift = drift_per_1000(s["t"], s["etot"], dt)
            assert drift < 5e-4, f"NVE drift {drift:.2e} per particle per 1000 steps at dt = 0.005"
            assert np.ptp(s["etot"]) < 2e-3
            assert np.std(s["kT"]) > 0.01           # it is a dynamic state, not frozen
    assert fluct[0.005] / fluct[0.0025] > 2.5      # shadow-energy fluctuation ~ dt^2 (4 ideally)


def test_dpd_thermostat_conserves_momentum_and_holds_temperature(equilibrated):
    sim = copy_state(equilibrated, lj(thermostat="dpd", T=1.4, gamma=2.0))
    p = sim.md.p
    p0 = p.v[: p.n].sum(0)            # Langevin left some total momentum: the DPD thermostat keeps it
    assert np.abs(p0).max() > 1e-3
    s = series(sim, 2000, "dpd", 0.005)
    p = sim.md.p
    assert np.abs(p.v[: p.n].sum(0) - p0).max() < 1e-10 * p.n
    assert np.mean(s["kT"][100:]) == pytest.approx(1.4, rel=0.03)


def test_langevin_holds_temperature_and_noise_is_standard_normal(equilibrated):
    sim = copy_state(equilibrated, lj(T=0.8, gamma=2.0))
    s = series(sim, 2000, "langevin", 0.005)
    assert np.mean(s["kT"][100:]) == pytest.approx(0.8, rel=0.03)
    g = normals_array(langevin_key(3, 17), np.arange(100_000))
    assert np.abs(g.mean(0)).max() < 0.02 and np.abs(g.var(0) - 1).max() < 0.02
    assert np.abs(np.mean(g ** 4, 0) - 3).max() < 0.1                       # Gaussian, not uniform
    assert abs(np.mean(g * normals_array(langevin_key(3, 18), np.arange(100_000)))) < 0.01   # fresh per step


@pytest.mark.parametrize("chains", [0, 10])
def test_cell_and_verlet_search_give_the_same_trajectory(chains):
    """The in-process twin of the 1-vs-2-rank test: the two pair searches, DPD thermostat on."""
    kw = dict(thermostat="dpd", gamma=1.5)
    if chains:
        kw.update(potential="wca", rho=0.85, chain_length=chains, pushoff_steps=200, dt=0.005)
    out = []
    for skin in (0.0, 0.3):
        sim = Simulation(lj(skin=skin, **kw), seed=9)
        sim.pushoff()
        sim.integrate(300, "dpd", sim.p.dt)
        assert sim.md.mode == ("verlet" if skin else "cells")
        out.append(sim.md.gather("x", "v"))
    np.testing.assert_array_equal(out[0]["id"], out[1]["id"])
    d = out[0]["x"] - out[1]["x"]           # the Verlet search folds positions only at list builds
    box = np.asarray(sim.box)
    assert np.abs(d - box * np.round(d / box)).max() < 1e-8
    np.testing.assert_allclose(out[0]["v"], out[1]["v"], atol=1e-7)


def test_energy_and_pressure_on_a_small_box(equilibrated):
    """384 particles for 20 tau: the reference within the statistical error of so short a run."""
    sim = copy_state(equilibrated, lj())
    s = series(sim, 4000, "langevin", 0.005)
    assert np.mean(s["kT"]) == pytest.approx(1.0, abs=0.02)
    assert np.mean(s["etot"]) == pytest.approx(E_REF, rel=0.03)
    assert np.mean(s["pressure"]) == pytest.approx(P_REF, rel=0.12)


def test_params_are_validated_with_the_key_named():
    where = Where("case.toml", "domains.md.params")
    with pytest.raises(ConfigError, match=r"domains.md.params.rc: wca is cut at 2\^\(1/6\)"):
        parse(Params, {"potential": "wca", "rc": 2.5}, where)
    with pytest.raises(ConfigError, match=r"params.thermostat: expected one of .*did you mean 'langevin'"):
        parse(Params, {"thermostat": "langevn"}, where)
    with pytest.raises(ConfigError, match=r"params.box: every side must be at least 5"):
        parse(Params, {"box": [4.0, 10.0, 10.0]}, where)
    with pytest.raises(ConfigError, match=r"params.shift: wca is always shifted"):
        parse(Params, {"potential": "wca", "shift": False}, where)
    assert parse(Params, {"potential": "wca", "chain_length": 10, "box": [5.0, 5, 5]}, where).reach == 1.5


def test_fcc_lattice_and_random_walk_chains():
    box = np.array([6.0, 7.0, 8.0])
    x = fcc_lattice(box, 252)
    assert len(x) == 252 and np.all((x >= 0) & (x < box))
    d = x[:, None] - x[None]
    d = np.linalg.norm(d - box * np.round(d / box), axis=-1)[np.triu_indices(252, 1)]
    assert d.min() > 0.85 * (4 / 0.75) ** (1 / 3) / np.sqrt(2)     # near the fcc spacing, periodic images too
    xc, dmin = random_walk_chains(30, 8, box, np.random.default_rng(1), bond=0.97, d_min=0.8)
    b = np.linalg.norm(np.diff(xc.reshape(30, 8, 3), axis=1), axis=-1)
    np.testing.assert_allclose(b, 0.97, rtol=1e-12)
    assert dmin > 0.5


def test_chain_observables_follow_bonds_through_the_periodic_box():
    box = np.array([5.0, 5.0, 5.0])
    chain = np.c_[np.arange(8) * 0.9 + 1.0, np.full(8, 2.0), np.full(8, 3.0)]   # straight, 7 bonds of 0.9
    wrapped = chain - box * np.floor(chain / box)
    assert wrapped[:, 0].max() < 5.0 and chain[:, 0].max() > 5.0
    u = unwrap_chains(wrapped, 1, 8, box)
    np.testing.assert_allclose(u[0], chain, atol=1e-12)
    c = chain_conformations(u)
    assert c["ree2"][0] == pytest.approx((7 * 0.9) ** 2)
    assert c["rg2"][0] == pytest.approx(0.81 * (8 ** 2 - 1) / 12)   # a rod of 8 equally spaced beads
    np.testing.assert_allclose(c["bonds"], 0.9)
