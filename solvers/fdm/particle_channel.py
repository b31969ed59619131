"""The continuum part of a hybrid particle-continuum channel (channel.bottom = "particles").

The grid covers [y0, y0 + L] in case coordinates: its top is the moving wall, its bottom lies
inside the particle region (the overlap), where it takes as Dirichlet data the particle program's
cell mean of v_x (a field named like `u_particle*`: [mean, standard error, samples] per cell, averaged over the
interval just ended, fetched at y0 with the interface's spatial sampler) stamped at the start of
each interval of run.dt_comm: held through the interval (`particle_time = "hold"`), or
extrapolated linearly from the two latest means ("linear": no lag for a steadily accelerating
flow, but the cell means' noise enters amplified). Each interval boundary it pushes `u_continuum` (u at the nodes) and
`tau_continuum` (density nu du/dy at the nodes) for the particle program's constraint layer.

It also reports the whole channel's error, since every particle cell mean reaches it: against the
analytic start-up series on [0, H] (H = y0 + L, wall at rest at 0, u_top at H), over `windows`
intervals around t nu / H^2 = each of `times` and over the last quarter of the run (steady state),
the particle cells below y0 and the grid nodes at y >= y0, each as a mean over the same intervals
as the analytic solution it is compared with. Metrics: max_mean_error (the largest of those, as a
fraction of the velocity scale: |u_top| or the steady peak), mean_error_t<time>, mean_error_steady
(each also split into _particles and _continuum), flux (the steady window's volume flux per unit
width: particle cells by the midpoint rule, the grid by the trapezoidal rule) against
u_top H / 2 + f H^3 / (12 nu) as flux_error, and profiles.png.

Coupled restart (run.checkpoint_every, solvers/common/checkpoint.py): after an interval's exchange,
the grid, the interval means so far and the latest particle boundary value.
"""
from __future__ import annotations

import math

import numpy as np

from couplet.interface.errors import ConfigError
from couplet.solvers.common.analytic import startup_channel
from couplet.solvers.common.output import write_fields
from couplet.solvers.common.plots import save, subplots
from couplet.solvers.common.ports import wire
from couplet.solvers.common.reference import profile_metrics

from .channel import Channel1D
from .config import PARTICLE_PORT, ports


