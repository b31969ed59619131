"""Obstructed channel, hybrid: a DPD patch around a block obstacle inside a 2D continuum channel.

    python -m couplet.solvers.dpd.patch2d cases/hybrid-obstructed-channel/obstructed.toml [OUT_DIR]

Geometry (case coordinates, DPD units throughout: lengths r_c, the continuum's nu the DPD fluid's
measured kinematic viscosity): a channel [0, Lx] x [0, H] with no-slip walls at y = 0, H, the
parabolic inflow u = 4 U y (H - y) / H^2 at x = 0 and a no-stress outflow at x = Lx
(fdm/ns2d_channel.py). The DPD patch spans the channel's height over [xp0, xp1] (frozen walls at
y = 0, H as the continuum's, periodic along z, which is averaged) and holds the block obstacle.

Coupling (Schwarz, one process, in turn every interval of N_t DPD steps = dt_comm):
- continuum -> particles: the Maxwell buffer (particles/patch.StripBuffer) in the strips
  [xp0, xp0 + layer) and [xp1 - layer, xp1), which meet across the DPD box's periodic seam, takes
  the continuum's (u, v) of the interval's start;
- particles -> continuum: every continuum face with x in [xp0 + layer + gap, xp1 - layer - gap]
  is Dirichlet data (ns2d_channel.ChannelGrid.impose), the DPD bin means (bins of `bin`, averaged over
  the last `window` intervals) interpolated there; the continuum never sees the obstacle, the
  particles do. Its internal boundary sits `gap` inside the buffer.

Reference: the all-continuum run of the same geometry (the block a staircase of zero-velocity faces,
exact for a grid-aligned block), solved to steady state. Metrics: `profile_error_<station>`, the
largest |u_hybrid - u_ref| over the station's profile as a fraction of U (stations in the continuum
read the hybrid's continuum, stations in the patch its particles: time means over the sampling
phase), the mass ledger and the cost against an all-particle run of the same channel (estimated
from the measured cost per particle step: the all-particle run is not made).
"""
from __future__ import annotations

import collections
import json
import sys
import time
import tomllib
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from couplet.interface.errors import ConfigError
from couplet.solvers.fdm.ns2d_channel import ChannelGrid
from couplet.solvers.particles.patch import BlockObstacle, Bins2D, PatchHooks, StripBuffer, bilinear, embed_obstacle

from .config import Params
from .simulation import DPDSimulation


