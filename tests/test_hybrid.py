"""Hybrid particle-continuum coupling: particle boundaries, constraint dynamics, the DPD+FDM case."""
from types import SimpleNamespace

import numpy as np
import pytest
from case_runs import assert_reduced_hybrid, couplet_run

from couplet.run.case import load_case
from couplet.interface.errors import ConfigError
from couplet.solvers.dpd.config import CouplingParams, Params
from couplet.solvers.dpd.hybrid import check_schedule, measured_rdf
from couplet.solvers.particles.boundaries import (OpenBoundary, TangentialForce, boundary_pressure_force,
                                                  dpd_conservative, virial_excess_pressure)
from couplet.solvers.particles.constraints import CONSTRAINTS, make_constraint
from couplet.solvers.particles.state import Particles

# p and kT of the standard DPD fluid (rho 3, a 25, gamma 4.5) with velocity-Verlet at dt = 0.04:
# LAMMPS, as cases/dpd-equilibrium/README.md lists them (23.84, 1.028)
P_REF, KT_REF = 23.84, 1.028


@pytest.fixture(scope="module")
def rdf():
    r, g, p, kT = measured_rdf(Params(), seed=1)
    return np.concatenate([[0.0], r]), np.concatenate([[0.0], g]), p, kT


def test_boundary_pressure_force_integrates_to_the_excess_pressure(rdf):
    """int_0^rc n F_w(h) dh = p - n kT with the measured g(r): within 1 % of this project's (LAMMPS's)
    23.84 - 3 x 1.028 (the rest is the dissipative and random pairs' virial at dt = 0.04, which F_w
    leaves out) and within 0.1 % of the virial integral of the same g; with g = 1 it is 14 % high."""
    r, g, p, kT = rdf
    fr = dpd_conservative(r, 25.0, 1.0)
    h = np.linspace(0.0, 1.0, 401)
    integral = np.trapezoid(3.0 * boundary_pressure_force(h, r, g, 3.0, fr), h)
    assert integral == pytest.approx(P_REF - 3.0 * KT_REF, rel=0.01)
    assert integral == pytest.approx(p - 3.0 * kT, rel=0.01)          # the same run's pressure
    assert integral == pytest.approx(virial_excess_pressure(r, g, 3.0, fr), rel=1e-3)
    flat = np.trapezoid(3.0 * boundary_pressure_force(h, r, np.ones_like(g), 3.0, fr), h)
    assert flat == pytest.approx(2 * np.pi / 3 * 9 * 25 / 20, rel=1e-3)   # (2 pi/3) n^2 a rc^4 / 20 = 23.56
    assert flat / integral - 1.0 > 0.1


def _scene(n=4000, seed=3, layer=(4.0, 5.0)):
    rng = np.random.default_rng(seed)
    p = Particles(n)
    x = rng.random((n, 3)) * [6.0, 5.0, 6.0]
    p.set_local(x, rng.normal(0.0, 1.0, (n, 3)), np.arange(n), np.zeros(n, np.int32))
    p.f[:n] = rng.normal(0.0, 5.0, (n, 3))
    sim = SimpleNamespace(system=SimpleNamespace(p=p), dec=SimpleNamespace(allreduce=lambda a: np.array(a, float)),
                          n_fluid=1)
    return sim, p


def _sub_means(p, y0=4.0, y1=5.0, nsub=4, what="v"):
    a = getattr(p, what)[: p.n]
    y = p.x[: p.n, 1]
    k = np.floor((y - y0) / (y1 - y0) * nsub).astype(int)
    return np.array([a[(k == j) & (y >= y0)].mean(axis=0) for j in range(nsub)])


