"""The DPD simulation of one domain: set-up, the time step, thermodynamic sums, checkpoints.

    sim = DPDSimulation(params, comm=None, seed=1)
    for _ in range(100):
        sim.step()
    sim.thermo()      # {"kT", "pressure", "momentum", ...} summed over the ranks

Independent of the driver, so tests run it in-process. Integrators:
- "vv": Groot-Warren modified velocity-Verlet (lambda = 1/2: plain velocity-Verlet), all
  DPD forces in one pair loop with the predicted velocity;
- "shardlow": Shardlow's S1 splitting: a sequential sweep over the pairs applies the
  dissipative and random forces (the second half implicit), then velocity-Verlet with the
  conservative forces. The sweep is sequential, so it runs on one rank without ghosts.
"""
from __future__ import annotations

import logging

import numpy as np

from couplet.interface.errors import ConfigError
from couplet.solvers.particles import integrate, pairs
from couplet.solvers.particles.decomposition import DecompositionError
from couplet.solvers.common.output import load_checkpoint
from couplet.solvers.particles.rng import step_key
from couplet.solvers.particles.system import ParticleSystem
from couplet.solvers.particles.walls import Walls

from . import kernels

SHARDLOW_SEED_SALT = 0x5EED5EED


class DPDSimulation:
    def __init__(self, params, comm=None, seed: int = 1, timeout: float = 120.0, log=None, restart=None,
                 truncation=None):
        P = self.params = params
        self.seed = int(seed)
        self.log = log or logging.getLogger("couplet.dpd")
        self.vv = P.integrator == "vv"
        ns = self.n_fluid = P.n_species
        nt = self.n_types = ns + (1 if P.walls else 0)
        a = np.full((nt, nt), float(P.a))
        if P.a_matrix is not None:
            a[:ns, :ns] = np.asarray(P.a_matrix, float)
        gamma = np.full((nt, nt), float(P.gamma))
        if P.gamma_matrix is not None:
            gamma[:ns, :ns] = np.asarray(P.gamma_matrix, float)
        self.mobile = np.ones(nt, np.bool_)
        if P.walls:
            a[ns, :] = a[:, ns] = P.a if P.a_wall is None else P.a_wall
            gamma[ns, :] = gamma[:, ns] = P.gamma if P.gamma_wall is None else P.gamma_wall
            a[ns, ns] = gamma[ns, ns] = 0.0            # frozen-frozen pairs do nothing
            self.mobile[ns] = False
        self.a_t, self.g_t = a, gamma
        self.s_t = np.sqrt(2.0 * gamma * P.kT)
        self.s_dt = self.s_t / np.sqrt(P.dt)
        self.mobile_f = self.mobile.astype(np.float64)
        size = 1 if comm is None else comm.size
        if not self.vv and (size > 1 or P.shear_rate is not None):
            raise ConfigError("domains.dpd.params.integrator: 'shardlow' sweeps the pairs in sequence and runs on"
                              f" one rank without Lees-Edwards images (got {size} ranks, shear_rate"
                              f" {P.shear_rate}); use integrator = 'vv' or ranks = 1")
        try:       # Newton mode: DPD pair forces are equal and opposite (each cross-rank pair once)
            self.system = ParticleSystem(comm, P.box, P.periodic, P.rc, shear_rate=P.shear_rate, grid=P.grid,
                                         separate_vt=self.vv and P.lambda_ != 0.5, timeout=timeout, newton=True)
        except DecompositionError as exc:
            raise ConfigError(f"domains.dpd.params.{exc}") from None
        self.dec = self.system.dec
        self.walls = None
        if P.walls:
            self.walls = Walls(P.box, P.wall_thickness, P.rc, P.wall_velocity, P.wall_reflection == "bounce-back",
                               P.wall_force_bins, P.wall_tolerance, P.kT, P.wall_force == "adaptive",
                               truncation=truncation)
        self.constraint = None              # a particles.constraints.Constraint (hybrid mode) acts each step
        self.step_count = 0
        self.virial_always = False          # set to sum the virial on every step (thermo() at any step)
        self.stress_profiles = True         # per-particle virial on measuring steps (stress profiles)
        self.pvir = None
        self.acc = np.zeros(pairs.N_ACC)
        self.momentum_conserved = not P.walls and P.body_force == 0.0 and P.shear_rate is None
        if restart is None:
            self._initial_state()
            self.forces(refresh_at=0.0)
        else:
            self._restore(restart)

    # ------------------------------------------------------------------ set-up
    @property
    def t(self) -> float:
        return self.step_count * self.params.dt

    @property
    def volume(self) -> float:
        box = np.asarray(self.params.box, float)
        return float(np.prod(box)) * (self.walls.channel / box[1] if self.walls else 1.0)

    def _initial_state(self):
        """Every rank draws the same global configuration from the seed and keeps its own part."""
        P = self.params
        rng = np.random.default_rng([self.seed, 0xD0D])
        box = np.asarray(P.box, float)
        lo, span = np.zeros(3), box.copy()
        if self.walls:
            lo[1], span[1] = self.walls.y_lo, self.walls.channel
        n = int(round(P.rho * np.prod(span)))
        x = lo + rng.random((n, 3)) * span
        v = rng.normal(0.0, np.sqrt(P.kT / P.mass), (n, 3))
        v -= v.mean(axis=0)
        frac = np.asarray(P.species, float) / np.sum(P.species)
        counts = np.floor(frac * n).astype(int)
        counts[0] += n - counts.sum()
        types = rng.permutation(np.repeat(np.arange(len(frac)), counts)).astype(np.int32)
        if P.body_force != 0.0 and P.body_force_profile == "reverse" and not self.walls:
            # start near the steady reverse-Poiseuille flow (viscosity guess 0.9): the flow would
            # otherwise take several L^2 / nu to develop
            h = 0.5 * box[1]
            y = np.mod(x[:, 1], h)
            sign = np.where(x[:, 1] < h, 1.0, -1.0)
            v[:, 0] += sign * P.rho * P.body_force / (2 * 0.9) * y * (h - y)
        if P.shear_rate is not None:               # start from the linear shear profile
            v[:, 0] += P.shear_rate * (x[:, 1] - 0.5 * box[1])
        if self.walls:
            u0, u1 = self.walls.u
            v[:, 0] += u0 + (u1 - u0) * (x[:, 1] - self.walls.y_lo) / self.walls.channel
            xw, vw = self.walls.frozen_particles(P.rho, rng)
            x = np.concatenate([x, xw])
            v = np.concatenate([v, vw])
            types = np.concatenate([types, np.full(len(xw), self.n_fluid, np.int32)])
        self.n_total = len(x)
        self.system.set_particles(x, v, np.arange(len(x), dtype=np.int64), types)

    # ------------------------------------------------------------------ the step
    def measures(self, step: int) -> bool:
        """Whether the forces of this step feed a measurement (then the pair virial is summed)."""
        return step % self.params.sample_every == 0 or self.virial_always

    def forces(self, refresh_at: float | None = None) -> None:
        """Pair forces at the current positions (and predicted velocities), plus body and wall forces.

        refresh_at: refresh the particle system at this time first (migration, ghosts, sort), the
        interior pairs running while the ghost messages travel."""
        P, sysm = self.params, self.system
        p = sysm.p
        full = self.measures(self.step_count)
        stress = full and self.stress_profiles
        self.acc = acc = np.zeros(pairs.N_ACC)
        self.pvir = np.zeros((p.capacity, 6)) if stress else None
        if self.vv:
            key = step_key(self.seed, self.step_count)
            loop = kernels.dpd_loop_stress if stress else kernels.dpd_loop if full else kernels.dpd_loop_fast
            par = (key, self.a_t, self.g_t, self.s_dt, 1.0 / P.rc, float(P.exponent), float(P.rc))
            data = lambda: (p.vt, p.id, p.type)                         # noqa: E731 (p's arrays may grow)
        else:
            loop = (kernels.conservative_loop_stress if stress else kernels.conservative_loop if full
                    else kernels.conservative_loop_fast)
            par = (self.a_t, 1.0 / P.rc, float(P.rc))
            data = lambda: (p.type,)                                    # noqa: E731
        rc2 = P.rc * P.rc

        def pair_pass(grid_args):
            if stress and len(self.pvir) < p.n:                     # ghosts arrived: room for their rows
                self.pvir = np.concatenate([self.pvir, np.zeros((p.capacity - len(self.pvir), 6))])
            loop(*grid_args, p.x, sysm.pair_weights(), rc2, data(), par, p.f, acc,
                 self.pvir if stress else sysm._no_pvir)

        ghost_sums = (lambda: [self.pvir]) if stress else tuple        # noqa: E731
        if refresh_at is None:
            sysm.pairs_now(pair_pass, ghost_sums)
        else:
            sysm.refresh_pairs(refresh_at, pair_pass, ghost_sums)
        if P.body_force != 0.0:
            fluid = p.type[: p.n] < self.n_fluid
            g = np.full(p.n, P.body_force)
            if P.body_force_profile == "reverse":
                g[p.x[: p.n, 1] >= 0.5 * P.box[1]] *= -1.0
            p.f[: p.n, 0] += g * fluid
        if self.walls is not None:
            self.walls.apply(p, self.n_fluid)
        if self.constraint is not None:
            self.constraint.forces(self)

    def step(self) -> None:
        P, sysm = self.params, self.system
        p = sysm.p
        inv_m = 1.0 / P.mass
        if not self.vv:     # Shardlow S1: dissipative + random sweep at x(t), then VV on the conservative force
            key = step_key(self.seed ^ SHARDLOW_SEED_SALT, self.step_count)
            kernels.shardlow_sweep(*pairs.pair_loop_args(sysm.grid, sysm.cell_start), p.x, P.rc * P.rc,
                                   (p.v, p.id, p.type, self.mobile_f),
                                   (key, self.g_t, self.s_t, 1.0 / P.rc, float(P.exponent), float(P.dt), inv_m))
        p.drop_ghosts()
        integrate.kick_drift(p.x, p.v, p.f, p.vt, p.n, P.dt, inv_m, P.lambda_, self.mobile, p.type, p.separate_vt)
        if self.walls is not None:
            self.walls.reflect(p, self.n_fluid)
        self.step_count += 1
        self.forces(refresh_at=self.t)
        integrate.kick(p.v, p.f, p.n, P.dt, inv_m, self.mobile, p.type)
        if self.constraint is not None:
            self.constraint.after_step(self)

    # ------------------------------------------------------------------ measurements
    def thermo(self) -> dict:
        """kT, pressure, momentum per particle and pair energy, summed over the ranks (every rank gets them)."""
        P, p = self.params, self.system.p
        s = integrate.local_sums(p.v, p.wlocal, p.type, self.mobile, p.n, P.mass)
        tot = self.dec.allreduce(np.concatenate([s, self.acc[:3], [self.acc[pairs.ENERGY]]]))
        n = tot[4]
        dof = 3.0 * n - (3.0 if self.momentum_conserved else 0.0)
        mv2 = tot[3]
        return {"kT": mv2 / dof, "pressure": (mv2 + tot[5] + tot[6] + tot[7]) / (3.0 * self.volume),
                "momentum": float(np.linalg.norm(tot[:3]) / max(n, 1.0)), "momentum_vec": tot[:3].copy(),
                "energy": tot[8] / max(n, 1.0), "n": n}

    # ------------------------------------------------------------------ checkpoints
    def checkpoint_arrays(self):
        """Own particles of all ranks on rank 0 (None elsewhere): id, x, v, f, type."""
        return self.system.gather("x", "v", "f", "type")

    def _restore(self, path) -> None:
        """From a checkpoint file, or an (arrays, scalars) pair already read (a coupled checkpoint)."""
        arrays, scalars = path if isinstance(path, tuple) else load_checkpoint(path)
        if scalars.get("seed") != self.seed:
            raise ConfigError(f"domains.dpd.params.restart: {path} was written with run.seed = {scalars.get('seed')},"
                              f" this run has {self.seed}")
        self.step_count = int(scalars["step"])
        self.n_total = len(arrays["id"])
        sysm = self.system
        x = arrays["x"]
        mine = sysm.dec.owns(x)
        sysm.p.set_local(x[mine], arrays["v"][mine], arrays["id"][mine], arrays["type"][mine])
        sysm.p.f[: sysm.p.n] = arrays["f"][mine]
        if self.walls is not None and "wall_force" in arrays:
            self.walls.force[:] = arrays["wall_force"]
            self.walls.potential[:] = arrays["wall_potential"]
        self.acc = np.asarray(arrays["acc"], float) / max(self.dec.size, 1) if "acc" in arrays else self.acc
        sysm.p.drop_ghosts()
        sysm.dec.exchange(sysm.p, self.t)
        p = sysm.p
        keys = sysm.grid.keys(p.x[: p.n], p.wlocal[: p.n] > 0.5)
        from couplet.solvers.particles.cells import sort_by_cell

        order, sysm.cell_start = sort_by_cell(keys, p.x[: p.n, 2], sysm.grid.n_cells)
        p.permute(order, with_forces=True)
        self.restored_scalars = scalars
        self.restored_arrays = arrays
