"""DPD on 2 to 4 real MPI ranks: the same trajectory as 1 rank, momentum, the program under the launcher.

The module is also the MPI worker: `mpiexec -n 2 python test_dpd_mpi.py OUT.npz JSON-PARAMS` runs
DPDSimulation on COMM_WORLD and writes the gathered states; a failing rank aborts the job.
"""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.mpi
HERE = Path(__file__).resolve()
CHECK_STEPS = (0, 1, 10, 50, 100)


def trajectory(params_kw, comm=None, seed=11):
    from couplet.solvers.dpd.config import Params
    from couplet.solvers.dpd.simulation import DPDSimulation

    if comm is None:
        params_kw = {k: v for k, v in params_kw.items() if k != "grid"}
    sim = DPDSimulation(Params(plots=False, **params_kw), comm=comm, seed=seed)
    states = {}
    p0 = sim.thermo()["momentum_vec"]
    for step in range(max(CHECK_STEPS) + 1):
        if step in CHECK_STEPS:
            got = sim.system.gather("x", "v")
            if got is not None:
                states[step] = got
        if step == 10:                 # a measuring step's forces (sample_every = 10): virial, energy, pvir
            thermo = sim.thermo()
            rows = sim.system.local_rows()
            ids, pvir = sim.dec.gather_rows(sim.system.p.id[rows], sim.pvir[rows])
            if ids is not None:
                states["pvir"] = pvir[np.argsort(ids)]
                states["thermo"] = np.array([thermo["pressure"], thermo["energy"]])
        if step < max(CHECK_STEPS):
            sim.step()
    drift = float(np.abs(sim.thermo()["momentum_vec"] - p0).max())
    return states, drift, sim


