"""AdResS unit tests: the weight, lambda of both forms (and the product form's swap asymmetry),
momentum of the pair forces, the H-AdResS forces as the gradient of its Hamiltonian, and energy
conservation of H-AdResS in NVE."""
import numpy as np
import pytest

from couplet.solvers.adress.cgtable import CGTable
from couplet.solvers.adress.build import TETRA_BONDS, tetra_liquid
from couplet.solvers.adress.integrate import Integrator
from couplet.solvers.adress.system import AdresSystem, Regions
from couplet.solvers.adress.weight import mixing, weight_np
from couplet.solvers.md.potentials import WCA_RC, lj_params

BOX = (20.0, 8.0, 8.0)        # 128 molecules at the tetrahedral liquid's molecule density 0.1
REGIONS = Regions(10.0, 3.0, 3.0)
MORSE = CGTable.from_morse(0.105, 2.4, 2.31)


def make(form, x):
    return AdresSystem(BOX, x, np.ones(len(x)), TETRA_BONDS, 4, REGIONS, form, lj_params(1.0, 1.0, WCA_RC, True),
                       WCA_RC, MORSE, (30.0, 1.5))


@pytest.fixture(scope="module")
def liquid():
    """An equilibrated tetrahedral liquid (H-AdResS, Langevin): positions and velocities."""
    rng = np.random.default_rng(7)
    x, v = tetra_liquid(128, BOX, 0.97, 1.0, rng)
    s = make("symmetric", x)
    it = Integrator(s, v, 0.004, 1.0, 1.0, rng)
    it.run(600, thermostat=True)
    return s.x.copy(), it.v.copy()


def test_weight_ramps_continuous():
    X = np.linspace(0.0, 20.0, 4001)
    w, dw = weight_np(X, 10.0, 3.0, 3.0, 20.0)
    assert w[np.abs(X - 10) < 3].min() == 1.0 and w[np.abs(X - 10) > 6].max() == 0.0
    assert np.abs(np.diff(w)).max() <= np.pi / 6 * 0.005 + 1e-12     # no jump: |w'| <= pi / (2 d_hy), step 0.005
    assert np.abs(np.diff(dw)).max() <= 2 * (np.pi / 6) ** 2 * 0.005 + 1e-12   # w' continuous: |w''| <= 2 (pi / 2 d_hy)^2
    h = 1e-6
    fd = (weight_np(X + h, 10.0, 3.0, 3.0, 20.0)[0] - weight_np(X - h, 10.0, 3.0, 3.0, 20.0)[0]) / (2 * h)
    np.testing.assert_allclose(dw, fd, atol=1e-6)
    np.testing.assert_allclose(weight_np([5.5, 14.5], 10.0, 3.0, 3.0, 20.0)[0], 0.5)   # cos^2(pi/4) mid-ramp


def test_lambda_both_forms_and_swap_asymmetry():
    # the lecture's example: w_a = w_b = 1/2
    assert mixing(0.5, 0.5, "product") == pytest.approx(0.25)           # 0.25 F_MD + 0.75 F_CG
    # swapped regions (w -> 1 - w weighs CG): the MD share becomes 1 - (1 - w_a)(1 - w_b) = 0.75
    assert 1.0 - mixing(0.5, 0.5, "product") != pytest.approx(mixing(0.5, 0.5, "product"))
    assert 1.0 - mixing(1 - 0.5, 1 - 0.5, "product") == pytest.approx(0.75)
    rng = np.random.default_rng(0)
    wa, wb = rng.random(100), rng.random(100)
    sym = mixing(wa, wb, "symmetric")
    np.testing.assert_allclose(sym, 1.0 - mixing(1 - wa, 1 - wb, "symmetric"))    # symmetric: no asymmetry
    np.testing.assert_allclose(sym, 0.5 * (wa + wb))
    np.testing.assert_allclose(mixing(wa, wb, "product"), wa * wb)
    for form in ("product", "symmetric"):
        assert mixing(1.0, 1.0, form) == 1.0 and mixing(0.0, 0.0, form) == 0.0
        np.testing.assert_allclose(mixing(wa, wb, form), mixing(wb, wa, form))
    assert mixing(1.0, 0.0, "product") == 0.0 and mixing(1.0, 0.0, "symmetric") == 0.5
    with pytest.raises(ValueError, match="form"):
        mixing(0.5, 0.5, "average")


