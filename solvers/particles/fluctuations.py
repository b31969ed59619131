"""Hydrodynamic fluctuations of a particle system: Fourier modes, time correlations, fits.

    ks = box_wavevectors(box, [(1, 0, 0), (2, 0, 0)])
    modes = ModeSeries(ks)
    for each sample:  modes.add(mode_sums(x, v, m, ks), n_particles)     # (sums over ranks first)
    acf = correlate(modes.component("T"), max_lag=300, blocks=10)       # <g_T*(t) g_T(t+tau)>
    nu, nu_err = fit_transverse(acf, dt_sample, k)

The modes are complex, f(k, t) = (1/N) sum_j f_j exp(-i k.x_j(t)): rho(k) with f_j = 1 and
g(k) with f_j = m_j v_j, split into the longitudinal part g_L = e_L.g and two transverse parts
(e_L = k/|k|, e_T2 = the z axis made normal to k, e_T1 = e_T2 x e_L; for k along x: T1 = y,
T2 = z). The complex transform uses both the cos and the sin projections (the sin projection
alone throws half of the samples away). Equal-time check (equipartition, velocities of
different particles uncorrelated): <|g_a(k)|^2> = kT sum_j m_j / N^2, i.e. kT m / N.

Correlations are averaged over every time origin; their errors are the spread of `blocks`
consecutive blocks of origins, and fitted parameters get their errors from fits to each block
(the lags of one ACF are strongly correlated, so a least-squares error from one fit would be
too small). Theory forms: `couplet.solvers.particles.hydrodynamics`.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from numba import njit
from scipy.optimize import least_squares

from . import hydrodynamics as hd

COMPONENTS = ("rho", "L", "T1", "T2")


# ---------------------------------------------------------------------- modes
def box_wavevectors(box, numbers) -> np.ndarray:
    """Wave vectors 2 pi (n_x/L_x, n_y/L_y, n_z/L_z) of a periodic box, shape (K, 3)."""
    n = np.atleast_2d(np.asarray(numbers, float))
    if n.shape[1] != 3 or np.any(np.all(n == 0, axis=1)):
        raise ValueError(f"wave numbers must be non-zero triples (n_x, n_y, n_z), got {n.tolist()}")
    return 2.0 * np.pi * n / np.asarray(box, float)


def mode_basis(k) -> np.ndarray:
    """Orthonormal (e_L, e_T1, e_T2) rows for each wave vector: shape (K, 3, 3)."""
    k = np.atleast_2d(np.asarray(k, float))
    e_l = k / np.linalg.norm(k, axis=1, keepdims=True)
    ref = np.where(np.abs(e_l[:, 2:3]) < 0.9, [[0.0, 0.0, 1.0]], [[1.0, 0.0, 0.0]])
    e_t2 = ref - np.sum(ref * e_l, axis=1, keepdims=True) * e_l
    e_t2 /= np.linalg.norm(e_t2, axis=1, keepdims=True)
    return np.stack([e_l, np.cross(e_t2, e_l), e_t2], axis=1)


def mode_sums(x, v, m, k) -> np.ndarray:
    """Unnormalised sums over the given particles, per wave vector (rows of k): [Re, Im] of
    sum_j exp(-i k.x_j) and of sum_j m_j v_ja exp(-i k.x_j) for a = x, y, z: (K, 8)."""
    m = np.ascontiguousarray(np.broadcast_to(np.asarray(m, float), (len(x),)))
    return sample_row(np.ascontiguousarray(x, float), np.ascontiguousarray(v, float), m,
                      np.ascontiguousarray(k, float))[:-3].reshape(len(k), 8)


@njit(inline="always")
def add_mode_terms(out, o, c, s, mv0, mv1, mv2):
    """out[o:o+8] += [Re, Im] of exp(-i k.x) and of m v_a exp(-i k.x), with (c, s) = [Re, Im] exp(-i k.x)."""
    out[o] += c
    out[o + 1] += s
    out[o + 2] += mv0 * c
    out[o + 3] += mv0 * s
    out[o + 4] += mv1 * c
    out[o + 5] += mv1 * s
    out[o + 6] += mv2 * c
    out[o + 7] += mv2 * s


@njit(cache=True, fastmath=True)
def sample_row(x, v, m, k):
    """One sample as a real row (ranks add them): the (K, 8) `mode_sums` flattened, then N,
    sum_j m_j and sum_j m_j^2 |v_j|^2 / 3."""
    nk = k.shape[0]
    out = np.zeros(nk * 8 + 3)
    for i in range(x.shape[0]):
        mv0, mv1, mv2 = m[i] * v[i, 0], m[i] * v[i, 1], m[i] * v[i, 2]
        for q in range(nk):
            ph = k[q, 0] * x[i, 0] + k[q, 1] * x[i, 1] + k[q, 2] * x[i, 2]
            c, s = np.cos(ph), -np.sin(ph)
            add_mode_terms(out, 8 * q, c, s, mv0, mv1, mv2)
        out[nk * 8 + 1] += m[i]
        out[nk * 8 + 2] += (mv0 * mv0 + mv1 * mv1 + mv2 * mv2) / 3.0
    out[nk * 8] = x.shape[0]
    return out


class ModeSeries:
    """Time series of the modes rho, g_L, g_T1, g_T2 (`COMPONENTS`) of a fixed set of wave vectors.

    Kept as the raw sums (cheap to append on the fly, exact to store in a checkpoint); `array()`
    normalises and projects them all at once."""

    def __init__(self, k):
        self.k = np.atleast_2d(np.asarray(k, float))
        self.basis = mode_basis(self.k)
        self.rows: list[np.ndarray] = []       # per sample: the (K, 8) sums, N, sum_j m_j, sum_j m_j^2 v_j^2 / 3

    def add(self, sums, n: float, mass_sum: float | None = None, self_sum: float = float("nan")) -> None:
        """One sample from `mode_sums` (summed over ranks) of n particles; mass_sum = sum_j m_j (default n)
        and self_sum = sum_j m_j^2 |v_j|^2 / 3 (what N^2 <|g_a|^2> is without cross-particle correlations)."""
        self.rows.append(np.concatenate([np.ravel(sums), [n, n if mass_sum is None else mass_sum, self_sum]]))

    def __len__(self) -> int:
        return len(self.rows)

    def raw(self) -> np.ndarray:
        return np.asarray(self.rows, float).reshape(len(self.rows), 8 * len(self.k) + 3)

    def extend(self, raw) -> None:
        """Append stored samples (`raw()` of another series of the same wave vectors, e.g. a checkpoint's)."""
        self.rows.extend(np.asarray(raw, float))

    @property
    def scalars(self) -> np.ndarray:
        """(S, 3): N, sum_j m_j, sum_j m_j^2 |v_j|^2 / 3 per sample."""
        return self.raw()[:, -3:]

    def array(self) -> np.ndarray:
        """(S, K, 4) complex: rho, g_L, g_T1, g_T2 per sample and wave vector."""
        r = self.raw()
        s = r[:, :-3].reshape(len(r), len(self.k), 8)
        z = (s[:, :, 0::2] + 1j * s[:, :, 1::2]) / r[:, -3, None, None]       # rho, g_x, g_y, g_z
        g = np.einsum("kab,skb->ska", self.basis, z[:, :, 1:])
        return np.concatenate([z[:, :, :1], g], axis=2)


class ModeSampler:
    """On-the-fly sampling for a solver: the modes of each rank's own particles, added over the ranks.

    allreduce: the sum of a float array over the ranks (None: one process). Times itself (`seconds`,
    from the second sample on: the first loads the compiled kernel)."""

    def __init__(self, k, allreduce=None):
        self.series = ModeSeries(k)
        self.allreduce = allreduce
        self.seconds = 0.0
        self._timed = False

    def sample(self, x, v, m) -> None:
        """x, v: (n, 3) of this rank's own particles; m: their masses (an array or one value)."""
        t0 = time.perf_counter()
        if np.ndim(m) == 0:
            m = np.full(len(x), float(m))
        local = sample_row(x, v, m, self.series.k)
        self.series.rows.append(local if self.allreduce is None else self.allreduce(local))
        if self._timed:
            self.seconds += time.perf_counter() - t0
        self._timed = True


# ---------------------------------------------------------------------- correlations
@dataclass
class Correlation:
    """<a*(t) b(t + tau)> at lags 0..max_lag samples: the mean over all origins and per block."""

    mean: np.ndarray        # (L+1,) complex
    blocks: np.ndarray      # (nb, L+1) complex

    def normalised(self, part: str = "real"):
        """(C / C(0), its block error): each block normalised by its own C(0)."""
        get = np.real if part == "real" else np.imag
        m, b = get(self.mean), get(self.blocks)
        m0 = np.real(self.mean[0])
        b0 = np.real(self.blocks[:, :1])
        per_block = b / b0
        return m / m0, per_block.std(axis=0, ddof=1) / np.sqrt(len(b)), per_block


def correlate(a, b=None, max_lag: int = 100, blocks: int = 10) -> Correlation:
    """Time correlation <a*(t) b(t + tau)> over every origin t (FFT), for tau = 0..max_lag samples.

    a, b: (S,) or (S, M) complex series; M channels (equivalent independent modes) are averaged.
    Origins are split into `blocks` consecutive blocks; a block's lags reach into the next block,
    so the mean of the blocks (weighted by their origin counts) is the full estimate."""
    a = np.asarray(a, complex)
    b = a if b is None else np.asarray(b, complex)
    if a.ndim == 1:
        a, b = a[:, None], b[:, None]
    n = len(a)
    if n < 2 * blocks or max_lag >= n // blocks:
        raise ValueError(f"correlate: {n} samples are too few for {blocks} blocks of lags up to {max_lag}")
    edges = np.linspace(0, n, blocks + 1).astype(int)
    lag = np.arange(max_lag + 1)
    sums = np.zeros((blocks, max_lag + 1), complex)
    counts = np.zeros((blocks, max_lag + 1))
    for i in range(blocks):
        t0, t1 = edges[i], edges[i + 1]
        t_end = min(t1 + max_lag, n)
        size = 1 << int(np.ceil(np.log2((t1 - t0) + (t_end - t0))))
        fa = np.fft.fft(a[t0:t1], size, axis=0)
        fb = np.fft.fft(b[t0:t_end], size, axis=0)
        corr = np.fft.ifft(np.conj(fa) * fb, axis=0)[: max_lag + 1]
        sums[i] = corr.mean(axis=1)
        counts[i] = np.minimum(t1, n - lag) - t0
    return Correlation(mean=sums.sum(0) / counts.sum(0), blocks=sums / counts)


def equal_time_variance(series, blocks: int = 10):
    """<|f|^2> over samples and channels, with its block error: series (S,) or (S, M)."""
    p = np.abs(np.asarray(series, complex)) ** 2
    p = p.reshape(len(p), -1).mean(axis=1)
    nb = min(blocks, len(p))
    means = np.array([c.mean() for c in np.array_split(p, nb)])
    return float(p.mean()), float(means.std(ddof=1) / np.sqrt(nb))


# ---------------------------------------------------------------------- fits
def _fit_blocks(model, p0, t, mean, per_block, bounds):
    """Least-squares fit to the mean and to each block; error = spread of the block fits / sqrt(nb)."""
    def fit(c):
        r = least_squares(lambda p: model(t, *p) - c, p0, bounds=bounds, x_scale="jac")
        return r.x
    best = fit(mean)
    each = np.array([fit(c) for c in per_block])
    return best, each.std(axis=0, ddof=1) / np.sqrt(len(each))


def decay_window(c, c_min: float) -> int:
    """Number of leading lags before the ACF first falls below c_min (at least 3)."""
    below = np.flatnonzero(np.asarray(c) < c_min)
    return max(int(below[0]) if len(below) else len(c), 3)


def fit_transverse(corr: Correlation, dt: float, k: float, c_min: float = 0.2):
    """nu (and its block error) from C_T(t) = exp(-nu k^2 t), fitted before C_T falls below c_min."""
    c, _, per_block = corr.normalised()
    w = decay_window(c, c_min)
    t = np.arange(w) * dt
    nu0 = -np.log(max(c[w - 1], 1e-3)) / (k * k * t[-1])
    (nu,), (err,) = _fit_blocks(lambda t_, nu_: hd.transverse(t_, k, nu_), [nu0], t, c[:w], per_block[:, :w],
                                ([0.0], [np.inf]))
    return float(nu), float(err), float(t[-1])


def fit_sound(corr: Correlation, dt: float, k: float, gamma0: float = 0.3, envelope_min: float = 0.1,
              form: str = "longitudinal"):
    """(c, Gamma) and their block errors from the exact damped longitudinal (or density) form.

    Start: c from the first zero crossing; window: until the fitted envelope exp(-Gamma k^2 t)
    reaches envelope_min (refitted once on that window)."""
    model = hd.longitudinal if form == "longitudinal" else hd.density
    c, _, per_block = corr.normalised()
    zero = np.flatnonzero(c < 0)
    if len(zero) == 0:
        raise ValueError("fit_sound: the ACF never changes sign (no sound in the window)")
    t0 = zero[0] * dt
    c0 = 0.5 * np.pi / (k * t0)                       # both forms first cross zero near omega t = pi/2
    w = min(len(c), int(round(4 * t0 / dt)) + 1)
    bounds = ([0.0, 0.0], [np.inf, np.inf])
    f = lambda t_, cs, g: model(t_, k, cs, g)                             # noqa: E731
    for _ in range(2):
        t = np.arange(w) * dt
        p, err = _fit_blocks(f, [c0, gamma0], t, c[:w], per_block[:, :w], bounds)
        c0, gamma0 = p
        w = min(len(c), max(int(np.log(1.0 / envelope_min) / (p[1] * k * k) / dt) + 1, 4))
    return float(p[0]), float(err[0]), float(p[1]), float(err[1]), float(t[-1])
