"""The fluctuation tools: Fourier modes, the correlation estimator, fits, equal-time variances, theory."""
import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp
from scipy.linalg import expm

from couplet.solvers.particles import fluctuations as fl
from couplet.solvers.particles import hydrodynamics as hd


def test_mode_sums_and_basis_against_numpy():
    rng = np.random.default_rng(0)
    x, v, m = rng.random((50, 3)) * [10, 5, 5], rng.normal(size=(50, 3)), rng.random(50) + 0.5
    ks = fl.box_wavevectors([10, 5, 5], [(1, 0, 0), (2, 1, 0), (0, 0, 1)])
    s = fl.mode_sums(x, v, m, ks)
    e = np.exp(-1j * x @ ks.T)                                   # (N, K)
    assert np.allclose(s[:, 0] + 1j * s[:, 1], e.sum(0))
    for a in range(3):
        assert np.allclose(s[:, 2 + 2 * a] + 1j * s[:, 3 + 2 * a], (m * v[:, a]) @ e)
    b = fl.mode_basis(ks)
    assert np.allclose(np.einsum("kab,kcb->kac", b, b), np.eye(3))
    assert np.allclose(b[0], np.eye(3))                         # k along x: L = x, T1 = y, T2 = z
    assert np.allclose(np.einsum("kb,kab->ka", ks, b)[:, 1:], 0)   # T1, T2 normal to k
    assert np.allclose(b[1, 2], [0, 0, 1])                      # in-plane k: T2 = z
    with pytest.raises(ValueError, match="non-zero"):
        fl.box_wavevectors([10, 5, 5], [(0, 0, 0)])


def test_correlate_is_the_average_over_all_origins():
    rng = np.random.default_rng(1)
    a = rng.normal(size=(203, 2)) + 1j * rng.normal(size=(203, 2))
    b = rng.normal(size=(203, 2)) + 1j * rng.normal(size=(203, 2))
    c = fl.correlate(a, b, max_lag=12, blocks=5)
    direct = [np.mean(np.conj(a[: len(a) - t]) * b[t:]) for t in range(13)]
    assert np.allclose(c.mean, direct, rtol=1e-12, atol=1e-14)
    assert c.blocks.shape == (5, 13)
    with pytest.raises(ValueError, match="too few"):
        fl.correlate(a, max_lag=50, blocks=5)


def _ou(n, phi, channels, rng):
    """Complex Ornstein-Uhlenbeck series with <z*(t) z(t+tau)> = phi^tau (unit variance)."""
    noise = (rng.normal(size=(n, channels)) + 1j * rng.normal(size=(n, channels))) * np.sqrt((1 - phi ** 2) / 2)
    z = np.empty((n, channels), complex)
    z[0] = (rng.normal(size=channels) + 1j * rng.normal(size=channels)) / np.sqrt(2)
    for i in range(1, n):
        z[i] = phi * z[i - 1] + noise[i]
    return z


def test_transverse_fit_on_an_ou_process_recovers_nu_within_its_block_error():
    """exp(-nu k^2 t) sampled exactly: nu = 0.3 at k = 2 pi/10, 2 channels, 20 000 samples of dt = 0.1.

    Over 8 independent series the fitted nu scatters like the reported block error (within a factor 2),
    the mean is within 3 standard errors of the truth, and the error is near the Cramer-Rao bound of a
    continuously observed OU process, nu sqrt(2 / (nu k^2 T M)) (6.5 % here), within a factor 1.5."""
    k, nu, dt = 2 * np.pi / 10, 0.3, 0.1
    rng = np.random.default_rng(2)
    fits = []
    for _ in range(8):
        z = _ou(20000, np.exp(-nu * k * k * dt), 2, rng)
        corr = fl.correlate(z, max_lag=250, blocks=10)
        nu_fit, err, t_max = fl.fit_transverse(corr, dt, k)
        fits.append((nu_fit, err))
        c, c_err, _ = corr.normalised()
        assert np.all(np.abs(c[:200] - hd.transverse(np.arange(200) * dt, k, nu)) < 5 * c_err[:200] + 1e-12)
    nus, errs = np.array(fits).T
    assert 0.5 < nus.std(ddof=1) / errs.mean() < 2.0
    assert abs(nus.mean() - nu) < 3 * nus.std(ddof=1) / np.sqrt(len(nus))
    bound = nu * np.sqrt(2 / (nu * k * k * 20000 * dt * 2))
    assert 1 / 1.5 < nus.std(ddof=1) / bound < 1.5
    assert 0.7 < t_max * nu * k * k / np.log(1 / 0.2) < 1.3          # the window ends near C = 0.2