@dataclass
class Setup:
    """The case (obstructed.toml: one flat table per group, [channel], [patch], [dpd], [run])."""

    Lx: float = 40.0                 # channel length
    H: float = 10.0                  # channel height
    h: float = 0.25                  # continuum cell width
    h_ref: float | None = None       # the all-continuum reference's cell width (None: h)
    u_max: float = 0.5               # inflow centre-line velocity U
    nu: float = 0.292                # eta / rho = 0.876 / 3 (cases/dpd-poiseuille-periodic, dt = 0.04)
    dt_c: float = 0.144              # continuum step
    xp: tuple[float, float] = (10.0, 30.0)          # the DPD patch [xp0, xp1]
    block: tuple[float, float, float, float] = (19.0, 21.0, 4.0, 6.0)   # obstacle x0, x1, y0, y1
    layer: float = 1.0               # Maxwell buffer strip width at each end of the patch
    gap: float = 1.0                 # from a buffer strip to the continuum's internal boundary
    bin: float = 1.0                 # DPD bin size (x and y)
    window: int = 10                 # intervals averaged into the continuum's data
    lz: float = 3.0                  # DPD box along z
    # the DPD fluid: the DPD program's own defaults (the standard Groot-Warren fluid)
    rho: float = Params.rho
    a: float = Params.a
    gamma: float = Params.gamma
    kT: float = Params.kT
    dt: float = Params.dt
    wall_thickness: float = Params.wall_thickness
    n_t: int = 180                   # DPD steps per interval (dt_comm = n_t dt)
    t_transient: float = 200.0       # coupled time before the sampling phase
    t_sample: float = 400.0          # sampling phase
    seed: int = 1
    stations: tuple[float, ...] = (5.0, 20.0, 35.0)
    steady_tol: float = 1e-7         # the reference's steady state: max |du/dt|

    @classmethod
    def load(cls, path) -> "Setup":
        path = Path(path)
        raw = tomllib.loads(path.read_text())
        flat = {}
        for group, table in raw.items():
            if not isinstance(table, dict):
                raise ConfigError(f"{path}: {group!r}: expected a table ([channel], [patch], [dpd], [run])")
            flat.update(table)
        return cls.make(flat, str(path))

    @classmethod
    def make(cls, values: dict, where: str = "Setup") -> "Setup":
        names = {f.name for f in fields(cls)}
        bad = sorted(set(values) - names)
        if bad:
            raise ConfigError(f"{where}: unknown keys {bad}; expected some of {sorted(names)}")
        s = cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in values.items()})
        s.check(where)
        return s

    def check(self, where: str) -> None:
        def need(ok, key, what):
            if not ok:
                raise ConfigError(f"{where}: {key}: {what}, got {getattr(self, key)!r}")
        for key in ("Lx", "H", "h"):
            need(round(getattr(self, key) / self.h, 9) % 1 == 0, key, "must be a whole number of cells h")
        need(self.h_ref is None or (0 < self.h_ref <= self.h and round(self.h / self.h_ref, 9) % 1 == 0), "h_ref",
             "must divide h (the reference is at least as fine as the hybrid's continuum)")
        x0, x1 = self.xp
        need(0 < x0 < x1 < self.Lx, "xp", "the patch [xp0, xp1] must lie inside (0, Lx)")
        bx0, bx1, by0, by1 = self.block
        need(x0 + self.layer + self.gap < bx0 < bx1 < x1 - self.layer - self.gap and 0 < by0 < by1 < self.H,
             "block", "the obstacle must lie inside the continuum's internal boundary and the channel")
        need(min(self.layer, self.gap) > 0, "layer", "layer and gap must be > 0")
        need(self.lz >= 2.0, "lz", "the periodic z box needs >= 2 r_c")
        need(self.u_max * self.dt_c / self.h < 0.5, "dt_c", "the continuum's advective CFL U dt_c / h must be < 0.5")
        need(round(self.n_t * self.dt / self.dt_c, 9) % 1 == 0, "dt_c", "must divide dt_comm = n_t dt")
        dt_safe = Params(rho=self.rho, a=self.a, gamma=self.gamma, kT=self.kT, dt=self.dt).dt_safe
        need(self.dt <= dt_safe * (1 + 1e-9), "dt", f"must be at most {dt_safe:.3g} for a = {self.a:g}, gamma ="
             f" {self.gamma:g} (beyond it velocity-Verlet DPD runs hot: the walled patch has no kT check)")

    @property
    def c2(self) -> float:
        """The DPD fluid's squared speed of sound dp/drho (Groot & Warren: p = rho kT + 0.101 a rho^2)."""
        return self.kT + 2 * 0.101 * self.a * self.rho

    @property
    def dt_comm(self) -> float:
        return self.n_t * self.dt

    @property
    def hole(self) -> tuple[float, float]:
        return self.xp[0] + self.layer + self.gap, self.xp[1] - self.layer - self.gap


def channel(s: Setup, h: float | None = None) -> ChannelGrid:
    h = s.h if h is None else h
    g = ChannelGrid(round(s.Lx / h), round(s.H / h), h, s.nu, s.dt_c * h / s.h, s.u_max)
    g.u[:] = g.inflow                    # start from the Poiseuille flow of the empty channel
    return g


def reference(s: Setup) -> ChannelGrid:
    """The all-continuum run (cells h_ref): the block as zero-velocity faces, to steady state."""
    g = channel(s, s.h_ref)
    bx0, bx1, by0, by1 = s.block
    g.impose(*g.region_masks(lambda x, y: (x >= bx0) & (x <= bx1) & (y >= by0) & (y <= by1)))
    for _ in range(200000):
        if g.step() < s.steady_tol:
            return g
    raise RuntimeError("reference: no steady state")


def dpd_patch(s: Setup):
    """The DPD simulation of the patch (engine x = case x - xp0, y = case y + wall_thickness)."""
    w = s.wall_thickness
    Lp = s.xp[1] - s.xp[0]
    P = Params(box=(Lp, s.H + 2 * w, s.lz), rho=s.rho, a=s.a, gamma=s.gamma, kT=s.kT, dt=s.dt, walls=True,
               wall_thickness=w, wall_force="none")
    sim = DPDSimulation(P, seed=s.seed)
    p = sim.system.p
    fluid = p.type[:p.n] < sim.n_fluid
    y = p.x[:p.n, 1] - w
    p.v[:p.n, 0] += fluid * 4 * s.u_max * y * (s.H - y) / s.H**2     # start from the empty channel's flow
    bx0, bx1, by0, by1 = s.block
    obstacle = BlockObstacle(bx0 - s.xp[0], bx1 - s.xp[0], by0 + w, by1 + w)
    embed_obstacle(sim, obstacle, s.seed)
    buffer = StripBuffer([(0.0, s.layer), (Lp - s.layer, Lp)], P.mass, s.kT, s.dt, seed=s.seed)
    sim.constraint = PatchHooks(buffer, obstacle)
    nb = round(Lp / s.bin), round(s.H / s.bin)
    bins = Bins2D(0.0, w, s.bin, s.bin, *nb)
    return sim, buffer, obstacle, bins


