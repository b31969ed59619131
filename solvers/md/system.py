"""One rank's MD system on the particle engine (`ParticleSystem`): pair and bond forces.

Two ways to find pairs, same pair functions (potentials.py), same forces:

- *verlet* (the default where the skin is > 0 and the box allows it): the engine's Verlet lists
  (particles/verlet.py), rebuilt when a particle of any rank has moved more than skin / 2; in
  between only the ghosts' positions (and velocities, for the DPD thermostat) travel;
- *cells*: every step the engine migrates, receives ghosts, sorts by cell and runs its cell loop
  (the soft push-off, skin = 0, or a box too small for ghosts of rc + skin).

Without bonds the system runs in Newton mode where the decomposition allows it (one split axis:
ghosts above the brick only, each pair across ranks computed once, forces on the ghosts returned).
With bonds the ghost layers are on both sides and at least R0 wide, so each rank sees both
partners of every bond of its own particles (bonds.py, partners looked up by id); the cell grid of
the pair loop is built at the pair cut-off, so WCA pairs are not searched in 1.5-sigma cells.

`forces(step)` leaves the forces in p.f and returns this rank's sums
[pair energy, pair virial (conservative), bond energy, bond virial].
"""
from __future__ import annotations

import numpy as np

from couplet.solvers.particles import pairs
from couplet.solvers.particles.decomposition import DecompositionError
from couplet.solvers.particles.rng import step_key
from couplet.solvers.particles.system import ParticleSystem
from couplet.solvers.particles.verlet import VerletList

from . import potentials as pot
from .bonds import BondError, Topology, fene_forces, id_map

E_PAIR, W_PAIR, E_BOND, W_BOND = range(4)


