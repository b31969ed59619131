"""SPH solver: kernels, pair passes against brute-force numpy, EOS, walls, single-resolution flows."""
import numpy as np
import pytest

from couplet.solvers.sph import kernels as K
from couplet.solvers.sph import physics as P
from couplet.solvers.sph.analytic import couette, poiseuille
from couplet.solvers.sph.build import build
from couplet.solvers.sph.config import Params, Problem
from couplet.solvers.sph.system import Fluid, SphSystem, WallGroup

KINDS = sorted(K.KINDS.items())


# ---------------------------------------------------------------------------- kernels
@pytest.mark.parametrize("name,kind", KINDS)
@pytest.mark.parametrize("dim", [2, 3])
def test_kernel_normalised(name, kind, dim):
    rc = 1.7
    r = np.linspace(0.0, rc, 40001)
    w, f = K.w_and_f_array(kind, r, rc, K.norm(kind, dim, rc))
    shell = 2 * np.pi * r if dim == 2 else 4 * np.pi * r ** 2
    assert np.trapezoid(w * shell, r) == pytest.approx(1.0, abs=1e-7)
    # the second moment of F: int F r^2 dV = D (what makes the viscous sum nu lap v)
    assert np.trapezoid(f * r ** 2 * shell, r) == pytest.approx(dim, rel=1e-6)


@pytest.mark.parametrize("name,kind", KINDS)
def test_kernel_matches_reference_and_derivative(name, kind):
    rc = 0.9
    r = np.linspace(1e-3, rc * 1.2, 997)
    w, f = K.w_and_f_array(kind, r, rc, K.norm(kind, 2, rc))
    w_ref, dw_ref = K.kernel_np(kind, r, rc, 2)
    np.testing.assert_allclose(w, w_ref, rtol=1e-12, atol=1e-12 * w_ref.max())
    np.testing.assert_allclose(f, -dw_ref / r, rtol=1e-10, atol=1e-10 * f.max())
    # dW/dr of the reference against a finite difference of W
    h = 1e-6
    wp, _ = K.kernel_np(kind, r + h, rc, 2)
    wm, _ = K.kernel_np(kind, r - h, rc, 2)
    np.testing.assert_allclose(dw_ref, (wp - wm) / (2 * h), atol=1e-6 * abs(dw_ref).max())
    assert w[r >= rc].max() == 0.0 and f[r >= rc].max() == 0.0
    # F is finite and continuous at r -> 0
    _, f0 = K.w_and_f_array(kind, np.array([0.0, 1e-9 * rc]), rc, 1.0)
    assert np.isfinite(f0).all() and f0[0] == pytest.approx(f0[1], rel=1e-6)


@pytest.mark.parametrize("name,kind", KINDS)
def test_lattice_number_density(name, kind):
    # a particle of a perfect square lattice sees d = 1 / cell area to a fraction of a percent
    for dim in (2, 3):
        assert K.lattice_sum(kind, dim, 3.0, 1.0) == pytest.approx(1.0, rel=6e-3)


def test_unknown_kernel_is_an_error():
    with pytest.raises(ValueError, match="known"):
        K.kind_of("cubic")


# ---------------------------------------------------------------------------- pair passes
def _random_fluid(seed=3, walls=False):
    rng = np.random.default_rng(seed)
    dx = 0.1
    L = (1.0, 0.8)
    x = np.stack(np.meshgrid(np.arange(10) * dx + dx / 2, np.arange(8) * dx + dx / 2, indexing="ij"), -1)
    x = x.reshape(-1, 2) + rng.normal(0, 0.02, (80, 2))
    types = np.zeros(len(x), np.int32)
    wall_groups = []
    if walls:
        x[:, 1] = np.clip(x[:, 1], 0.01, 0.79)
        xw = np.stack(np.meshgrid(np.arange(10) * dx + dx / 2, -np.arange(1, 4) * dx + dx / 2, indexing="ij"), -1)
        xt = xw.reshape(-1, 2) * [1, -1] + [0, 0.8]
        x = np.concatenate([x, xw.reshape(-1, 2), xt])
        types = np.concatenate([types, np.full(30, 1), np.full(30, 2)]).astype(np.int32)
        wall_groups = [WallGroup("plane", (1, 0.0, 1)), WallGroup("plane", (1, 0.8, -1), (0.7, 0.0, 0.0))]
    x[:, 0] %= L[0]
    v = rng.normal(0, 1, x.shape)
    v[types > 0] = 0.0
    v[types == 2, 0] = 0.7
    return x, v, types, L, wall_groups


