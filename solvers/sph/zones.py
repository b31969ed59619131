"""Fluctuations of an SDPD fluid in nested zones y in [g, Y0 - g) of its fluid slab [0, Y0): the examined
zones of a truncated domain (truncated.py: Y0 = L_y - ebc_width) or the same zones of a periodic run.

Every `zone_every` steps after run.t_equil, over the own fluid particles (`zone_gaps` g; the library's
`couplet.solvers.particles.zone_modes`):
- the Fourier modes rho(k), g_L, g_T1, g_T2 of each zone (k = modes_k along x and z), for their ACFs;
- per zone the kinetic temperature, the density m <N>/V and its variance m^2 Var(N)/V^2 with its block
  error (the particle count N of the zone: zero for a closed zone), the mean of the particles' summation mass densities
  rho_i = m d_i and their variance;
- profiles along y (bins of one lattice spacing): count, rho_i, its variance, kT;
- every 20th sample, the equal-time spatial correlations of the whole fluid slab (zone 0):
  <d rho_i d rho_j>(r) / <d rho^2> and <v_i . v_j>(r) / <|v|^2>, pairs binned in r < 2 rc (minimum image
  along x and z only, so the same for a truncated and a periodic run); `velocity_corr_max` is the largest
  |<v_i . v_j>| / <|v|^2> over the bins with 1000 pairs or more (0 for a delta-correlated velocity).

With `zone_reference` (the zones.h5 of a periodic run of the same fluid and zones, a file beside the case)
the metrics compare each zone with the reference's: temperature, density and density variance (relative
differences) and the ACFs (`zone_modes.compare_zones`: the largest |C - C_ref| over the lags, and in
units of the combined block error).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from numba import njit

from couplet.solvers.common.output import write_group
from couplet.solvers.particles import zone_modes
from couplet.solvers.particles.fluctuations import box_wavevectors, equal_time_variance

from .physics import FLUID

CORR_EVERY = 20          # zone samples between spatial-correlation samples
CORR_BINS = 24


@njit(cache=True)
def pair_correlations(x, drho, v, lx, lz, r_max, bins):
    """Sums over pairs i < j closer than r_max (minimum image along x and z) per r bin: count,
    drho_i drho_j and v_i . v_j."""
    out = np.zeros((3, bins))
    n = x.shape[0]
    w = r_max / bins
    for i in range(n):
        for j in range(i + 1, n):
            dx = x[i, 0] - x[j, 0]
            dx -= lx * np.rint(dx / lx)
            dz = x[i, 2] - x[j, 2]
            dz -= lz * np.rint(dz / lz)
            dy = x[i, 1] - x[j, 1]
            r = math.sqrt(dx * dx + dy * dy + dz * dz)
            if r < r_max:
                b = int(r / w)
                out[0, b] += 1.0
                out[1, b] += drho[i] * drho[j]
                out[2, b] += v[i, 0] * v[j, 0] + v[i, 1] * v[j, 1] + v[i, 2] * v[j, 2]
    return out


class SphZones:
    """On-the-fly zone measurements of one SPH system (all ranks call `sample` in lockstep)."""

    def __init__(self, params, system, n_equil: int, y0: float, rc: float):
        self.p, self.sys, self.n_equil, self.y0, self.rc = params, system, int(n_equil), float(y0), float(rc)
        box = params.problem.box
        self.sampler = zone_modes.ZoneModeSampler(box_wavevectors(box, params.modes_k), 0.0, y0, params.zone_gaps,
                                                  axis=1, allreduce=system.decomp.allreduce)
        nbin = max(1, int(round(y0 / params.spacings(3)[1])))
        self.bin_edges = np.linspace(0.0, y0, nbin + 1)
        self.profile = np.zeros((4, nbin))         # sums: count, rho, rho^2, m v^2 / 3
        self.zone_sums = np.zeros((len(params.zone_gaps), 3))   # count, rho_i, rho_i^2
        self.corr = np.zeros((3, CORR_BINS))
        self.corr_var = np.zeros(3)                # sums: count, drho^2, |v|^2 (over the correlation samples)
        self.samples = 0

    def sample(self, n: int) -> None:
        if n <= self.n_equil or n % self.p.zone_every:
            return
        s = self.sys
        m = s.fluid.mass
        rows = s.fluid_rows(FLUID)
        x = np.zeros((len(rows), 3))
        x[:, :s.dim] = s.physical(rows)
        v = s.p.v[rows]
        self.sampler.sample(x, v, m)
        rho = m * s.d[rows]
        e = m * (v * v).sum(axis=1) / 3.0
        y = x[:, 1]
        b = np.clip(np.searchsorted(self.bin_edges, y, side="right") - 1, 0, len(self.bin_edges) - 2)
        inside = (y >= 0.0) & (y < self.y0)
        nb = self.profile.shape[1]
        prof = [np.bincount(b[inside], w[inside], nb) for w in (np.ones(len(y)), rho, rho * rho, e)]
        zs = []
        for g in self.p.zone_gaps:
            sel = (y >= g) & (y < self.y0 - g)
            zs += [np.count_nonzero(sel), rho[sel].sum(), (rho[sel] ** 2).sum()]
        tot = s.decomp.allreduce(np.concatenate([np.ravel(prof), zs]))
        self.profile += tot[:4 * nb].reshape(4, nb)
        self.zone_sums += tot[4 * nb:].reshape(-1, 3)
        if self.samples % CORR_EVERY == 0 and s.decomp.comm is None:     # one rank: every particle is here
            zone = inside
            dr = rho[zone] - rho[zone].mean()
            box = self.p.problem.box
            self.corr += pair_correlations(np.ascontiguousarray(x[zone]), dr, np.ascontiguousarray(v[zone]),
                                           box[0], box[2], 2.0 * self.rc, CORR_BINS)
            self.corr_var += (len(dr), (dr * dr).sum(), (v[zone] ** 2).sum())
        self.samples += 1

    # ------------------------------------------------------------------ results
    def report(self) -> dict:
        p = self.p
        rep = zone_modes.analyse_zones(self.sampler, p.zone_every * self.sys.dt, p.modes_max_lag, p.modes_blocks)
        box = p.problem.box
        m = self.sys.fluid.mass
        for z, series, (cnt, s1, s2) in zip(rep["zones"], self.sampler.series, self.zone_sums):
            lo, hi = z["bounds"]
            n = series.scalars[:, 0]
            volume = box[0] * box[2] * (hi - lo)
            z["density"] = m * n.mean() / volume                  # the zone's number density, times m
            z["density_var"], z["density_var_err"] = equal_time_variance((n - n.mean()) * m / volume, p.modes_blocks)
            z["rho_i"] = s1 / cnt                                 # the particles' summation densities m d_i
            z["rho_i_var"] = s2 / cnt - (s1 / cnt) ** 2
        c, s1, s2, se = self.profile
        with np.errstate(invalid="ignore", divide="ignore"):
            rep["profile"] = {"y": 0.5 * (self.bin_edges[1:] + self.bin_edges[:-1]), "count": c / max(self.samples, 1),
                              "density": s1 / c, "density_var": s2 / c - (s1 / c) ** 2, "kT": se / c}
            cnt, dvar, vvar = self.corr_var
            r_edges = np.linspace(0.0, 2.0 * self.rc, CORR_BINS + 1)
            rep["spatial"] = {"r": 0.5 * (r_edges[1:] + r_edges[:-1]),
                              "density": (self.corr[1] / self.corr[0]) / (dvar / cnt),
                              "velocity": (self.corr[2] / self.corr[0]) / (vvar / cnt), "pairs": self.corr[0].copy()}
        return rep

    def finish(self, out, rank: int, case_dir) -> dict:
        if not self.samples:
            return {}
        rep = self.report()
        metrics = {"zone_samples": float(self.samples), "zones_s": self.sampler.seconds}
        for i, z in enumerate(rep["zones"]):
            metrics[f"zone_kT_g{i}"] = z["kT"]
            metrics[f"zone_density_g{i}"] = z["density"]
            metrics[f"zone_density_var_g{i}"] = z["density_var"]
            metrics[f"zone_rho_i_g{i}"] = z["rho_i"]
            metrics[f"zone_rho_i_var_g{i}"] = z["rho_i_var"]
            metrics[f"zone_count_g{i}"] = z["mean_count"]
        sp = rep["spatial"]
        if np.isfinite(sp["velocity"]).any():     # bins with enough pairs for a mean (the first few have none)
            full = self.corr[0] >= 1000
            metrics["velocity_corr_max"] = float(np.max(np.abs(sp["velocity"][full]), initial=0.0))
            metrics["density_corr_range"] = correlation_range(sp["r"], sp["density"])
        ref = None
        if self.p.zone_reference:
            path = Path(case_dir) / self.p.zone_reference
            ref = read_h5(path)
            metrics.update(compare(rep, ref))
        if rank == 0:
            write_h5(Path(out) / "zones.h5", rep)
            plot(Path(out) / "zones.png", rep, ref)
        return metrics


def correlation_range(r, c, level: float = 0.05) -> float:
    """The first r at which |c| falls below `level` (the density correlation range)."""
    below = np.flatnonzero(np.isfinite(c) & (np.abs(c) < level))
    return float(r[below[0]]) if len(below) else float(r[-1])


def compare(rep: dict, ref: dict) -> dict:
    """Metrics of each zone (index i of zone_gaps) against the reference run's same zone (module doc)."""
    out = {}
    diffs = zone_modes.compare_zones(rep, ref)
    ref_by_gap = {round(z["gap"], 9): z for z in ref["zones"]}
    worst = []
    for i, (z, d) in enumerate(zip(rep["zones"], diffs)):
        r = ref_by_gap[round(z["gap"], 9)]
        out[f"kT_rel_error_g{i}"] = abs(z["kT"] / r["kT"] - 1.0)
        out[f"density_rel_error_g{i}"] = abs(z["density"] / r["density"] - 1.0)
        out[f"density_var_rel_error_g{i}"] = abs(z["density_var"] / r["density_var"] - 1.0)
        out[f"density_var_z_g{i}"] = abs(z["density_var"] - r["density_var"]) / max(
            math.hypot(z["density_var_err"], r["density_var_err"]), 1e-300)
        out[f"rho_i_rel_error_g{i}"] = abs(z["rho_i"] / r["rho_i"] - 1.0)
        out[f"rho_i_var_rel_error_g{i}"] = abs(z["rho_i_var"] / r["rho_i_var"] - 1.0)
        devs = [float(np.max(d[name + "_max_dev"])) for name in rep["components"] if name + "_max_dev" in d]
        zs = [float(np.max(d[name + "_max_z"])) for name in rep["components"] if name + "_max_z" in d]
        for name in rep["components"]:
            if name + "_max_dev" in d:
                out[f"{name}_acf_dev_g{i}"] = float(np.max(d[name + "_max_dev"]))
        out[f"acf_dev_g{i}"] = max(devs)
        out[f"acf_z_g{i}"] = max(zs)
        worst.append(max(devs))
    out["acf_dev_gap0"] = worst[0]
    out["acf_dev_growth"] = max(worst) - worst[0]      # > 0: a zone further from the buffer is worse
    return out