def _sound_process(n, dt, k, c, gamma, rng):
    """Exactly sampled Brownian oscillator x' = v, v' = -c^2 k^2 x - 2 Gamma k^2 v + noise (kT = 1):
    v has the longitudinal ACF and x the density ACF of the hydrodynamic theory."""
    a = np.array([[0.0, 1.0], [-(c * k) ** 2, -2 * gamma * k * k]])
    cov = np.diag([1 / (c * k) ** 2, 1.0])
    prop = expm(a * dt)
    chol = np.linalg.cholesky(cov - prop @ cov @ prop.T)
    out = np.empty((n, 2), complex)
    s = np.linalg.cholesky(cov) @ (rng.normal(size=2) + 1j * rng.normal(size=2)) / np.sqrt(2)
    noise = (rng.normal(size=(n, 2)) + 1j * rng.normal(size=(n, 2))) / np.sqrt(2)
    for i in range(n):
        out[i] = s
        s = prop @ s + chol @ noise[i]
    return out


@pytest.mark.parametrize("form,col", [("longitudinal", 1), ("density", 0)])
def test_sound_fit_on_a_brownian_oscillator_recovers_c_and_gamma(form, col):
    """c = 4, Gamma = 0.3 at k = 2 pi/10 (sin term 4.7 %): both within 4 block errors, c within 0.5 %."""
    k, c, gamma, dt = 2 * np.pi / 10, 4.0, 0.3, 0.05
    z = _sound_process(40000, dt, k, c, gamma, np.random.default_rng(3 + col))
    corr = fl.correlate(z[:, col], max_lag=300, blocks=10)
    c_fit, c_err, g_fit, g_err, _ = fl.fit_sound(corr, dt, k, form=form)
    assert abs(c_fit - c) < 4 * c_err and abs(c_fit / c - 1) < 0.005
    assert abs(g_fit - gamma) < 4 * g_err and g_err / gamma < 0.1
    # the leading form without the sin term is visibly off at this k (5 % of the amplitude)
    t = np.arange(60) * dt
    exact = (hd.longitudinal if form == "longitudinal" else hd.density)(t, k, c, gamma)
    assert np.max(np.abs(exact - np.exp(-gamma * k * k * t) * np.cos(c * k * t))) > 0.03


def test_ideal_gas_equal_time_variance_is_kT_over_mN():
    """Independent ideal-gas configurations (N = 200, kT = 1.5, m = 2): <|g_a(k)|^2> = kT m / N for every
    component of 3 wave vectors, exact within 3 standard errors; the error is the expected 1/sqrt(samples)."""
    rng = np.random.default_rng(4)
    n, kT, m, box = 200, 1.5, 2.0, np.array([10.0, 5.0, 5.0])
    ks = fl.box_wavevectors(box, [(1, 0, 0), (2, 0, 0), (1, 1, 0)])
    modes = fl.ModeSeries(ks)
    mass = np.full(n, m)
    for _ in range(4000):
        x = rng.random((n, 3)) * box
        v = rng.normal(0.0, np.sqrt(kT / m), (n, 3))
        modes.add(fl.mode_sums(x, v, mass, ks), n, mass.sum())
    z = modes.array()
    ratio, err = fl.equal_time_variance(z[:, :, 1:], blocks=20)
    ratio, err = ratio * n / (kT * m), err * n / (kT * m)
    assert abs(ratio - 1) < 3 * err
    assert err == pytest.approx(1 / np.sqrt(4000 * 9), rel=0.3)
    rho, rho_err = fl.equal_time_variance(z[:, :, 0], blocks=20)        # S(k) = 1 for the ideal gas
    assert abs(rho * n - 1) < 3 * rho_err * n


