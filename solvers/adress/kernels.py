"""Numba kernels of AdResS: the two pair functions for the engine's loop and the per-molecule work.

Atom pairs (WCA between atoms of different molecules, on the atom cell grid):

    atom_pair: data = (ids, mol_of_atom, w_mol, v_md [n_mol]),  par = (c12, c6, e_shift, symmetric)

returns lambda F_ij and lambda V_ij and adds V_ij / 2 to v_md of both molecules (V^MD_a = 1/2
sum_b V^MD_ab, Potestio et al. 2013). Bead pairs (the tabulated CG potential between centres of
mass, cgtable.CGTable, on the bead cell grid):

    bead_pair: data = (ids, w_mol, v_cg [n_mol]),  par = (h, U table, F table, symmetric)

returns (1 - lambda) F_ab and (1 - lambda) V_ab and adds V_ab / 2 to v_cg of both. The loop's
energy sums are then sum lambda V^MD + sum (1 - lambda) V^CG, which for the symmetric form is
sum_a [w_a V^MD_a + (1 - w_a) V^CG_a], the H-AdResS potential. Pairs of one molecule are not
in the atom table (their bonds and WCA are the intramolecular potential, always on).

"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from couplet.solvers.particles.pairs import make_pair_loop

from .cgtable import table_eval
from .weight import mix


@njit(inline="always")
def atom_pair(i, j, dx, dy, dz, r2, data, par):
    ids, molof, wmol, vmd = data
    c12, c6, e_shift, symmetric = par
    ma = molof[ids[i]]
    mb = molof[ids[j]]
    if ma == mb:
        return 0.0, 0.0, 0.0, 0.0
    lam = mix(wmol[ma], wmol[mb], symmetric)
    ir2 = 1.0 / r2
    ir6 = ir2 * ir2 * ir2
    a = c12 * ir6
    fr = lam * ir6 * (12.0 * a - 6.0 * c6) * ir2
    e = ir6 * (a - c6) - e_shift
    vmd[ma] += 0.5 * e
    vmd[mb] += 0.5 * e
    return fr * dx, fr * dy, fr * dz, lam * e


@njit(inline="always")
def bead_pair(i, j, dx, dy, dz, r2, data, par):
    ids, wmol, vcg = data
    h, utab, ftab, symmetric = par
    ma = ids[i]
    mb = ids[j]
    lam = mix(wmol[ma], wmol[mb], symmetric)
    if lam >= 1.0:
        return 0.0, 0.0, 0.0, 0.0
    r = math.sqrt(r2)
    e, fm = table_eval(r, h, utab, ftab)
    fr = (1.0 - lam) * fm / r
    vcg[ma] += 0.5 * e
    vcg[mb] += 0.5 * e
    return fr * dx, fr * dy, fr * dz, (1.0 - lam) * e


atom_loop = make_pair_loop(atom_pair)
bead_loop = make_pair_loop(bead_pair)


@njit(cache=True)
def centres(x, mass, n_per, n_mol, length, com, com_wrapped):
    """Centres of mass of molecules of n_per consecutive atoms (unwrapped x), and wrapped into the box."""
    for a in range(n_mol):
        m = 0.0
        cx = cy = cz = 0.0
        for k in range(n_per):
            i = a * n_per + k
            m += mass[i]
            cx += mass[i] * x[i, 0]
            cy += mass[i] * x[i, 1]
            cz += mass[i] * x[i, 2]
        com[a, 0] = cx / m
        com[a, 1] = cy / m
        com[a, 2] = cz / m
        for d in range(3):
            c = com[a, d]
            com_wrapped[a, d] = c - length[d] * math.floor(c / length[d])


@njit(cache=True)
def intramolecular(x, f, bonds, n_per, n_mol, k, r0, c12, c6, e_shift, rc2):
    """FENE + WCA on the bonds (local atom index pairs) of every molecule, added to f; returns energy.

    Positions are unwrapped, so molecules are whole. A bond at or past R0 returns NaN energy."""
    r02 = r0 * r0
    en = 0.0
    for a in range(n_mol):
        base = a * n_per
        for q in range(bonds.shape[0]):
            i = base + bonds[q, 0]
            j = base + bonds[q, 1]
            dx = x[i, 0] - x[j, 0]
            dy = x[i, 1] - x[j, 1]
            dz = x[i, 2] - x[j, 2]
            r2 = dx * dx + dy * dy + dz * dz
            if not r2 < r02:
                return np.nan
            s = 1.0 - r2 / r02
            fr = -k / s
            en += -0.5 * k * r02 * math.log(s)
            if r2 < rc2:
                ir2 = 1.0 / r2
                ir6 = ir2 * ir2 * ir2
                fr += ir6 * (12.0 * c12 * ir6 - 6.0 * c6) * ir2
                en += ir6 * (c12 * ir6 - c6) - e_shift
            f[i, 0] += fr * dx
            f[i, 1] += fr * dy
            f[i, 2] += fr * dz
            f[j, 0] -= fr * dx
            f[j, 1] -= fr * dy
            f[j, 2] -= fr * dz
    return en


@njit(cache=True)
def scatter_atoms(f, rows_id, rows_f, n):
    """f[id] += row force for the n own rows of a particle system (ids are atom indices)."""
    for r in range(n):
        a = rows_id[r]
        f[a, 0] += rows_f[r, 0]
        f[a, 1] += rows_f[r, 1]
        f[a, 2] += rows_f[r, 2]


@njit(cache=True)
def scatter_beads(f, rows_id, rows_f, n, mass, mol_mass, n_per):
    """Bead forces of the n own rows of a particle system to their atoms by mass fraction."""
    for r in range(n):
        a = rows_id[r]
        for k in range(n_per):
            i = a * n_per + k
            share = mass[i] / mol_mass[a]
            f[i, 0] += share * rows_f[r, 0]
            f[i, 1] += share * rows_f[r, 1]
            f[i, 2] += share * rows_f[r, 2]


@njit(cache=True)
def add_drift(f, mass, mol_mass, n_per, v_md, v_cg, dw):
    """The H-AdResS drift force -(V^MD_a - V^CG_a) dw/dX_a along x, shared by mass fraction m_i / M_a."""
    for a in range(mol_mass.shape[0]):
        if dw[a] != 0.0:
            g = (v_md[a] - v_cg[a]) * dw[a] / mol_mass[a]
            for k in range(n_per):
                i = a * n_per + k
                f[i, 0] -= g * mass[i]