def write_h5(path, rep: dict) -> None:
    """Groups zone<i> (bounds, gap, samples, t, each ACF [K, lags] with its error, the scalars), profile,
    spatial; datasets k; attributes dt_sample, blocks, components."""
    import h5py

    with h5py.File(path, "w") as f:
        f.attrs["dt_sample"] = rep["dt"]
        f.attrs["blocks"] = rep["blocks"]
        f.attrs["components"] = ",".join(rep["components"])
        f.create_dataset("k", data=rep["k"])
        for i, z in enumerate(rep["zones"]):
            write_group(f.create_group(f"zone{i}"), z)
        for name in ("profile", "spatial"):
            g = f.create_group(name)
            for key, val in rep[name].items():
                g.create_dataset(key, data=np.asarray(val))


def read_h5(path) -> dict:
    """A zones.h5 back as `SphZones.report`'s dict (zones, k, dt, blocks, components, profile, spatial)."""
    import h5py

    from couplet.interface.errors import ConfigError

    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"zone_reference: no file {str(path)!r} (write it with a periodic run of the same zones)")
    with h5py.File(path, "r") as f:
        zones = []
        i = 0
        while f"zone{i}" in f:
            g = f[f"zone{i}"]
            zones.append({**{k: g.attrs[k] for k in g.attrs}, **{k: g[k][()] for k in g}})
            i += 1
        return {"zones": zones, "k": f["k"][()], "dt": float(f.attrs["dt_sample"]), "blocks": int(f.attrs["blocks"]),
                "components": tuple(str(f.attrs["components"]).split(",")),
                **{name: {k: f[name][k][()] for k in f[name]} for name in ("profile", "spatial") if name in f}}