def test_constraint_registry_and_each_method():
    """least_constraint: one full step brings every sub-layer's tangential mean to V exactly
    (round-off); relaxation: by the fraction eps (neither touches the normal force); flux: the added force sums to tau A; maxwell_buffer: mean V(y)
    and kT within 4 standard errors; particles outside the layer untouched."""
    assert sorted(CONSTRAINTS) == ["flux", "least_constraint", "maxwell_buffer", "relaxation"]
    dt, V = 0.04, (0.2, 0.6)
    target = 0.2 + 0.4 * (np.arange(4) + 0.5) / 4
    for name in CONSTRAINTS:
        sim, p = _scene()
        f0, v0 = p.f[: p.n].copy(), p.v[: p.n].copy()
        c = make_constraint(name, (4.0, 5.0), 36.0, 1.0, 1.0, dt, eps=0.1)
        c.set_target(*V, tau=0.3)
        before = _sub_means(p)
        c.forces(sim)
        outside = p.x[: p.n, 1] < 4.0
        assert np.array_equal(p.f[: p.n][outside], f0[outside])
        dv_step = (p.f[: p.n] - f0) * dt                      # what the constraint adds over one step
        if name == "least_constraint":
            p.v[: p.n] += p.f[: p.n] * dt                     # a full step's kick with the total force
            np.testing.assert_allclose(_sub_means(p)[:, 0], target, atol=1e-12)
            np.testing.assert_allclose(_sub_means(p)[:, 2], 0.0, atol=1e-12)
            np.testing.assert_array_equal(p.f[: p.n, 1], f0[:, 1])        # the normal direction untouched
        elif name == "relaxation":
            p.v[: p.n] += dv_step
            np.testing.assert_allclose(_sub_means(p)[:, 0] - before[:, 0], 0.1 * (target - before[:, 0]), atol=1e-12)
            np.testing.assert_array_equal(p.f[: p.n, 1], f0[:, 1])
        elif name == "flux":
            assert dv_step[:, 0].sum() / dt == pytest.approx(0.3 * 36.0, rel=1e-12)
            assert np.abs(dv_step[:, 1:]).max() == 0.0
        else:
            assert np.array_equal(p.f[: p.n], f0)
            c.after_step(sim)
            assert np.array_equal(p.v[: p.n][outside], v0[outside])
            inside = ~outside
            y = p.x[: p.n, 1][inside]
            resid = p.v[: p.n, 0][inside] - (0.2 + 0.4 * (y - 4.0))
            assert abs(resid.mean()) < 4.0 / np.sqrt(inside.sum())
            peculiar = p.v[: p.n][inside] - np.c_[0.2 + 0.4 * (y - 4.0), 0 * y, 0 * y]
            assert np.mean(peculiar ** 2) == pytest.approx(1.0, abs=4 * np.sqrt(2.0 / (3 * inside.sum())))


def test_open_boundary_ledger_is_exact():
    """Ballistic through-flow upward at v_n = 0.5: inserted at the bottom by flux, deleted beyond the top;
    per interval inserted - deleted = change in N exactly; the density stays near n; and an insertion
    keeps min_distance from every particle and from the others it inserts."""
    rng = np.random.default_rng(5)
    box, n = np.array([5.0, 6.0, 5.0]), 3.0
    n0 = int(n * box.prod())
    p = Particles(4 * n0)
    x = rng.random((n0, 3)) * box
    v = rng.normal(0.0, 0.1, (n0, 3)) + [0.0, 0.5, 0.0]
    p.set_local(x, v, np.arange(n0), np.zeros(n0, np.int32))
    inlet = OpenBoundary(0.0, "bottom", box, n, kT=0.01, depth=0.05, min_distance=0.05, seed=2)
    outlet = OpenBoundary(6.0, "top", box, n, kT=0.01)
    dt = 0.02
    mismatch, n_start, start = [], p.n_local, (0, 0)
    for step in range(1, 601):
        p.x[: p.n] += p.v[: p.n] * dt
        outlet.delete(p, 1)
        inlet.delete(p, 1)            # nothing goes out through the inlet at this speed; counted anyway
        inlet.insert(p, 0.5, [0.0, 0.5, 0.0], dt)
        if step % 50 == 0:            # the interval's ledger of both boundaries against the count
            tot = (inlet.ledger["inserted"] + outlet.ledger["inserted"],
                   inlet.ledger["deleted"] + outlet.ledger["deleted"])
            mismatch.append((tot[0] - start[0]) - (tot[1] - start[1]) - (p.n_local - n_start))
            n_start, start = p.n_local, tot
    assert mismatch == [0] * 12
    assert outlet.ledger["deleted"] > 100 and inlet.ledger["deleted"] == 0
    inserted = inlet.ledger["inserted"]
    assert inserted == pytest.approx(n * 25.0 * 0.5 * 600 * dt, abs=1.0)
    ins = p.x[: p.n][p.id[: p.n] >= n0]
    assert p.n_local / box.prod() == pytest.approx(n, rel=0.05)
    assert len(ins) > 100
    dense = OpenBoundary(0.0, "bottom", box, n, kT=1.0, depth=1.0, min_distance=0.3, seed=4)
    before = p.n
    got = dense.insert(p, 1.0, [0.0, 0.0, 0.0], 0.2)                # 15 particles in one go
    assert got == 15 and p.n == before + 15
    new, old = p.x[before: p.n], p.x[: before]
    d = new[:, None, :] - np.concatenate([old, new])[None, :, :]
    d[..., [0, 2]] -= box[[0, 2]] * np.rint(d[..., [0, 2]] / box[[0, 2]])
    r = np.sqrt((d ** 2).sum(-1))
    r[np.arange(15), before + np.arange(15)] = np.inf
    assert r.min() >= 0.3


