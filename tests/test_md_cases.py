"""The two MD cases through the launcher (real mpiexec jobs, one rank) at a tiny size, and the
overstretched-bond error as a user sees it. Full-size validation: --runslow."""
import json

import h5py
import numpy as np
import pytest

from couplet.run.launch import run_case

pytestmark = pytest.mark.mpi

CONTRACT = ("kT", "pressure", "pressure_err", "total_energy_per_particle", "potential_energy_per_particle",
            "energy_drift")


def test_lj_fluid_tiny(tmp_path):
    summary = run_case("lj-fluid", out=tmp_path, quiet=True, overrides=[
        "run.t_end=5.0", "run.t_equil=2.0", "domains.md.params.box=[8.0, 8.0, 8.0]",
        "domains.md.params.structure_every=50", "domains.md.params.snapshot_every=1.5",
        "domains.md.params.drift_steps=200", "domains.md.params.plots=true"])
    assert summary["status"] == "ok", summary["error"]
    m = summary["metrics"]
    assert set(CONTRACT) <= set(m)
    assert m["n_particles"] == 384 and m["steps"] == 1000
    assert m["total_energy_per_particle"] == pytest.approx(-2.9286, rel=0.05)
    assert m["potential_energy_per_particle"] == pytest.approx(-4.4286, rel=0.05)
    assert m["kT"] == pytest.approx(1.0, rel=0.05)
    assert 0 < m["pressure_err"] < 0.2 and m["energy_drift"] < 2e-3
    out = tmp_path / "md"
    with h5py.File(out / "particles.h5") as f:
        snaps = sorted(f)
        assert len(snaps) == 3          # t = 2.0, 3.5 (every 1.5 from t_equil) and the final one (5.0)
        g = f[snaps[-1]]
        assert g.attrs["step"] == 1000 and g.attrs["time"] == pytest.approx(5.0)
        assert g["x"].shape == (384, 3) and g["v"].shape == (384, 3)
        np.testing.assert_array_equal(g["id"][()], np.arange(384))
        assert np.all((g["x"][()] >= 0) & (g["x"][()] < 8.0))
    with h5py.File(out / "fields.h5") as f:
        r, g = f["rdf/r"][()], f["rdf/g"][()]
        assert 1.0 < r[np.argmax(g)] < 1.2 and g.max() > 2.0     # first peak of a dense liquid
        rho = f["profile_z/density"][()]
        assert len(rho) == 20 and np.mean(rho) == pytest.approx(0.75, rel=1e-9)   # every particle in a bin
        assert np.mean(f["profile_z/temperature"][()]) == pytest.approx(1.0, rel=0.1)
    for name in ("particles.xdmf", "fields.xdmf", "rdf.png", "thermo.txt"):
        assert (out / name).stat().st_size > 100
    assert json.loads((tmp_path / "summary.json").read_text())["config"]["domains"]["md"]["params"]["rc"] == 2.5


def test_polymer_melt_tiny(tmp_path):
    summary = run_case("polymer-melt", out=tmp_path, quiet=True, overrides=[
        "run.t_end=5.0", "run.t_equil=2.0", "domains.md.params.box=[7.0, 7.0, 7.0]",
        "domains.md.params.pushoff_steps=300", "domains.md.params.structure_every=25",
        "domains.md.params.plots=true"])
    assert summary["status"] == "ok", summary["error"]
    m = summary["metrics"]
    assert m["n_particles"] == 290
    assert m["mean_bond"] == pytest.approx(0.97, rel=0.02)
    assert 6.0 < m["ree2"] < 16.0 and 1.2 < m["rg2"] < 2.8       # N = 10: near-ideal chains, C ~ 1.3
    out = tmp_path / "md"
    with h5py.File(out / "fields.h5") as f:
        b, pb = f["bond_length/b"][()], f["bond_length/p"][()]
        assert 0.93 < b[np.argmax(pb)] < 1.01 and np.sum(pb) * (b[1] - b[0]) == pytest.approx(1.0)
        assert "com_rdf" in f
    for name in ("bond_length.png", "com_rdf.png", "rdf.png"):
        assert (out / name).stat().st_size > 1000


def test_overstretched_bond_stops_the_run_naming_molecule_and_step(tmp_path):
    """No push-off: overlapping beads fling their neighbours apart within a few steps."""
    summary = run_case("polymer-melt", out=tmp_path, quiet=True, overrides=[
        "run.t_end=2.0", "run.t_equil=1.0", "domains.md.params.box=[7.0, 7.0, 7.0]",
        "domains.md.params.pushoff_steps=0"])
    assert summary["status"] == "failed"
    assert "BondError: FENE bond between particles" in summary["error"]
    assert "of molecule" in summary["error"] and "at step" in summary["error"]


@pytest.mark.slow
def test_lj_fluid_reproduces_the_reference_within_one_percent(tmp_path):
    summary = run_case("lj-fluid", out=tmp_path, quiet=True)
    assert summary["status"] == "ok", summary["error"]
    assert all(c["pass"] for c in summary["checks"].values()), summary["checks"]


@pytest.mark.slow
def test_polymer_melt_reproduces_the_reference(tmp_path):
    summary = run_case("polymer-melt", out=tmp_path, quiet=True)
    assert summary["status"] == "ok", summary["error"]
    assert all(c["pass"] for c in summary["checks"].values()), summary["checks"]
