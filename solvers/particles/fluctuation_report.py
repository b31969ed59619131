"""Analysis of sampled Fourier modes: ACFs and fits per wave vector, equal-time variances, HDF5, PNG.

    report = analyse(series, dt_sample, max_lag=30.0, blocks=10, kT=1.0)
    report["metrics"]            # nu_k1, c_T_k1, ..., variance_error (see `analyse`)
    write_h5(path, report); plot(path, report, nu_ref=0.29, c_ref=4.0)

One implementation for every solver (DPD, SDPD, the examined region of a hybrid run): it only
sees a `ModeSeries` (couplet.solvers.particles.fluctuations).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from couplet.solvers.common.plots import save, subplots

from . import fluctuations as fl
from . import hydrodynamics as hd


def analyse(series: fl.ModeSeries, dt: float, max_lag: float = 30.0, blocks: int = 10, kT: float | None = None,
            gamma0: float = 0.3, rho: float | None = None) -> dict:
    """ACFs (transverse: both parts averaged; longitudinal; density; the rho-g_L cross-correlation),
    fits (nu; c_T and Gamma_T from the longitudinal and from the density ACF) and the equal-time
    variance of every wave vector; dt = time between samples, max_lag in time units.

    Metrics, per wave vector q = 1, 2, ...: nu_kq, c_T_kq, Gamma_T_kq, c_T_rho_kq (and *_err), and
    variance_kq = N^2 <|g_a(k)|^2> / sum_j m_j^2 v_ja^2 (1 when the velocities of different particles
    are uncorrelated: <|v_a(k)|^2> = kT / (m N) with kT the run's kinetic temperature sum m v^2 / 3N).
    Over all wave vectors and components: variance_error = that ratio - 1, variance_error_err, and with
    kT given variance_error_input_kT = N^2 <|g_a|^2> / (kT sum_j m_j) - 1. With the mass density rho given,
    the bulk viscosity zeta_kq = 2 rho Gamma_T_kq - 4/3 rho nu_kq (`hydrodynamics.bulk_viscosity`)."""
    z = series.array()
    n, mass_sum, self_sum = series.scalars.T
    lag = int(round(max_lag / dt))
    lag = min(lag, len(z) // blocks - 1)
    t = np.arange(lag + 1) * dt
    metrics, modes = {}, []
    scale = n[:, None, None]                                   # N g(k): the unnormalised sums
    for q, kv in enumerate(series.k, start=1):
        k = float(np.linalg.norm(kv))
        rec = {"k": kv, "t": t}
        for name, data in (("T", z[:, q - 1, 2:4]), ("L", z[:, q - 1, 1]), ("rho", z[:, q - 1, 0])):
            corr = fl.correlate(data, max_lag=lag, blocks=blocks)
            rec[name] = corr
            rec[name + "_acf"], rec[name + "_err"], _ = corr.normalised()
        cross = fl.correlate(z[:, q - 1, 0], z[:, q - 1, 1], max_lag=lag, blocks=blocks)
        norm = np.sqrt(rec["rho"].mean[0].real * rec["L"].mean[0].real)
        rec["cross_acf"] = cross.mean.imag / norm
        rec["cross_err"] = cross.blocks.imag.std(0, ddof=1) / np.sqrt(blocks) / norm
        rec["nu"], rec["nu_err"], rec["nu_window"] = fl.fit_transverse(rec["T"], dt, k)
        rec["c_T"], rec["c_T_err"], rec["Gamma_T"], rec["Gamma_T_err"], rec["sound_window"] = \
            fl.fit_sound(rec["L"], dt, k, gamma0)
        rec["c_T_rho"], rec["c_T_rho_err"], rec["Gamma_T_rho"], rec["Gamma_T_rho_err"], _ = \
            fl.fit_sound(rec["rho"], dt, k, gamma0, form="density")
        var, var_err = fl.equal_time_variance(z[:, q - 1, 1:] * scale[:, 0], blocks)
        rec["variance"], rec["variance_err"] = var / self_sum.mean(), var_err / self_sum.mean()
        if rho is not None:
            rec["zeta"], rec["zeta_err"] = hd.bulk_viscosity(rec["Gamma_T"], rec["nu"], rho,
                                                             rec["Gamma_T_err"], rec["nu_err"])
        for key in ("nu", "c_T", "Gamma_T", "c_T_rho", "variance") + (("zeta",) if rho is not None else ()):
            metrics[f"{key}_k{q}"] = float(rec[key])
            metrics[f"{key}_k{q}_err"] = float(rec[key + "_err"])
        modes.append(rec)
    var, var_err = fl.equal_time_variance(z[:, :, 1:] * scale, blocks)
    metrics["variance_error"] = float(var / self_sum.mean() - 1.0)
    metrics["variance_error_err"] = float(var_err / self_sum.mean())
    if kT is not None:
        metrics["variance_error_input_kT"] = float(var / (kT * mass_sum.mean()) - 1.0)
    metrics["kT_modes"] = float(self_sum.mean() / mass_sum.mean())   # sum m^2 v^2 / (3 sum m): kT for equal masses
    metrics["mode_samples"] = float(len(z))
    return {"metrics": metrics, "modes": modes, "dt": dt, "blocks": blocks}


def analyse_shear(sampler, nu: float, blocks: int = 10, c_min: float = 0.1, c_T: float | None = None,
                  gamma: float | None = None) -> dict:
    """Lees-Edwards ACFs (T1, T2, L, rho per requested k0) against C_T2 = exp(-nu alpha) and
    C_T1 = (k0/k(t)) exp(-nu alpha). Metrics per k0 q: T2_deviation_kq (T1_deviation_kq) = max |C - theory|
    over the lags before the theory falls below c_min, T2_bias_kq the mean of C - theory there and T2_err_kq
    the mean block error; T2_deviation = the largest deviation over the k0. With c_T and Gamma_T given, also
    C_L against `hydrodynamics.sheared_longitudinal` (exact=True), over the lags where its envelope
    (k/k0)^(1/2) exp(-Gamma alpha) is above c_min: L_deviation_kq, L_err_kq, L_deviation."""
    t = np.arange(sampler.lags + 1) * sampler.interval
    metrics, modes = {}, []
    for q, (n, corrs) in enumerate(zip(sampler.numbers, sampler.correlations(blocks)), start=1):
        k0 = 2.0 * np.pi * n / sampler.box
        rec = {"k": k0, "t": t}
        for name, corr in corrs.items():
            rec[name + "_acf"], rec[name + "_err"], _ = corr.normalised()
        for comp in ("T1", "T2"):
            theory = hd.sheared_transverse(k0, sampler.rate, t, nu, comp)
            inside = theory >= c_min
            rec[comp + "_theory"] = theory
            metrics[f"{comp}_deviation_k{q}"] = float(np.max(np.abs(rec[comp + "_acf"] - theory)[inside]))
            metrics[f"{comp}_bias_k{q}"] = float(np.mean((rec[comp + "_acf"] - theory)[inside]))
            metrics[f"{comp}_err_k{q}"] = float(np.mean(rec[comp + "_err"][inside]))
        if c_T is not None and gamma is not None:
            rec["L_theory"] = hd.sheared_longitudinal(k0, sampler.rate, t, c_T, gamma, exact=True)
            k_t = np.linalg.norm(hd.advected(k0, sampler.rate, t), axis=1)
            inside = np.sqrt(k_t / np.linalg.norm(k0)) * np.exp(-gamma * hd.sheared_alpha(k0, sampler.rate, t)) >= c_min
            metrics[f"L_deviation_k{q}"] = float(np.max(np.abs(rec["L_acf"] - rec["L_theory"])[inside]))
            metrics[f"L_err_k{q}"] = float(np.mean(rec["L_err"][inside]))
        modes.append(rec)
    metrics["T2_deviation"] = max(metrics[f"T2_deviation_k{q}"] for q in range(1, len(modes) + 1))
    if c_T is not None and gamma is not None:
        metrics["L_deviation"] = max(metrics[f"L_deviation_k{q}"] for q in range(1, len(modes) + 1))
    metrics["shear_origins"] = float(len(sampler.products))
    return {"metrics": metrics, "modes": modes, "dt": sampler.interval, "blocks": blocks, "shear_rate": sampler.rate}


def write_shear_h5(path: Path, report: dict) -> None:
    import h5py

    with h5py.File(path, "w") as f:
        for key in ("dt", "blocks", "shear_rate"):
            f.attrs[key] = report[key]
        for key, val in report["metrics"].items():
            f.attrs[key] = val
        for q, rec in enumerate(report["modes"], start=1):
            g = f.create_group(f"k{q}")
            g.attrs["k0"] = rec["k"]
            for key, val in rec.items():
                if key != "k":
                    g.create_dataset(key, data=val)


def plot_shear(path: Path, report: dict) -> None:
    """T2, T1 and L ACFs per k0 (band: one block error) against exp(-nu alpha), (k0/k) exp(-nu alpha)."""
    modes = report["modes"]
    fig, axes = subplots(len(modes), 3, figsize=(11, 3.0 * len(modes)), squeeze=False)
    for row, rec in zip(axes, modes):
        t = rec["t"]
        for ax, name in zip(row, ("T2", "T1", "L")):
            c, e = rec[name + "_acf"], rec[name + "_err"]
            ax.fill_between(t, c - e, c + e, color="C0", alpha=0.3, lw=0)
            ax.plot(t, c, color="C0", lw=1, label="measured")
            if name + "_theory" in rec:
                ax.plot(t, rec[name + "_theory"], "k--", lw=0.8, label="theory")
            ax.axhline(0, color="0.7", lw=0.5)
            k0 = np.round(rec["k"] / (2 * np.pi), 3)
            ax.set(xlabel="t", title=f"gdot = {report['shear_rate']:g}, k0 / 2 pi = {k0.tolist()}: C_{name}")
            ax.title.set_fontsize(8)
        row[0].legend(fontsize=7)
    save(fig, path, dpi=100)


def write_h5(path: Path, report: dict, series: fl.ModeSeries | None = None) -> None:
    """Group k<q> per wave vector: t and each ACF with its block error, fits as attributes;
    with `series`, the raw modes (S, K, 4) complex (rho, g_L, g_T1, g_T2) for re-analysis."""
    import h5py

    with h5py.File(path, "w") as f:
        f.attrs["dt_sample"] = report["dt"]
        f.attrs["blocks"] = report["blocks"]
        for key, val in report["metrics"].items():
            f.attrs[key] = val
        for q, rec in enumerate(report["modes"], start=1):
            g = f.create_group(f"k{q}")
            g.attrs["k"] = rec["k"]
            g.create_dataset("t", data=rec["t"])
            for name in ("T", "L", "rho", "cross"):
                g.create_dataset(f"{name}_acf", data=rec[name + "_acf"])
                g.create_dataset(f"{name}_err", data=rec[name + "_err"])
            for key in ("nu", "nu_err", "nu_window", "c_T", "c_T_err", "Gamma_T", "Gamma_T_err", "sound_window",
                        "c_T_rho", "c_T_rho_err", "variance", "variance_err", "zeta", "zeta_err"):
                if key in rec:
                    g.attrs[key] = rec[key]
        if series is not None:
            f.create_dataset("series", data=series.array())
            f.create_dataset("series_scalars", data=series.scalars)
            f.create_dataset("k", data=series.k)


class StoredSeries:
    """The modes a `write_h5` file stored (series, series_scalars, k), re-analysable with `analyse`;
    `head(n)` keeps the first n samples (e.g. the statistical error against run length)."""

    def __init__(self, z, scalars, k):
        self.z, self.scalars, self.k = np.asarray(z, complex), np.asarray(scalars, float), np.asarray(k, float)

    @classmethod
    def read(cls, path) -> "StoredSeries":
        import h5py

        with h5py.File(path, "r") as f:
            if "series" not in f:
                raise ValueError(f"{path}: no stored modes (dataset 'series'); written without the series")
            return cls(f["series"][()], f["series_scalars"][()], f["k"][()])

    def __len__(self) -> int:
        return len(self.z)

    def array(self) -> np.ndarray:
        return self.z

    def head(self, n: int) -> "StoredSeries":
        return StoredSeries(self.z[:n], self.scalars[:n], self.k)


def plot(path: Path, report: dict, nu_ref: float | None = None, c_ref: float | None = None) -> None:
    """ACFs (band: one block error) against the theory with the fitted parameters (solid) and with
    the reference nu, c_T (dashed, Gamma_T fitted): one row per wave vector."""
    modes = report["modes"]
    fig, axes = subplots(len(modes), 4, figsize=(14, 3.0 * len(modes)), squeeze=False)
    for row, rec in zip(axes, modes):
        k, t = float(np.linalg.norm(rec["k"])), rec["t"]
        fits = {
            "T": (hd.transverse(t, k, rec["nu"]), None if nu_ref is None else hd.transverse(t, k, nu_ref),
                  f"transverse, nu = {rec['nu']:.3f} +- {rec['nu_err']:.3f}"),
            "L": (hd.longitudinal(t, k, rec["c_T"], rec["Gamma_T"]),
                  None if c_ref is None else hd.longitudinal(t, k, c_ref, rec["Gamma_T"]),
                  f"longitudinal, c = {rec['c_T']:.3f}, Gamma = {rec['Gamma_T']:.3f}"),
            "rho": (hd.density(t, k, rec["c_T_rho"], rec["Gamma_T_rho"]),
                    None if c_ref is None else hd.density(t, k, c_ref, rec["Gamma_T_rho"]),
                    f"density, c = {rec['c_T_rho']:.3f}"),
            "cross": (hd.cross(t, k, rec["c_T"], rec["Gamma_T"]), None, "Im rho*-g_L (normalised)"),
        }
        for ax, name in zip(row, ("T", "L", "rho", "cross")):
            c, e = rec[name + "_acf"], rec[name + "_err"]
            fit, ref, title = fits[name]
            ax.fill_between(t, c - e, c + e, color="C0", alpha=0.3, lw=0)
            ax.plot(t, c, color="C0", lw=1, label="measured")
            ax.plot(t, fit, color="C3", lw=1, label="theory, fitted")
            if ref is not None:
                ax.plot(t, ref, "k--", lw=0.8, label="theory, reference")
            ax.axhline(0, color="0.7", lw=0.5)
            ax.set(xlabel="t", title=f"|k| = {k:.3f}: {title}")
            ax.title.set_fontsize(8)
        row[0].legend(fontsize=7)
    save(fig, path, dpi=100)