def run_particle_channel(ctx) -> dict:
    c = ctx.params.channel
    run = ctx.run
    dt_comm, t_end = run.dt_comm, run.t_end
    where = f"{ctx.case.file}: domains.{ctx.domain}.params.channel"
    if dt_comm is None:
        raise ConfigError(f"{ctx.case.file}: run.dt_comm: bottom = 'particles' exchanges every dt_comm; none given")
    windows = round(t_end / dt_comm)
    if abs(windows * dt_comm - t_end) > 1e-9 * t_end:
        raise ConfigError(f"{ctx.case.file}: run.dt_comm = {dt_comm:g} must divide run.t_end = {t_end:g}")
    per = max(1, math.ceil(dt_comm / (c.dt or dt_comm) - 1e-9))
    ch = Channel1D(c.ny, c.L, c.nu, dt_comm / per, c.scheme)
    y = c.y0 + ch.y
    H = c.y0 + c.L
    wired = wire(ctx, ports(ctx.params))
    feeds = wired[PARTICLE_PORT]
    if len(feeds) != 1:
        raise ConfigError(f"{where}.bottom: 'particles' takes its bottom data from one field named like"
                          f" {PARTICLE_PORT!r}; this domain receives {[w.field for w in feeds]}")
    uni_p, cfg_p, name_p = feeds[0].uniface, feeds[0].config, feeds[0].field
    pts = y[:, None]

    def exchange(t, u):
        for w in wired["u_continuum"]:
            w.uniface.push(w.field, pts, u)
        for w in wired["tau_continuum"]:
            w.uniface.push(w.field, pts, c.density * c.nu * np.gradient(u, ch.h, edge_order=2))
        for uni in ctx.unifaces.values():
            uni.commit(t)

    resumed = ctx.checkpoints.load()        # run.restart: interfaces restored, continue at its time
    cells_y, cell_means, grid_means = None, [], []
    ub_prev, start = None, 0
    if resumed is None:
        u = np.zeros(c.ny + 1)
        u[-1] = c.u_top
        exchange(0.0, u)
    else:
        t, arrays, scalars = resumed
        u, cell_means, grid_means = arrays["u"], list(arrays["cell_means"]), list(arrays["grid_means"])
        ub_prev, start = scalars["ub_prev"], int(round(t / dt_comm))
    ctx.started()
    for k in range(start, windows):
        t = k * dt_comm
        ub = float(uni_p.fetch(name_p, np.array([[c.y0]]), t, cfg_p.spatial, cfg_p.temporal)[0, 0])
        # the mean over [t - dt_comm, t] stands at t - dt_comm / 2; "linear" extrapolates from the one before
        rate = 0.0 if ub_prev is None or c.particle_time == "hold" else (ub - ub_prev) / dt_comm
        ub_prev = ub
        if k > 0:                   # the particle means of the interval that just ended
            cells_y = uni_p.fetch_points(name_p, t)[:, 0]
            cell_means.append(uni_p.fetch_values(name_p, t)[:, 0].copy())
        acc = np.zeros_like(u)
        for i in range(per):
            u = ch.step(u, (ub + rate * (0.5 * dt_comm + (i + 1) * dt_comm / per), c.u_top), c.forcing)
            acc += u
        grid_means.append(acc / per)
        exchange((k + 1) * dt_comm, u)
        ctx.progress((k + 1) * dt_comm, (k + 1) * per)
        if ctx.checkpoints.due((k + 1) * dt_comm):      # every interface committed the time
            cm = np.array(cell_means) if cell_means else np.zeros((0, 0))
            ctx.checkpoints.write((k + 1) * dt_comm, {"u": u, "cell_means": cm, "grid_means": np.array(grid_means)},
                                  {"ub_prev": ub_prev})
    # the last interval's particle means (stamped t_end)
    cells_y = uni_p.fetch_points(name_p, t_end)[:, 0]
    cell_means.append(uni_p.fetch_values(name_p, t_end)[:, 0].copy())
    cell_means, grid_means = np.array(cell_means), np.array(grid_means)
    below = cells_y < c.y0
    metrics, curves = {}, []
    steady = startup_channel(np.linspace(0.0, H, 201), np.inf, H, c.nu, 0.0, c.u_top, c.forcing)
    U = max(abs(c.u_top), float(np.max(np.abs(steady))))       # the velocity scale: wall speed or peak
    targets = [(f"t{tau:g}", tau * H * H / c.nu) for tau in c.times]
    n_last = max(c.windows, windows // 4)
    for label, t_star in targets + [("steady", None)]:
        if t_star is None:
            sel = np.arange(windows - n_last, windows)
        else:
            k = min(int(t_star / dt_comm), windows - 1)
            sel = np.arange(max(0, k - (c.windows - 1) // 2), min(windows, k + c.windows // 2 + 1))
        sub = np.concatenate([dt_comm * (kk + (np.arange(per) + 1.0) / per) for kk in sel])   # the grid's sample times
        if t_star is None and t_end * c.nu / H ** 2 < 1.0:
            ctx.log.warning("fdm: t_end nu / H^2 = %.2f: the 'steady' window is not yet steady", t_end * c.nu / H ** 2)
        def exact(yy, sub=sub):
            return np.mean([startup_channel(yy, ts, H, c.nu, 0.0, c.u_top, c.forcing) for ts in sub], axis=0)

        ep, eg = exact(cells_y[below]), exact(y)
        sp, sg = cell_means[sel][:, below].mean(axis=0), grid_means[sel].mean(axis=0)
        e_p = float(np.max(np.abs(sp - ep))) / U if below.any() else 0.0
        e_g = float(np.max(np.abs(sg - eg))) / U
        metrics[f"mean_error_{label}"] = max(e_p, e_g)
        metrics[f"mean_error_{label}_particles"] = e_p
        metrics[f"mean_error_{label}_continuum"] = e_g
        if t_star is None:            # volume flux: particle cells below y0 (midpoint rule), the grid above
            width = cells_y[1] - cells_y[0] if len(cells_y) > 1 else 1.0
            flux = float(np.sum(sp) * width + np.trapezoid(sg, y))
            exact_flux = float(np.sum(ep) * width + np.trapezoid(eg, y))
            analytic_flux = c.u_top * H / 2.0 + c.forcing * H ** 3 / (12.0 * c.nu)
            metrics.update(flux=flux, flux_analytic=analytic_flux, flux_error=abs(flux / analytic_flux - 1.0),
                           flux_quadrature_error=abs(exact_flux / analytic_flux - 1.0))
        curves.append((label, sub.mean(), cells_y[below], sp, y, sg, exact))
    metrics["max_mean_error"] = max(metrics[f"mean_error_{lab}"] for lab, _ in targets + [("steady", None)])
    metrics["t_end_nu_over_H2"] = t_end * c.nu / H ** 2
    metrics["steps_per_interval"] = float(per)
    metrics.update(profile_metrics(ctx, y, dt_comm * np.arange(1, windows + 1), grid_means))   # [reference.profile]
    write_fields(ctx.out, {"profile": ("y", y, {"u": u}), "cells": ("y_cells", cells_y, {"u": cell_means[-1]})},
                 {"time": t_end})
    if ctx.rank == 0:
        _plot(ctx.out / "profiles.png", curves, H, c)
    return metrics


def _plot(path, curves, H, c) -> None:
    fig, ax = subplots(figsize=(5, 5))
    yy = np.linspace(0.0, H, 200)
    for i, (label, t, yc, up, yg, ug, exact) in enumerate(curves):
        col = f"C{i}"
        ax.plot(exact(yy), yy, "-", color=col, lw=1, label=f"analytic t = {t:.4g}")
        ax.plot(up, yc, "o", color=col, ms=4, label=f"particles ({label})")
        ax.plot(ug, yg, "--", color=col, lw=1.5, label=f"FDM ({label})")
    ax.axhline(c.y0, color="k", lw=0.5, ls=":")
    ax.set_xlabel("u")
    ax.set_ylabel("y")
    ax.legend(fontsize=6)
    save(fig, path, dpi=110)
