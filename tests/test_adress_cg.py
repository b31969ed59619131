"""The coarse-grained model of the AdResS tetrahedral liquid: the tabulated potential, the CG liquid
with its DPD thermostat, the shipped IBI table against the atomistic centre-of-mass RDF it was fitted
to, and the kT guard of the AdResS production."""
from pathlib import Path

import numpy as np
import pytest

from couplet.solvers.adress.build import lattice
from couplet.solvers.adress.cgmodel import CGLiquid
from couplet.solvers.adress.cgtable import CGTable
from couplet.solvers.adress.ibi import RDF, atomistic_rdf, cg_rdf
from couplet.solvers.adress.profiles import KTGuard, SlabProfiles
from couplet.solvers.particles.health import StabilityError

CASE = Path(__file__).resolve().parents[1] / "cases" / "adress-tetrahedral-liquid"
BOX = (30.0, 10.0, 10.0)


def test_table_force_is_minus_the_derivative_and_morse_matches():
    t = CGTable.from_morse(0.105, 2.4, 2.31)
    r = np.linspace(0.8, 2.4, 401)
    u, f = t(r)
    ex = np.exp(-2.4 * (r - 2.31))
    inside = r < 2.31
    np.testing.assert_allclose(u, np.where(inside, 0.105 * (1 - ex) ** 2, 0.0), atol=1e-7)
    np.testing.assert_allclose(f, np.where(inside, -2 * 0.105 * 2.4 * (1 - ex) * ex, 0.0), atol=1e-5)
    h = 1e-6
    rr = np.array([1.003, 1.5171, 2.0049])           # inside knot intervals: F = -dU/dr of the interpolant
    up, _ = t(rr + h)
    um, _ = t(rr - h)
    np.testing.assert_allclose(t(rr)[1], -(up - um) / (2 * h), rtol=1e-6)


def test_table_file_checked(tmp_path):
    bad = tmp_path / "t.txt"
    np.savetxt(bad, np.column_stack([np.linspace(0.1, 2, 10), np.ones(10), np.zeros(10)]))
    with pytest.raises(ValueError, match="start at 0"):
        CGTable.load(bad)
    np.savetxt(bad, np.column_stack([np.linspace(0, 2, 10), np.ones(10), np.zeros(10)]))
    with pytest.raises(ValueError, match="must be 0 at the last r"):
        CGTable.load(bad)


def test_rdf_of_an_ideal_gas_is_one():
    rng = np.random.default_rng(3)
    rdf = RDF(BOX, 3.0, 0.25)
    for _ in range(20):
        rdf.add(rng.uniform(0, 1, (300, 3)) * BOX)
    g = rdf.g()[2:]                                  # r > 0.5: enough pairs per bin
    assert abs(g.mean() - 1) < 0.03 and np.abs(g - 1).max() < 0.25


def test_cg_liquid_dpd_thermostat_keeps_momentum_and_temperature():
    t = CGTable.load(CASE / "cg_table.txt")
    liquid = CGLiquid(BOX, lattice(300, BOX), 4.0, t, 1.0, 5.0, 0.01, seed=4)
    p0 = liquid.v.sum(0) * 4.0
    kT = []
    liquid.run(1500, lambda k: kT.append(k.kT_now()) if k.step_count > 500 else None)
    np.testing.assert_allclose(liquid.v.sum(0) * 4.0, p0, atol=1e-9)     # pair forces: momentum conserved
    assert np.mean(kT) == pytest.approx(1.0, rel=0.03)                    # 300 beads, 1000 steps: ~1% noise


def test_shipped_cg_table_reproduces_the_atomistic_com_rdf():
    """The IBI table (cg_table.txt, from `python -m couplet.solvers.adress.ibi`) against the atomistic
    COM RDF it was fitted to (com_rdf.txt, column 2): a fresh CG run of 60 time units. Tolerance: 0.08
    in g at every distance below the cut-off and 0.03 root-mean-square (the run's own noise is about
    0.02 per bin of 0.05 at the first peak)."""
    t = CGTable.load(CASE / "cg_table.txt")
    data = np.loadtxt(CASE / "com_rdf.txt")
    r, g_ref = data[:, 0], data[:, 1]
    dr = r[1] - r[0]
    g = cg_rdf(t, BOX, 0.1, 1.0, 4.0, r[-1] + 0.5 * dr, dr, 5.0, 60.0, seed=5).g()
    inside = r < t.rc
    dev = np.abs(g - g_ref)[inside]
    assert dev.max() < 0.08 and np.sqrt((dev ** 2).mean()) < 0.03, (dev.max(), np.sqrt((dev ** 2).mean()))


@pytest.mark.slow
def test_atomistic_com_rdf_regenerates():
    """A fresh all-atomistic run gives the shipped reference RDF (its first peak and its rise)."""
    data = np.loadtxt(CASE / "com_rdf.txt")
    r, g_ref = data[:, 0], data[:, 1]
    dr = r[1] - r[0]
    g = atomistic_rdf(BOX, 0.1, 1.0, r[-1] + 0.5 * dr, dr, 10.0, 100.0, seed=9).g()
    assert np.abs(g - g_ref).max() < 0.08


def test_kT_guard_names_the_parameter():
    prof = SlabProfiles(30.0, 2.0, 100.0)
    guard = KTGuard(prof.bins, 1.0, 0.25, 5, "reduce params.dt")
    rng = np.random.default_rng(0)
    x = rng.uniform(0, 30, 1200)
    m = np.ones(1200)
    for step in range(5):                       # a liquid at kT = 1: no stop
        guard.add(prof, x, m, rng.normal(0, 1, (1200, 3)), step)
    v = rng.normal(0, 1, (1200, 3))
    v[x < 4] *= 1.3                             # kT 1.69 in the first two bins
    with pytest.raises(StabilityError, match="params.kT_limit = 0.25; reduce params.dt"):
        for step in range(5, 10):
            guard.add(prof, x, m, v, step)
