"""hybrid-couette-lammps-fdm: LAMMPS (a third-party program, examples/hybrid-couette-lammps-fdm/lammps_dpd.py)
as the particle side of the hybrid Couette case.

Without LAMMPS (CI): the case loads and validates, the program says how to get LAMMPS, and its
numpy boundary and constraint rules equal couplet's own (solvers/particles: the peer code it
reimplements) to round-off on the same particles. With LAMMPS (`pip install lammps`): a short
coupled run, and (--runslow) the reduced-size run against couplet's own DPD at the same settings.
"""
import importlib.util
import json
import subprocess
import sys
import types

import numpy as np
import pytest

from couplet.interface.errors import ConfigError
from couplet.run.case import REPO_CASES, load_case

CASE = REPO_CASES.parent / "examples" / "hybrid-couette-lammps-fdm"
REDUCED = ["domains.fdm.params.channel.y0=3.0", "domains.fdm.params.channel.L=10.0",
           "domains.fdm.params.channel.ny=40", "domains.fdm.params.channel.windows=3"]


def _program():
    spec = importlib.util.spec_from_file_location("lammps_dpd_program", CASE / "lammps_dpd.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod            # dataclasses look their module up
    spec.loader.exec_module(mod)
    return mod


def _have_lammps() -> bool:
    try:
        _program().import_lammps()
        return True
    except RuntimeError:
        return False


needs_lammps = pytest.mark.skipif(not _have_lammps(), reason="LAMMPS's Python module is not installed"
                                  " (pip install lammps; not a couplet dependency)")


def test_the_case_validates_the_programs_parameters():
    case = load_case(CASE)
    assert case.domains["lammps"].params.eps == 0.1
    with pytest.raises(ConfigError, match="eps"):
        load_case(CASE, ["domains.lammps.params.eps=1.5"])
    with pytest.raises(ConfigError, match="constraint"):
        load_case(CASE, ["domains.lammps.params.constraint=flux"])


def test_without_lammps_the_program_says_how_to_get_it(monkeypatch):
    monkeypatch.setitem(sys.modules, "lammps", None)       # `import lammps` raises ImportError
    with pytest.raises(RuntimeError, match="pip install lammps"):
        _program().import_lammps()


def _scene(seed=3, n=4000):
    rng = np.random.default_rng(seed)
    x = rng.random((n, 3)) * [10.0, 10.0, 10.0] + [0.0, 1.0, 0.0]
    v = rng.normal(0.0, 1.0, (n, 3)) + [0.3, 0.0, 0.1]
    f = rng.normal(0.0, 5.0, (n, 3))
    return x, v, f


def _sim(x, v, f):
    """The few attributes couplet's constraints read from a simulation (one rank, all fluid)."""
    n = len(x)
    p = types.SimpleNamespace(x=x, v=v, f=f, type=np.zeros(n, np.int32), wlocal=np.ones(n), n=n)
    return types.SimpleNamespace(system=types.SimpleNamespace(p=p), n_fluid=1,
                                 dec=types.SimpleNamespace(allreduce=lambda a: np.asarray(a, float), rank=0))


@pytest.mark.parametrize("method", ["relaxation", "least_constraint"])
def test_the_constraint_layer_equals_couplets(method):
    from couplet.solvers.particles.constraints import make_constraint

    m = _program()
    P = m.Params(constraint=method, eps=0.1)
    x, v, f = _scene()
    ours = f.copy()
    layer = m.Layer(P, 11.0, lambda a: np.asarray(a, float))
    layer.u = np.array([1.2, 1.5])
    layer.forces(x[:, 1], v, ours)
    theirs = f.copy()
    con = make_constraint(method, (10.0, 11.0), 100.0, 1.0, 1.0, P.dt, eps=P.eps, sublayers=P.sublayers)
    con.set_target(1.2, 1.5)
    con.forces(_sim(x, v, theirs))
    assert np.abs(ours - f).max() > 1.0                        # it acts
    np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-12)


def test_the_boundaries_equal_couplets_walls_and_truncation_line():
    """F_w(h) from one g(r), the adaptive slab force after three iterations on the same counts, the
    force on every particle, the reflections (bounce-back at the wall, specular at the line)."""
    from couplet.solvers.particles.boundaries import TruncationLine, dpd_conservative
    from couplet.solvers.particles.walls import Walls

    m = _program()
    P = m.Params()
    r = np.linspace(0.0, 2.0, 201)
    g = np.where(r > 0.1, 1.0 + 0.3 * np.exp(-4 * (r - 0.8) ** 2), 0.0)     # a g(r)-like curve
    line = TruncationLine(11.0, P.rc, P.rho, r, g, dpd_conservative(r, P.a, P.rc))
    h = np.linspace(0.0, P.rc, 201)
    table = m.boundary_force_table(h, r, g, P)
    np.testing.assert_allclose(table, line.table, rtol=1e-13, atol=1e-12)
    ours = m.Boundaries(P, 1.0, 11.0, h, table, 100.0)
    walls = Walls(P.box, P.wall_thickness, P.rc, (0.0, 0.0), True, P.wall_force_bins, 0.02, P.kT, True,
                  truncation=line)
    rng = np.random.default_rng(5)
    for _ in range(3):
        counts = np.concatenate([rng.uniform(40, 70, (2, 5)), [[2400.0], [0.0]]], axis=1)
        ours.adapt(counts.copy())
        walls.samples = 1
        walls.adapt(counts.copy())
    np.testing.assert_allclose(ours.force, walls.force, rtol=1e-13)
    x, v, f = _scene()
    fy = f[:, 1].copy()
    ours.forces(x[:, 1], fy)
    theirs = f.copy()
    p = types.SimpleNamespace(x=x, v=v, f=theirs, type=np.zeros(len(x), np.int32), n=len(x))
    walls.apply(p, 1)
    np.testing.assert_allclose(fy, theirs[:, 1], rtol=0, atol=1e-10)
    x[:, 1] += rng.normal(0.0, 0.1, len(x))                  # some beyond the wall and the line
    x2, v2 = ours.reflect(x.copy(), v.copy())
    p = types.SimpleNamespace(x=x.copy(), v=v.copy(), f=f, type=np.zeros(len(x), np.int32), n=len(x))
    walls.reflect(p, 1)
    assert ours.crossed == line.crossed > 0
    np.testing.assert_array_equal(x2, p.x)
    np.testing.assert_array_equal(v2, p.v)


