"""The DPD solver in-process: conservation, equation of state, integrators, restart, config errors, cases."""
from pathlib import Path

import h5py
import numpy as np
import pytest

from couplet.run.case import load_case
from couplet.solvers.common.resolved import RunConfig
from couplet.interface.errors import ConfigError
from couplet.solvers.dpd.config import Params
from couplet.solvers.dpd.simulation import DPDSimulation
from couplet.solvers.dpd.solver import run_dpd


def small(**kw):
    base = dict(box=(5.0, 5.0, 5.0), plots=False)
    base.update(kw)
    return Params(**base)


def state(sim):
    got = sim.system.gather("x", "v")
    return got["x"], got["v"]


@pytest.mark.parametrize("integrator", ["vv", "shardlow"])
def test_momentum_is_conserved_to_round_off(integrator):
    sim = DPDSimulation(small(integrator=integrator, species=[0.5, 0.5], a_matrix=[[25, 40], [40, 25]]), seed=3)
    p0 = sim.thermo()["momentum_vec"]
    for _ in range(100):
        sim.step()
    th = sim.thermo()
    assert np.abs(th["momentum_vec"] - p0).max() < 1e-10 * th["n"]
    assert 0.9 < th["kT"] < 1.15


def test_equation_of_state_and_temperature_small_box():
    """vv at dt = 0.04 against LAMMPS (kT = 1.028, p = 23.84), 648 particles, t = 40."""
    m = run_dpd(small(box=(6.0, 6.0, 6.0), rdf_samples=2), RunConfig(t_end=40.0, t_equil=4.0, seed=2),
                out=_tmp("eos"))
    assert m["kT"] == pytest.approx(1.028, abs=max(0.012, 4 * m["kT_err"]))
    assert m["pressure"] == pytest.approx(23.84, abs=max(0.15, 4 * m["pressure_err"]))
    assert 0 < m["kT_err"] < 0.01 and 0 < m["pressure_err"] < 0.1


def test_shardlow_keeps_the_temperature_at_large_dt():
    """Shardlow S1 at dt = 0.04 stays closer to kT = 1 than velocity-Verlet (+2.8 %; S1 measured +1.1 %)."""
    run = RunConfig(t_end=40.0, t_equil=4.0, seed=4)
    ssa = run_dpd(small(box=(6.0, 6.0, 6.0), integrator="shardlow", rdf_samples=0), run, out=_tmp("ssa"))
    vv = run_dpd(small(box=(6.0, 6.0, 6.0), rdf_samples=0), run, out=_tmp("vv"))
    assert abs(ssa["kT"] - 1.0) < max(0.02, 4 * ssa["kT_err"])
    assert ssa["kT"] < vv["kT"] - 0.005
    assert ssa["pressure"] == pytest.approx(23.64, abs=0.2)


def test_groot_warren_lambda_changes_the_temperature():
    """lambda = 0.65 (Groot & Warren's choice) at dt = 0.04 runs the predicted-velocity path."""
    sim = DPDSimulation(small(lambda_=0.65), seed=5)
    assert sim.system.p.separate_vt
    kT = []
    for k in range(300):
        sim.step()
        if k > 50 and k % 5 == 0:
            kT.append(sim.thermo()["kT"])
    assert 0.95 < np.mean(kT) < 1.1


def test_restart_continues_bit_identically(tmp_path):
    run = RunConfig(t_end=1.2, t_equil=0.4, seed=7)
    straight = run_dpd(small(), run, out=tmp_path / "a")
    run_dpd(small(checkpoint_every=0.6), RunConfig(t_end=0.6, t_equil=0.4, seed=7), out=tmp_path / "b")
    ckpt = tmp_path / "b" / "checkpoint.h5"
    resumed = run_dpd(small(restart=str(ckpt)), run, out=tmp_path / "c")
    fa, fc = _final(tmp_path / "a"), _final(tmp_path / "c")
    assert np.array_equal(fa["id"], fc["id"])
    assert np.array_equal(fa["x"], fc["x"]) and np.array_equal(fa["v"], fc["v"])
    for key in ("kT", "pressure", "samples"):
        assert straight[key] == resumed[key]


def test_restart_with_adapting_walls_is_bit_identical(tmp_path):
    """A checkpoint (t = 8) between the adaptive wall force iterations (t = 6, 12)."""
    kw = dict(box=(4.0, 6.0, 4.0), walls=True, wall_velocity=(-0.5, 0.5))
    run = RunConfig(t_end=16.0, t_equil=12.0, seed=3)
    straight = run_dpd(small(**kw), run, out=tmp_path / "a")
    run_dpd(small(checkpoint_every=8.0, **kw), RunConfig(t_end=8.0, t_equil=12.0, seed=3), out=tmp_path / "b")
    resumed = run_dpd(small(restart=str(tmp_path / "b" / "checkpoint.h5"), **kw), run, out=tmp_path / "c")
    fa, fc = _final(tmp_path / "a"), _final(tmp_path / "c")
    assert np.array_equal(fa["x"], fc["x"]) and np.array_equal(fa["v"], fc["v"])
    assert straight["wall_force_iterations"] == resumed["wall_force_iterations"] == 2   # at steps 150, 300
    assert straight["density_flatness"] == resumed["density_flatness"]


