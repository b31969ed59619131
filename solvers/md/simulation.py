"""An MD run without the program around it: build, push off, equilibrate, measure.

`Simulation(params, seed, comm)` builds the initial configuration (fcc lattice, or random-walk
chains pushed apart) on the engine; `integrate(steps, thermostat, dt, on_step)` advances it. The
solver program (solver.py) and the in-process tests both drive it, so the tests exercise the
same code path as `couplet run`, one rank, without mpiexec.
"""
from __future__ import annotations

import logging

import numpy as np

from .bonds import Topology
from .config import WCA_RC, Params
from .initial import fcc_lattice, maxwell_velocities, random_walk_chains
from couplet.solvers.particles.integrate import kick, kick_drift, local_sums

from .integrate import baoab_first, langevin_key
from .observables import thermo
from .system import MDSystem

PUSHOFF_AMPLITUDE = (1.0, 60.0)     # cosine push-off amplitude ramp (eps)


class Simulation:
    def __init__(self, params: Params, seed: int = 1, comm=None, log: logging.Logger | None = None,
                 timeout: float = 120.0):
        self.p = params
        self.seed = int(seed)
        self.log = log or logging.getLogger("couplet.md")
        self.box = np.asarray(params.box, float)
        rng = np.random.default_rng(self.seed)
        p = params
        self.n = p.n_particles
        if p.chain_length:
            self.topology = Topology.chains(p.n_chains, p.chain_length)
            x, dmin = random_walk_chains(p.n_chains, p.chain_length, self.box, rng)
            self.log.info("%d random-walk chains of %d beads, closest beads %.3f apart", p.n_chains,
                          p.chain_length, dmin)
        else:
            self.topology = None
            x = fcc_lattice(self.box, self.n, rng)
        v = maxwell_velocities(self.n, p.T, rng)
        self.md = MDSystem(comm, self.box, p.reach, self.topology, (p.fene_k, p.fene_r0), skin=p.skin,
                           seed=self.seed, grid=p.grid, timeout=timeout)
        self.md.set_particles(x, v, np.arange(self.n))
        self.step = 0
        self.t = 0.0
        self.acc = None
        self._mobile = np.ones(1, np.bool_)        # one particle type, mobile (the engine's integrator)
        self.set_potential()

    # ------------------------------------------------------------------ set-up
    def set_potential(self) -> None:
        p = self.p
        if p.potential == "wca":
            self.md.set_lj(WCA_RC * p.sigma, p.epsilon, p.sigma, True)
        else:
            self.md.set_lj(p.cutoff, p.epsilon, p.sigma, p.shift)
        self.md.use_verlet(p.skin > 0)

    def thermostat(self, kind: str, dt: float) -> None:
        p = self.p
        if kind == "dpd":
            self.md.set_dpd(p.gamma, p.T, dt, p.thermostat_cutoff)
        else:
            self.md.set_dpd(None, p.T, dt, None)
        self.acc = self.md.forces(self.step, self.t)

    def dof(self, kind: str) -> int:
        return 3 * self.n if kind == "langevin" else 3 * self.n - 3

    # ------------------------------------------------------------------ stepping
    def integrate(self, steps: int, kind: str, dt: float, on_step=None, gamma: float | None = None,
                  energy_every: int = 1) -> None:
        """`steps` steps of velocity Verlet (none, dpd) or BAOAB (langevin); on_step(self) after each.

        Energies and virials (self.acc) are computed on steps that are multiples of energy_every and on
        the last step; in between self.acc holds zeros for them (the kernels skip that work)."""
        if steps <= 0:
            return
        self.thermostat(kind, dt)
        md = self.md
        g = self.p.gamma if gamma is None else gamma
        c1 = float(np.exp(-g * dt))
        c2 = float(np.sqrt((1.0 - c1 * c1) * self.p.T))
        last = self.step + steps
        mobile = self._mobile
        for _ in range(steps):
            self.step += 1
            p = md.p                       # own particles are rows [0, n_local), the ghosts follow
            if kind == "langevin":
                baoab_first(p.x, p.v, p.f, p.id, p.n_local, dt, c1, c2, langevin_key(self.seed, self.step))
            else:
                kick_drift(p.x, p.v, p.f, p.vt, p.n_local, dt, 1.0, 0.5, mobile, p.type, False)
            self.acc = md.forces(self.step, self.t + dt,
                                 energy=self.step % energy_every == 0 or self.step == last)
            p = md.p
            kick(p.v, p.f, p.n_local, dt, 1.0, mobile, p.type)
            self.t += dt
            if on_step is not None:
                on_step(self)

    def pushoff(self) -> None:
        """Separate overlapping chain beads: cosine potential ramped up, then WCA at small time steps,
        all under Langevin (friction at least 1), so the melt starts at kT."""
        p = self.p
        if not p.chain_length or p.pushoff_steps == 0:
            return
        md = self.md
        rc = WCA_RC * p.sigma
        g = max(p.gamma, 1.0)
        dt = min(p.dt, 0.005)
        a0, a1 = PUSHOFF_AMPLITUDE
        md.set_soft(a0, rc)
        md.use_verlet(False)
        n = p.pushoff_steps
        levels = max(min(n // 20, 50), 1)
        for k in range(levels):
            md.set_soft(a0 + (a1 - a0) * k / max(levels - 1, 1), rc)
            self.integrate(n // levels + (k < n % levels), "langevin", dt, gamma=g)
        self.set_potential()
        for frac in (0.1, 0.3):
            self.integrate(max(n // 10, 50), "langevin", frac * p.dt, gamma=g)
        self.integrate(max(n // 2, 200), "langevin", p.dt, gamma=g)   # let the WCA packing settle at kT
        self.log.info("push-off done: %d soft steps, then WCA", n)

    # ------------------------------------------------------------------ measurements
    def sample(self, kind: str) -> dict:
        """Thermodynamic sample of the current state (reduced over ranks)."""
        p = self.md.p
        kin = local_sums(p.v, p.wlocal, p.type, self._mobile, p.n, 1.0)
        tot = self.md.dec.allreduce(np.concatenate([kin, self.acc]))
        return thermo(tot[:5], tot[5:], float(np.prod(self.box)), self.dof(kind), self.n)

    def gather_positions(self):
        """Wrapped positions sorted by id on rank 0 (None elsewhere)."""
        got = self.md.gather("x")
        if got is None:
            return None
        return got["x"] - self.box * np.floor(got["x"] / self.box)