def bin_average(g: ChannelGrid, x_lo: float, width: float, yc) -> np.ndarray:
    """The mean of u over the continuum faces inside each bin [x_lo, x_lo + width) x [y - width/2, y + width/2)
    (what a DPD bin mean measures; the faces on the bin's edges count half)."""
    wx = np.clip(np.minimum(g.xf - x_lo + 0.5 * g.h, x_lo + width - g.xf + 0.5 * g.h) / g.h, 0, 1)
    out = []
    for y in yc:
        wy = np.clip(np.minimum(g.yc - (y - 0.5 * width) + 0.5 * g.h, y + 0.5 * width - g.yc + 0.5 * g.h) / g.h, 0, 1)
        wgt = wx[:, None] * wy[None, :]
        out.append(float((wgt * g.u).sum() / wgt.sum()))
    return np.array(out)


def fluid_count(sim) -> int:
    p = sim.system.p
    return int(np.count_nonzero(p.type[:p.n_local] < sim.n_fluid))


def run(s: Setup, out: Path | None = None, log=print) -> dict:
    t0 = time.process_time()
    ref = reference(s)
    ref_s = time.process_time() - t0
    w, x0 = s.wall_thickness, s.xp[0]
    g = channel(s)
    lo, hi = s.hole
    mu, mv = g.region_masks(lambda x, y: (x >= lo) & (x <= hi))
    pu, pv = g.face_points()
    g.impose(mu, mv, g.u[1:], g.v[:, 1:-1])
    flux_in = g.flux()[0]
    sim, buffer, obstacle, bins = dpd_patch(s)
    n_before = fluid_count(sim)
    # the grid the buffer reads: the continuum's cell centres (and walls) over the patch, engine coordinates
    cols = np.flatnonzero((g.xc > x0 - s.h) & (g.xc < s.xp[1] + s.h))
    xs = g.xc[cols] - x0
    ys = np.r_[0.0, g.yc, s.H] + w
    # the grid the continuum reads: bin centres, with the walls' zero velocity rows
    bxs, bys = bins.xc + x0, np.r_[0.0, bins.yc - w, s.H]

    def buffer_field():
        uc = 0.5 * (g.u[1:] + g.u[:-1])[cols]
        vc = 0.5 * (g.v[:, 1:] + g.v[:, :-1])[cols]
        uv = np.zeros((len(cols), len(ys), 2))
        uv[:, 1:-1, 0], uv[:, 1:-1, 1] = uc, vc
        buffer.set_field(xs, ys, uv)

    def hole_data(sums):
        m = Bins2D.means(sums)
        m = np.concatenate([np.zeros((m.shape[0], 1, 2)), m, np.zeros((m.shape[0], 1, 2))], axis=1)
        du = bilinear(bxs, bys, m, pu[mu][:, 0], pu[mu][:, 1])[:, 0]
        dv = bilinear(bxs, bys, m, pv[mv][:, 0], pv[mv][:, 1])[:, 1]
        ud, vd = np.zeros(mu.shape), np.zeros(mv.shape)
        ud[mu], vd[mv] = du, dv
        # the flux correction: every face column of the data carries the inflow's flux (the free region
        # upstream is enclosed by the inflow, the walls and the data: its pressure problem is solvable
        # only then); a scaling, so the obstacle's zero data stay zero
        col_flux = s.h * ud.sum(axis=1)
        scale = np.where(mu.any(axis=1) & (col_flux > 0), flux_in / np.where(col_flux > 0, col_flux, 1.0), 1.0)
        g.set_values(ud * scale[:, None], vd)

    transient = round(s.t_transient / s.dt_comm)
    intervals = transient + round(s.t_sample / s.dt_comm)
    per_interval = round(s.dt_comm / s.dt_c)
    recent = collections.deque(maxlen=s.window)
    sample_sums = np.zeros_like(bins.sums)
    station_u = np.zeros((len(s.stations), g.ny))
    dpd_s = fdm_s = coupling_s = 0.0              # CPU seconds (process_time: the machine may be shared)
    for k in range(intervals):
        tc = time.process_time()
        buffer_field()
        coupling_s += time.process_time() - tc
        tc = time.process_time()
        for _ in range(s.n_t):
            sim.step()
            bins.sample(sim)
        dpd_s += time.process_time() - tc
        tc = time.process_time()
        sums = bins.take()
        recent.append(sums)
        hole_data(sum(recent))
        coupling_s += time.process_time() - tc
        tc = time.process_time()
        for _ in range(per_interval):
            g.step()
        fdm_s += time.process_time() - tc
        if k >= transient:
            sample_sums += sums
            station_u += np.array([g.u_at(x) for x in s.stations])
        if log and (k + 1) % max(1, intervals // 10) == 0:
            log(f"interval {k + 1}/{intervals}  t = {(k + 1) * s.dt_comm:.1f}")
    station_u /= intervals - transient
    n_after = fluid_count(sim)
    means = Bins2D.means(sample_sums)
    metrics, profiles = {}, {}
    for x, u_cont in zip(s.stations, station_u):
        u_ref = ref.u_at(x)
        if s.hole[0] <= x <= s.hole[1]:       # inside the patch: the particles' profile at the bin column
            i = int(np.clip(np.floor((x - x0) / s.bin), 0, bins.nx - 1))
            y, u = bins.yc - w, means[i, :, 0]
            u_ref = bin_average(ref, x0 + i * s.bin, s.bin, bins.yc - w)
            source = "dpd"
        else:
            y, u, source = g.yc, u_cont, "continuum"
            u_ref = np.interp(g.yc, ref.yc, u_ref)
        metrics[f"profile_error_{x:g}"] = float(np.max(np.abs(u - u_ref)) / s.u_max)
        profiles[x] = (y, u, u_ref, source)
    # the particles' mass flux through the station columns against the continuum's, and the density
    # contrast along the patch (fluid bins, y-averaged; the DPD fluid is compressible: dp / (rho c^2))
    count = sample_sums[0]
    per_bin = count.sum() / max(np.count_nonzero(count), 1)
    flux = s.bin * sample_sums[1].sum(axis=1) / per_bin                  # [nx]: sum over the column of n u / rho
    n_x = np.array([c[c > 0].mean() / per_bin for c in count])
    inner = slice(round(s.layer / s.bin), bins.nx - round(s.layer / s.bin))
    metrics["patch_flux_ratio"] = float(flux[inner].mean() / flux_in)
    metrics["density_contrast"] = float(n_x[inner].max() - n_x[inner].min())
    p_ref = np.interp([s.xp[0] + s.layer, s.xp[1] - s.layer], ref.xc, ref.p[:, ref.ny // 2])
    metrics["reference_dp_over_rho_c2"] = float((p_ref[0] - p_ref[1]) / s.c2)
    steps = intervals * s.n_t
    n_all = sim.system.p.n_local                               # every row the engine steps (fluid and frozen)
    per_ps = dpd_s / (steps * n_all)
    n_all_run = round(s.rho * s.Lx * (s.H + 2 * w) * s.lz)     # the same channel all in particles, walls included
    metrics.update({
        "mass_mismatch": float(n_after - n_before), "inserted": 0.0, "deleted": 0.0,
        "obstacle_hits": float(obstacle.hits), "n_particles": float(n_all), "particle_steps": float(steps),
        "dpd_s": dpd_s, "fdm_s": fdm_s, "coupling_s": coupling_s, "reference_s": ref_s,
        "coupling_share": coupling_s / (dpd_s + fdm_s + coupling_s),
        "us_per_particle_step": per_ps * 1e6,
        "all_particle_estimate_s": per_ps * n_all_run * steps,
        "all_particle_estimate_note": "estimate: measured cost per particle step x particles of the whole channel",
        "hybrid_s": dpd_s + fdm_s + coupling_s,
    })
    metrics["cost_ratio_all_particle"] = metrics["all_particle_estimate_s"] / metrics["hybrid_s"]
    if out is not None:
        write(out, s, metrics, profiles)
    return metrics


def write(out: Path, s: Setup, metrics: dict, profiles: dict) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
    fig, axes = plt.subplots(1, len(profiles), figsize=(4 * len(profiles), 3.6), sharey=True)
    for ax, (x, (y, u, u_ref, source)) in zip(np.atleast_1d(axes), profiles.items()):
        ax.plot(u_ref, y, "k-", label="all-continuum")
        ax.plot(u, y, "o" if source == "dpd" else "--", color="C0" if source == "dpd" else "C1",
                label=f"hybrid ({'DPD bins' if source == 'dpd' else 'continuum'})")
        ax.set_title(f"x = {x:g}: error {metrics[f'profile_error_{x:g}']:.3f} U")
        ax.set_xlabel("u")
        ax.legend(fontsize=8)
    np.atleast_1d(axes)[0].set_ylabel("y")
    fig.tight_layout()
    fig.savefig(out / "profiles.png", dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if not argv:
        print(__doc__.splitlines()[2].strip())
        return 2
    s = Setup.load(argv[0])
    m = run(s, Path(argv[1]) if len(argv) > 1 else None)
    print(json.dumps(m, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