def test_final_snapshot_layout(tmp_path):
    run_dpd(small(snapshot_every=0.2), RunConfig(t_end=0.4, seed=1), out=tmp_path)
    with h5py.File(tmp_path / "particles.h5") as f:
        groups = sorted(f)
        assert len(groups) == 2
        last = f[groups[-1]]
        assert last.attrs["step"] == 10 and last.attrs["time"] == pytest.approx(0.4)
        assert last["x"].shape == (375, 3) and last["v"].shape == (375, 3) and last["id"].shape == (375,)
        assert np.array_equal(last["id"][()], np.arange(375))
    import xml.etree.ElementTree as ET

    grids = ET.parse(tmp_path / "particles.xdmf").getroot().findall(".//Grid/Grid")
    assert [g.get("Name") for g in grids] == ["snap_000000005", "snap_000000010"]
    assert grids[-1].find("Time").get("Value") == "0.4"
    assert grids[-1].find("Geometry/DataItem").text == "particles.h5:/snap_000000010/x"
    fields = ET.parse(tmp_path / "fields.xdmf").getroot()
    assert {g.get("Name") for g in fields.findall(".//Grid/Grid")} == {"profiles", "rdf"}
    with h5py.File(tmp_path / "fields.h5") as f:
        assert "density" in f["profiles"] and "g" in f["rdf"]


def test_lees_edwards_shear_gives_a_viscosity():
    sim_params = small(box=(6.0, 6.0, 6.0), shear_rate=0.5, rdf_samples=0)
    m = run_dpd(sim_params, RunConfig(t_end=30.0, t_equil=5.0, seed=2), out=_tmp("le"))
    assert 0.6 < m["viscosity"] < 1.2 and m["viscosity_err"] < 0.2
    assert 1.0 < m["kT"] < 1.08          # viscous heating at this shear rate


# ---------------------------------------------------------------- config errors
@pytest.mark.parametrize("key, value, match", [
    ("gamma", -1.0, "gamma: must be >= 0"),
    ("rc", 0.0, "rc: must be > 0"),
    ("rc", -1.0, "rc: must be > 0"),
    ("box", [1.5, 10.0, 10.0], "box: every side must be at least 2 rc"),
    ("lambda", 1.5, "lambda: must be in"),
    ("integrator", '"leapfrog"', "integrator"),
    ("modes_every", -1, "modes_every: must be >= 0"),
    ("modes_k", "[[0, 0, 0]]", "modes_k: must be non-zero integer triples"),
    ("modes_k", "[[0.5, 0, 0]]", r"modes_k\[0\]\[0\]: expected int"),
])
def test_bad_config_is_a_clear_error(key, value, match):
    with pytest.raises(ConfigError, match=match) as err:
        load_case("dpd-equilibrium", [f"domains.dpd.params.{key}={value}"])
    assert "case.toml" in str(err.value) and f"domains.dpd.params.{key}" in str(err.value)


def test_fourier_modes_need_a_periodic_box():
    with pytest.raises(ConfigError, match="modes_every: Fourier modes need a periodic box"):
        load_case("dpd-couette-walls", ["domains.dpd.params.modes_every=5"])


def test_box_too_small_for_the_rank_grid_is_a_clear_error():
    from couplet.solvers.particles.decomposition import Decomposition

    class FakeComm:        # only size and rank are read before the check
        size, rank = 4, 0

    with pytest.raises(Exception, match="box: .*2 rc"):
        Decomposition(FakeComm(), (3.0, 3.0, 3.0), (True,) * 3, 1.0)


def test_shardlow_on_several_ranks_is_refused():
    class FakeComm:
        size, rank = 2, 0

    with pytest.raises(ConfigError, match="shardlow"):
        DPDSimulation(small(integrator="shardlow"), comm=FakeComm())


# ---------------------------------------------------------------- helpers
_TMP = {}


def _tmp(name):
    import tempfile

    return Path(tempfile.mkdtemp(prefix=f"dpd-{name}-"))


def _final(folder: Path):
    with h5py.File(folder / "particles.h5") as f:
        g = f[sorted(f)[-1]]
        return {k: g[k][()] for k in ("id", "x", "v")}


@pytest.mark.parametrize("reflection", ["bounce-back", "specular"])
def test_fluid_stays_between_the_walls_and_walls_stay_frozen(reflection):
    P = small(box=(4.0, 6.0, 4.0), walls=True, wall_reflection=reflection, wall_velocity=(0.0, 0.5))
    sim = DPDSimulation(P, seed=8)
    y_lo, y_hi = sim.walls.y_lo, sim.walls.y_hi
    for _ in range(100):
        sim.step()
    got = sim.system.gather("x", "v", "type")
    fluid = got["type"] == 0
    assert np.all((got["x"][fluid, 1] >= y_lo) & (got["x"][fluid, 1] < y_hi))
    wall_v = got["v"][~fluid]
    assert np.array_equal(np.unique(wall_v[:, 1:]), [0.0])          # frozen: velocity never changes
    assert set(np.unique(wall_v[:, 0])) == {0.0, 0.5}
    assert np.all((got["x"][~fluid, 1] < y_lo) | (got["x"][~fluid, 1] >= y_hi))