def test_pair_forces_conserve_momentum(liquid):
    x, _ = liquid
    s = make("product", x)
    f = s.forces()
    assert s.energy["md"] > 0 and s.energy["cg"] > 0          # both kinds of pairs present
    assert np.abs(f.sum(0)).max() < 1e-9 * np.abs(f).max()
    h = make("symmetric", x)
    f = h.forces()
    drift = -((h.v_md - h.v_cg) * h.dw).sum()                  # the only force that is not pairwise
    assert abs(drift) > 1e-3
    np.testing.assert_allclose(f.sum(0), [drift, 0.0, 0.0], atol=1e-9 * np.abs(f).max())


def test_no_atomistic_work_where_not_needed(liquid):
    x, _ = liquid
    s = make("product", x)
    s.forces()
    assert s.active["atoms"] == 4 * np.count_nonzero(s.w > 0)        # product: both w > 0 needed
    assert s.active["beads"] == np.count_nonzero(s.w < 1)
    h = make("symmetric", x)
    h.forces()
    assert 4 * np.count_nonzero(h.w > 0) < h.active["atoms"] < len(x)  # symmetric: plus a rim of w = 0
    everywhere = AdresSystem(BOX, x, np.ones(len(x)), TETRA_BONDS, 4, Regions(10.0, 10.0, 3.0), "symmetric",
                             lj_params(1.0, 1.0, WCA_RC, True), WCA_RC, MORSE, (30.0, 1.5))
    everywhere.forces()                                               # all atomistic: no CG pair work at all
    assert everywhere.active == {"atoms": len(x), "beads": 0} and everywhere.energy["cg"] == 0.0


def test_hadress_forces_are_the_hamiltonian_gradient(liquid):
    """Pair forces, drift force and bonds against a central difference of V = V_intra +
    sum_a [w_a V^MD_a + (1 - w_a) V^CG_a], on atoms of hybrid molecules (where the drift acts)."""
    x, _ = liquid
    s = make("symmetric", x)
    f = s.forces().copy()
    hybrid = np.flatnonzero((s.w > 0.05) & (s.w < 0.95) & (np.abs(s.v_md - s.v_cg) > 0.05))
    assert len(hybrid) >= 3
    h = 1e-5
    for a in hybrid[:4]:
        i = 4 * a
        for d in range(3):
            s.x[i, d] += h
            s.forces()
            up = s.potential()
            s.x[i, d] -= 2 * h
            s.forces()
            um = s.potential()
            s.x[i, d] += h
            assert f[i, d] == pytest.approx(-(up - um) / (2 * h), rel=1e-5, abs=1e-5)
    # the product form has no Hamiltonian: its x force on a hybrid atom is not -dV/dx
    p = make("product", x)
    fp = p.forces()[4 * hybrid[0], 0]
    assert abs(fp - f[4 * hybrid[0], 0]) > 1e-3


def test_hadress_nve_conserves_energy(liquid):
    x, v = liquid
    s = make("symmetric", x)
    it = Integrator(s, v, 0.004, 1.0, 0.0, None)
    e = []
    it.run(1000, thermostat=False, on_step=lambda k: e.append(k.total_energy()) if k.step_count % 10 == 0 else None)
    e = np.array(e) / len(x)
    # velocity Verlet at dt = 0.004: fluctuations ~ 1e-4 per atom and no drift beyond them
    assert e.max() - e.min() < 2e-3
    assert abs(e[-10:].mean() - e[:10].mean()) < 1e-3
