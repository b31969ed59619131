"""Fourier modes restricted to slabs of a region: fluctuations at increasing distance from a boundary.

    sampler = SlabModeSampler(ks, edges=[0, 1, 2, 4], axis=1, allreduce=...)   # slabs [e_s, e_s+1) in y
    each sample:  sampler.sample(x, v - u(y), m)     # own particles; v about the mean profile
    rep = analyse_slabs(sampler, dt_sample, max_lag=10.0, nu=0.29)
    rep["slabs"][s]["T2_acf"][q]                   # slab s, wave vector q: C_T2(tau), with its block error

One pass over the particles (numba) fills the modes of every slab: slab s holds the particles with
edges[s] <= x_axis < edges[s+1] at the sampling instant (others are skipped), and its mode is
f_s(k, t) = (1/N_s(t)) sum_{j in s} f_j exp(-i k.x_j), the estimator of
`couplet.solvers.particles.fluctuations` on that slab. Each slab is a `fluctuations.ModeSeries`,
so the correlations, fits and equal-time variances are that module's. For wave vectors along the
slabs (k normal to `axis`) and velocities without cross-particle correlations, the equal-time
check holds slab by slab: N_s^2 <|g_a(k)|^2> = sum_{j in s} m_j^2 v_ja^2.

A mean flow must be removed by the caller (v minus the mean profile): a density fluctuation
carried by a mean velocity would otherwise show in the momentum modes. For k along z and the flow
along x, the x velocity is the T2 part (`fluctuations.mode_basis`: T2 = x when k is along z).
"""
from __future__ import annotations

import time

import numpy as np
from numba import njit

from couplet.solvers.common.output import write_group
from couplet.solvers.common.plots import save, subplots

from . import fluctuations as fl
from . import hydrodynamics as hd


@njit(cache=True, fastmath=True)
def slab_sample_row(x, v, m, k, edges, axis):
    """Sums of every slab as one real row (ranks add them): per slab the (K, 8) `fluctuations.mode_sums`
    layout flattened, then N_s, sum m_j and sum m_j^2 |v_j|^2 / 3 (8 K + 3 numbers a slab, slab-major)."""
    nk = k.shape[0]
    ns = edges.shape[0] - 1
    width = 8 * nk + 3
    out = np.zeros(ns * width)
    lo, hi = edges[0], edges[ns]
    for i in range(x.shape[0]):
        y = x[i, axis]
        if y < lo or y >= hi:
            continue
        s = np.searchsorted(edges, y, side="right") - 1
        b = s * width
        mv0, mv1, mv2 = m[i] * v[i, 0], m[i] * v[i, 1], m[i] * v[i, 2]
        for q in range(nk):
            ph = k[q, 0] * x[i, 0] + k[q, 1] * x[i, 1] + k[q, 2] * x[i, 2]
            c, sn = np.cos(ph), -np.sin(ph)
            fl.add_mode_terms(out, b + 8 * q, c, sn, mv0, mv1, mv2)
        out[b + 8 * nk] += 1.0
        out[b + 8 * nk + 1] += m[i]
        out[b + 8 * nk + 2] += (mv0 * mv0 + mv1 * mv1 + mv2 * mv2) / 3.0
    return out


class SlabModeSampler:
    """On-the-fly modes of every slab (`edges` along `axis`), summed over the ranks by `allreduce`
    (None: one process). Times itself (`seconds`, from the second sample on)."""

    def __init__(self, k, edges, axis: int = 1, allreduce=None):
        self.k = np.ascontiguousarray(np.atleast_2d(np.asarray(k, float)))
        self.edges = np.ascontiguousarray(np.asarray(edges, float))
        if self.edges.ndim != 1 or len(self.edges) < 2 or np.any(np.diff(self.edges) <= 0):
            raise ValueError(f"slab edges must increase (at least two values), got {np.asarray(edges).tolist()}")
        if axis not in (0, 1, 2):
            raise ValueError(f"slab axis must be 0, 1 or 2, got {axis}")
        if np.any(self.k[:, axis] != 0.0):
            raise ValueError(f"wave vectors must lie along the slabs (component {axis} zero), got {self.k.tolist()}")
        self.axis = axis
        self.allreduce = allreduce
        self.series = [fl.ModeSeries(self.k) for _ in range(len(self.edges) - 1)]
        self.seconds = 0.0
        self._timed = False

    @property
    def centres(self) -> np.ndarray:
        return 0.5 * (self.edges[1:] + self.edges[:-1])

    def sample(self, x, v, m) -> None:
        """x, v: (n, 3) of this rank's own particles (v about the mean flow); m: masses (array or one value).
        A slab empty in a sample gets no sample (its mode is undefined then)."""
        t0 = time.perf_counter()
        m = np.full(len(x), float(m)) if np.ndim(m) == 0 else np.ascontiguousarray(m, float)
        row = slab_sample_row(np.ascontiguousarray(x, float), np.ascontiguousarray(v, float), m, self.k,
                              self.edges, self.axis)
        if self.allreduce is not None:
            row = self.allreduce(row)
        self._keep(row.reshape(len(self.edges) - 1, -1))
        if self._timed:
            self.seconds += time.perf_counter() - t0
        self._timed = True

    def _keep(self, slabs) -> None:
        """Add one sample's raw row of every slab (rows [slabs, 8 K + 3]) to its series."""
        for s, part in enumerate(slabs):
            if part[-3] > 0:
                self.series[s].rows.append(part)


