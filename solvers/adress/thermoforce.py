"""The thermodynamic force (Fritsch et al., PRL 108, 170602, 2012) on the centres of mass.

F_th^{k+1}(s) = F_th^k(s) - prefactor * d rho^k / ds, with s = |X - xc| the distance from the slab
centre (the profile is symmetrised by folding both sides onto s, smoothed with a Gaussian, then
differentiated); prefactor stands for 1 / (rho0^2 kappa_T) with rho the molecule number density
(Fritsch et al. write M / (rho0^2 kappa_T) for the mass density; it is the same force). F_th acts
along x, pointing away from the centre for F_th > 0, on molecules with s in [d_at - pad, d_at +
d_hy + pad] (zero outside; each update is tapered to zero over the pad at both ends, so F_th is
continuous). Its potential Phi(s) = -int_0^s F_th keeps the NVE energy defined.

For H-AdResS the free-energy compensation (Potestio et al., PRL 110, 108301, 2013) is the first
step: the mean drift force -<V^MD - V^CG>(s) dw/dX is cancelled by F_FEC(s) = <V^MD - V^CG>(s) dw/ds
(`add_fec`, with the mean measured in the hybrid region; the Helmholtz form: Kirkwood's
dF/dw = <V^MD - V^CG>_w); the thermodynamic-force iterations then remove what remains (the
pressure difference between the two models, which the Gibbs form would hold).
A converged table is saved with a case (`save`, columns s F_th Phi) and read back by `load`.
"""
from __future__ import annotations

import numpy as np


class ThermoForce:
    def __init__(self, s_max: float, lo: float, hi: float, spacing: float = 0.25, taper: float = 0.0):
        self.s = np.arange(0.0, s_max + spacing, spacing)
        self.mask = (self.s >= lo) & (self.s <= hi)
        # updates are weighted by 1 on [lo + taper, hi - taper], falling smoothly to 0 at lo and hi,
        # so F_th stays continuous where it ends
        t = np.clip(np.minimum(self.s - lo, hi - self.s) / taper, 0.0, 1.0) if taper > 0 else np.ones_like(self.s)
        self.window = np.where(self.mask, t * t * (3.0 - 2.0 * t), 0.0)
        self.f = np.zeros_like(self.s)
        self.phi = np.zeros_like(self.s)

    @classmethod
    def load(cls, path, lo: float, hi: float, taper: float = 0.0) -> "ThermoForce":
        """A table written by `save` (uniform s from 0) whose F_th is zero outside [lo, hi]."""
        data = np.loadtxt(path, ndmin=2)
        if data.shape[1] != 3 or len(data) < 2 or abs(data[0, 0]) > 1e-12:
            raise ValueError(f"{path}: a thermodynamic-force table has columns s F_th Phi from s = 0")
        tf = cls(float(data[-1, 0]), lo, hi, float(data[1, 0] - data[0, 0]), taper)
        if len(tf.s) != len(data) or not np.allclose(tf.s, data[:, 0]):
            raise ValueError(f"{path}: the s column must be uniform from 0")
        if np.any(data[~tf.mask, 1] != 0.0):
            raise ValueError(f"{path}: F_th is not zero outside s in [{lo:g}, {hi:g}] (d_at - tf_pad, d_at + d_hy +"
                             " tf_pad): the table was made for another d_at, d_hy or tf_pad")
        tf.f = data[:, 1].copy()
        tf._integrate()
        return tf

    def save(self, path, header: str) -> None:
        np.savetxt(path, np.column_stack([self.s, self.f, self.phi]), fmt="%.8g",
                   header=header + "\ncolumns: s F_th Phi")

    def _integrate(self) -> None:
        self.phi = -np.concatenate([[0.0], np.cumsum(0.5 * (self.f[1:] + self.f[:-1]) * np.diff(self.s))])

    def add_fec(self, s_centres, dv_mean, d_at: float, d_hy: float) -> float:
        """Add F_FEC(s) = <V^MD - V^CG>(s) dw/ds over the hybrid ramp; returns max |F_FEC|."""
        s = self.s
        ramp = (s > d_at) & (s < d_at + d_hy)
        th = 0.5 * np.pi * (s - d_at) / d_hy
        dw_ds = -(0.5 * np.pi / d_hy) * 2.0 * np.cos(th) * np.sin(th)
        df = np.where(ramp, np.interp(s, s_centres, dv_mean) * dw_ds, 0.0)
        self.f += df
        self._integrate()
        return float(np.abs(df).max())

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
        df = -prefactor * np.gradient(rho_s, self.s) * self.window
        self.f += df
        self._integrate()
        return float(np.abs(df).max())

    def forces(self, s_signed):
        """(force along x, potential) of molecules at signed distances s_signed = X - xc (min image)."""
        d = np.abs(s_signed)
        return np.sign(s_signed) * np.interp(d, self.s, self.f, right=0.0), np.interp(d, self.s, self.phi,
                                                                                        right=self.phi[-1])