def test_tangential_force_damps():
    """The PI form F_t = -(C e + I) w(h) drives a layer's mean velocity to u_BC against a constant
    drag (-0.3 per particle, standing in for the fluid's stress): a toy layer without pair forces
    (v += F dt); the error falls below 1 % of the first interval's, and I balances the drag."""
    rng = np.random.default_rng(1)
    n = 600
    p = Particles(n)
    p.set_local(rng.random((n, 3)) * [5.0, 1.0, 5.0], rng.normal(0.0, 0.05, (n, 3)), np.arange(n),
                np.zeros(n, np.int32))
    t = TangentialForce(1.0, 1.0, u_bc=0.4, gain=2.0, interval=0.2)
    errors = []
    for _ in range(40):
        for _ in range(20):
            p.f[: n] = 0.0
            p.f[: n, 0] = -0.3
            t.apply(p, 1)
            p.v[: n] += p.f[: n] * 0.01
            t.sample(p, 1)
        errors.append(abs(t.adapt(t.sum.copy())))
    assert errors[-1] < 0.01 * errors[0]
    assert t.integral == pytest.approx(-0.3, rel=0.01)


def test_config_refusals():
    """A particle region thinner than rc + the layer, eps > 1, and a relaxation time longer than dt_comm."""
    with pytest.raises(ValueError, match="rc \\+ coupling.layer"):
        Params(box=(6.0, 2.5, 6.0), walls=True, coupling=CouplingParams(constraint="relaxation", layer=1.0))
    with pytest.raises(ConfigError, match="eps"):
        load_case("hybrid-couette-dpd-fdm", ["coupling.eps=1.5"])
    with pytest.raises(ConfigError, match="rc \\+ coupling.layer"):       # at load, i.e. at `couplet check`
        load_case("hybrid-couette-dpd-fdm", ["domains.dpd.params.box=[10.0, 2.5, 10.0]"])
    with pytest.raises(ConfigError, match="relaxation time"):      # at load, i.e. at `couplet check`
        load_case("hybrid-couette-dpd-fdm", ["coupling.eps=0.004"])
    c = load_case("hybrid-couette-dpd-fdm").domains["dpd"].params.coupling
    assert check_schedule(c, 0.04, 7.2, 7.2 * 10) == 180


REDUCED = ["domains.dpd.params.box=[6.0, 6.0, 6.0]", "domains.fdm.params.channel.y0=3.0",
           "domains.fdm.params.channel.L=10.0", "domains.fdm.params.channel.ny=40", "run.t_end=583.2",
           "domains.fdm.params.channel.windows=3"]


def _run_case(tmp_path, *overrides):
    return couplet_run("hybrid-couette-dpd-fdm", tmp_path, *REDUCED, *overrides)


def test_hybrid_couette_reduced(tmp_path):
    """L_p = 5, H = 13, 6 x 6 area (648 particles), t nu/H^2 = 1, least constraint: mean error within
    10 % of U at each time (one realisation of 540 fluid particles: the cell means' noise is about
    0.03-0.05), density near the line flat to 5 %, no particle gained or lost."""
    m = _run_case(tmp_path, "coupling.constraint=least_constraint")["metrics"]
    assert_reduced_hybrid(m, tmp_path)


@pytest.mark.slow
@pytest.mark.timeout(3600)
@pytest.mark.parametrize("method", sorted(CONSTRAINTS))
def test_hybrid_couette_full(tmp_path, method):
    """Full size (H = 28, 3300 particles, t nu/H^2 = 1, 4-5 min on one busy core): the case's own checks."""
    m = couplet_run("hybrid-couette-dpd-fdm", tmp_path, f"coupling.constraint={method}", timeout=1800)["metrics"]
    assert m["max_mean_error"] < 0.05 and m["density_flatness"] < 0.05 and m["mass_mismatch"] == 0


