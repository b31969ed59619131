"""The particle side of a hybrid coupling, for any particle solver (DPD, MD): cell means out,
constraint-layer targets in, on the declared ports (coupling_params.coupling_ports) and `wire`.

Geometry: the particle region [y_lo, y_hi) of the engine (case coordinates y_case = y - y_lo). Each
truncated side has a constraint layer of width `coupling.layer` next to its line (constraints.py)
and its own target field; a wall side has neither. The solver provides the walls or lines
themselves (reflection, boundary pressure force) and steps the particles.

Schedule (the solver's loop): every interval boundary t_k it pushes, stamped t_k, the cell means
of v_x over the interval just ended (`u_particle*`: [mean, standard error, samples] at the cell
centres; the standard error from 10 blocks of the interval, the samples the particle count summed
over its steps), and fetches each truncated side's target (u at the layer's edges, and the stress
at the line for the flux method) stamped t_k for the next interval: a lagged (Jacobi) exchange.
Within the interval the target is extrapolated linearly from the last two frames
(`coupling.target_time = "linear"`; "hold" keeps the frame of t_k).

Opt-in (`coupling.modes_every` > 0): the transverse modes k = (0, 0, 2 pi n / L_z) of the velocity
about the latest interval's cell means, in every cell (slab_modes.SlabModeSampler: the cells are the
slabs), sampled every modes_every steps of the coupled run; `finish` writes their ACFs
(slab_modes.h5, slab_modes.png): the fluctuations at increasing distance from a constraint layer
(scripts/hybrid_fluctuations.py compares them with a periodic run of the same fluid).

The simulation object handed to the constraints must offer `system.p` (the particles), `dec`
(allreduce, rank) and `n_fluid` (types below it are fluid).
"""
from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
from numba import njit

from couplet.interface.errors import ConfigError
from couplet.solvers.common.output import write_fields
from couplet.solvers.common.ports import wire
from couplet.solvers.common.reference import profile_metrics

from .analysis import block_average
from .slab_modes import SlabModeSampler, analyse_slabs, plot_slabs, write_slabs_h5
from .constraints import Layers, make_constraint
from .coupling_params import BLOCKS, SEND_PORT, check_schedule, coupling_ports  # noqa: F401 (re-exported)

BOTTOM_SEED = 104729   # the bottom layer's random stream is seed + this (the top's is the run's seed)


@njit(cache=True)
def cell_sums(x, v, types, wlocal, n, fluid_types, y0, width, nb, out):
    """out[0, k] += count, out[1, k] += sum v_x of own fluid particles in cell k = (y - y0) / width."""
    for i in range(n):
        if types[i] >= fluid_types or wlocal[i] < 0.5:
            continue
        k = int(math.floor((x[i, 1] - y0) / width))
        if 0 <= k < nb:
            out[0, k] += 1.0
            out[1, k] += v[i, 0]


class Side:
    """One truncated side: its constraint, its target's wired fields, its layer's edges (case coordinates)."""

    def __init__(self, name, constraint, target, stress, edges, line_y):
        self.name, self.constraint = name, constraint
        self.target, self.stress = target, stress        # Wired (stress: None unless wired)
        self.edges = np.asarray(edges, float)[:, None]   # [[y_lo_edge], [y_hi_edge]] of the layer
        self.line = np.array([[float(line_y)]])
        self.last = None                                 # (t, [u_lo, u_hi, tau]) of the latest fetch

    def fetch(self, t, linear: bool):
        """The target (u at the layer's edges, tau at the line) stamped t, and its rate of change from
        the frame before (zero for the first, and for target_time = "hold")."""
        w = self.target
        now = np.zeros(3)
        u = np.asarray(w.uniface.fetch(w.field, self.edges, t, w.config.spatial, w.config.temporal))
        now[:2] = u[:, 0] if u.ndim == 2 else u      # a peer particle domain's [mean, sem, samples]: the mean
        if self.stress is not None:
            s = self.stress
            now[2] = float(np.ravel(s.uniface.fetch(s.field, self.line, t, s.config.spatial, s.config.temporal))[0])
        rate = np.zeros(3) if self.last is None else (now - self.last[1]) / (t - self.last[0])
        self.last = (t, now)
        return now, rate if linear else np.zeros(3)


