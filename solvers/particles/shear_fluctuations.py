"""Fourier modes and their time correlations under Lees-Edwards shear (flow x, gradient y, rate gdot).

    s = ShearModeSampler([(1, 0, 0), (1, 1, 0)], box, gdot, interval=0.2, max_lag=20.0, allreduce=...)
    each sample:  s.sample(t, x, v, m)          # own particles; t on the sampling grid
    acf = s.correlations(blocks=10)[0]["T2"]   # a fluctuations.Correlation, lags 0..max_lag

Under shear a plane wave exp(-i k.x) is Lees-Edwards periodic (the image above the box sits at
(x + Delta, y + L_y), Delta = gdot L_y t) only if k_x Delta + k_y L_y is a multiple of 2 pi. The
advected wave vectors k_m(t) = (k_x, 2 pi m / L_y - gdot t k_x, k_z) (integer m) satisfy it at
every t, and a fluctuation advected by the mean flow keeps its label m. A mode measured from a
time origin t0 must start at the requested k0 = 2 pi (n_x/L_x, n_y/L_y, n_z/L_z); k_m(t0) = k0 only
when gdot t0 L_y / L_x is an integer j, so the origins are restricted to t0 = j L_x / (gdot L_y),
where the label is m = n_y + j n_x (mixing other origins in biases the ACF). Each origin's mode is
followed for max_lag along k_m(t) and projected on the instantaneous basis of k_m(t)
(`fluctuations.mode_basis`: T2 = z for k_z = 0, T1 in the flow plane).

Velocities are the fluctuations about the imposed profile, dv = v - gdot (y - y_c) x (y folded into
the box, y_c = L_y/2: the profile the Lees-Edwards images make continuous), and the phases are
taken from y - y_c: the mean flow is zero there, so a fluctuation carried by it keeps its phase in
k_m(t).(x, y - y_c) (measured from y = 0, every mode would turn by k_x gdot y_c t, a Doppler shift). Theory:
`hydrodynamics.sheared_transverse` (C_T2 = exp(-nu alpha)); Bian, Deng & Karniadakis, Commun.
Comput. Phys. (2018), DOI 10.4208/cicp.OA-2017-0051.
"""
from __future__ import annotations

import time

import numpy as np
from numba import njit

from .fluctuations import Correlation, add_mode_terms, mode_basis


@njit(cache=True, fastmath=True)
def sheared_sample_row(x, v, m, k_first, dky, n_orig):
    """`fluctuations.sample_row` for the wave vectors of n_orig consecutive origins: origin o has
    k_first + o dky (per requested k0), so one sincos for the first and one rotation per particle
    replace a sincos per origin. Layout: the (n_orig * K, 8) sums (origin-major), N, sum m, sum m^2 v^2/3."""
    nk = k_first.shape[0]
    out = np.zeros(n_orig * nk * 8 + 3)
    for i in range(x.shape[0]):
        mv0, mv1, mv2 = m[i] * v[i, 0], m[i] * v[i, 1], m[i] * v[i, 2]
        for q in range(nk):
            ph = k_first[q, 0] * x[i, 0] + k_first[q, 1] * x[i, 1] + k_first[q, 2] * x[i, 2]
            c, s = np.cos(ph), -np.sin(ph)
            dph = dky[q] * x[i, 1]
            rc, rs = np.cos(dph), -np.sin(dph)
            for o in range(n_orig):
                add_mode_terms(out, 8 * (o * nk + q), c, s, mv0, mv1, mv2)
                c, s = c * rc - s * rs, c * rs + s * rc
        out[n_orig * nk * 8 + 1] += m[i]
        out[n_orig * nk * 8 + 2] += (mv0 * mv0 + mv1 * mv1 + mv2 * mv2) / 3.0
    out[n_orig * nk * 8] = x.shape[0]
    return out