def test_ideal_gas_acfs_follow_free_streaming():
    """Free streaming (N = 2000, kT = m = 1, k along x, y and z): each ACF is its particles' self term,
    e.g. C_T(t) = sum_j v_jy^2 cos(k v_jx t) / sum_j v_jy^2 (the Gaussian exp(-(k t)^2 / 2) to O(N^-1/2)), and
    Im <rho*(0) g_L(t)> = -sum_j v_jx sin(k v_jx t) / N^2 (continuity's sign); the estimator's
    cross-particle terms average out over the time origins."""
    rng = np.random.default_rng(5)
    n, box = 2000, np.array([10.0, 10.0, 10.0])
    ks = fl.box_wavevectors(box, [(1, 0, 0), (0, 1, 0), (0, 0, 1)])
    x, v = rng.random((n, 3)) * box, rng.normal(size=(n, 3))
    modes, dt = fl.ModeSeries(ks), 0.1
    for _ in range(3000):
        modes.add(fl.mode_sums(x, v, np.ones(n), ks), n)
        x += v * dt
    z, k = modes.array(), ks[0, 0]
    t = np.arange(41) * dt
    phase = np.cos(k * t[:, None, None] * v[None, :, :])                 # (t, j, direction of k)
    v2 = v ** 2
    t_axes = [(1, 2), (2, 0), (0, 1)]                                    # T1, T2 axes for k along x, y, z
    expect_t = np.mean([(phase[:, :, d] * v2[:, a]).sum(1) / v2[:, a].sum() for d in range(3) for a in t_axes[d]], 0)
    expect_l = np.mean([(phase[:, :, d] * v2[:, d]).sum(1) / v2[:, d].sum() for d in range(3)], 0)
    expect_r = phase.mean(axis=(1, 2))
    c_t, e_t, _ = fl.correlate(z[:, :, 2:].reshape(len(z), -1), max_lag=40).normalised()
    c_l, e_l, _ = fl.correlate(z[:, :, 1], max_lag=40).normalised()
    c_r, e_r, _ = fl.correlate(z[:, :, 0], max_lag=40).normalised()
    for got, err, expect in ((c_t, e_t, expect_t), (c_l, e_l, expect_l), (c_r, e_r, expect_r)):
        assert np.all(np.abs(got - expect) < 4 * err + 1e-9) and err.max() < 0.06
    assert np.max(np.abs(c_t - np.exp(-0.5 * (k * t) ** 2))) < 0.05
    corr = fl.correlate(z[:, :, 0], z[:, :, 1], max_lag=40)
    cross, cross_err = corr.mean.imag, corr.blocks.imag.std(0, ddof=1) / np.sqrt(len(corr.blocks))
    sines = np.sin(k * t[:, None, None] * v[None, :, :])
    expect_x = -np.mean([(sines[:, :, d] * v[:, d]).sum(1) for d in range(3)], 0) / n ** 2
    assert np.all(np.abs(cross - expect_x) < 4 * cross_err + 1e-12) and np.all(cross[1:] < 0)