def plot(path, rep: dict, ref: dict | None = None) -> None:
    """Per component (columns), the ACF at the first wave vector of every zone (colours), the reference's
    dashed; a last column with the density and temperature profiles."""
    from couplet.solvers.common import plots

    comps = rep["components"]
    fig, axes = plots.subplots(1, len(comps) + 1, figsize=(3.6 * (len(comps) + 1), 3.2))
    ref_by_gap = {} if ref is None else {round(z["gap"], 9): z for z in ref["zones"]}
    for ax, name in zip(axes, comps):
        for i, z in enumerate(rep["zones"]):
            t, c, e = z["t"], z[name + "_acf"][0], z[name + "_err"][0]
            ax.fill_between(t, c - e, c + e, color=f"C{i}", alpha=0.25, lw=0)
            ax.plot(t, c, color=f"C{i}", lw=1, label=f"gap {z['gap']:g}")
            r = ref_by_gap.get(round(z["gap"], 9))
            if r is not None:
                ax.plot(r["t"], r[name + "_acf"][0], color=f"C{i}", ls="--", lw=0.8)
        ax.axhline(0, color="0.7", lw=0.5)
        ax.set(xlabel="t", title=f"C_{name}(k1) (dashed: reference)")
        ax.title.set_fontsize(8)
        ax.legend(fontsize=6)
    pr = rep["profile"]
    ax = axes[-1]
    ax.plot(pr["y"], pr["density"] / np.nanmean(pr["density"]), label="rho / mean")
    ax.plot(pr["y"], pr["kT"] / np.nanmean(pr["kT"]), label="kT / mean")
    ax.plot(pr["y"], pr["density_var"] / np.nanmean(pr["density_var"]), label="var rho / mean")
    ax.set(xlabel="y", title="profiles")
    ax.legend(fontsize=6)
    plots.save(fig, path, dpi=100)