@pytest.mark.slow
@pytest.mark.timeout(1800)
def test_hybrid_poiseuille_reduced_flux(tmp_path):
    """Reduced Poiseuille (H = 13, g = 0.0138: peak 1.0): the steady flux within 2 % and the steady
    profile within 5 % of the peak (the transient is lag-limited at this size: g dt_comm = 0.1)."""
    m = couplet_run("hybrid-poiseuille-dpd-fdm", tmp_path, *REDUCED, "domains.dpd.params.body_force=0.0138",
                    "domains.fdm.params.channel.forcing=0.0138", "coupling.constraint=least_constraint")["metrics"]
    assert m["flux_error"] < 0.02 and m["mean_error_steady"] < 0.05 and m["mass_mismatch"] == 0


def test_bottom_truncation_line_and_layer_mirror_the_top():
    """A bottom line (fluid above) is the top line's mirror image: reflection, F_w and the flux
    constraint's force (-tau A, its ramp rising towards the line) of a scene mirrored about y = 2.5."""
    from couplet.solvers.particles.boundaries import TruncationLine

    r = np.linspace(0.0, 1.2, 121)
    g = np.where(r < 0.3, 0.0, 1.0)
    fr = dpd_conservative(r, 25.0)
    top = TruncationLine(5.0, 1.0, 3.0, r, g, fr, side="top")
    bottom = TruncationLine(0.0, 1.0, 3.0, r, g, fr, side="bottom")
    sim_t, pt = _scene(layer=(4.0, 5.0))
    sim_b, pb = _scene(layer=(4.0, 5.0))
    pb.x[: pb.n, 1] = 5.0 - pt.x[: pt.n, 1]
    pb.v[: pb.n, 1] = -pt.v[: pt.n, 1]
    pt.x[:5, 1] = 5.0 + 0.1 * np.arange(1, 6)           # five beyond each line
    pb.x[:5, 1] = -0.1 * np.arange(1, 6)
    assert top.reflect(pt, 1) == bottom.reflect(pb, 1) == 5
    np.testing.assert_allclose(pb.x[: pb.n, 1], 5.0 - pt.x[: pt.n, 1], atol=1e-12)
    np.testing.assert_array_equal(pb.v[: pb.n, 1], -pt.v[: pt.n, 1])
    pt.f[: pt.n] = 0.0
    pb.f[: pb.n] = 0.0
    top.apply(pt, 1)
    bottom.apply(pb, 1)
    assert np.abs(pt.f[: pt.n, 1]).max() > 1.0
    np.testing.assert_allclose(pb.f[: pb.n, 1], -pt.f[: pt.n, 1], atol=1e-12)
    ct = make_constraint("flux", (4.0, 5.0), 36.0, 1.0, 1.0, 0.04, line="top")
    cb = make_constraint("flux", (0.0, 1.0), 36.0, 1.0, 1.0, 0.04, line="bottom")
    for c, sim, p in ((ct, sim_t, pt), (cb, sim_b, pb)):
        p.f[: p.n] = 0.0
        c.set_target(0.0, 0.0, tau=0.3)
        c.forces(sim)
    assert pt.f[: pt.n, 0].sum() == pytest.approx(0.3 * 36.0, rel=1e-12)
    np.testing.assert_allclose(pb.f[: pb.n, 0], -pt.f[: pt.n, 0], atol=1e-12)


def test_two_truncated_sides_are_configuration():
    """bottom = top = "truncation": a required target port per side (the flux method: a stress port
    too), twice rc + layer of region needed, and the two sides' fields must differ."""
    from couplet.solvers.particles.coupling_params import coupling_ports

    c = CouplingParams(constraint="flux", bottom="truncation", top="truncation", bottom_target="u_particle_md")
    required = sorted(p.name for p in coupling_ports(c) if p.required)
    assert required == ["tau_continuum", "tau_continuum_bottom", "u_continuum", "u_particle_md"]
    assert c.min_region(1.0) == 4.0
    Params(box=(6.0, 4.0, 6.0), walls=True, coupling=c)
    with pytest.raises(ValueError, match="rc \\+ coupling.layer"):
        Params(box=(6.0, 3.5, 6.0), walls=True, coupling=c)
    with pytest.raises(ValueError, match="must differ"):
        CouplingParams(constraint="relaxation", bottom="truncation", bottom_target="u_continuum")
    with pytest.raises(ValueError, match="at least one side"):
        CouplingParams(constraint="relaxation", top="wall")


