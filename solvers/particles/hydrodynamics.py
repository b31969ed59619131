"""Linearised fluctuating hydrodynamics: the normalised time correlations of Fourier modes.

Landau-Lifshitz equations linearised about rest (isothermal, as DPD's thermostat makes them):
the transverse momentum diffuses, the longitudinal momentum and the density carry damped
sound. With k = |k|, nu = eta/rho, Gamma = (4 eta/3 + zeta)/(2 rho) and
omega = k sqrt(c^2 - Gamma^2 k^2) (from C'' + 2 Gamma k^2 C' + c^2 k^2 C = 0):

    transverse     C_T(t)   = exp(-nu k^2 t)
    longitudinal   C_L(t)   = exp(-Gamma k^2 t) [cos(omega t) - (Gamma k^2 / omega) sin(omega t)]
    density        C_rho(t) = exp(-Gamma k^2 t) [cos(omega t) + (Gamma k^2 / omega) sin(omega t)]
    cross          Im <rho*(0) g_L(t)> / sqrt(<|rho|^2><|g_L|^2>) = -(c k / omega) exp(-Gamma k^2 t) sin(omega t)

(C_L starts with slope -2 Gamma k^2, C_rho with slope 0; at k = 2 pi/10 the sin terms are about
5 % and dropping them biases Gamma.) The cross form follows from continuity, m d rho_k/dt =
-i k g_L,k, with the modes f(k) = (1/N) sum_j f_j exp(-i k.x_j). References: Boon & Yip, Molecular
Hydrodynamics (1980), ch. 2; Bian, Li, Deng & Karniadakis, Phys. Rev. E 92, 053302 (2015).

Under Lees-Edwards shear (flow x, gradient y, rate gdot) a mode's wave vector is advected,
k(t) = (k_x, k_y - gdot t k_x, k_z), and the transverse (out-of-plane, T2) mode decays as
exp(-nu alpha) with alpha = int_0^t |k(s)|^2 ds (Bian, Deng & Karniadakis, Commun. Comput. Phys.
2018, DOI 10.4208/cicp.OA-2017-0051).
"""
from __future__ import annotations

import numpy as np


def _omega(k, c, gamma):
    """Damped sound frequency (complex when overdamped, so cos and sin turn into cosh and sinh)."""
    return k * np.sqrt(complex(c * c - gamma * gamma * k * k))


def transverse(t, k, nu):
    return np.exp(-nu * k * k * np.asarray(t, float))


def _sound(t, k, c, gamma, sign):
    t = np.asarray(t, float)
    w = _omega(k, c, gamma)
    damp = gamma * k * k
    if abs(w) < 1e-12:                         # critically damped: the limit omega -> 0
        return np.exp(-damp * t) * (1.0 + sign * damp * t)
    return np.real(np.exp(-damp * t) * (np.cos(w * t) + sign * (damp / w) * np.sin(w * t)))


def longitudinal(t, k, c, gamma):
    """Longitudinal current ACF, exact damped form (the -sin term keeps C_L'(0) = -2 Gamma k^2)."""
    return _sound(t, k, c, gamma, -1.0)


def density(t, k, c, gamma):
    """Density ACF, exact damped form (the +sin term keeps C_rho'(0) = 0)."""
    return _sound(t, k, c, gamma, +1.0)


def cross(t, k, c, gamma):
    """Im <rho*(k,0) g_L(k,t)> normalised by sqrt(<|rho|^2> <|g_L|^2>)."""
    t = np.asarray(t, float)
    w = _omega(k, c, gamma)
    if abs(w) < 1e-12:
        return -c * k * t * np.exp(-gamma * k * k * t)
    return np.real(-(c * k / w) * np.exp(-gamma * k * k * t) * np.sin(w * t))


def bulk_viscosity(gamma, nu, rho, gamma_err=0.0, nu_err=0.0):
    """zeta = 2 rho Gamma_T - 4/3 rho nu (from Gamma_T = (4 eta/3 + zeta) / (2 rho), eta = rho nu, the
    isothermal sound attenuation) and its error, the two errors added in quadrature."""
    zeta = 2.0 * rho * gamma - 4.0 * rho * nu / 3.0
    return zeta, float(np.hypot(2.0 * rho * gamma_err, 4.0 * rho * nu_err / 3.0))


