"""The thermodynamic force (Fritsch et al., PRL 108, 170602, 2012) on the centres of mass.

F_th^{k+1}(s) = F_th^k(s) - prefactor * d rho^k / ds, with s = |X - xc| the distance from the slab
centre (the profile is symmetrised by folding both sides onto s, smoothed with a Gaussian, then
differentiated); prefactor stands for 1 / (rho0^2 kappa_T) with rho the molecule number density
(Fritsch et al. write M / (rho0^2 kappa_T) for the mass density; it is the same force). F_th acts along x, pointing away from
the centre for F_th > 0, on molecules with s in [d_at - pad, d_at + d_hy + pad] (zero outside, the
ends tapered by the smoothing). Its potential Phi(s) = -int_0^s F_th keeps the NVE energy defined.
"""
from __future__ import annotations

import numpy as np


class ThermoForce:
    def __init__(self, s_max: float, lo: float, hi: float, spacing: float = 0.25):
        self.s = np.arange(0.0, s_max + spacing, spacing)
        self.mask = (self.s >= lo) & (self.s <= hi)
        self.f = np.zeros_like(self.s)
        self.phi = np.zeros_like(self.s)

    def update(self, s_samples_density, prefactor: float, smooth: float) -> float:
        """One iteration from the folded density profile (s_centres, rho); returns max |Delta F|."""
        sc, rho = s_samples_density
        rho_s = np.interp(self.s, sc, rho)
        if smooth > 0:
            h = self.s[1] - self.s[0]
            k = np.arange(-int(3 * smooth / h), int(3 * smooth / h) + 1) * h
            g = np.exp(-0.5 * (k / smooth) ** 2)
            pad = len(k) // 2
            ext = np.concatenate([rho_s[pad:0:-1], rho_s, np.full(pad, rho_s[-1])])   # mirror at s = 0
            rho_s = np.convolve(ext, g / g.sum(), mode="valid")
        df = -prefactor * np.gradient(rho_s, self.s) * self.mask
        self.f += df
        self.phi = -np.concatenate([[0.0], np.cumsum(0.5 * (self.f[1:] + self.f[:-1]) * np.diff(self.s))])
        return float(np.abs(df).max())

    def forces(self, s_signed):
        """(force along x, potential) of molecules at signed distances s_signed = X - xc (min image)."""
        d = np.abs(s_signed)
        return np.sign(s_signed) * np.interp(d, self.s, self.f, right=0.0), np.interp(d, self.s, self.phi,
                                                                                        right=self.phi[-1])