def run_worker(tmp_path, params_kw, ranks=2, timeout=240):
    out = tmp_path / "mpi.npz"
    cmd = ["mpiexec", "-n", str(ranks), sys.executable, str(HERE), str(out), json.dumps(params_kw)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    data = np.load(out)
    states = {s: {k: data[f"{k}{s}"] for k in ("id", "x", "v")} for s in CHECK_STEPS}
    states.update(pvir=data["pvir"], thermo=data["thermo"], newton=bool(data["newton"]))
    return states, float(data["drift"]), json.loads(str(data["grid"]))


@pytest.mark.parametrize("params_kw, split, newton, ranks", [
    (dict(box=(8.0, 5.0, 5.0), grid=[2, 1, 1]), "x", True, 2),
    (dict(box=(5.0, 5.0, 8.0)), "z", True, 2),
    (dict(box=(5.0, 8.0, 5.0), grid=[1, 2, 1], shear_rate=0.4), "y, Lees-Edwards", False, 2),
    (dict(box=(5.0, 8.0, 5.0), grid=[1, 2, 1], walls=True, wall_velocity=(-0.5, 0.5)), "y, walls", True, 2),
    (dict(box=(6.0, 10.0, 5.0), grid=[1, 3, 1], walls=True), "y, walls, 3 ranks", True, 3),
])
def test_several_ranks_follow_the_one_rank_trajectory(tmp_path, params_kw, split, newton, ranks):
    """Positions and velocities to round-off; and the pressure, pair energy and per-particle
    virials of step 10, which in Newton mode count each cross-rank pair once, fully (3 ranks on a
    wall axis: a middle brick has neighbours on both sides, the end ones on one)."""
    mpi, drift, grid = run_worker(tmp_path, params_kw, ranks=ranks)
    assert sorted(grid, reverse=True)[0] == ranks
    assert mpi["newton"] == newton
    ref, ref_drift, _ = trajectory(params_kw)
    box = np.asarray(params_kw["box"])
    for step in CHECK_STEPS:
        a, b = ref[step], mpi[step]
        assert np.array_equal(a["id"], b["id"])
        dx = a["x"] - b["x"]
        dx -= box * np.round(dx / box)
        err_x, err_v = np.abs(dx).max(), np.abs(a["v"] - b["v"]).max()
        # round-off only (summation order); chaos amplifies it by a few decades over 100 steps
        limit = {0: 0.0, 1: 1e-12, 10: 1e-10}.get(step, 1e-6)
        assert err_x <= limit and err_v <= limit, (split, step, err_x, err_v)
    assert np.allclose(mpi["thermo"], ref["thermo"], rtol=1e-9, atol=0), (mpi["thermo"], ref["thermo"])
    assert np.abs(mpi["pvir"] - ref["pvir"]).max() <= 1e-9 * np.abs(ref["pvir"]).max()
    if "walls" not in params_kw and "shear_rate" not in params_kw:
        assert drift < 1e-11 and ref_drift < 1e-11


def test_four_ranks_in_a_2x2_grid_follow_the_one_rank_trajectory(tmp_path):
    """Edge and corner ghosts come from the staged (x, then y) exchange; 4 ranks on 2 cores."""
    kw = dict(box=(8.0, 8.0, 5.0), grid=[2, 2, 1])
    mpi, drift, grid = run_worker(tmp_path, kw, ranks=4)
    assert grid == [2, 2, 1]
    ref, _, _ = trajectory(kw)
    for step in (1, 10):
        dx = ref[step]["x"] - mpi[step]["x"]
        dx -= 8.0 * np.round(dx / 8.0)
        assert np.abs(dx).max() < 1e-10 and np.abs(ref[step]["v"] - mpi[step]["v"]).max() < 1e-10
    assert drift < 1e-11


def test_restart_on_two_ranks_is_bit_identical(tmp_path):
    from couplet.run.launch import run_case

    common = ["domains.dpd.ranks=2", "domains.dpd.params.box=[8.0, 5.0, 5.0]", "domains.dpd.params.plots=false",
              "run.t_equil=0.4"]
    a = run_case("dpd-equilibrium", out=tmp_path / "a", quiet=True, overrides=common + ["run.t_end=1.2"])
    b = run_case("dpd-equilibrium", out=tmp_path / "b", quiet=True,
                 overrides=common + ["run.t_end=0.6", "domains.dpd.params.checkpoint_every=0.6"])
    c = run_case("dpd-equilibrium", out=tmp_path / "c", quiet=True,
                 overrides=common + ["run.t_end=1.2", f'domains.dpd.params.restart="{tmp_path / "b" / "dpd" / "checkpoint.h5"}"'])
    assert a["status"] == b["status"] == c["status"] == "ok", (a["error"], b["error"], c["error"])
    import h5py

    def final(run):
        with h5py.File(tmp_path / run / "dpd" / "particles.h5") as f:
            g = f[sorted(f)[-1]]
            return g["x"][()], g["v"][()]

    (xa, va), (xc, vc) = final("a"), final("c")
    assert np.array_equal(xa, xc) and np.array_equal(va, vc)
    assert a["metrics"]["pressure"] == c["metrics"]["pressure"]


def test_dpd_program_on_two_ranks_through_the_launcher(tmp_path):
    from couplet.run.launch import run_case

    summary = run_case("dpd-equilibrium", out=tmp_path, quiet=True,
                       overrides=["run.t_end=4", "run.t_equil=0.8", "domains.dpd.ranks=2",
                                  "domains.dpd.params.box=[8.0, 6.0, 6.0]", "domains.dpd.params.plots=false"])
    assert summary["status"] == "ok", summary["error"]
    m = summary["metrics"]
    assert abs(m["kT"] - 1.03) < 0.06 and abs(m["pressure"] - 23.84) < 0.5
    assert m["momentum_max"] < 1e-12
    assert (tmp_path / "dpd" / "particles.h5").is_file()


def test_couette_walls_on_two_ranks_through_the_launcher(tmp_path):
    """Two ranks split along the wall axis (Newton mode on a non-periodic axis): the run ends on
    every rank and reports the wall metrics (the final wall counts are reduced by every rank)."""
    from couplet.run.launch import run_case

    summary = run_case("dpd-couette-walls", out=tmp_path, quiet=True,
                       overrides=["run.t_end=8", "run.t_equil=4", "domains.dpd.ranks=2"])
    assert summary["status"] == "ok", summary["error"]
    m = summary["metrics"]
    assert 0.0 < m["density_flatness"] < 0.2 and 0.0 < m["wall_slab_flatness"] < 1.0
    assert 0.0 < m["couette_deviation"] < 0.2


def test_box_too_small_for_two_ranks_fails_cleanly(tmp_path):
    from couplet.run.launch import run_case

    summary = run_case("dpd-equilibrium", out=tmp_path, quiet=True,
                       overrides=["run.t_end=1", "run.t_equil=0.2", "domains.dpd.ranks=2",
                                  "domains.dpd.params.box=[3.0, 3.0, 3.0]"])
    assert summary["status"] == "failed"
    assert "domain 'dpd' failed" in summary["error"] and "box" in summary["error"] and "2 rc" in summary["error"]


if __name__ == "__main__":
    from mpi4py import MPI

    world = MPI.COMM_WORLD
    try:
        out, kw = Path(sys.argv[1]), json.loads(sys.argv[2])
        states, drift, sim = trajectory(kw, comm=world)
        if world.rank == 0:
            pvir, thermo = states.pop("pvir"), states.pop("thermo")
            arrays = {f"{k}{s}": v for s, st in states.items() for k, v in st.items()}
            np.savez(out, drift=drift, grid=json.dumps([int(g) for g in sim.dec.dims]), pvir=pvir, thermo=thermo,
                     newton=sim.dec.newton, **arrays)
    except BaseException:
        import traceback

        traceback.print_exc()
        sys.stderr.flush()
        world.Abort(1)