def _steady_cells(run_dir):
    """The DPD cell means over the last half of the intervals, and their standard errors from 4 blocks of them."""
    h = np.load(run_dir / "dpd" / "history.npz")
    u = h["u"][len(h["u"]) // 2:]
    blocks = np.array([b.mean(axis=0) for b in np.array_split(u, 4)])
    return u.mean(axis=0), blocks.std(axis=0, ddof=1) / 2.0


@pytest.mark.slow
@pytest.mark.timeout(1800)
@pytest.mark.parametrize("method", sorted(CONSTRAINTS))
def test_hybrid_couette_two_ranks_across_the_layer(tmp_path, method):
    """The reduced Couette case with the DPD program on 2 ranks split along x (every rank holds part of
    the constraint layer: its sums are reduced over the ranks) against 1 rank: the steady cell means
    agree within 4 combined standard errors (plus 1 % of U); both runs keep the reduced case's mean
    tolerance and mass, and a density ripple below 6 % (12 % for the Maxwell buffer, whose reset layer
    leaves a larger ripple at this size: measured 0.052 / 0.095 / 0.079 for seeds 1-3 on 1 rank, 0.100 and
    0.085 for seeds 1 and 2 on 2 ranks)."""
    flat = 0.12 if method == "maxwell_buffer" else 0.06
    means = []
    for ranks, grid in ((1, "[1, 1, 1]"), (2, "[2, 1, 1]")):
        out = tmp_path / f"r{ranks}"
        m = _run_case(out, f"coupling.constraint={method}", f"domains.dpd.ranks={ranks}",
                      f"domains.dpd.params.grid={grid}")["metrics"]
        assert m["max_mean_error"] < 0.10 and m["density_flatness"] < flat and m["mass_mismatch"] == 0
        means.append(_steady_cells(out))
    (u1, e1), (u2, e2) = means
    assert np.all(np.abs(u1 - u2) < 4.0 * np.hypot(e1, e2) + 0.02)


def test_maxwell_buffer_tangential_reset_keeps_the_normal_velocity():
    """maxwell_reset = "tangential": v_x about V(y) and v_z drawn anew in the layer, v_y untouched."""
    sim, p = _scene()
    v0 = p.v[: p.n].copy()
    c = make_constraint("maxwell_buffer", (4.0, 5.0), 36.0, 1.0, 1.0, 0.04, maxwell_reset="tangential")
    c.set_target(0.2, 0.6)
    c.after_step(sim)
    inside = p.x[: p.n, 1] >= 4.0
    np.testing.assert_array_equal(p.v[: p.n, 1], v0[:, 1])
    assert not np.any(p.v[: p.n, 0][inside] == v0[:, 0][inside])
    np.testing.assert_array_equal(p.v[: p.n][~inside], v0[~inside])


def test_dpd_region_truncated_on_both_sides_runs():
    """The Triple-Decker's middle layer as configuration: a DPD region [0, 8) with truncation lines at
    both ends (no frozen wall), least-constraint layers at each, targets 0-0.1 and 0.7-0.8: after 300
    steps every particle is inside, none gained or lost, each line reflected some, and the bottom and
    top unit slabs sit below and above the middle of the profile."""
    from couplet.solvers.dpd.hybrid import make_truncation
    from couplet.solvers.dpd.simulation import DPDSimulation
    from couplet.solvers.particles.constraints import Layers

    c = CouplingParams(constraint="least_constraint", bottom="truncation", top="truncation",
                       bottom_target="u_particle_md")
    P = Params(box=(6.0, 8.0, 6.0), walls=True, coupling=c)
    lines, _ = make_truncation(P, 1)
    sim = DPDSimulation(P, None, seed=1, truncation=lines)
    assert (sim.walls.y_lo, sim.walls.y_hi) == (0.0, 8.0) and sim.n_total == 864     # no frozen particles
    lo = make_constraint("least_constraint", (0.0, 1.0), 36.0, 1.0, 1.0, P.dt, line="bottom")
    hi = make_constraint("least_constraint", (7.0, 8.0), 36.0, 1.0, 1.0, P.dt, line="top")
    lo.set_target(0.0, 0.1)
    hi.set_target(0.7, 0.8)
    sim.constraint = Layers([lo, hi])
    for _ in range(300):
        sim.step()
    p = sim.system.p
    y, vx = p.x[: p.n_local, 1], p.v[: p.n_local, 0]
    assert p.n_local == 864 and y.min() >= 0.0 and y.max() < 8.0
    assert lines[0].crossed > 0 and lines[1].crossed > 0
    assert vx[y < 1.0].mean() == pytest.approx(0.05, abs=0.05)
    assert vx[y >= 7.0].mean() == pytest.approx(0.75, abs=0.05)