def analyse_slabs(sampler: SlabModeSampler, dt: float, max_lag: float, blocks: int = 10, nu: float | None = None,
                  components=("T2",), c_min: float = 0.1) -> dict:
    """Per slab and wave vector: the normalised ACF of each component (rho, L, T1, T2) with its block
    error, the fitted nu of the first component (`fluctuations.fit_transverse`), the equal-time variance
    ratio N_s^2 <|g|^2> / sum m^2 v_a^2 (1 without cross-particle velocity correlations) and, with nu
    given, the largest |C - exp(-nu k^2 t)| before the theory falls below c_min."""
    index = {name: i for i, name in enumerate(fl.COMPONENTS)}
    out = []
    lag = int(round(max_lag / dt))
    for s, series in enumerate(sampler.series):
        z = series.array()
        n, _, self_sum = series.scalars.T
        rec = {"edges": sampler.edges[s:s + 2], "samples": len(z), "t": np.arange(lag + 1) * dt,
               "mean_count": float(n.mean()) if len(z) else 0.0}
        for name in components:
            rec[name + "_acf"], rec[name + "_err"] = [], []
        rec.update(nu=[], nu_err=[], variance=[], variance_err=[], deviation=[])
        for q, kv in enumerate(sampler.k):
            k = float(np.linalg.norm(kv))
            for name in components:
                corr = fl.correlate(z[:, q, index[name]], max_lag=lag, blocks=blocks)
                c, err, _ = corr.normalised()
                rec[name + "_acf"].append(c)
                rec[name + "_err"].append(err)
                if name == components[0]:
                    first = corr
            nu_fit, nu_err, _ = fl.fit_transverse(first, dt, k)
            rec["nu"].append(nu_fit)
            rec["nu_err"].append(nu_err)
            var, var_err = fl.equal_time_variance(z[:, q, 1:] * n[:, None], blocks)
            rec["variance"].append(var / self_sum.mean())
            rec["variance_err"].append(var_err / self_sum.mean())
            if nu is not None:
                theory = hd.transverse(rec["t"], k, nu)
                inside = theory >= c_min
                rec["deviation"].append(float(np.max(np.abs(rec[components[0] + "_acf"][-1] - theory)[inside])))
        out.append({key: (np.asarray(val) if isinstance(val, list) else val) for key, val in rec.items()})
    return {"slabs": out, "k": sampler.k, "dt": dt, "blocks": blocks, "components": tuple(components)}


def write_slabs_h5(path, rep: dict) -> None:
    """Group slab<s> per slab (edges, samples, mean_count, t and each ACF [K, lags] with its error,
    nu, variance, deviation per wave vector); the wave vectors as dataset k."""
    import h5py

    with h5py.File(path, "w") as f:
        f.attrs["dt_sample"] = rep["dt"]
        f.attrs["blocks"] = rep["blocks"]
        f.create_dataset("k", data=rep["k"])
        for s, slab in enumerate(rep["slabs"]):
            write_group(f.create_group(f"slab{s}"), slab)


def plot_slabs(path, rep: dict, nu: float | None = None) -> None:
    """The first component's ACF per wave vector (columns) and slab (curves), with exp(-nu k^2 t) dashed."""
    name = rep["components"][0]
    ks = rep["k"]
    fig, axes = subplots(1, len(ks), figsize=(4.5 * len(ks), 3.4), squeeze=False)
    for q, ax in enumerate(axes[0]):
        for s, slab in enumerate(rep["slabs"]):
            t, c, e = slab["t"], slab[name + "_acf"][q], slab[name + "_err"][q]
            ax.fill_between(t, c - e, c + e, color=f"C{s}", alpha=0.25, lw=0)
            lo, hi = slab["edges"]
            ax.plot(t, c, color=f"C{s}", lw=1, label=f"[{lo:g}, {hi:g})")
        if nu is not None:
            ax.plot(t, hd.transverse(t, float(np.linalg.norm(ks[q])), nu), "k--", lw=0.8, label="exp(-nu k^2 t)")
        ax.axhline(0, color="0.7", lw=0.5)
        ax.set(xlabel="t", title=f"C_{name}, k = {np.round(ks[q], 4).tolist()}")
        ax.title.set_fontsize(8)
        ax.legend(fontsize=6)
    save(fig, path, dpi=100)
