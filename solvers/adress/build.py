"""Initial state of the tetrahedral liquid: rigid-orientation tetrahedra on a lattice, Maxwell velocities.

The molecule is the 4-atom tetrahedron of the ESPResSo++ AdResS example (Praprotnik et al., J.
Chem. Phys. 123, 224106, 2005): every pair of its atoms bonded (6 FENE bonds, with WCA on them).
"""
from __future__ import annotations

import numpy as np

TETRA_BONDS = np.array([(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)], np.int64)


def tetrahedron(bond: float) -> np.ndarray:
    """[4, 3] vertices of a regular tetrahedron of edge `bond` about its centre."""
    v = np.array([(1, 1, 1), (1, -1, -1), (-1, 1, -1), (-1, -1, 1)], float)
    return v * bond / (2.0 * np.sqrt(2.0))


def lattice(n: int, box) -> np.ndarray:
    """n sites of the coarsest simple-cubic-like grid over the box (cells about equal per axis)."""
    box = np.asarray(box, float)
    a = (box.prod() / n) ** (1.0 / 3.0)
    counts = np.maximum(np.floor(box / a).astype(int), 1)
    while counts.prod() < n:
        counts[np.argmax(box / counts)] += 1
    g = np.stack(np.meshgrid(*[(np.arange(c) + 0.5) * (b / c) for c, b in zip(counts, box)], indexing="ij"), -1)
    return g.reshape(-1, 3)[:n]


def tetra_liquid(n_mol: int, box, bond: float, kT: float, rng) -> tuple[np.ndarray, np.ndarray]:
    """(x [4 n_mol, 3], v) of n_mol tetrahedra on a lattice, velocities Maxwell at kT with zero total momentum."""
    x = (lattice(n_mol, box)[:, None, :] + tetrahedron(bond)[None]).reshape(-1, 3)
    v = rng.normal(0.0, np.sqrt(kT), x.shape)
    v -= v.mean(0)
    return x, v