@pytest.mark.parametrize("walls", [False, True])
@pytest.mark.parametrize("form", ["espanol", "morris"])
def test_density_and_forces_match_brute_force(walls, form):
    x, v, types, L, groups = _random_fluid(walls=walls)
    rc = 0.3
    fl = Fluid(dim=2, mass=0.01, rho0=1.0, eta=0.7, c=10.0, rc=rc, walls=groups, viscous_form=form,
               p_back=0.5)
    lo = np.array([0.0, -0.4])
    box = (L[0], 1.6) if walls else L
    periodic = (True, False) if walls else (True, True)
    sysm = SphSystem(None, box, periodic, fl, dt=1e-3, origin=lo if walls else None)
    sysm.add(x, v, np.arange(len(x)), types)
    sysm.start()
    p = sysm.p
    n = p.n
    inv = np.argsort(p.id[:n])
    x3 = np.c_[x, np.zeros(len(x))]
    v3 = np.c_[v, np.zeros(len(x))]
    box_ref = (L[0], 10.0 if walls else L[1], 1.0)
    d_ref = P.density_np(x3, box_ref, (True, not walls, False), K.QUINTIC, rc, 2)
    np.testing.assert_allclose(sysm.d[:n][inv], d_ref, rtol=1e-12)
    pres = P.pressure_np(d_ref, fl.mass, fl.rho0, fl.p0, fl.gamma, fl.p_back)
    np.testing.assert_allclose(sysm.pres[:n][inv], pres, rtol=1e-10, atol=1e-10 * abs(pres).max())
    walls_np = [(0, w.row()[1], w.velocity) for w in groups]
    f_ref = P.forces_np(x3, v3, d_ref, pres, types, box_ref, (True, not walls, False), K.QUINTIC,
                        rc, 2, fl.eta, walls_np, fl.beta_max, form)
    np.testing.assert_allclose(p.f[:n][inv], f_ref, atol=1e-10 * abs(f_ref).max())
    # pairwise forces: momentum of fluid + walls is conserved exactly (no noise)
    assert abs(p.f[:n].sum(0)).max() < 1e-10 * abs(p.f[:n]).max()


def test_noise_has_the_fluctuation_dissipation_covariance():
    # random pair force for one pair: covariance 2 kT gamma (A (1 - ee) + (A + B) ee) / dt
    fl = Fluid(dim=2, mass=1.0, rho0=1.0, eta=0.8, c=10.0, rc=1.0, kT=0.3)
    sysm = SphSystem(None, (3.0, 3.0), (True, True), fl, dt=1e-2)
    e = np.array([0.6, 0.8])
    sysm.add(np.array([[1.0, 1.0], [1.0, 1.0] - 0.5 * e]), np.zeros((2, 2)), [5, 9], [0, 0])
    samples = []
    for step in range(4000):
        sysm.step_count = step
        sysm._rebuild()
        sysm.pres[:2] = 0.0
        sysm._forces()
        i = int(np.flatnonzero(sysm.p.id[:2] == 5)[0])
        samples.append(sysm.p.f[i, :2].copy())
    f = np.array(samples)
    A, B = P.viscous_coefficients(2)
    _, F = K.w_and_f_array(K.QUINTIC, np.array([0.5]), 1.0, K.norm(K.QUINTIC, 2, 1.0))
    gam = fl.eta * F[0] / (sysm.d[0] * sysm.d[1])
    ee = np.outer(e, e)
    expect = 2 * fl.kT * gam * (A * (np.eye(2) - ee) + (A + B) * ee) / sysm.dt
    np.testing.assert_allclose(np.cov(f.T), expect, rtol=0.08, atol=0.03 * expect.max())
    assert abs(f.mean(0)).max() < 4 * np.sqrt(expect.max() / len(f))


