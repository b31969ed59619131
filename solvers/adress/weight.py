"""The resolution weight w(X) of a molecule's centre of mass and the two pair mixings lambda.

Slab geometry along x (Praprotnik, Delle Site & Kremer, J. Chem. Phys. 123, 224106, 2005):
w = 1 in the atomistic slab |X - xc| < d_at, w = 0 beyond d_at + d_hy, and between them the
cos^2 ramp w = cos^2[(pi/2)(|X - xc| - d_at)/d_hy], so w and dw/dX are continuous (X is taken
as the minimum image about xc in the periodic box).

Pair mixing of the force F_ab = lambda F_MD + (1 - lambda) F_CG:
  "product"   lambda = w_a w_b            (force AdResS; not a gradient field, needs a thermostat)
  "symmetric" lambda = (w_a + w_b) / 2    (H-AdResS, Potestio et al., PRL 110, 108301, 2013)
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

FORMS = ("product", "symmetric")


@njit(cache=True)
def weights(X, xc, d_at, d_hy, length, w, dw):
    """w[a] and dw/dX[a] of the centre-of-mass x coordinates X (periodic length)."""
    half_pi = 0.5 * math.pi
    for a in range(X.shape[0]):
        s = X[a] - xc
        s -= length * math.floor(s / length + 0.5)
        d = abs(s)
        if d < d_at:
            w[a] = 1.0
            dw[a] = 0.0
        elif d < d_at + d_hy:
            th = half_pi * (d - d_at) / d_hy
            c = math.cos(th)
            w[a] = c * c
            sign = 1.0 if s > 0 else -1.0
            dw[a] = -sign * (half_pi / d_hy) * 2.0 * c * math.sin(th)
        else:
            w[a] = 0.0
            dw[a] = 0.0


def weight_np(X, xc, d_at, d_hy, length):
    """Numpy reference of `weights`: (w, dw/dX)."""
    X = np.asarray(X, float)
    w = np.empty_like(X)
    dw = np.empty_like(X)
    weights(X, float(xc), float(d_at), float(d_hy), float(length), w, dw)
    return w, dw


@njit(inline="always")
def mix(wa, wb, symmetric):
    """lambda of a pair of molecules: (w_a + w_b)/2 if symmetric else w_a w_b."""
    if symmetric:
        return 0.5 * (wa + wb)
    return wa * wb


def mixing(wa, wb, form: str):
    """lambda for both forms (numpy, for tests and tables)."""
    if form not in FORMS:
        raise ValueError(f"form must be one of {FORMS}, got {form!r}")
    wa, wb = np.asarray(wa, float), np.asarray(wb, float)
    return 0.5 * (wa + wb) if form == "symmetric" else wa * wb