class ShearModeSampler:
    def __init__(self, numbers, box, shear_rate: float, interval: float, max_lag: float, allreduce=None,
                 y_center: float | None = None):
        self.numbers = np.atleast_2d(np.asarray(numbers, float))
        self.box = np.asarray(box, float)
        self.rate = float(shear_rate)
        self.y_c = 0.5 * self.box[1] if y_center is None else float(y_center)
        self.interval = float(interval)
        self.lags = int(round(max_lag / interval))
        if self.rate == 0.0:
            self.every = 1                                     # every sample is an admissible origin
        else:
            period = self.box[0] / (abs(self.rate) * self.box[1]) / self.interval
            self.every = int(round(period))
            if self.every < 1 or abs(period - self.every) > 1e-6 * period:
                raise ValueError(f"the Lees-Edwards period L_x / (gdot L_y) = {period * self.interval:g} must be a"
                                 f" whole number of sampling intervals ({self.interval:g})")
        self.allreduce = allreduce
        self.open: dict[int, list] = {}                        # origin index -> [first sample, products]
        self.products: list[np.ndarray] = []                   # per finished origin: (lags+1, K, 4) complex
        self.seconds = 0.0

    def wavevectors(self, t: float, origin: int) -> np.ndarray:
        """k_m(t) of every requested k0 for the origin t0 = origin * L_x / (gdot L_y)."""
        n = self.numbers
        k = 2.0 * np.pi * n / self.box
        if self.rate != 0.0:
            k[:, 1] = 2.0 * np.pi * (n[:, 1] + np.sign(self.rate) * origin * n[:, 0]) / self.box[1] \
                - self.rate * t * k[:, 0]
        return k

    def sample(self, t: float, x, v, m) -> None:
        """x, v: (n, 3) own particles (x folded into the box); m: masses (array or one value)."""
        t0 = time.perf_counter()
        s = int(round(t / self.interval))
        if s % self.every == 0:
            self.open[s // self.every] = []
        if not self.open:                                      # before the first origin
            return
        xc = np.array(x, float)
        xc[:, 1] -= self.y_c
        dv = np.array(v, float)
        dv[:, 0] -= self.rate * xc[:, 1]
        m = np.full(len(x), float(m)) if np.ndim(m) == 0 else np.asarray(m, float)
        origins = sorted(self.open)                            # consecutive: origin j0 + o has k_first + o dky
        distinct = len(origins) if self.rate != 0.0 else 1     # at rest every origin has k0
        k_first = self.wavevectors(t, origins[0])
        dky = 2.0 * np.pi * np.sign(self.rate) * self.numbers[:, 0] / self.box[1]
        ks = np.concatenate([k_first + np.outer(o * dky, [0.0, 1.0, 0.0]) for o in range(distinct)])
        row = sheared_sample_row(xc, dv, m, k_first, dky, distinct)
        row = row if self.allreduce is None else self.allreduce(row)
        sums = row[:-3].reshape(len(ks), 8)
        z = (sums[:, 0::2] + 1j * sums[:, 1::2]) / row[-3]
        g = np.einsum("kab,kb->ka", mode_basis(ks), z[:, 1:])
        modes = np.concatenate([z[:, :1], g], axis=1).reshape(distinct, len(self.numbers), 4)
        modes = np.broadcast_to(modes, (len(origins),) + modes.shape[1:])
        for j, a in zip(origins, modes):
            self.open[j].append(a)
            if len(self.open[j]) == self.lags + 1:
                series = np.asarray(self.open.pop(j))
                self.products.append(np.conj(series[0])[None] * series)
        self.seconds += time.perf_counter() - t0

    def correlations(self, blocks: int = 10) -> list[dict]:
        """Per requested k0: {"rho", "L", "T1", "T2"} -> Correlation over the finished origins."""
        p = np.asarray(self.products)                           # (origins, lags+1, K, 4)
        if len(p) < 2 * blocks:
            raise ValueError(f"{len(p)} finished time origins are too few for {blocks} blocks")
        parts = np.array_split(p, blocks)
        out = []
        for q in range(len(self.numbers)):
            out.append({name: Correlation(mean=p[:, :, q, c].mean(0),
                                          blocks=np.array([b[:, :, q, c].mean(0) for b in parts]))
                        for c, name in enumerate(("rho", "L", "T1", "T2"))})
        return out