def test_theory_forms():
    """Initial slopes of the exact damped forms, overdamped continuation, and the sheared alpha, beta by quadrature."""
    k, c, g, h = 0.6, 4.0, 0.3, 1e-6
    assert hd.longitudinal(0.0, k, c, g) == pytest.approx(1.0)
    assert (hd.longitudinal(h, k, c, g) - 1) / h == pytest.approx(-2 * g * k * k, rel=1e-4)
    assert (hd.density(h, k, c, g) - 1) / h == pytest.approx(0.0, abs=1e-4)
    assert (hd.cross(h, k, c, g)) / h == pytest.approx(-c * k, rel=1e-4)
    t = np.linspace(0, 5, 11)
    for cs, gs in ((c, g), (0.1, 1.0)):                          # under- and overdamped: the ODE's solution
        for form, slope in ((hd.longitudinal, -2 * gs * k * k), (hd.density, 0.0)):
            ode = solve_ivp(lambda _, y: [y[1], -2 * gs * k * k * y[1] - (cs * k) ** 2 * y[0]], (0, 5), [1.0, slope],
                            t_eval=t, rtol=1e-10, atol=1e-12)
            assert np.allclose(form(t, k, cs, gs), ode.y[0], atol=1e-7)
    k0 = np.array([2 * np.pi / 10, -2 * np.pi / 10, 0.3])
    for rate in (0.1, 1.0):
        a = quad(lambda s: np.sum(hd.advected(k0, rate, s)[0] ** 2), 0, 7.0)[0]
        b = quad(lambda s: np.linalg.norm(hd.advected(k0, rate, s)[0]), 0, 7.0)[0]
        assert hd.sheared_alpha(k0, rate, 7.0) == pytest.approx(a, rel=1e-9)
        assert hd.sheared_beta(k0, rate, 7.0) == pytest.approx(b, rel=1e-9)
    # shear along +x with gradient +y tilts (k, +k) towards k_y = 0 first: it decays slower than (k, -k)
    kk = 2 * np.pi / 10
    slow, fast = (hd.sheared_transverse([kk, s, 0], 0.1, 5.0, 0.28) for s in (kk, -kk))
    rest = hd.sheared_transverse([kk, kk, 0], 0.0, 5.0, 0.28)
    assert slow > rest > fast


def test_lees_edwards_estimator_on_a_synthetic_sheared_plane_wave():
    """Particles carried by u = gdot (y - y_c) x (gdot = 0.5, box 10 x 10 x 5) with a z velocity made of
    sheared plane waves: every Lagrangian mode m decays along its advected k_m(t) at the rate nu |k_m(t)|^2
    (nu = 0.3) and is refreshed by noise. The estimator (origins every L_x/(gdot L_y) = 2, fluctuations
    about the profile, phases from y - y_c) recovers C_T2 = exp(-nu alpha) within 4 block errors for
    k0 = (1, 0, 0) and (1, +-1, 0) (2 pi/10 units), (k, +k) slower than (k, -k)."""
    from couplet.solvers.particles.shear_fluctuations import ShearModeSampler

    rng = np.random.default_rng(7)
    box, rate, nu, h, n = np.array([10.0, 10.0, 5.0]), 0.5, 0.3, 0.2, 400
    numbers = [(1, 0, 0), (1, 1, 0), (1, -1, 0)]
    sampler = ShearModeSampler(numbers, box, rate, interval=h, max_lag=8.0)
    x0 = rng.random((n, 3)) * box
    r0 = x0 - [0, box[1] / 2, 0]                                   # Lagrangian labels, y from y_c
    amps = {}                                    # (n_x, label m) -> [amplitude, time its last origin closes]
    kx = 2 * np.pi / box[0]
    for s in range(3000):
        t = s * h
        if s % sampler.every == 0:                                 # the labels this origin opens
            j = s // sampler.every
            for nx, ny, _ in numbers:
                a = amps.get((nx, ny + j * nx), [(rng.normal() + 1j * rng.normal()) / np.sqrt(2), 0.0])
                amps[(nx, ny + j * nx)] = [a[0], t + 8.0 + h]
        x = x0.copy()
        x[:, 0] = np.mod(x0[:, 0] + rate * r0[:, 1] * t, box[0])
        keys = list(amps)
        k_lagr = np.array([[kx * nx, 2 * np.pi * m / box[1]] for nx, m in keys])
        field = np.exp(1j * (r0[:, :2] @ k_lagr.T)) @ np.array([amps[key][0] for key in keys])
        v = np.column_stack([rate * r0[:, 1], np.zeros(n), 2 * field.real])
        sampler.sample(t, x, v, 1.0)
        for key in keys:                                           # exact OU step along k_m(t)
            nx, m = key
            k_t = [kx * nx, 2 * np.pi * m / box[1] - rate * t * kx * nx, 0.0]
            decay = np.exp(-nu * hd.sheared_alpha(k_t, rate, h))
            amps[key][0] = decay * amps[key][0] + np.sqrt((1 - decay ** 2) / 2) * (rng.normal() + 1j * rng.normal())
            if t > amps[key][1]:                                   # no origin measures it any more
                del amps[key]
    tau = np.arange(sampler.lags + 1) * h
    decays = []
    for (nx, ny, nz), acf in zip(numbers, sampler.correlations(blocks=10)):
        c, err, _ = acf["T2"].normalised()
        theory = hd.sheared_transverse(2 * np.pi * np.array([nx, ny, nz]) / box, rate, tau, nu)
        inside = theory > 0.1
        assert np.all(np.abs(c - theory)[inside] < 4 * err[inside] + 1e-9) and err[inside].max() < 0.08
        decays.append(c[5])
    assert decays[1] > decays[2] + 0.05                            # t = 1: (k, +k) 0.83, (k, -k) 0.74