class MDSystem:
    def __init__(self, comm, box, reach: float, topology: Topology | None = None, fene=(30.0, 1.5),
                 skin: float = 0.3, seed: int = 1, grid=None, timeout: float = 120.0, periodic=(True, True, True)):
        """reach: the largest pair or thermostat cut-off this system will use (the ghost layer is
        max(reach + skin, R0) wide on several ranks, max(reach, R0) if the box is too small for
        that, where there are bonds). periodic: per axis (a hybrid domain bounded in y: (True, False, True))."""
        self.box = np.asarray(box, float)
        self.topology = topology
        self.fene_k, self.fene_r0 = (float(fene[0]), float(fene[1]))
        bonded = topology is not None and topology.n_bonds > 0
        ghost = max(reach, self.fene_r0 if bonded else 0.0)
        self.skin = float(skin)
        several = (comm is not None and comm.size > 1) or not all(periodic)   # (walls: ghosts of rc + skin)
        self.system = None
        if several and skin > 0:
            try:
                self.system = ParticleSystem(comm, self.box, list(periodic), min(2.5, reach), grid=grid,
                                             timeout=timeout, newton=not bonded, ghost=max(reach + skin, ghost))
            except DecompositionError:
                self.system = None         # too small for ghosts of rc + skin: cells every step
        if self.system is None:
            self.system = ParticleSystem(comm, self.box, list(periodic), min(2.5, reach), grid=grid, timeout=timeout,
                                         newton=not bonded, ghost=ghost)
        self.dec = self.system.dec
        self.seed = int(seed)
        self.n_ids = 0
        self._builds_done = 0
        self.rc = None          # pair cut-off
        self.rcut = None        # search cut-off: max(rc, thermostat cut-off)
        self.verlet = None
        self.want_verlet = False
        self.mode = "cells"
        self.pair = None
        self.dpd = None
        self._maps = None
        self.set_lj(min(2.5, reach), 1.0, 1.0, True)

    # ------------------------------------------------------------------ set-up
    @property
    def p(self):
        return self.system.p

    @property
    def rank(self) -> int:
        return self.dec.rank

    @property
    def size(self) -> int:
        return self.dec.size

    def set_particles(self, x, v, ids, types=None) -> None:
        """Own the particles of the global arrays that lie in this brick (types: default all 0)."""
        x = np.asarray(x, float)
        x = x - self.box * np.floor(x / self.box)
        x[x >= self.box] = 0.0
        ids = np.asarray(ids, np.int64)
        self.n_ids = int(self.dec.allmax(float(ids.max() + 1))) if len(ids) else 0
        self.system.set_particles(x, v, ids, np.zeros(len(ids), np.int32) if types is None else types)
        self._invalidate()

    def set_lj(self, rc: float, epsilon: float, sigma: float, shift: bool) -> None:
        self.pair = ("lj", pot.lj_params(epsilon, sigma, rc, shift))
        self.rc = float(rc)
        self._update_cut()

    def set_soft(self, amplitude: float, rc: float) -> None:
        self.pair = ("soft", (float(amplitude), float(np.pi / rc)))
        self.rc = float(rc)
        self._update_cut()

    def set_dpd(self, gamma: float | None, kT: float, dt: float, rc_t: float | None) -> None:
        """DPD thermostat pair forces (gamma None: off) inside rc_t (default: the pair cut-off)."""
        if gamma is None:
            self.dpd = None
        else:
            rc_t = self.rc if rc_t is None else float(rc_t)
            self.dpd = (float(gamma), float(np.sqrt(2.0 * gamma * kT / dt)), rc_t)
        self._update_cut()

    def use_verlet(self, on: bool) -> bool:
        """Switch to Verlet lists where possible (box >= 2 (rcut + skin), ghosts of rcut + skin);
        returns whether they are used."""
        self.want_verlet = on
        self._update_cut()
        return self.mode == "verlet"

    def _verlet_possible(self) -> bool:
        d = self.dec
        rcs = self.rcut + self.skin
        return (self.want_verlet and self.skin > 0 and self.pair[0] == "lj"
                and bool(np.all(self.box >= 2 * rcs)) and (d.size == 1 or d.rc >= rcs - 1e-12))

    def _update_cut(self) -> None:
        rcut = self.rc if self.dpd is None else max(self.rc, self.dpd[2])
        if rcut > self.dec.rc + 1e-12:
            raise ValueError(f"rc: the cut-off {rcut:g} exceeds the reach {self.dec.rc:g} this system was built for")
        if self.rcut != rcut:
            self.rcut = rcut
            self.system.set_cutoff(rcut)
        self.mode = "verlet" if self._verlet_possible() else "cells"
        self._invalidate()                 # (a new potential or thermostat starts from a fresh build)

    def _invalidate(self) -> None:
        if self.verlet is not None:
            self._builds_done += self.verlet.builds
        self.verlet = None
        self._maps = None

    # ------------------------------------------------------------------ forces
    def forces(self, step: int, t: float = 0.0, energy: bool = True) -> np.ndarray:
        """Forces on every own row at the current positions (after the particles moved).

        energy False lets the kernels skip the pair energy and virial (returned as 0)."""
        system = self.system
        acc = np.zeros(4)
        key = step_key(self.seed, step)
        kind, par = self.pair
        tv = np.zeros(1)
        if self.mode == "verlet":
            vl = self.verlet
            if vl is None:
                vl = self.verlet = VerletList(system, self.rcut, self.skin)
            if vl.update(t, velocities=self.dpd is not None):
                self._maps = None
            p = system.p
            if self.dpd is None:
                a = vl.pairs(pot.lj_list if energy else pot.lj_list_fast, (), par)
            else:
                a = vl.pairs(pot.lj_dpd_list if energy else pot.lj_dpd_list_fast,
                             (p.v, p.id, system.pair_weights(), tv), self._dpd_par(key))
        else:
            system.refresh(t)
            self._maps = None
            p = system.p
            if kind == "soft":
                a = system.pair(pot.soft_loop, (), par)
            elif self.dpd is None:
                a = system.pair(pot.lj_loop if energy else pot.lj_loop_fast, (), par)
            else:
                a = system.pair(pot.lj_dpd_loop if energy else pot.lj_dpd_loop_fast,
                                (p.v, p.id, system.pair_weights(), tv), self._dpd_par(key))
        acc[E_PAIR] = a[pairs.ENERGY]
        acc[W_PAIR] = a[pairs.VXX] + a[pairs.VYY] + a[pairs.VZZ] - tv[0]
        if self.topology is not None and self.topology.n_bonds:
            acc[E_BOND], acc[W_BOND] = self._bonds(step, t)
        return acc

    def _dpd_par(self, key):
        g, sig, rct = self.dpd
        return self.pair[1] + (self.rc ** 2, key, g, sig, 1.0 / rct)

    def _bonds(self, step: int, t: float):
        p = self.p
        if self._maps is None:
            self._maps = id_map(p.id, p.n, self.n_ids)
        head, nxt = self._maps
        topo = self.topology
        out, bad, partner, r2 = fene_forces(p.x, p.f, p.id, p.wlocal, p.n, head, nxt, topo.ptr, topo.part,
                                            self.box, self.dec.wrap, self.fene_k, self.fene_r0)
        if bad >= 0:
            a = int(p.id[bad])
            r = float(np.sqrt(r2)) if np.isfinite(r2) else float("inf")
            where = f"r = {r:.4g}" if np.isfinite(r) else "r beyond the ghost layer (or not finite)"
            raise BondError(f"FENE bond between particles {a} and {int(partner)} of molecule {int(topo.mol[a])}"
                            f" stretched past R0 = {self.fene_r0:g} ({where}) at step {step} (t = {t:.6g}):"
                            " reduce dt or push the initial configuration apart")
        return out[0], out[1]

    # ------------------------------------------------------------------ sums and gathers
    def own_rows(self):
        return self.p.local_view()

    def gather(self, *names):
        """Own particles of every rank on rank 0 sorted by id (None elsewhere): {'id', names...}."""
        return self.system.gather(*names)

    def n_total(self) -> int:
        return int(round(self.dec.allreduce(np.array([float(self.p.n_local)]))[0]))

    def builds(self) -> int:
        """Verlet list builds so far."""
        return self._builds_done + (0 if self.verlet is None else self.verlet.builds)
