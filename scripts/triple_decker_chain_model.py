"""A deterministic model of the Triple-Decker's Poiseuille chain (MD | DPD | FDM, velocity-only overlaps):
the steady profile the exchange itself converges to, without particle noise.

    python scripts/triple_decker_chain_model.py [--t-end 720] [--geometry old|case|all]

Each program is 1D diffusion u_t = nu u_yy + g in case units (nu = 0.292, g = 0.01, H = 12) on a fine
finite-volume grid: the MD region [0, md_hi] above the no-slip wall at y = 0, the DPD region [lo, hi]
truncated on both sides (a reflecting line: zero stress), the FDM grid [y0, 12] with u(12) = 0. A
particle program's constraint layers are the relaxation method of solvers/particles/constraints.py
(4 sub-layers, each mean driven to the target V at its centre at the rate eps / dt: MD 0.5 / 0.005 per
tau_MD, DPD 0.3 / 0.04), V linear between the target's values at the layer's edges. Every tau = 7.2 each
program pushes its cell means over the interval (bins of `coupling.bin`: 1 sigma in the MD, `mid_bin` in
the DPD); each receiver fetches its targets with pseudo_linear (the two nearest cell centres, inverse
distance) at the layer's edges, extrapolated linearly through the interval (target_time = "linear"), and
the FDM takes the DPD cell means at y0 as its Dirichlet value (held), as in the case.

What it shows (case triple-decker-poiseuille, README): sampling cell means of a curved profile
(interpolating between 1-wide cells, a constrained layer's cell among them) puts each target a few
tenths of a percent of the peak low, and the Dirichlet-Dirichlet chain, whose effective overlaps are
small (the MD's Dirichlet point 2.76 against the DPD's 2.5 in the old geometry), amplifies that bias
several times: the old geometry's steady deficit is about 6 % of the peak, the shipped one's about 1 %.
"""
from __future__ import annotations

import argparse

import numpy as np
from numba import njit

NU, G, H = 0.292, 0.01, 12.0
F, ETA = 0.03, 0.876                 # rho g and eta: the reference parabola
SIGMA = 0.3939746                    # one MD length in case units
RATE_MD = 0.5 / (0.005 * 1.6)        # relaxation eps / dt per case time unit
RATE_DPD = 0.3 / 0.04


def reference(y):
    return F / (2.0 * ETA) * y * (H - y)


PEAK = reference(H / 2)

GEOMETRIES = {
    # the case before the fix: DPD [1.5, 7.5], 1-wide bins, FDM from 5.5 (measured 0.045 in the particle run)
    "old": dict(md_hi=8 * SIGMA, mid=(1.5, 7.5), mid_bin=1.0, y0=5.5),
    # the shipped case: DPD [0.5, 7.5] with 0.5-wide bins, FDM from 4.25 (a DPD cell centre)
    "case": dict(md_hi=8 * SIGMA, mid=(0.5, 7.5), mid_bin=0.5, y0=4.25),
}


@njit(cache=True)
def _advance(u, h, nu, g, wall, sub, layer_of, v_now, v_rate, rate, dt, n_steps, bin_of, nb, fixed_lo, u_lo, u_hi):
    """n_steps explicit steps of one program; returns the interval mean per bin. sub[i]: sub-layer index
    (0..3) of point i or -1; layer_of[i]: its layer (0, 1); v_now/v_rate [2, 2]: the layers' edge targets
    and their rates; fixed_lo: Dirichlet values u_lo, u_hi at the first and last points (the FDM)."""
    n = u.shape[0]
    acc = np.zeros(nb)
    cnt = np.zeros(nb)
    for i in range(n):
        cnt[bin_of[i]] += 1.0
    du = np.empty(n)
    sums = np.zeros((2, 4))
    nsub = np.zeros((2, 4))
    for i in range(n):
        if sub[i] >= 0:
            nsub[layer_of[i], sub[i]] += 1.0
    for j in range(n_steps):
        for i in range(1, n - 1):
            du[i] = nu * (u[i + 1] - 2.0 * u[i] + u[i - 1]) / (h * h) + g
        du[n - 1] = nu * (u[n - 2] - u[n - 1]) / (h * h) + g               # reflecting top line
        if wall:
            du[0] = nu * (u[1] - 3.0 * u[0]) / (h * h) + g                 # u = 0 on the wall face
        else:
            du[0] = nu * (u[1] - u[0]) / (h * h) + g                       # reflecting bottom line
        sums[:, :] = 0.0
        for i in range(n):
            if sub[i] >= 0:
                sums[layer_of[i], sub[i]] += u[i]
        s = (j + 1) * dt
        for i in range(n):
            if sub[i] >= 0:
                k, q = layer_of[i], sub[i]
                a = v_now[k, 0] + v_rate[k, 0] * s
                b = v_now[k, 1] + v_rate[k, 1] * s
                target = a + (b - a) * (q + 0.5) / 4.0
                du[i] += rate * (target - sums[k, q] / nsub[k, q])
        for i in range(n):
            u[i] += dt * du[i]
        if fixed_lo:
            u[0] = u_lo
            u[n - 1] = u_hi
        for i in range(n):
            acc[bin_of[i]] += u[i]
    return acc / (cnt * n_steps)


