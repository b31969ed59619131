"""The SPH solver program: one resolution of a flow, alone or coupled to another resolution.

The case's [problem] table says which flow (couette, poiseuille, perturbation, cylinder, periodic)
and fluid; the domain's params say the resolution, time step and region. A domain whose region ends
inside the problem box is a coupled sub-domain (hybrid.LayerConstraint, built with the system): every run.dt_comm it pushes its
free particles' velocity (and density) and commits, and between exchanges its constrained layer
follows the other domain's last data. run.dt_comm must be a whole number of this domain's steps.

Metrics (rank 0's, over all ranks of the domain): see the case READMEs. L2 errors are
sqrt(mean_i (u_i - u(y_i, t))^2) over the free fluid particles inside the domain's `report` part,
divided by the velocity scale (U for Couette, the steady centre velocity for Poiseuille).
"""
from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from couplet.interface.errors import ConfigError
from couplet.solvers.common.ports import wire
from couplet.solvers.particles.health import StabilityError

from . import analytic, checkpoint, output
from .build import build
from .config import Problem, checkpoint_steps, ports, schedule
from .physics import FLUID


ROLES = {"state*": "state", "v*": "velocity", "u*": "velocity", "rho*": "density"}   # port -> what it carries


def _links(ctx):
    """[(uniface, {field: (role, sampler radius)} sent, {role: (field, FieldConfig)} received)], the
    fields found through the declared ports (config.ports)."""
    bound = {(w.uniface.name, w.field): w for ws in wire(ctx, ports(ctx.params)).values() for w in ws}
    links = []
    for name, uniface in ctx.unifaces.items():
        sends, receives = {}, {}
        for fname in ctx.fields(name):          # in the case's order
            w = bound[(name, fname)]
            if w.port.direction == "send":
                sends[fname] = ROLES[w.port.name]
            else:
                receives[ROLES[w.port.name]] = (fname, w.config)
        links.append((uniface, sends, receives))
    return links


