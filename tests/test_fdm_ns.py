"""2D Navier-Stokes on a staggered grid: lid-driven cavity at Re = 100 against Ghia, Ghia & Shin (1982)."""

import numpy as np
import pytest

from couplet.run.case import from_dict
from couplet.solvers.fdm.ns2d import MACGrid, lid_driven
from couplet.run.twin import peer_case, run_beside_peer, run_inprocess

# Ghia et al. 1982, Table I, Re = 100: u along the vertical centre line
GHIA_Y = np.array([0.9766, 0.9688, 0.9609, 0.9531, 0.8516, 0.7344, 0.6172, 0.5, 0.4531, 0.2813, 0.1719,
                   0.1016, 0.0703, 0.0625, 0.0547])
GHIA_U = np.array([0.84123, 0.78871, 0.73722, 0.68717, 0.23151, 0.00332, -0.13641, -0.20581, -0.21090,
                   -0.15662, -0.10150, -0.06434, -0.04775, -0.04192, -0.03717])
# Ghia, Ghia & Shin, J. Comput. Phys. 48 (1982) 387, Table II, Re = 100: v along the horizontal centre line
GHIA_X = np.array([0.0625, 0.0703, 0.0781, 0.0938, 0.1563, 0.2266, 0.2344, 0.5, 0.8047, 0.8594, 0.9063, 0.9453,
                   0.9531, 0.9609, 0.9688])
GHIA_V = np.array([0.09233, 0.10091, 0.10890, 0.12317, 0.16077, 0.17507, 0.17527, 0.05454, -0.24533, -0.22445,
                   -0.16914, -0.10313, -0.08864, -0.07391, -0.05906])


def steady_cavity(n, tol=1e-6):
    grid = lid_driven(n, 0.01, min(0.5 / n, 0.01))
    for _ in range(20000):
        if grid.step() < tol:
            return grid
    raise AssertionError("no steady state")


def test_re100_cavity_matches_ghia_and_is_divergence_free():
    grid = steady_cavity(32)
    y, u = grid.centreline_u()
    assert np.max(np.abs(np.interp(GHIA_Y, y, u) - GHIA_U)) < 5e-3
    assert np.abs(grid.divergence()).max() < 1e-12
    assert u.min() == pytest.approx(-0.2109, abs=5e-3)
    # v on 32 cells: 0.0084 at most (x = 0.86, next to the downstream wall's boundary layer), second order
    x, v = grid.centreline_v()
    assert np.max(np.abs(np.interp(GHIA_X, x, v) - GHIA_V)) < 1e-2


@pytest.mark.slow
def test_cavity_converges_at_second_order():
    u_min = [steady_cavity(n).centreline_u()[1].min() for n in (16, 32, 64)]
    order = np.log2((u_min[1] - u_min[0]) / (u_min[2] - u_min[1]))
    assert order > 1.5


def test_steady_state_does_not_depend_on_dt():
    a = lid_driven(16, 0.05, 0.02)
    b = lid_driven(16, 0.05, 0.01)
    for g in (a, b):
        for _ in range(5000):
            if g.step() < 1e-10:
                break
    assert np.max(np.abs(a.u - b.u)) < 1e-8


def test_walls_from_an_interface_equal_the_built_in_lid(tmp_path):
    """A scripted peer drives the top wall through the interface: same flow as the built-in lid."""
    solver = {"solver": "fdm", "params": {"problem": "cavity", "cavity": {
        "n": 16, "lid": 0.0, "coupled": ["top"], "dt": 0.025}}}
    case = peer_case(tmp_path, {"t_end": 0.5, "dt_comm": 0.05, "timeout": 20.0}, "cavity", solver, "peer", "lid", 2,
                     "wall_top", "velocity")
    grid = MACGrid(16, 1.0, 0.01, 0.025)
    npts, tpts = grid.wall_points("top")
    pts = np.r_[npts, tpts]
    vel = np.c_[np.r_[np.zeros(len(npts)), np.ones(len(tpts))], np.zeros(len(pts))]
    from couplet.solvers.fdm.solver import run

    _, got = run_beside_peer(case, "cavity", tmp_path / "c", run, "peer", {"wall_top": (pts, vel)},
                             [0.05 * k for k in range(11)], {"velocity": 0.5})
    ref = lid_driven(16, 0.01, 0.025)
    for _ in range(20):
        ref.step()
    uc, vc = ref.centre_velocity()
    assert np.allclose(got["velocity"], np.c_[uc.ravel(), vc.ravel()], atol=1e-12)


def test_cavity_program_in_process(tmp_path):
    raw = {"run": {"t_end": 40.0}, "domains": {"cavity": {"solver": "fdm", "params": {
        "problem": "cavity", "cavity": {"n": 16, "steady_tol": 1e-5}}}}}
    m = run_inprocess(from_dict(raw, "cavity", "c.toml"), tmp_path)["cavity"]
    assert m["steady_change"] < 1e-5 and m["t"] < 40.0
    assert m["u_min_centreline"] == pytest.approx(-0.195, abs=0.01)
    assert m["max_divergence"] < 1e-12


def test_bench_continuum_quick_writes_json(tmp_path):
    import importlib.util
    import json
    from pathlib import Path

    path = Path(__file__).resolve().parent.parent / "scripts" / "bench_continuum.py"
    spec = importlib.util.spec_from_file_location("bench_continuum", path)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    bench.main(["--quick", "--steps", "2", "--out", str(tmp_path / "b.json")])
    report = json.loads((tmp_path / "b.json").read_text())
    kinds = {r["solver"] for r in report["results"]}
    assert kinds == {"fdm.ns2d", "fem.heat", "spectral.channel"}
    assert all(r["step_s"] > 0 for r in report["results"])