class Program:
    """A particle program's grid, layers and bins (case coordinates)."""

    def __init__(self, lo, hi, binw, layer, rate, wall, h):
        self.lo, self.hi, self.layer, self.rate, self.wall = lo, hi, layer, rate, wall
        n = int(round((hi - lo) / h))
        self.h = (hi - lo) / n
        self.y = lo + (np.arange(n) + 0.5) * self.h
        self.u = np.zeros(n)
        nb = int(round((hi - lo) / binw))
        self.centres = lo + (np.arange(nb) + 0.5) * (hi - lo) / nb
        self.bin_of = np.minimum(((self.y - lo) / ((hi - lo) / nb)).astype(np.int64), nb - 1)
        self.sub = np.full(n, -1, np.int64)
        self.layer_of = np.zeros(n, np.int64)
        spans = [(hi - layer, hi)] + ([] if wall else [(lo, lo + layer)])   # layer 0 top, 1 bottom
        for k, (a, b) in enumerate(spans):
            inside = (self.y >= a) & (self.y < b)
            self.sub[inside] = np.minimum(((self.y[inside] - a) / (b - a) * 4).astype(np.int64), 3)
            self.layer_of[inside] = k
        self.cells = np.zeros(nb)


def pseudo_linear(points, values, q):
    d = np.abs(points - q)
    i = np.argsort(d)[:2]
    d1, d2 = d[i]
    return values[i[0]] if d1 == 0 else (values[i[0]] * d2 + values[i[1]] * d1) / (d1 + d2)


def run(md_hi, mid, mid_bin, y0, t_end=720.0, tau=7.2, dt=0.002, layer=1.0, couette=False, fraction=0.25,
        linear=True):
    """The chain to t_end (Poiseuille, or `couette`: no body force, the top wall at U = 2); returns the
    errors of the mean over the last `fraction` of the intervals, fractions of the peak (of U):
    (md cells, mid cells, fdm nodes) with their heights. linear=False holds the targets through each
    interval (target_time = "hold", the Couette case's)."""
    g, u_top = (0.0, 2.0) if couette else (G, 0.0)
    ref, scale = ((lambda y: u_top * y / H), u_top) if couette else (reference, PEAK)
    md = Program(0.0, md_hi, SIGMA, SIGMA, RATE_MD, True, SIGMA / 8)
    dp = Program(mid[0], mid[1], mid_bin, layer, RATE_DPD, False, 0.05)
    yf = np.linspace(y0, H, int(round((H - y0) / 0.05)) + 1)
    uf = np.zeros_like(yf)
    n_t, windows = int(round(tau / dt)), int(round(t_end / tau))
    prev = {}

    def targets(name, now, k):
        old = prev.get(name)
        prev[name] = (k, now)
        return now, np.zeros(2) if old is None or not linear else (now - old[1]) / ((k - old[0]) * tau)

    keep = []
    for k in range(windows):
        md_t = targets("md", np.array([pseudo_linear(dp.centres, dp.cells, q) for q in (md_hi - SIGMA, md_hi)]), k)
        top_t = targets("top", np.interp([mid[1] - layer, mid[1]], yf, uf), k)
        bot_t = targets("bot", np.array([pseudo_linear(md.centres, md.cells, q) for q in (mid[0], mid[0] + layer)]), k)
        u_b = pseudo_linear(dp.centres, dp.cells, y0)
        zero = np.zeros((2, 2))
        md_cells = _advance(md.u, md.h, NU, g, True, md.sub, md.layer_of, np.array([md_t[0], [0, 0]]),
                            np.array([md_t[1], [0, 0]]), md.rate, dt, n_t, md.bin_of, len(md.centres), False, 0.0, 0.0)
        dp_cells = _advance(dp.u, dp.h, NU, g, False, dp.sub, dp.layer_of, np.array([top_t[0], bot_t[0]]),
                            np.array([top_t[1], bot_t[1]]), dp.rate, dt, n_t, dp.bin_of, len(dp.centres), False, 0.0, 0.0)
        _advance(uf, yf[1] - yf[0], NU, g, False, np.full(len(yf), -1, np.int64), np.zeros(len(yf), np.int64),
                 zero, zero, 0.0, dt, n_t, np.zeros(len(yf), np.int64), 1, True, u_b, u_top)
        md.cells, dp.cells = md_cells, dp_cells
        keep.append((md_cells, dp_cells, uf.copy()))
    q = max(1, int(round(fraction * len(keep))))
    mean = [np.mean([s[i] for s in keep[-q:]], axis=0) for i in range(3)]
    ys = (md.centres, dp.centres, yf)
    return [(y, (m - ref(y)) / scale) for y, m in zip(ys, mean)]


def owned_error(result, geometry):
    """max |error| over each program's owned points (its cells / nodes outside its constraint layers)."""
    g = geometry
    spans = ((0.0, g["md_hi"] - SIGMA), (g["mid"][0] + 1.0, g["mid"][1] - 1.0), (g["y0"], H))
    return [float(np.max(np.abs(e[(y >= a) & (y <= b)]))) for (y, e), (a, b) in zip(result, spans)]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--t-end", type=float, default=720.0)
    ap.add_argument("--geometry", choices=[*GEOMETRIES, "all"], default="all")
    a = ap.parse_args(argv)
    for name in GEOMETRIES if a.geometry == "all" else [a.geometry]:
        res = run(**GEOMETRIES[name], t_end=a.t_end)
        md, mid, fdm = owned_error(res, GEOMETRIES[name])
        print(f"{name:5s} steady error (fraction of the peak, max over owned points): md {md:.4f}  mid {mid:.4f}"
              f"  fdm {fdm:.4f};  signed mean md {res[0][1].mean():+.4f} mid {res[1][1].mean():+.4f}")


if __name__ == "__main__":
    main()
