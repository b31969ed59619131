"""Fourier modes of nested zones of a slab region: the fluctuations measured at increasing gaps from its faces.

    sampler = ZoneModeSampler(ks, lo=0.0, hi=5.0, gaps=[0.0, 0.5, 1.0], axis=1)
    each sample:  sampler.sample(x, v, m)            # own particles (v about the mean flow)
    rep = analyse_zones(sampler, dt_sample, max_lag=6.0)
    rep["zones"][i]["T2_acf"][q]                     # zone i = [lo + gaps[i], hi - gaps[i]), wave vector q
    diff = compare_zones(rep, reference_rep)          # the same zones of another run (e.g. a periodic one)

Zone i holds the particles with lo + gaps[i] <= x_axis < hi - gaps[i] at the sampling instant, so a
larger gap is a zone further from both faces (a truncated domain's buffers, say). One pass of
`slab_modes.slab_sample_row` over the particles fills the rings between consecutive gaps and the
core; the raw sums are additive, so a zone's row is the sum of its rings and core, and each zone is a
`fluctuations.ModeSeries` whose mode is f(k, t) = (1/N_zone(t)) sum_{j in zone} f_j exp(-i k.x_j):
correlations, block errors and fits are `fluctuations`'. The wave vectors must lie along the slabs.

A zone's ACF depends on its thickness (the modes with a wave vector normal to the slabs that the
restriction to the zone mixes in decay faster), so it is compared with the same zone of a reference
run, not with exp(-nu k^2 t) (`compare_zones`).
"""
from __future__ import annotations

import numpy as np

from . import fluctuations as fl
from .slab_modes import SlabModeSampler


def zone_slab_edges(lo: float, hi: float, gaps) -> np.ndarray:
    """Slab edges of the nested zones [lo + g, hi - g): the lower rings, the core, the upper rings."""
    g = np.asarray(gaps, float)
    if g.ndim != 1 or len(g) < 1 or np.any(g < 0) or np.any(np.diff(g) <= 0):
        raise ValueError(f"zone gaps must be increasing values >= 0, got {np.asarray(gaps).tolist()}")
    if lo + g[-1] >= hi - g[-1]:
        raise ValueError(f"the largest gap {g[-1]:g} leaves no zone inside [{lo:g}, {hi:g})")
    return np.concatenate([lo + g, (hi - g)[::-1]])


class ZoneModeSampler(SlabModeSampler):
    """On-the-fly modes of every nested zone, summed over the ranks by `allreduce` (None: one process):
    the slab sampler on the zones' ring edges, each zone the sum of the slabs it holds. Times itself
    (`seconds`, from the second sample on: the first loads the compiled kernel)."""

    def __init__(self, k, lo: float, hi: float, gaps, axis: int = 1, allreduce=None):
        k = np.atleast_2d(np.asarray(k, float))
        if axis not in (0, 1, 2):
            raise ValueError(f"zone axis must be 0, 1 or 2, got {axis}")
        if np.any(k[:, axis] != 0.0):
            raise ValueError(f"wave vectors must lie along the zones (component {axis} zero), got {k.tolist()}")
        super().__init__(k, zone_slab_edges(lo, hi, gaps), axis, allreduce)
        self.gaps = np.asarray(gaps, float)
        self.lo, self.hi = float(lo), float(hi)
        self.series = [fl.ModeSeries(self.k) for _ in self.gaps]

    def zone(self, i: int) -> tuple[float, float]:
        return self.lo + self.gaps[i], self.hi - self.gaps[i]

    def _keep(self, slabs) -> None:
        """Zone i holds the slabs i .. last - i; a zone without particles in a sample gets no sample."""
        last = len(slabs) - 1
        for i, series in enumerate(self.series):
            part = slabs[i:last - i + 1].sum(axis=0)
            if part[-3] > 0:
                series.rows.append(part)


def analyse_zones(sampler: ZoneModeSampler, dt: float, max_lag: float, blocks: int = 10,
                  components=fl.COMPONENTS) -> dict:
    """Per zone and wave vector: the normalised ACF of each component (rho, L, T1, T2) with its block
    error and per-block curves, the kinetic temperature sum m v^2 / (3 N) (one mass: N^2 <|g|^2>-free),
    the equal-time variance ratio N^2 <|g_a(k)|^2> / sum m^2 v_a^2 (1 without cross-particle velocity
    correlations) and the mean particle count."""
    index = {name: i for i, name in enumerate(fl.COMPONENTS)}
    lag = int(round(max_lag / dt))
    zones = []
    for i, series in enumerate(sampler.series):
        z = series.array()
        n, mass, self_sum = series.scalars.T
        rec = {"bounds": np.asarray(sampler.zone(i)), "gap": float(sampler.gaps[i]), "samples": len(z),
               "t": np.arange(lag + 1) * dt, "mean_count": float(n.mean()),
               "kT": float(np.mean(self_sum / mass)) if len(z) else float("nan")}
        for name in components:
            acf, err = [], []
            for q in range(len(sampler.k)):
                c, e, _ = fl.correlate(z[:, q, index[name]], max_lag=lag, blocks=blocks).normalised()
                acf.append(c)
                err.append(e)
            rec[name + "_acf"], rec[name + "_err"] = np.asarray(acf), np.asarray(err)
        var = [fl.equal_time_variance(z[:, q, 1:] * n[:, None], blocks) for q in range(len(sampler.k))]
        rec["variance"] = np.array([v for v, _ in var]) / self_sum.mean()
        rec["variance_err"] = np.array([e for _, e in var]) / self_sum.mean()
        zones.append(rec)
    return {"zones": zones, "k": sampler.k, "dt": dt, "blocks": blocks, "components": tuple(components)}


def compare_zones(rep: dict, ref: dict) -> list[dict]:
    """Per zone (matched by gap), component and wave vector: the largest |C - C_ref| over the common lags
    (`max_dev`) and the largest |C - C_ref| / sqrt(err^2 + err_ref^2) (`max_z`: about 2-3 for two
    statistically equal curves of some tens of lags). Arrays [K] per component."""
    ref_by_gap = {round(z["gap"], 9): z for z in ref["zones"]}
    out = []
    for z in rep["zones"]:
        r = ref_by_gap.get(round(z["gap"], 9))
        if r is None:
            raise ValueError(f"the reference has no zone at gap {z['gap']:g} (it has {sorted(ref_by_gap)})")
        if not np.allclose(np.asarray(rep["k"]), np.asarray(ref["k"])) or abs(rep["dt"] - ref["dt"]) > 1e-9 * rep["dt"]:
            raise ValueError("the reference was sampled at other wave vectors or another sampling interval")
        rec = {"gap": z["gap"]}
        for name in rep["components"]:
            if name + "_acf" not in r:
                continue
            lags = min(z[name + "_acf"].shape[1], r[name + "_acf"].shape[1])
            d = np.abs(z[name + "_acf"][:, :lags] - r[name + "_acf"][:, :lags])
            s = np.hypot(z[name + "_err"][:, :lags], r[name + "_err"][:, :lags])
            rec[name + "_max_dev"] = d.max(axis=1)
            rec[name + "_max_z"] = (d / np.maximum(s, 1e-300)).max(axis=1)
        out.append(rec)
    return out
