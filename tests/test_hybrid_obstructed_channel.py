"""Obstructed channel: the 2D continuum channel (Poiseuille, an obstacle, faces of imposed velocity), the
DPD patch's pieces (strip buffer, block obstacle, 2D bins) and the hybrid run against the all-continuum one."""

import numpy as np
import pytest

from couplet.interface.errors import ConfigError
from couplet.solvers.dpd.config import Params
from couplet.solvers.dpd.patch2d import Setup, bin_average, reference, run
from couplet.solvers.dpd.simulation import DPDSimulation
from couplet.solvers.fdm.ns2d_channel import ChannelGrid, parabola
from couplet.solvers.particles.patch import BlockObstacle, Bins2D, StripBuffer, bilinear, embed_obstacle


def steady(g, tol=1e-9, steps=40000):
    for _ in range(steps):
        if g.step() < tol:
            return g
    raise AssertionError("no steady state")


def block(x, y):
    return (x >= 18) & (x <= 22) & (y >= 3) & (y <= 7)


def test_empty_channel_is_poiseuille_at_second_order_with_the_exact_flux():
    """Steady flow of the empty channel against u = 4 U y (H - y) / H^2 and dp/dx = -8 nu U / H^2."""
    errs = []
    for ny in (8, 16):
        g = steady(ChannelGrid(2 * ny, ny, 10.0 / ny, 0.292, 0.05, 1.0))
        errs.append(np.abs(g.u_at(15.0) - parabola(g.yc, 10.0, 1.0)).max())
        assert np.ptp(g.flux()) < 1e-12 and np.abs(g.divergence()).max() < 1e-12
        q = g.nx // 4                                        # the interior, away from the ends
        dpdx = (g.p[3 * q, 0] - g.p[q, 0]) / (g.xc[3 * q] - g.xc[q])
        assert dpdx == pytest.approx(-8 * 0.292 / 100, rel=0.1 if ny == 8 else 0.02)
    assert errs[1] < 0.01 and np.log2(errs[0] / errs[1]) > 1.5     # measured 0.0099 -> 0.0032


def test_obstacle_faces_stay_zero_and_interior_data_reproduce_the_flow_outside():
    """Schwarz consistency: a run whose region x in [12, 28] (around the block) is Dirichlet data taken
    from the all-continuum solution reproduces that solution everywhere (to the steady tolerance)."""
    g = ChannelGrid(80, 20, 0.5, 0.292, 0.05, 1.0)
    g.u[:] = g.inflow
    g.impose(*g.region_masks(block))
    steady(g, 1e-8)
    assert np.all(g.u[1:][g.mask_u] == 0.0) and np.all(g.v[:, 1:-1][g.mask_v] == 0.0)
    assert np.ptp(g.flux()) < 1e-12
    assert g.u_at(20.0)[8:12].max() == 0.0 and g.u_at(20.0).max() > 1.4    # the flow goes round the block
    h = ChannelGrid(80, 20, 0.5, 0.292, 0.05, 1.0)
    mu, mv = h.region_masks(lambda x, y: (x >= 12) & (x <= 28))
    h.impose(mu, mv, g.u[1:], g.v[:, 1:-1])
    steady(h, 1e-8)
    assert np.abs(h.u - g.u).max() < 1e-6 and np.abs(h.v - g.v).max() < 1e-6


def test_bilinear_is_exact_for_a_linear_field():
    xs, ys = np.linspace(0, 4, 5), np.linspace(0, 2, 3)
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    field = np.stack([1 + 2 * X - Y, 3 * Y], axis=-1)
    px, py = np.array([0.3, 3.99, 2.5]), np.array([1.7, 0.2, 1.0])
    np.testing.assert_allclose(bilinear(xs, ys, field, px, py), np.c_[1 + 2 * px - py, 3 * py], atol=1e-12)


def patch_sim(seed=3):
    P = Params(box=(8.0, 12.0, 3.0), walls=True, wall_force="none")
    return DPDSimulation(P, seed=seed)


def test_strip_buffer_resets_only_its_strips_to_the_continuum_field():
    sim = patch_sim()
    buf = StripBuffer([(0.0, 1.0), (7.0, 8.0)], 1.0, 1.0, 0.04, seed=2)
    xs, ys = np.array([0.0, 8.0]), np.array([0.0, 7.0])
    buf.set_field(xs, ys, np.tile([0.5, -0.2], (2, 2, 1)))
    p = sim.system.p
    before = p.v[:p.n].copy()
    buf.after_step(sim)
    rows = buf.rows(sim)
    x = p.x[rows, 0]
    assert np.all((x < 1.0) | (x >= 7.0)) and len(rows) > 150
    others = np.setdiff1d(np.arange(p.n), rows)
    np.testing.assert_array_equal(p.v[others], before[others])
    # the reset velocities: the target plus a Maxwellian at kT (some 180 rows: 5 sigma bounds)
    fluid = rows[p.type[rows] < sim.n_fluid]
    v = p.v[fluid]
    tol = 5 / np.sqrt(len(fluid))
    assert abs(v[:, 0].mean() - 0.5) < tol and abs(v[:, 1].mean() + 0.2) < tol and abs(v[:, 2].mean()) < tol
    assert abs(v.var(axis=0).mean() - 1.0) < 0.2