def _run(tmp_path, case, *overrides):
    args = [sys.executable, "-m", "couplet.cli", "run", case, "--out", str(tmp_path)]
    for o in overrides:
        args += ["--set", o]
    subprocess.run(args, check=True, capture_output=True, timeout=1800)
    return json.loads((tmp_path / "summary.json").read_text())


@needs_lammps
def test_lammps_hybrid_couette_short(tmp_path):
    """Box 6 x 6 x 6 (540 fluid + 108 frozen atoms), H = 13, 10 intervals after 10 time units at rest:
    the job completes, no atom is lost, the near-line density is flat to 8 % (one adaptive
    iteration only), the mean error within 10 % of U (short windows of one realisation)."""
    s = _run(tmp_path, str(CASE), *REDUCED, "domains.lammps.params.box=[6.0, 6.0, 6.0]",
             "run.t_end=72.0", "domains.lammps.params.t_equil=10.0")
    assert s["status"] == "ok", s["error"]
    m = s["metrics"]
    assert m["mass_mismatch"] == 0 and m["n_particles"] == 648
    assert m["density_flatness"] < 0.08
    assert m["max_mean_error"] < 0.10
    hist = np.load(tmp_path / "lammps" / "history.npz")
    assert hist["u"].shape == (11, 5) and np.all(hist["sem"][1:] > 0)


@needs_lammps
@pytest.mark.slow
@pytest.mark.timeout(3600)
def test_lammps_agrees_with_couplets_dpd_reduced(tmp_path):
    """The reduced case (H = 13, t nu/H^2 = 1, relaxation eps 0.1) by LAMMPS and by couplet's DPD, seed 1:
    each meets the reduced tolerances of test_hybrid (10 % of U, steady 5 %), and their steady cell
    means (the last quarter of the intervals) differ by less than 6 % of U in every cell. One
    realisation's slowest fluctuation moves a whole steady profile by up to 5 % of U: measured with
    seeds 1-4, max |difference| / U = 0.022, 0.011, 0.048, 0.040; averaged over the four seeds the
    profiles differ by at most 0.011 (0.9 standard errors of the seed-to-seed spread)."""
    a = _run(tmp_path / "lammps", str(CASE), *REDUCED, "run.t_end=583.2",
             "domains.lammps.params.box=[6.0, 6.0, 6.0]")
    b = _run(tmp_path / "dpd", "hybrid-couette-dpd-fdm", *REDUCED, "run.t_end=583.2",
             "domains.dpd.params.box=[6.0, 6.0, 6.0]")
    for s in (a, b):
        assert s["metrics"]["max_mean_error"] < 0.10 and s["metrics"]["mean_error_steady"] < 0.05
    steady = []
    for h in (np.load(tmp_path / "lammps" / "lammps" / "history.npz"), np.load(tmp_path / "dpd" / "dpd" / "history.npz")):
        steady.append(h["u"][len(h["t"]) - (len(h["t"]) - 1) // 4:].mean(axis=0))
    assert np.max(np.abs(steady[0] - steady[1])) / 2.0 < 0.06       # U = 2


@needs_lammps
def test_an_error_in_the_callback_ends_the_run_and_is_raised():
    """ctypes prints and drops an exception raised in a LAMMPS callback; the program keeps it, ends
    the run and raises it when `run` returns; the steps before it are counted exactly."""
    from mpi4py import MPI

    m = _program()
    P = m.Params(box=(4.0, 4.0, 4.0))
    lmp = m.start_lammps(m.import_lammps(), MPI.COMM_SELF, P, P.box, False, 7)
    rng = np.random.default_rng(0)
    x = rng.random((96, 3)) * [4.0, 3.0, 4.0] + [0.0, 1.0, 0.0]
    m.add_atoms(lmp, x, rng.normal(0.0, 1.0, (96, 3)), np.full(96, m.FLUID), None)
    h = np.linspace(0.0, 1.0, 201)
    hy = m.Hybrid(lmp, P, m.Boundaries(P, 1.0, 4.0, h, np.zeros(201), 16.0),
                  m.Layer(P, 4.0, lambda a: np.asarray(a, float)), 100)
    lmp.command("fix couple all external pf/callback 1 1")
    lmp.set_fix_external_callback("couple", hy.callback)
    hy.advance(5)
    assert hy.step == 5

    def fail(step, xf, vf):
        if step == 8:
            raise ValueError("boom at step 8")
    hy.on_step = [fail]
    with pytest.raises(ValueError, match="boom at step 8"):
        hy.advance(10)
    lmp.close()