class ParticleCoupling:
    """The constraint layers, the cell sums of one interval and the push / fetch of the coupling.

    ctx: the driver context; sim: the simulation (see the module doc); c: its CouplingParams;
    y_lo, y_hi: the region in engine coordinates; area: the region's cross-section A (x z)."""

    def __init__(self, ctx, sim, c, y_lo: float, y_hi: float, area: float, mass: float, kT: float, dt: float,
                 seed: int, solver: str = "DPD"):
        self.ctx, self.sim, self.c, self.dt, self.area = ctx, sim, c, float(dt), float(area)
        self.mass = float(mass)
        self.y0 = float(y_lo)
        self.L = float(y_hi) - self.y0
        self.nb = max(1, int(round(self.L / c.bin)))
        self.width = self.L / self.nb
        self.centres = (np.arange(self.nb) + 0.5) * self.width     # case coordinates
        self.step_sums = []
        wired = wire(ctx, coupling_ports(c))
        self.sends = wired[SEND_PORT]
        self.sides = []
        for side in c.truncated:
            lo, hi = ((y_hi - c.layer, y_hi) if side == "top" else (y_lo, y_lo + c.layer))
            con = make_constraint(c.constraint, (lo, hi), area, mass, kT, dt, eps=c.eps, sublayers=c.sublayers,
                                  seed=seed if side == "top" else seed + BOTTOM_SEED, line=side,
                                  maxwell_reset=c.maxwell_reset, rank=sim.dec.rank)
            target, stress = (wired[c.target_field(side)], wired[c.stress_field(side)])
            for name, got in ((c.target_field(side), target), (c.stress_field(side), stress)):
                if len(got) > 1:
                    raise ConfigError(f"{ctx.case.file}: interfaces: the field {name!r} of domain {ctx.domain!r}"
                                      f" comes through {len(got)} interfaces; one feeds the {side} layer")
            if not target or (con.needs == "stress" and not stress):
                need = c.target_field(side) if not target else c.stress_field(side)
                raise ConfigError(f"{ctx.case.file}: interfaces: the hybrid {solver} domain {ctx.domain!r} needs a"
                                  f" field {need!r} for its {side} layer (constraint {c.constraint!r})")
            edges = [self.L - c.layer, self.L] if side == "top" else [0.0, c.layer]
            line_y = self.L if side == "top" else 0.0
            self.sides.append(Side(side, con, target[0], stress[0] if stress else None, edges, line_y))
        self.constraint = Layers(s.constraint for s in self.sides)
        self.constraint_s = _time_constraint(self.constraint)
        self.history = []          # (t, mean, sem) per interval
        self.coupling_s = 0.0
        self._targets = []
        self.modes = None          # the opt-in slab-mode sampler (coupling.modes_every)
        if c.modes_every > 0:
            lz = float(sim.system.box[2])
            k = [[0.0, 0.0, 2.0 * np.pi * n / lz] for n in c.modes]
            self.modes = SlabModeSampler(k, self.y0 + np.arange(self.nb + 1) * self.width, axis=1,
                                         allreduce=sim.dec.allreduce if sim.dec.size > 1 else None)
            self._mode_steps = 0

    def sample(self):
        p = self.sim.system.p
        out = np.zeros((2, self.nb))
        cell_sums(p.x, p.v, p.type, p.wlocal, p.n, self.sim.n_fluid, self.y0, self.width, self.nb, out)
        self.step_sums.append(out)

    def sample_modes(self):
        """Every modes_every-th step: own fluid particles' modes, v_x about the latest interval's cell means."""
        self._mode_steps += 1
        if self._mode_steps % self.c.modes_every:
            return
        p = self.sim.system.p
        own = (p.wlocal[: p.n] > 0.5) & (p.type[: p.n] < self.sim.n_fluid)
        x, v = p.x[: p.n][own], p.v[: p.n][own].copy()
        if self.history:
            cell = np.clip(((x[:, 1] - self.y0) / self.width).astype(np.int64), 0, self.nb - 1)
            v[:, 0] -= self.history[-1][1][cell]
        self.modes.sample(x, v, self.mass)

    def means(self):
        sums = self.sim.dec.allreduce(np.array(self.step_sums))     # [steps, 2, nb]
        self.step_sums = []
        count = sums[:, 0].sum(axis=0)
        mean = sums[:, 1].sum(axis=0) / np.maximum(count, 1.0)
        per_step = sums[:, 1] / np.maximum(sums[:, 0], 1.0)
        if len(per_step) < 2:      # the snapshot pushed at t = 0: no error estimate, said by -1
            return mean, np.full(self.nb, -1.0), count
        sem = np.array([block_average(per_step[:, k], BLOCKS)[1] for k in range(self.nb)])
        return mean, sem, count    # finite: an interval holds >= BLOCKS steps (checked at load)

    def push(self, t):
        """The interval's means (rank-summed; rank 0 pushes, the others commit empty frames)."""
        tc = time.perf_counter()
        mean, sem, count = self.means()
        pts = self.centres[:, None]
        if self.sim.dec.rank == 0:
            for w in self.sends:
                w.uniface.push(w.field, pts, np.stack([mean, sem, count], axis=1))
        for uni in self.ctx.unifaces.values():
            uni.commit(t)
        self.history.append((t, mean, sem))
        self.coupling_s += time.perf_counter() - tc

    def fetch(self, t):
        """Every side's target stamped t, for the interval that starts at t."""
        tc = time.perf_counter()
        linear = self.c.target_time == "linear"
        self._targets = [side.fetch(t, linear) for side in self.sides]
        self.coupling_s += time.perf_counter() - tc

    def set_targets(self, j: int):
        """The targets of step j of the interval (its forces are at t_k + (j + 1) dt)."""
        for side, (now, rate) in zip(self.sides, self._targets):
            side.constraint.set_target(*(now + rate * (j + 1) * self.dt))

    def run_intervals(self, windows: int, n_t: int, dt_comm: float, step, after_interval=None,
                      start: int = 0, after_push=None) -> float:
        """The coupled time: the snapshot pushed at t = 0, then per interval the fetch, n_t steps
        (`step()` advances the solver one step with its own per-step work) each sampled, the push.
        `start`: the first interval (a restart continues there; no snapshot); `after_push(t)`: after
        each interval's push (a coupled checkpoint). Returns the loop's wall time."""
        self.constraint_s[0] = 0.0
        if start == 0:
            self.sample()
            self.push(0.0)
        self.coupling_s, t_loop = 0.0, time.perf_counter()
        for k in range(start, windows):
            self.fetch(k * dt_comm)
            for j in range(n_t):
                self.set_targets(j)
                step()
                self.sample()
                if self.modes is not None:
                    self.sample_modes()
            if after_interval is not None:
                after_interval()
            self.push((k + 1) * dt_comm)
            self.ctx.progress((k + 1) * dt_comm, (k + 1) * n_t)
            if after_push is not None:
                after_push((k + 1) * dt_comm)
        return time.perf_counter() - t_loop

    def finish(self, lines, width: float, n_before: int, n_after: int, setup_s: float, loop_s: float,
               steps: int) -> dict:
        """After the loop (collective): the near-line density against the bulk from the walls' slab
        counts (slabs of `width` / bins next to each line), the interval history written
        (fields.h5 cells, history.npz) and the metrics every particle hybrid reports; {} off rank 0."""
        sim = self.sim
        counts = sim.dec.allreduce(sim.walls.counts)
        crossed = float(sim.dec.allreduce(np.array([float(sum(ln.crossed for ln in lines if ln is not None))]))[0])
        if sim.dec.rank != 0:
            return {}
        out = Path(self.ctx.out)
        mode_metrics = {}
        if self.modes is not None:
            rep = analyse_slabs(self.modes, self.c.modes_every * self.dt, self.c.modes_lag)
            write_slabs_h5(out / "slab_modes.h5", rep)
            plot_slabs(out / "slab_modes.png", rep)
            mode_metrics = {"modes_s": self.modes.seconds}
        nb = counts.shape[1] - 1
        slab = self.area * width / nb
        rho_bulk = counts[0, nb] / (self.area * (sim.walls.channel - 2.0 * width))
        near = [counts[i, :nb] / slab / rho_bulk - 1.0 for i, ln in enumerate(lines) if ln is not None]
        beyond = np.arange(nb) * (width / nb) >= self.c.layer - 1e-9 * width   # slabs wholly below the layer
        times = np.array([h[0] for h in self.history])
        means = np.array([h[1] for h in self.history])
        sems = np.array([h[2] for h in self.history])
        write_fields(out, {"cells": ("y", self.centres, {"u_mean_final": means[-1]})}, {"time": float(times[-1])})
        np.savez(out / "history.npz", t=times, y=self.centres, u=means, sem=sems)
        rate = (lambda x: x / loop_s) if loop_s > 0 else (lambda x: float("nan"))
        metrics = {"density_flatness": float(np.max(np.abs(near))), "truncation_crossings": crossed,
                   # the truncation reflects: nothing is inserted or deleted, so the count itself must not change
                   "mass_mismatch": float(0 - (n_after - n_before)), "inserted": 0.0, "deleted": 0.0,
                   "n_particles": float(n_after), "setup_s": setup_s, "loop_s": loop_s,
                   "coupling_s": self.coupling_s, "coupling_share": rate(self.coupling_s),
                   "constraint_s": self.constraint_s[0], "particle_steps_per_s": rate(steps * n_after),
                   "wall_force_iterations": float(sim.walls.iterations)}
        metrics.update(profile_metrics(self.ctx, self.centres, times, means))   # against the case's [reference.profile]
        metrics["density_deviation"] = metrics["density_flatness"]             # the Triple-Decker cases' name for it
        if beyond.any():     # the fluid beyond the constraint layer (a Maxwell buffer's own slabs move slowly)
            metrics["density_flatness_beyond_layer"] = float(np.max(np.abs(np.array(near)[:, beyond])))
        metrics.update(mode_metrics)
        return metrics


def _time_constraint(constraint) -> list:
    """Wrap the constraint's per-step hooks to sum their time (the constraint's share of the cost)."""
    total = [0.0]
    for name in ("forces", "after_step"):
        fn = getattr(constraint, name)

        def timed(sim, fn=fn):
            t = time.perf_counter()
            fn(sim)
            total[0] += time.perf_counter() - t
        setattr(constraint, name, timed)
    return total