def test_block_obstacle_holds_frozen_particles_and_bounces_fluid_back():
    sim = patch_sim()
    ob = BlockObstacle(3.0, 5.0, 2.5, 4.5)
    p = sim.system.p
    n0, displaced = p.n, int(ob.inside(p.x[:p.n]).sum())
    embed_obstacle(sim, ob, seed=1)
    inside = ob.inside(p.x[:p.n])
    assert np.all(p.type[:p.n][inside] == sim.n_fluid)                  # only frozen particles inside
    assert inside.sum() == round(3.0 * 2 * 2 * 3)                       # at the fluid's density
    assert p.n == n0 - displaced + inside.sum()                          # the fluid it displaced is gone
    fl = np.flatnonzero(p.type[:p.n] < sim.n_fluid)[:2]
    p.x[fl[0], :2], p.v[fl[0]] = (3.2, 3.5), (1.0, 0.5, -0.3)           # 0.2 inside the west face
    p.x[fl[1], :2], p.v[fl[1]] = (4.0, 4.4), (0.0, -1.0, 0.0)           # 0.1 inside the north face
    ob.reflect(p, sim.n_fluid)
    np.testing.assert_allclose(p.x[fl[0], :2], (2.8, 3.5))
    np.testing.assert_allclose(p.x[fl[1], :2], (4.0, 4.6))
    np.testing.assert_array_equal(p.v[fl[0]], (-1.0, -0.5, 0.3))
    assert ob.hits == 2


def test_bins_average_the_fluid_velocity():
    sim = patch_sim()
    p = sim.system.p
    p.v[:p.n, 0] = 0.7
    p.v[:p.n, 1] = p.x[:p.n, 1]
    b = Bins2D(0.0, 1.0, 1.0, 1.0, 8, 10)
    b.sample(sim)
    m = Bins2D.means(b.take())
    np.testing.assert_allclose(m[..., 0], 0.7)
    assert np.all(np.abs(m[..., 1] - b.yc[None, :]) < 0.5)
    assert b.steps == 0 and not b.sums.any()


def test_bin_average_of_a_uniform_field():
    g = ChannelGrid(16, 8, 0.5, 0.3, 0.05, 1.0)
    g.u[:] = 2.0
    np.testing.assert_allclose(bin_average(g, 3.0, 1.0, [0.5, 2.5]), 2.0)


def test_setup_refuses_bad_geometry():
    with pytest.raises(ConfigError, match="block"):
        Setup.make({"block": [10.5, 14.0, 3.0, 7.0]})
    with pytest.raises(ConfigError, match="unknown keys"):
        Setup.make({"blok": [1, 2, 3, 4]})
    with pytest.raises(ConfigError, match="dt_c"):
        Setup.make({"dt_c": 0.3})
    with pytest.raises(ConfigError, match=r"dt: must be at most 0.04 for a = 25"):
        Setup.make({"dt": 0.12})        # ran to the end before, density contrast 0.16, nothing said


def test_the_case_file_loads_with_its_stated_geometry():
    from pathlib import Path
    s = Setup.load(Path(__file__).parents[1] / "cases" / "hybrid-obstructed-channel" / "obstructed.toml")
    assert s.hole == (12.0, 28.0) and s.dt_comm == pytest.approx(7.2) and s.block == (19.0, 21.0, 4.0, 6.0)
    assert s.c2 == pytest.approx(16.15) and s.u_max / np.sqrt(s.c2) < 0.3     # Ma < 0.3


REDUCED = dict(h=0.5, h_ref=0.25, lz=3.0, t_transient=144.0, t_sample=216.0)


def test_reduced_hybrid_obstructed_channel_against_all_continuum():
    """The reduced case (continuum h = 0.5, reference h = 0.25, a 20 x 10 x 3 patch of 1800 fluid particles,
    50 intervals of 180 steps; about 12 s CPU). Measured (seeds 1, 2, 3): profile errors 0.0026 / 0.0023 /
    0.0059 (x = 5), 0.0063 / 0.0103 / 0.016 (x = 35), 0.084 / 0.142 / 0.170 (x = 20, the DPD bins of a short
    run: the seed spread), patch_flux_ratio 0.967 / 0.968 / 0.971."""
    m = run(Setup.make(REDUCED), log=None)
    assert m["mass_mismatch"] == 0.0 and m["inserted"] == m["deleted"] == 0.0
    assert m["profile_error_5"] < 0.01          # upstream: the continuum, its data downstream from the particles
    assert m["profile_error_35"] < 0.02         # downstream of the patch, in the wake
    assert m["profile_error_20"] < 0.2          # through the obstacle: the DPD bins themselves
    assert 0.93 < m["patch_flux_ratio"] < 1.02 and m["obstacle_hits"] > 0


@pytest.mark.slow
def test_full_hybrid_obstructed_channel():
    """The case's full size (measured seed 1: 0.0039, 0.068, 0.009; 36 s CPU)."""
    from pathlib import Path
    s = Setup.load(Path(__file__).parents[1] / "cases" / "hybrid-obstructed-channel" / "obstructed.toml")
    m = run(s, log=None)
    assert m["mass_mismatch"] == 0.0
    assert m["profile_error_5"] < 0.01 and m["profile_error_35"] < 0.02 and m["profile_error_20"] < 0.1
    assert 0.95 < m["patch_flux_ratio"] < 1.01