def run(ctx) -> dict:
    p = ctx.params
    problem = p.problem
    where = f"{ctx.case.file}: domains.{ctx.domain}"
    t0 = time.time()
    links = _links(ctx)
    try:
        spatial = None
        if p.ebc_density == "kriging" and p.ebc_width:        # the kriged buffer's covariance (truncated.py)
            from .zones import read_h5

            spatial = read_h5(Path(ctx.case.dir) / p.zone_reference)["spatial"]
        setup = build(problem, p, comm=ctx.comm, seed=ctx.run.seed, timeout=ctx.run.timeout, links=links,
                      where=where, spatial=spatial)
    except ValueError as exc:
        raise ConfigError(f"{where}.params: {exc}") from None
    sysm = setup.system
    sched = schedule(p, setup.dt, ctx.run, ctx.case.file, f"domains.{ctx.domain}.params.dt")
    total, per = sched.steps, (sched.per_exchange if sched.windowed else 0)
    coupled = setup.region.coupled    # interface, dt_comm and checkpoints against it: config.check, at load
    every_ckpt = checkpoint_steps(p, setup.dt, where)      # at load where dt is given (config.check)
    coupling = setup.constraint
    sysm.start()
    t1 = time.time()
    if coupling is not None:
        coupling.exchange(sysm, 0.0)
        coupling.check_coverage(sysm)
        sysm.start()                   # again, with the other sub-domain's data on the constrained layer
    rec = Recorder(ctx, problem, setup, coupling, total)
    first = 0
    if p.restart is not None:
        first = checkpoint.restore(p.restart, sysm, rec, ctx.run.seed, total, where)
    ctx.log.info("set-up %.2f s (kernels %.2f s), first exchange %.2f s", time.time() - t0, t1 - t0, time.time() - t1)
    ctx.log.info("domain %s: %d fluid + %d wall particles, spacing %s, rc %.4g, dt %.4g, %d steps%s",
                 ctx.domain, setup.n_fluid, setup.n_total - setup.n_fluid, [round(s, 6) for s in setup.spacing],
                 setup.rc, setup.dt, total, f", exchange every {per} steps" if per else "")
    ctx.started()
    if first == 0:
        rec.sample(0)
    else:
        ctx.log.info("restarted from %s at step %d (t = %.6g)", p.restart, first, sysm.t)
    warned = set()
    t_loop = time.perf_counter()
    for n in range(first + 1, total + 1):
        sysm.step()
        if coupling is not None and n % per == 0 and n < total:
            coupling.exchange(sysm, (n // per) * ctx.run.dt_comm)     # the next step's constraint uses it
        rec.sample(n)
        if every_ckpt and n % every_ckpt == 0:
            checkpoint.save(Path(ctx.out) / "checkpoint.h5", sysm, rec, ctx.run.seed)
        ctx.progress(sysm.t, n)
        if n % 50 == 0:
            _check_health(sysm, ctx, where, warned)
    _check_health(sysm, ctx, where, warned)
    loop_s = time.perf_counter() - t_loop
    metrics = rec.finish()
    steps = total - first           # the whole stepping phase: measurements, output, coupling included
    per_step = metrics[f"particle_steps_{ctx.domain}"] / max(total, 1)
    metrics["particle_steps_per_s"] = per_step * steps / loop_s if loop_s > 0 and steps else float("nan")
    if "modes_s" in metrics and loop_s > 0:
        metrics["modes_share"] = metrics["modes_s"] / loop_s        # share of the run the mode sampling took
    return metrics


DENSITY_WARN = 0.03     # weakly compressible SPH assumes |rho / rho0 - 1| ~ (u / c)^2 of about 1%
DENSITY_STOP = 0.2


def _check_health(sysm, ctx, where, warned: set):
    """Velocities finite and below 2 c, fluid densities within DENSITY_STOP of rho0 (else
    StabilityError); a warning (once) beyond DENSITY_WARN."""
    n = sysm.p.n
    vmax = float(np.abs(sysm.p.v[:n]).max()) if n else 0.0
    vmax = sysm.decomp.allmax(vmax if np.isfinite(vmax) else np.inf)
    fl = sysm.fluid
    if not np.isfinite(vmax) or vmax > 2.0 * fl.c:
        raise StabilityError(
            f"{where}: the particle velocities blew up at step {sysm.step_count} (t = {sysm.t:g}; max |v| = {vmax:g} against the"
            f" sound speed c = {fl.c:g}); reduce dt (now {sysm.dt:g}) or dt_comm, or raise c")
    rows = sysm.fluid_rows(FLUID)          # not the buffer rows a coupled domain imposes
    dev = float(np.abs(fl.mass * sysm.d[rows] / fl.rho0 - 1.0).max()) if len(rows) else 0.0   # d: number density
    dev = sysm.decomp.allmax(dev if np.isfinite(dev) else np.inf)
    safe_c = fl.c * np.sqrt(dev / 0.01) if np.isfinite(dev) else np.inf
    text = (f"{where}: the fluid density is {100 * dev:.3g}% off rho0 = {fl.rho0:g} at step {sysm.step_count}"
            f" (t = {sysm.t:g}); the weakly compressible model needs about 1%: raise c (now {fl.c:g}) to"
            f" about {safe_c:.3g}")
    if not dev <= DENSITY_STOP:
        raise StabilityError(text)
    if dev > DENSITY_WARN and "density" not in warned:
        warned.add("density")
        ctx.warn(text)


class Recorder:
    """Measurements during the run and the metrics at its end."""

    def __init__(self, ctx, problem: Problem, setup, coupler, total: int):
        self.ctx, self.pr, self.s, self.coupler = ctx, problem, setup, coupler
        self.sys = setup.system
        dt = setup.dt
        times = [t for t in problem.times if t <= ctx.run.t_end * (1 + 1e-9)]
        if len(times) < len(problem.times):
            ctx.log.info("problem.times beyond run.t_end = %g are not measured", ctx.run.t_end)
        self.at = {}
        for k, t in enumerate(times or [ctx.run.t_end]):
            self.at[min(max(int(round(t / dt)), 1), total)] = k
        self.errors = {}
        self.profiles = []
        self.series = []           # (t, amplitude) of the perturbation
        self.drag = []
        self.snap_every = max(1, total // max(1, ctx.params.snapshots)) if ctx.params.snapshots else 0
        self.total = total
        self.snapshots = []
        rep = ctx.params.report
        self.report = None if rep is None else (np.array([r[0] for r in rep]), np.array([r[1] for r in rep]))
        self.modes = None            # Fourier modes for the fluctuation ACFs (modes.py)
        if ctx.params.modes_every:
            from .modes import SphModes

            self.modes = SphModes(ctx.params, self.sys, int(round(ctx.run.t_equil / dt)))
        self.zones = None            # zone measurements of a truncated (or periodic) SDPD fluid (zones.py)
        if ctx.params.zone_every:
            from .zones import SphZones

            self.zones = SphZones(ctx.params, self.sys, int(round(ctx.run.t_equil / dt)),
                                  ctx.params.zone_height or problem.box[1] - ctx.params.ebc_width, setup.rc)

    # ------------------------------------------------------------------ sampling
    def _rows(self):
        s = self.sys
        rows = s.fluid_rows(FLUID)
        x = s.physical(rows)
        if self.report is not None:
            keep = np.all((x >= self.report[0]) & (x < self.report[1]), axis=1)
            rows, x = rows[keep], x[keep]
        return rows, x

    def _sum(self, *values) -> np.ndarray:
        return self.sys.decomp.allreduce(np.array(values, float))

    def sample(self, n: int) -> None:
        kind, s = self.pr.kind, self.sys
        if n in self.at and kind in ("couette", "poiseuille"):
            rows, x = self._rows()
            y = x[:, 1]
            t = s.t
            if kind == "couette":
                ua, scale = analytic.couette(y, t, self.pr.U, self.pr.box[1], self.pr.nu), abs(self.pr.U)
            else:
                g, H = self.pr.g[0], self.pr.box[1]
                ua, scale = analytic.poiseuille(y, t, g, H, self.pr.nu), abs(g) * H * H / (8 * self.pr.nu)
            err = s.p.v[rows, 0] - ua
            sq, cnt = self._sum(float((err ** 2).sum()), len(rows))
            self.errors[self.at[n]] = (t, math.sqrt(sq / max(cnt, 1)) / scale)
            self.profiles.append((t, *self._profile(y, s.p.v[rows, 0], ua)))
        if kind == "perturbation" and n % self.ctx.params.sample_every == 0:
            rows, x = self._rows()
            k = 2 * np.pi * self.pr.wavenumber / self.pr.box[1]
            comp = 0 if self.pr.perturbation == "transverse" else 1
            sk = np.sin(k * x[:, 1])
            num, den = self._sum(float((s.p.v[rows, comp] * sk).sum()), float((sk * sk).sum()))
            self.series.append((s.t, num / den if den > 0 else 0.0))
        if kind == "periodic" and n > 0 and n % self.ctx.params.sample_every == 0:
            rows, _ = self._rows()
            v = s.p.v[rows, :s.dim]
            e, cnt = self._sum(float(s.fluid.mass * (v ** 2).sum()), len(rows) * s.dim)
            self.series.append((s.t, e / max(cnt, 1)))
        if kind == "cylinder" and "cylinder" in self.s.wall_names and n > 0 and n % self.ctx.params.sample_every == 0:
            g = self.s.wall_names.index("cylinder")
            fx, fy = self._sum(*s.wall_force(g))
            self.series.append((s.t, fx, fy))
        if self.modes is not None:
            self.modes.sample(n)
        if self.zones is not None:
            self.zones.sample(n)
        if self.snap_every and n > 0 and (n % self.snap_every == 0 or n == self.total):
            self.snapshots.append(output.gather_snapshot(s, n))

    def _profile(self, y, u, ua):
        bins = self.ctx.params.profile_bins
        lo, hi = self.s.region.lo[1], self.s.region.hi[1]
        edges = np.linspace(lo, hi, bins + 1)
        idx = np.clip(np.digitize(y, edges) - 1, 0, bins - 1)
        su = np.bincount(idx, u, bins)
        sa = np.bincount(idx, ua, bins)
        cnt = np.bincount(idx, minlength=bins).astype(float)
        tot = self.sys.decomp.allreduce(np.concatenate([su, sa, cnt]))
        su, sa, cnt = tot[:bins], tot[bins:2 * bins], tot[2 * bins:]
        with np.errstate(invalid="ignore", divide="ignore"):
            return 0.5 * (edges[1:] + edges[:-1]), su / cnt, sa / cnt

    # ------------------------------------------------------------------ metrics
    def finish(self) -> dict:
        ctx, pr, s = self.ctx, self.pr, self.sys
        dom = ctx.domain
        metrics = {}
        if self.errors:
            worst = max(e for _, e in self.errors.values())
            metrics["max_l2_error"] = worst
            for k, (t, e) in sorted(self.errors.items()):
                metrics[f"l2_error_t{k + 1}"] = e
                metrics[f"l2_error_{dom}_t{k + 1}"] = e
                metrics[f"time_t{k + 1}"] = t
        if pr.kind == "perturbation":
            metrics.update(self._perturbation_metrics())
        if pr.kind == "periodic" and self.series:
            temps = np.array([e for _, e in self.series[len(self.series) // 4:]])
            metrics["temperature"] = float(temps.mean())
            if pr.kT > 0:
                metrics["temperature_rel_error"] = abs(float(temps.mean()) / pr.kT - 1.0)
        if pr.kind in ("cylinder", "poiseuille", "couette"):
            rows, _ = self._rows()
            su, cnt = self._sum(float(s.p.v[rows, 0].sum()), len(rows))
            metrics[f"u_mean_{dom}"] = su / max(cnt, 1)
        if pr.kind == "cylinder" and self.series:
            late = np.array([f[1] for f in self.series[-max(1, len(self.series) // 5):]])   # the last 20 %
            metrics["drag"] = float(late.mean())
            if pr.drag_reference:
                metrics["drag_rel_error"] = abs(float(late.mean()) / pr.drag_reference - 1.0)
        if self.modes is not None:
            metrics.update(self.modes.finish(ctx.out, ctx.rank))
        if self.zones is not None:
            metrics.update(self.zones.finish(ctx.out, ctx.rank, ctx.case.dir))
        if self.s.ebc is not None:
            metrics.update(self.s.ebc.metrics())
        n_fluid = int(round(self._sum(len(s.fluid_rows()))[0]))
        metrics[f"n_fluid_{dom}"] = n_fluid
        if self.coupler is not None:
            self.coupler.ledger.n0 = self.s.n_fluid
            led = self.coupler.ledger.ledger(n_fluid)
            metrics["count_mismatch"] = abs(led["count_mismatch"])
            metrics["mass_balance_residual"] = abs(led["mass_balance_residual"])
            metrics[f"inserted_{dom}"] = led["inserted"]
            metrics[f"deleted_{dom}"] = led["deleted"]
            metrics[f"inflow_{dom}"] = led["inflow"]
        metrics[f"particle_steps_{dom}"] = float(n_fluid + self.s.n_total - self.s.n_fluid) * self.total
        if ctx.rank == 0:
            output.write(ctx.out, self, metrics)
        return metrics

    def _perturbation_metrics(self) -> dict:
        pr, s = self.pr, self.sys
        if len(self.series) < 4:
            return {}
        t, a = np.array(self.series).T
        k = 2 * np.pi * pr.wavenumber / pr.box[1]
        nu = pr.nu
        out = {}
        if pr.perturbation == "transverse":
            ok = a > 0
            rate = -np.polyfit(t[ok], np.log(a[ok]), 1)[0]
            theory = analytic.transverse_decay(k, nu)
            out.update(decay_rate=float(rate), decay_rate_theory=theory,
                       decay_rate_rel_error=abs(rate / theory - 1.0))
        else:
            # longitudinal viscosity: eta (1 + 1/D) for the Espanol-Revenga form, eta for v_ij only
            nu_l = nu * (s.dim + 1) / s.dim if s.fluid.viscous_form == "espanol" else nu
            gamma, omega = analytic.longitudinal_wave(k, pr.c, nu_l)
            fit_gamma, fit_omega = fit_damped_cosine(t, a)
            out.update(wave_speed=fit_omega / k, wave_speed_theory=omega / k,
                       wave_speed_rel_error=abs(fit_omega / omega - 1.0),
                       wave_damping=fit_gamma, wave_damping_theory=gamma,
                       wave_damping_rel_error=abs(fit_gamma / gamma - 1.0) if gamma > 0 else 0.0)
        return out


def fit_damped_cosine(t, a) -> tuple[float, float]:
    """(damping, angular frequency) of a(t) = A exp(-gamma t) cos(omega t + phi), by least squares."""
    from scipy.optimize import curve_fit

    t = np.asarray(t, float)
    a = np.asarray(a, float)
    # initial guess of omega from the zero crossings
    sign = np.signbit(a)
    crossings = np.flatnonzero(sign[1:] != sign[:-1])
    if len(crossings) >= 2:
        omega0 = np.pi * (len(crossings) - 1) / (t[crossings[-1]] - t[crossings[0]])
    else:
        omega0 = np.pi / max(t[-1] - t[0], 1e-12)
    f = lambda tt, A, g, w, ph: A * np.exp(-g * tt) * np.cos(w * tt + ph)   # noqa: E731
    popt, _ = curve_fit(f, t, a, p0=[a[0] if a[0] != 0 else 1.0, 0.0, omega0, 0.0], maxfev=20000)
    return abs(float(popt[1])), abs(float(popt[2]))