def test_tait_equation_of_state():
    d = np.array([90.0, 100.0, 110.0])
    out = np.zeros(3)
    P.tait_pressure(d, 0.01, 1.0, 100.0 / 7.0, 7.0, 0.5, out, 3)
    np.testing.assert_allclose(out, 100.0 / 7.0 * ((d * 0.01) ** 7 - 1) + 0.5)
    P.tait_pressure(d, 0.01, 1.0, 3.0, 1.0, 0.0, out, 3)
    np.testing.assert_allclose(out, 3.0 * (d * 0.01 - 1))


# ---------------------------------------------------------------------------- flows
def test_start_up_series_reference_value():
    assert couette(np.array([0.9]), 0.01, 1.0, 1.0, 1.0)[0] == pytest.approx(0.47950, abs=5e-6)


def _run_poiseuille(dx, form, t_end=0.1):
    pr = Problem(kind="poiseuille", box=(0.4, 1.0), eta=1.0, c=10.0, g=(8.0, 0.0), viscous_form=form)
    setup = build(pr, Params(spacing=dx, problem=pr))
    s = setup.system
    s.start()
    for _ in range(int(round(t_end / setup.dt))):
        s.step()
    rows = s.fluid_rows()
    y = s.physical(rows)[:, 1]
    err = s.p.v[rows, 0] - poiseuille(y, s.t, 8.0, 1.0, 1.0)
    return np.sqrt(np.mean(err ** 2)), np.abs(s.p.v[rows, 1]).max()


def test_poiseuille_against_the_series():
    # 20 particles across, t = 0.1 (half-developed): Morris' friction within 0.5 % of u_max = 1;
    # the Espanol-Revenga form carries its lattice bias (its (e.v)e term sums to 0.958 of the
    # continuum on a square lattice with rc = 3 spacing), about 1.5 %
    err_m, vy = _run_poiseuille(0.05, "morris")
    assert err_m < 5e-3 and vy < 1e-3
    err_e, _ = _run_poiseuille(0.05, "espanol")
    assert 5e-3 < err_e < 2.5e-2


def test_sdpd_temperature_equals_kT():
    # thermal fluctuations: <m v^2> / D per particle equals the input kT (fluctuation-dissipation)
    kT = 1e-3
    pr = Problem(kind="periodic", box=(0.5, 0.5), eta=0.1, c=10.0, kT=kT)
    s = build(pr, Params(spacing=0.025, problem=pr)).system
    s.start()
    temps = []
    for step in range(900):
        s.step()
        if step >= 200 and step % 5 == 0:
            rows = s.fluid_rows()
            temps.append(s.fluid.mass * (s.p.v[rows, :2] ** 2).sum() / (2 * len(rows)))
    assert np.mean(temps) == pytest.approx(kT, rel=0.04)
    rows = s.fluid_rows()
    assert abs(s.p.v[rows, :2].sum(0)).max() < 1e-9 * len(rows)   # momentum stays zero


def test_dt_above_the_stability_limit_is_refused():
    pr = Problem(kind="couette", box=(0.25, 1.0))
    with pytest.raises(ValueError, match="viscosity .* limit"):
        build(pr, Params(spacing=0.025, dt=4e-4, problem=pr))
    build(pr, Params(spacing=0.025, dt=4e-4, check_dt=False, problem=pr))


