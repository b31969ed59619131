"""What a DPD run measures: thermodynamic samples, profiles, g(r), the wall force, and the metrics.

All ranks call `after_step` in lockstep (samples are collective); `finish` reduces, writes
fields.h5 / thermo.csv / plots on rank 0 and returns the metrics there.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from couplet.solvers.common.plots import save, subplots
from couplet.solvers.particles import pairs
from couplet.solvers.particles import fluctuation_report
from couplet.solvers.particles.analysis import RDF, RDF_MAX_PARTICLES, Profiles, block_average, load_kernels
from couplet.solvers.particles.fluctuations import ModeSampler, box_wavevectors
from couplet.solvers.particles.shear_fluctuations import ShearModeSampler
from couplet.solvers.common.output import write_fields


class Measurements:
    def __init__(self, sim, n_steps: int, n_equil: int):
        P = sim.params
        self.sim, self.P = sim, P
        self.n_steps, self.n_equil = n_steps, n_equil
        self.series = {k: [] for k in ("step", "kT", "pressure", "momentum", "energy", "pxy")}
        self.n_samples = max(n_steps // P.sample_every - n_equil // P.sample_every, 1)
        box = np.asarray(P.box, float)
        area = box[0] * box[2]
        walls = sim.walls
        lo, length = (walls.y_lo, walls.channel) if walls else (0.0, box[1])
        self.profiles = Profiles(1, length, P.profile_bins, area, P.mass, lo=lo)
        self.block_sums = np.zeros((P.blocks,) + self.profiles.sums.shape)
        self.sample_index = 0
        self.rdf = (RDF(min(P.rdf_rmax, 0.5 * box.min()), P.rdf_bins, RDF_MAX_PARTICLES)
                    if (P.rdf_samples and not walls) else None)
        load_kernels()                     # the measurement kernels' compiled code, in the set-up
        span = n_steps - n_equil
        self.rdf_steps = set(n_equil + int(round(span * (k + 1) / P.rdf_samples)) for k in range(P.rdf_samples)) \
            if self.rdf else set()
        self.adapt_window = 150.0          # steps of the first adaptive-wall-force iterations
        self.next_adapt = 150
        self.wall_history = []
        self.modes = None       # Fourier modes for the fluctuation ACFs (couplet.solvers.particles.fluctuations)
        if P.modes_every and P.shear_rate is not None:
            self.modes = ShearModeSampler(P.modes_k, box, P.shear_rate, P.modes_every * P.dt, P.modes_max_lag,
                                          sim.dec.allreduce)
        elif P.modes_every:
            self.modes = ModeSampler(box_wavevectors(box, P.modes_k), sim.dec.allreduce)

    # ------------------------------------------------------------------ sampling
    def after_step(self) -> None:
        sim, P = self.sim, self.P
        s = sim.step_count
        if sim.walls is not None:
            sim.walls.sample(sim.system.p, sim.n_fluid)
            if s <= self.n_equil and s == self.next_adapt:
                if sim.walls.iterations >= 8:         # longer windows as the force converges: less noise
                    self.adapt_window *= 1.3
                self.next_adapt = s + int(self.adapt_window)
                counts = sim.dec.allreduce(sim.walls.counts)
                flat = sim.walls.adapt(counts)
                self.wall_history.append((s, flat))
            if s == self.n_equil:              # measure the flatness on the measurement phase only
                sim.walls.counts[:] = 0.0
                sim.walls.samples = 0
        if s > self.n_equil and sim.measures(s):
            self.sample()
        if self.modes is not None and s > self.n_equil and s % P.modes_every == 0:
            rows = self.sim.system.p.local_view()
            x, v = sim.system.p.x[rows], sim.system.p.v[rows]
            if P.shear_rate is None:
                self.modes.sample(x, v, P.mass)
            else:
                self.modes.sample(sim.t, x, v, P.mass)
        if s in self.rdf_steps:
            got = sim.system.gather("x", "type")
            if got is not None:
                self.rdf.add(got["x"][got["type"] < sim.n_fluid], P.box)

    def sample(self) -> None:
        sim, P = self.sim, self.P
        th = self.thermo()
        for key in ("kT", "pressure", "momentum", "energy", "pxy"):
            self.series[key].append(th[key])
        self.series["step"].append(sim.step_count)
        p = sim.system.p
        rows = p.local_view()
        x, v = p.x[rows], p.v[rows]           # views where there are no ghost rows
        virial = None if sim.pvir is None else sim.pvir[rows]
        if sim.n_types > sim.n_fluid:         # frozen wall particles are not sampled
            fluid = p.type[rows] < sim.n_fluid
            x, v, virial = x[fluid], v[fluid], None if virial is None else virial[fluid]
        before = self.profiles.sums.copy()
        self.profiles.add(x, v, virial)
        b = min(self.sample_index * P.blocks // self.n_samples, P.blocks - 1)
        self.block_sums[b] += self.profiles.sums - before
        self.sample_index += 1

    def thermo(self) -> dict:
        """Thermodynamic sample; under Lees-Edwards velocities are taken relative to the shear flow."""
        sim, P = self.sim, self.P
        if P.shear_rate is None:
            th = sim.thermo()
            th["pxy"] = (self._kinetic_xy() + sim.dec.allreduce([sim.acc[pairs.VXY]])[0]) / sim.volume
            return th
        p = sim.system.p
        rows = p.local_view()
        mob = sim.mobile[p.type[rows]]
        x, v = p.x[rows][mob], p.v[rows][mob].copy()
        v[:, 0] -= P.shear_rate * (x[:, 1] - 0.5 * P.box[1])
        local = np.array([P.mass * (v ** 2).sum(), P.mass * (v[:, 0] * v[:, 1]).sum(), len(v),
                          *(P.mass * v.sum(0)), *sim.acc[:4], sim.acc[pairs.ENERGY]])
        tot = sim.dec.allreduce(local)
        n = tot[2]
        vol = sim.volume
        return {"kT": tot[0] / (3 * n), "pressure": (tot[0] + tot[6] + tot[7] + tot[8]) / (3 * vol),
                "pxy": (tot[1] + tot[9]) / vol, "momentum": float(np.linalg.norm(tot[3:6]) / n),
                "energy": tot[10] / n}

    def _kinetic_xy(self) -> float:
        p = self.sim.system.p
        rows = p.local_view()
        return float(self.sim.dec.allreduce([self.P.mass * np.dot(p.v[rows, 0], p.v[rows, 1])])[0])

    # ------------------------------------------------------------------ checkpoints
    def state(self):
        arrays = {f"series_{k}": np.asarray(v, float) for k, v in self.series.items()}
        arrays["profile_sums"] = self.sim.dec.allreduce(self.profiles.sums)
        arrays["block_sums"] = self.sim.dec.allreduce(self.block_sums)
        if self.rdf is not None:
            arrays["rdf_counts"] = self.rdf.counts
            arrays["rdf_norm"] = np.array([self.rdf.norm])
        scalars = {"sample_index": self.sample_index, "profile_samples": self.profiles.samples}
        if isinstance(self.modes, ModeSampler):        # every rank holds the summed modes
            arrays["modes"] = self.modes.series.raw()
        walls = self.sim.walls
        if walls is not None:      # the adaptive force's iteration state, for a bit-identical restart
            arrays["wall_counts"] = self.sim.dec.allreduce(walls.counts)
            scalars.update(wall_samples=walls.samples, wall_iterations=walls.iterations,
                           wall_last_flatness=walls.last_flatness, adapt_window=self.adapt_window,
                           next_adapt=self.next_adapt)
        return arrays, scalars

    def restore(self, arrays, scalars) -> None:
        for k in self.series:
            if f"series_{k}" in arrays:
                vals = arrays[f"series_{k}"].tolist()
                self.series[k] = [int(v) for v in vals] if k == "step" else vals
        rank0 = self.sim.dec.rank == 0        # the sums were reduced: keep them on one rank only
        if "profile_sums" in arrays and rank0:
            self.profiles.sums[:] = arrays["profile_sums"]
            self.block_sums[:] = arrays["block_sums"]
        self.profiles.samples = int(scalars.get("profile_samples", 0))
        self.sample_index = int(scalars.get("sample_index", 0))
        if self.rdf is not None and "rdf_counts" in arrays and rank0:
            self.rdf.counts[:] = arrays["rdf_counts"]
            self.rdf.norm = float(arrays["rdf_norm"][0])
        if isinstance(self.modes, ModeSampler) and "modes" in arrays:
            self.modes.series.extend(arrays["modes"])
        walls = self.sim.walls
        if walls is not None and "wall_counts" in arrays:
            walls.counts[:] = arrays["wall_counts"] if rank0 else 0.0
            walls.samples = int(scalars["wall_samples"])
            walls.iterations = int(scalars["wall_iterations"])
            walls.last_flatness = float(scalars["wall_last_flatness"])
            self.adapt_window = float(scalars["adapt_window"])
            self.next_adapt = int(scalars["next_adapt"])

    # ------------------------------------------------------------------ results
    def finish(self, out: Path, rank0: bool, plots: bool = True) -> dict:
        sim, P = self.sim, self.P
        sums = sim.dec.allreduce(self.profiles.sums)
        blocks = sim.dec.allreduce(self.block_sums)
        wall_counts = None if sim.walls is None else sim.dec.allreduce(sim.walls.counts)   # every rank reduces
        if not rank0:
            return {}
        metrics = {}
        kT, kT_err = block_average(self.series["kT"], P.blocks)
        p, p_err = block_average(self.series["pressure"], P.blocks)
        metrics.update(kT=kT, kT_err=kT_err, pressure=p, pressure_err=p_err,
                       momentum_max=float(np.max(self.series["momentum"])) if self.series["momentum"] else 0.0,
                       pair_energy=float(np.mean(self.series["energy"])) if self.series["energy"] else float("nan"),
                       samples=float(len(self.series["kT"])))
        y, prof = self.profiles.result(sums)
        if self.profiles.samples == 0 and sums[0].sum() == 0:      # nothing measured (t_equil >= t_end)
            return metrics
        if P.shear_rate is not None and P.shear_rate != 0.0:
            pxy, pxy_err = block_average(self.series["pxy"], P.blocks)
            metrics.update(viscosity=-pxy / P.shear_rate, viscosity_err=pxy_err / abs(P.shear_rate))
        if P.body_force != 0.0 and P.body_force_profile == "reverse":
            eta = _reverse_poiseuille_viscosity(y, prof["vx"], P.box[1], P.body_force * P.rho)
            per_block = [_reverse_poiseuille_viscosity(y, self.profiles.result(b)[1]["vx"], P.box[1],
                                                       P.body_force * P.rho) for b in blocks if b[0].sum() > 0]
            err = float(np.std(per_block, ddof=1) / np.sqrt(len(per_block))) if len(per_block) > 1 else float("nan")
            metrics.update(viscosity=eta, viscosity_err=err, kT=float(np.nanmean(prof["temperature"])))
        if sim.walls is not None:
            rho = prof["density"]
            metrics["density_flatness"] = float(np.max(np.abs(rho / np.mean(rho) - 1.0)))
            # slabs within rc of the walls, sampled every step of the measurement phase
            walls = sim.walls
            walls.counts[:] = wall_counts
            metrics["wall_slab_flatness"] = walls.adapt(walls.counts, update=False)
            metrics["wall_force_iterations"] = float(sim.walls.iterations)
            metrics["kT"] = float(np.nanmean(prof["temperature"]))
            u0, u1 = sim.walls.u
            if u0 != u1:
                c = np.polyfit(y, prof["vx"], 1)
                fit = np.polyval(c, y)
                metrics["couette_deviation"] = float(np.max(np.abs(prof["vx"] - fit)) / abs(u1 - u0))
                metrics["slip"] = float(max(abs(np.polyval(c, sim.walls.y_lo) - u0),
                                            abs(np.polyval(c, sim.walls.y_hi) - u1)) / abs(u1 - u0))
                inner = (y > sim.walls.y_lo + P.rc) & (y < sim.walls.y_hi - P.rc)   # the wall forces are not in sxy
                metrics["viscosity"] = float(np.mean(prof["sxy"][inner]) / c[0])
        if isinstance(self.modes, ShearModeSampler) and self.modes.products:
            metrics.update(self._shear_modes(out, plots))
        elif self.modes is not None and len(self.modes.series):
            metrics.update(self._modes(out, plots))
        groups = {"profiles": ("y", y, prof)}
        if self.rdf is not None and self.rdf.norm:
            groups["rdf"] = ("r", self.rdf.r, {"g": self.rdf.g})
        write_fields(out, groups, attrs={"samples": self.profiles.samples})
        self._write_series(out)
        if plots:
            _plots(out, self, y, prof)
        return metrics

    def _modes(self, out: Path, plots: bool) -> dict:
        """Fluctuation ACFs and fits (modes.h5, modes.png); nu_fit, c_T_fit, Gamma_T_fit, zeta_fit are those of the
        first k (zeta = 2 rho Gamma_T - 4/3 rho nu, rho the mass density)."""
        P = self.P
        rep = fluctuation_report.analyse(self.modes.series, P.modes_every * P.dt, P.modes_max_lag, P.blocks, P.kT,
                                         rho=P.rho * P.mass)
        fluctuation_report.write_h5(out / "modes.h5", rep, self.modes.series)
        if plots:
            fluctuation_report.plot(out / "modes.png", rep, P.modes_nu_ref, P.modes_c_ref)
        m = rep["metrics"]
        return {**m, "nu_fit": m["nu_k1"], "nu_fit_err": m["nu_k1_err"], "c_T_fit": m["c_T_k1"],
                "c_T_fit_err": m["c_T_k1_err"], "Gamma_T_fit": m["Gamma_T_k1"], "Gamma_T_fit_err": m["Gamma_T_k1_err"],
                "zeta_fit": m["zeta_k1"], "zeta_fit_err": m["zeta_k1_err"], "modes_s": self.modes.seconds}

    def _shear_modes(self, out: Path, plots: bool) -> dict:
        """Lees-Edwards ACFs against exp(-nu alpha) (modes.h5, modes.png)."""
        P = self.P
        rep = fluctuation_report.analyse_shear(self.modes, P.modes_nu_ref, P.blocks, c_T=P.modes_c_ref,
                                               gamma=P.modes_gamma_ref)
        fluctuation_report.write_shear_h5(out / "modes.h5", rep)
        if plots:
            fluctuation_report.plot_shear(out / "modes.png", rep)
        return {**rep["metrics"], "modes_s": self.modes.seconds}

    def _write_series(self, out: Path) -> None:
        keys = ("step", "kT", "pressure", "momentum", "energy", "pxy")
        rows = np.column_stack([np.asarray(self.series[k], float) for k in keys]) if self.series["step"] else \
            np.zeros((0, len(keys)))
        np.savetxt(out / "thermo.csv", rows, delimiter=",", header=",".join(keys), comments="")


def _reverse_poiseuille_viscosity(y, u, Ly, force_density):
    """eta from parabolas fitted to the two halves: u'' = -f/eta below Ly/2 and +f/eta above."""
    lower, upper = y < 0.5 * Ly, y >= 0.5 * Ly
    c_lo = np.polyfit(y[lower], u[lower], 2)[0]
    c_hi = np.polyfit(y[upper], u[upper], 2)[0]
    return float(force_density / (c_hi - c_lo))


def _plots(out: Path, m, y, prof) -> None:
    if m.rdf is not None and m.rdf.norm:
        fig, ax = subplots(figsize=(5, 3.5))
        ax.plot(m.rdf.r, m.rdf.g)
        ax.axhline(1.0, color="0.6", lw=0.8)
        ax.set(xlabel="r / rc", ylabel="g(r)", title="radial distribution function")
        save(fig, out / "rdf.png", dpi=110)
    if m.series["step"]:
        t = np.asarray(m.series["step"]) * m.P.dt
        fig, ax = subplots(2, 1, figsize=(6, 4.5), sharex=True)
        ax[0].plot(t, m.series["kT"])
        ax[0].set_ylabel("kT")
        ax[1].plot(t, m.series["pressure"])
        ax[1].set(ylabel="pressure", xlabel="t")
        save(fig, out / "thermo.png", dpi=110)
    fig, ax = subplots(1, 3, figsize=(10, 3.2))
    for a, key in zip(ax, ("density", "vx", "temperature")):
        a.plot(y, prof[key], "o-", ms=3)
        a.set(xlabel="y", title=key)
    save(fig, out / "profiles.png", dpi=110)