# ---------------------------------------------------------------------- Lees-Edwards shear
def advected(k0, shear_rate, t):
    """k(t) = (k_x, k_y - gdot t k_x, k_z) for each t: shape (len(t), 3)."""
    k0 = np.asarray(k0, float)
    t = np.atleast_1d(np.asarray(t, float))
    k = np.repeat(k0[None, :], len(t), axis=0)
    k[:, 1] -= shear_rate * t * k0[0]
    return k


def sheared_alpha(k0, shear_rate, t):
    """alpha(t) = int_0^t |k(s)|^2 ds = k0^2 t - gdot kx ky t^2 + gdot^2 kx^2 t^3 / 3."""
    kx, ky, kz = np.asarray(k0, float)
    t = np.asarray(t, float)
    return (kx * kx + ky * ky + kz * kz) * t - shear_rate * kx * ky * t ** 2 + shear_rate ** 2 * kx * kx * t ** 3 / 3


def sheared_beta(k0, shear_rate, t):
    """beta(t) = int_0^t |k(s)| ds (closed form; k_perp^2 = k_x^2 + k_z^2 dimensional)."""
    kx, ky, kz = np.asarray(k0, float)
    t = np.asarray(t, float)
    k_0 = np.sqrt(kx * kx + ky * ky + kz * kz)
    if shear_rate == 0.0 or kx == 0.0:
        return k_0 * t
    kyt = ky - shear_rate * t * kx
    kt = np.sqrt(kx * kx + kyt * kyt + kz * kz)
    kperp2 = kx * kx + kz * kz
    # d/ds of the bracket is -2 gdot kx |k(s)| (s = k_y(t)): [s k + kperp^2 ln(s + k)]' = 2 k
    return (ky * k_0 - kyt * kt - kperp2 * np.log((kyt + kt) / (ky + k_0))) / (2.0 * shear_rate * kx)


def sheared_transverse(k0, shear_rate, t, nu, component="T2"):
    """C_T2 = exp(-nu alpha) (out-of-plane); C_T1 = (k0 / k(t)) exp(-nu alpha) (in-plane)."""
    c = np.exp(-nu * sheared_alpha(k0, shear_rate, t))
    if component == "T2":
        return c
    k_t = np.linalg.norm(advected(k0, shear_rate, t), axis=1)
    return c * np.linalg.norm(k0) / k_t


def sheared_longitudinal(k0, shear_rate, t, c_T, gamma, exact: bool = False):
    """C_L = (k(t)/k0)^(1/2) exp(-Gamma alpha) cos(c_T beta) (WKB: wave action conserved).

    exact: the phase is int_0^t omega(|k(s)|) ds with omega(k) = k sqrt(c_T^2 - Gamma^2 k^2), and the
    initial-slope term -(Gamma k0^2 / omega(k0)) sin(phase) is kept, so that at gdot = 0 this is the
    exact damped form `longitudinal` (the seed form drops both: 4 % of the amplitude at k = 2 pi/10)."""
    t = np.asarray(t, float)
    k_0 = np.linalg.norm(k0)
    k_t = np.linalg.norm(advected(k0, shear_rate, t), axis=1)
    envelope = np.sqrt(k_t / k_0) * np.exp(-gamma * sheared_alpha(k0, shear_rate, t))
    if not exact:
        return envelope * np.cos(c_T * sheared_beta(k0, shear_rate, t))
    fine = np.linspace(0.0, max(float(np.max(t)), 1e-12), 40 * max(len(t), 50) + 1)
    kf = np.linalg.norm(advected(k0, shear_rate, fine), axis=1)
    w = kf * np.sqrt(np.maximum(c_T * c_T - gamma * gamma * kf * kf, 0.0))
    phase = np.interp(t, fine, np.concatenate([[0.0], np.cumsum(0.5 * (w[1:] + w[:-1]) * np.diff(fine))]))
    w0 = k_0 * np.sqrt(max(c_T * c_T - gamma * gamma * k_0 * k_0, 1e-300))
    return envelope * (np.cos(phase) - gamma * k_0 * k_0 / w0 * np.sin(phase))