@pytest.mark.parametrize("name,kind", [("quintic", K.QUINTIC), ("wendland_c4", K.WENDLAND_C4)])
def test_3d_density_and_forces_match_brute_force(name, kind):
    rng = np.random.default_rng(5)
    L = 0.6
    g = (np.arange(6) + 0.5) * 0.1
    x = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3) + rng.normal(0, 0.015, (216, 3))
    x %= L
    v = rng.normal(0, 1, x.shape)
    rc = 0.25
    fl = Fluid(dim=3, mass=1e-3, rho0=1.0, eta=0.3, c=5.0, rc=rc, kernel=name, p_back=0.2)
    s = SphSystem(None, (L, L, L), (True, True, True), fl, dt=1e-3)
    s.add(x, v, np.arange(len(x)), np.zeros(len(x), np.int32))
    s.start()
    n = s.p.n
    inv = np.argsort(s.p.id[:n])
    d_ref = P.density_np(x, (L, L, L), (True, True, True), kind, rc, 3)
    np.testing.assert_allclose(s.d[:n][inv], d_ref, rtol=1e-12)
    pres = P.pressure_np(d_ref, fl.mass, fl.rho0, fl.p0, fl.gamma, fl.p_back)
    f_ref = P.forces_np(x, v, d_ref, pres, np.zeros(len(x), int), (L, L, L), (True, True, True), kind, rc, 3,
                        fl.eta)
    np.testing.assert_allclose(s.p.f[:n][inv], f_ref, atol=1e-10 * abs(f_ref).max())


def test_normal_pressure_correction_matches_brute_force():
    # a band of "Gamma" particles (inward normal +y below y = 0.3, -y above y = 0.6): between a free
    # and a Gamma particle the normal part of the conservative force on the free one is kept only
    # when it points away from c; low densities in Gamma (p < 0) make most of those pairs attract
    x, v, types, L, _ = _random_fluid(seed=5)
    rc = 0.3
    fl = Fluid(dim=2, mass=0.01, rho0=1.0, eta=0.7, c=10.0, rc=rc)
    nrm = np.zeros((len(x), 3))
    nrm[x[:, 1] < 0.3, 1] = 1.0
    nrm[x[:, 1] > 0.6, 1] = -1.0

    class Normals:            # a constraint that only gives the normals (every row FLUID)
        def classify(self, s):
            s.mode[:s.p.n] = 0

        def impose(self, s, t):
            pass

        def after_density(self, s):
            pass

        def normals(self, s):
            return nrm[s.p.id[:s.p.n]]

    sysm = SphSystem(None, L, (True, True), fl, dt=1e-3, constraint=Normals())
    sysm.add(x, v, np.arange(len(x)), types)
    sysm.start()
    p = sysm.p
    n = p.n
    inv = np.argsort(p.id[:n])
    x3, v3 = np.c_[x, np.zeros(len(x))], np.c_[v, np.zeros(len(x))]
    box = (L[0], L[1], 1.0)
    d = sysm.d[:n][inv]
    pres = sysm.pres[:n][inv]
    f_ref = P.forces_np(x3, v3, d, pres, types, box, (True, True, False), K.QUINTIC, rc, 2, fl.eta,
                        normals=nrm)
    np.testing.assert_allclose(p.f[:n][inv], f_ref, atol=1e-10 * abs(f_ref).max())
    plain = P.forces_np(x3, v3, d, pres, types, box, (True, True, False), K.QUINTIC, rc, 2, fl.eta)
    free = np.abs(nrm).sum(1) == 0
    assert abs(f_ref - plain)[free].max() > 1e-3 * abs(plain).max()       # the rule acted
    np.testing.assert_allclose(f_ref[free, 0], plain[free, 0], atol=1e-10 * abs(plain).max())   # tangential kept


def test_morris_carrier_matches_numpy():
    x, v, types, L, groups = _random_fluid(seed=4, walls=True)
    groups = groups + [WallGroup("cylinder", (0.5, 0.4, 0.1))]
    types = types.copy()
    types[:5] = 3
    rows = [w.row() for w in groups]
    gkind = np.array([k for k, _ in rows], np.int64)
    gpar = np.array([r for _, r in rows], float)
    x3 = np.c_[x, np.zeros(len(x))]
    c = P.morris_carrier(x3, types.astype(np.int32), gkind, gpar, 1e-12)
    np.testing.assert_allclose(c, P.morris_carrier_np(x3, types, gkind, gpar, 1e-12), rtol=1e-13)
    assert (c[types == 0] > 0).all() and (c[types > 0] <= 0).all()
