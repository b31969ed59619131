"""An AdResS box: molecules of n_per atoms, their centres of mass as CG beads, and the forces.

    s = AdresSystem(box, x, mass, bonds, n_per, regions, form, atom_par, atom_rc, cg_table, fene)
    s.forces()          # s.f [n_atoms, 3]; s.energy: intramolecular, atomistic and CG parts

Two particle systems of the engine (couplet.solvers.particles) hold what the pair loops need this
step: the atoms of the molecules that can have an atomistic pair with lambda > 0 (cell width the
WCA cut-off), and the beads of those that can have a CG pair with lambda < 1 (cell width the CG
cut-off). With the product form an atomistic pair needs both w > 0; with the symmetric form one
w > 0 is enough, so the atoms of w = 0 molecules within reach of the hybrid region take part
(reach = atom cut-off + twice the largest atom-to-centre distance). Likewise for the beads. So
the atomistic work scales with the atomistic + hybrid volume, the CG work with the rest.

The atoms keep unwrapped positions here (molecules stay whole); the engine gets them folded into
the box every step. One rank (the engine without a communicator): molecules are not split across ranks.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from couplet.solvers.particles.pairs import ENERGY
from couplet.solvers.particles.system import ParticleSystem

from . import kernels
from .weight import weights


@dataclass
class Regions:
    """Atomistic slab |X - xc| < d_at along x, hybrid ramps of width d_hy on both sides."""

    xc: float
    d_at: float
    d_hy: float


class AdresSystem:
    def __init__(self, box, x, mass, bonds, n_per: int, regions: Regions, form: str,
                 atom_par: tuple, atom_rc: float, cg, fene: tuple):
        self.box = np.asarray(box, float)
        self.x = np.array(x, float)
        self.mass = np.asarray(mass, float)
        self.n = len(self.x)
        self.n_per = int(n_per)
        self.n_mol = self.n // self.n_per
        self.mol_of_atom = np.repeat(np.arange(self.n_mol), self.n_per).astype(np.int64)
        self.mol_mass = self.mass.reshape(self.n_mol, self.n_per).sum(1)
        self.bonds = np.asarray(bonds, np.int64).reshape(-1, 2)
        self.reg = regions
        self.symmetric = form == "symmetric"
        self.atom_par = (*atom_par, self.symmetric)         # (c12, c6, e_shift)
        self.atom_rc = float(atom_rc)
        self.cg = cg                                        # the CG pair potential, a cgtable.CGTable
        self.bead_par = (cg.h, cg.u, cg.f, self.symmetric)
        self.bead_rc = cg.rc
        self.fene = fene                                    # (k, R0)
        periodic = (True, True, True)
        self.atoms = ParticleSystem(None, self.box, periodic, self.atom_rc)
        self.beads = ParticleSystem(None, self.box, periodic, self.bead_rc)
        self.f = np.zeros_like(self.x)
        self.com = np.zeros((self.n_mol, 3))
        self.com_wrapped = np.zeros((self.n_mol, 3))
        self.w = np.zeros(self.n_mol)
        self.dw = np.zeros(self.n_mol)
        self.v_md = np.zeros(self.n_mol)
        self.v_cg = np.zeros(self.n_mol)
        self.energy = {"intra": 0.0, "md": 0.0, "cg": 0.0, "tf": 0.0}
        self.thermoforce = None                             # a ThermoForce on the centres of mass, or None
        self.active = {"atoms": 0, "beads": 0}

    def update_weights(self) -> None:
        kernels.centres(self.x, self.mass, self.n_per, self.n_mol, self.box, self.com, self.com_wrapped)
        weights(self.com_wrapped[:, 0], self.reg.xc, self.reg.d_at, self.reg.d_hy, self.box[0], self.w, self.dw)

    def offset(self):
        """Signed x distance of every centre of mass from the slab centre (minimum image)."""
        s = self.com_wrapped[:, 0] - self.reg.xc
        return s - self.box[0] * np.floor(s / self.box[0] + 0.5)

    def forces(self) -> np.ndarray:
        """All forces on the atoms into self.f (and the energies into self.energy)."""
        self.update_weights()
        f = self.f
        f[:] = 0.0
        self.v_md[:] = 0.0
        self.v_cg[:] = 0.0
        c12, c6, e_shift = self.atom_par[:3]
        e_intra = kernels.intramolecular(self.x, f, self.bonds, self.n_per, self.n_mol, self.fene[0],
                                         self.fene[1], c12, c6, e_shift, self.atom_rc ** 2)
        if not np.isfinite(e_intra):
            raise FloatingPointError("adress: a bond reached the FENE maximum extension R0 (the step is too"
                                     " large for the bonds): reduce params.dt; 0.004 is stable for the"
                                     " shipped tetrahedral liquid")
        spread = np.sqrt(((self.x - self.com[self.mol_of_atom]) ** 2).sum(1).max())
        off = self.offset()
        dist = np.abs(off)
        edge_at = self.reg.d_at + self.reg.d_hy            # w > 0 inside this distance
        if self.symmetric:
            atom_mols = dist < edge_at + self.atom_rc + 2.0 * spread
            bead_mols = (dist > self.reg.d_at - self.bead_rc) & (self.w < 1.0).any()   # none if all atomistic
        else:
            atom_mols = self.w > 0.0
            bead_mols = self.w < 1.0
        e_md = self._atom_pairs(atom_mols)
        e_cg = self._bead_pairs(bead_mols)
        if self.symmetric:
            kernels.add_drift(f, self.mass, self.mol_mass, self.n_per, self.v_md, self.v_cg, self.dw)
        e_tf = 0.0
        if self.thermoforce is not None:
            fx, phi = self.thermoforce.forces(off)
            f[:, 0] += self.mass / self.mol_mass[self.mol_of_atom] * fx[self.mol_of_atom]
            e_tf = float(phi.sum())
        self.energy.update(intra=e_intra, md=e_md, cg=e_cg, tf=e_tf)
        return f

    def _atom_pairs(self, mols) -> float:
        rows = np.flatnonzero(mols[self.mol_of_atom])
        self.active["atoms"] = len(rows)
        if len(rows) == 0:
            return 0.0
        s = self.atoms
        xa = self.x[rows]
        s.p.set_local(xa - self.box * np.floor(xa / self.box), 0.0, rows, 0)     # one rank owns all
        s.refresh(0.0)
        p = s.p
        acc = s.pair(kernels.atom_loop, (p.id, self.mol_of_atom, self.w, self.v_md), self.atom_par)
        kernels.scatter_atoms(self.f, p.id, p.f, p.n_local)
        return float(acc[ENERGY])

    def _bead_pairs(self, mols) -> float:
        rows = np.flatnonzero(mols)
        self.active["beads"] = len(rows)
        if len(rows) == 0:
            return 0.0
        s = self.beads
        s.p.set_local(self.com_wrapped[rows], 0.0, rows, 0)
        s.refresh(0.0)
        p = s.p
        acc = s.pair(kernels.bead_loop, (p.id, self.w, self.v_cg), self.bead_par)
        kernels.scatter_beads(self.f, p.id, p.f, p.n_local, self.mass, self.mol_mass, self.n_per)
        return float(acc[ENERGY])

    def potential(self) -> float:
        """The potential of the last `forces()`: for H-AdResS the Hamiltonian's potential
        V_intra + sum_a [w_a V^MD_a + (1 - w_a) V^CG_a] (+ the thermodynamic force's potential)."""
        e = self.energy
        return e["intra"] + e["md"] + e["cg"] + e["tf"]