def test_sheared_longitudinal_exact_form():
    """At gdot = 0 the exact sheared C_L is the exact damped `longitudinal`; without damping its phase is
    c_T beta (the seed form); under shear and damping it stays within the sin term (Gamma k0 / c) of the seed form."""
    k0, t = np.array([2 * np.pi / 10, 2 * np.pi / 10, 0.0]), np.linspace(0, 12, 97)
    c, g = 4.0, 0.3
    assert np.allclose(hd.sheared_longitudinal(k0, 0.0, t, c, g, exact=True),
                       hd.longitudinal(t, np.linalg.norm(k0), c, g), atol=1e-6)
    assert np.allclose(hd.sheared_longitudinal(k0, 0.2, t, c, 0.0, exact=True),
                       hd.sheared_longitudinal(k0, 0.2, t, c, 0.0), atol=1e-5)
    diff = hd.sheared_longitudinal(k0, 0.2, t, c, g, exact=True) - hd.sheared_longitudinal(k0, 0.2, t, c, g)
    assert 0.02 < np.max(np.abs(diff)) < 2 * g * np.linalg.norm(k0) / c
    assert hd.bulk_viscosity(0.3, 0.25, 3.0, 0.01, 0.02) == pytest.approx((1.8 - 1.0, np.hypot(0.06, 0.08)))


def test_stored_modes_reanalyse_to_the_same_metrics(tmp_path):
    """A run's modes.h5 (write_h5 with the series) read back as StoredSeries gives analyse's metrics exactly,
    and head(n) is the analysis of the first n samples (the run-length sweep, scripts/fluctuation_run_length.py)."""
    from couplet.solvers.particles import fluctuation_report as fr

    k, dt, n = 2 * np.pi / 10, 0.1, 6000
    rng = np.random.default_rng(8)
    sound = _sound_process(n, dt, k, 4.0, 0.3, rng)                # density (x) and longitudinal current (v)
    trans = _ou(n, np.exp(-0.3 * k * k * dt), 2, rng)
    series = fl.ModeSeries([[k, 0.0, 0.0]])
    for s in range(n):
        z = np.array([sound[s, 0], sound[s, 1], trans[s, 0], trans[s, 1]]) * 100.0   # N = 100: the raw sums
        series.add(np.column_stack([z.real, z.imag]).ravel()[None, :], 100.0, 100.0, 100.0)
    rep = fr.analyse(series, dt, max_lag=20.0, blocks=10, rho=2.0)
    fr.write_h5(tmp_path / "modes.h5", rep, series)
    stored = fr.StoredSeries.read(tmp_path / "modes.h5")
    again = fr.analyse(stored, dt, max_lag=20.0, blocks=10, rho=2.0)["metrics"]
    assert again == pytest.approx(rep["metrics"], rel=1e-12, abs=1e-15)
    assert rep["metrics"]["nu_k1"] == pytest.approx(0.3, rel=0.15)
    assert rep["metrics"]["zeta_k1"] == pytest.approx(2 * 2.0 * 0.3 - 4 / 3 * 2.0 * 0.3, abs=0.3)
    half = fr.analyse(stored.head(n // 2), dt, max_lag=20.0, blocks=10)["metrics"]
    assert half == pytest.approx(fr.analyse(series_head(series, n // 2), dt, max_lag=20.0, blocks=10)["metrics"])


def series_head(series, n):
    out = fl.ModeSeries(series.k)
    out.extend(series.raw()[:n])
    return out
