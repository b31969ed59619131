"""Fourier modes restricted to slabs (solvers/particles/slab_modes.py)."""
import numpy as np
import pytest

from couplet.solvers.particles import fluctuations as fl
from couplet.solvers.particles.slab_modes import SlabModeSampler, analyse_slabs, plot_slabs, slab_sample_row, write_slabs_h5


def test_slab_sums_against_a_direct_numpy_sum():
    rng = np.random.default_rng(10)
    box = np.array([10.0, 8.0, 5.0])
    x, v, m = rng.random((300, 3)) * box, rng.normal(size=(300, 3)), rng.random(300) + 0.5
    ks = fl.box_wavevectors(box, [(0, 0, 1), (0, 0, 2), (1, 0, 1)])
    edges = np.array([1.0, 2.0, 3.5, 6.0])                 # particles below 1 and above 6 are in no slab
    row = slab_sample_row(x, v, m, ks, edges, 1).reshape(3, -1)
    for s in range(3):
        inside = (x[:, 1] >= edges[s]) & (x[:, 1] < edges[s + 1])
        assert np.allclose(row[s, :-3].reshape(3, 8), fl.mode_sums(x[inside], v[inside], m[inside], ks))
        assert row[s, -3] == inside.sum()
        assert row[s, -2] == pytest.approx(m[inside].sum())
        assert row[s, -1] == pytest.approx((m[inside, None] ** 2 * v[inside] ** 2).sum() / 3)
    # ranks add their rows: two halves summed give the whole
    halves = []
    sampler = SlabModeSampler(ks, edges, allreduce=lambda r: r + halves[0])
    halves.append(slab_sample_row(x[150:], v[150:], m[150:], ks, edges, 1))
    sampler.sample(x[:150], v[:150], m[:150])
    assert np.allclose(np.concatenate([s.rows[0] for s in sampler.series]), row.ravel())
    with pytest.raises(ValueError, match="along the slabs"):
        SlabModeSampler(fl.box_wavevectors(box, [(0, 1, 0)]), edges)
    with pytest.raises(ValueError, match="increase"):
        SlabModeSampler(ks[:1], [2.0, 1.0])


def test_ideal_gas_variance_in_every_slab():
    """Independent ideal-gas configurations (N = 400, kT = 0.8, m = 1.5) in 4 slabs of unequal width:
    N_s^2 <|g_a(k)|^2> = sum_j m^2 v_ja^2 within 3 standard errors for k = 2 pi (0, 0, 1)/L_z and
    2 pi (0, 0, 2)/L_z, the error the expected 1/sqrt(samples x components) (within 3 times the 16 % scatter of a 20-block error); S(k) = 1 per slab. The ACFs of
    independent samples vanish at lag 1 within 4 errors."""
    rng = np.random.default_rng(11)
    n, kT, m, box = 400, 0.8, 1.5, np.array([6.0, 10.0, 5.0])
    ks = fl.box_wavevectors(box, [(0, 0, 1), (0, 0, 2)])
    sampler = SlabModeSampler(ks, [0.0, 1.0, 2.5, 5.0, 10.0])
    for _ in range(3000):
        sampler.sample(rng.random((n, 3)) * box, rng.normal(0.0, np.sqrt(kT / m), (n, 3)), m)
    rep = analyse_slabs(sampler, dt=1.0, max_lag=5.0, blocks=20, components=("T2", "T1", "rho"))
    for slab, width in zip(rep["slabs"], (1.0, 1.5, 2.5, 5.0)):
        assert slab["samples"] == 3000 and slab["mean_count"] == pytest.approx(n * width / 10, rel=0.02)
        assert np.all(np.abs(slab["variance"] - 1) < 3 * slab["variance_err"])
        assert slab["variance_err"] == pytest.approx(np.full(2, 1 / np.sqrt(3000 * 3)), rel=0.5)   # 20 blocks: 16 % each
        for name in ("T2", "T1"):
            assert np.all(np.abs(slab[name + "_acf"][:, 1]) < 4 * slab[name + "_err"][:, 1])
    z = sampler.series[2].array()
    count = sampler.series[2].scalars[:, 0]
    s_k, s_err = fl.equal_time_variance(z[:, :, 0] * np.sqrt(count)[:, None], blocks=10)
    assert abs(s_k - 1) < 3 * s_err


def test_slab_acf_of_a_shear_wave_per_slab(tmp_path):
    """A transverse wave v_x = sum_q a_q(t) cos(k_q z + phi) with OU amplitudes of rate nu k_q^2 (nu = 0.5) on
    particles that do not move: every slab sees the same C_T2 = exp(-nu k^2 t), and the fitted nu agrees."""
    rng = np.random.default_rng(12)
    box, nu, dt = np.array([4.0, 6.0, 8.0]), 0.5, 0.1
    ks = fl.box_wavevectors(box, [(0, 0, 1), (0, 0, 2)])
    x = rng.random((600, 3)) * box
    sampler = SlabModeSampler(ks, [0.0, 2.0, 4.0, 6.0])
    phi = np.exp(-nu * ks[:, 2] ** 2 * dt)
    a = (rng.normal(size=2) + 1j * rng.normal(size=2)) / np.sqrt(2)
    for _ in range(6000):
        vx = np.real(a[None, :] * np.exp(1j * x[:, 2:3] * ks[:, 2][None, :])).sum(1)
        v = np.column_stack([vx, np.zeros(len(x)), np.zeros(len(x))])
        sampler.sample(x, v, 1.0)
        a = phi * a + np.sqrt((1 - phi ** 2) / 2) * (rng.normal(size=2) + 1j * rng.normal(size=2))
    rep = analyse_slabs(sampler, dt, max_lag=8.0, blocks=10, nu=nu)
    for slab in rep["slabs"]:
        assert np.all(np.abs(slab["nu"] - nu) < 4 * slab["nu_err"]) and np.all(slab["nu_err"] < 0.15 * nu)
        assert np.all(slab["deviation"] < 0.15)
    write_slabs_h5(tmp_path / "slabs.h5", rep)
    plot_slabs(tmp_path / "slabs.png", rep, nu)
    import h5py

    with h5py.File(tmp_path / "slabs.h5") as f:
        assert f["slab1/T2_acf"].shape == (2, 81) and f["slab1"].attrs["samples"] == 6000
        assert np.allclose(f["slab2/nu"][()], rep["slabs"][2]["nu"])
    assert (tmp_path / "slabs.png").stat().st_size > 10000
