"""Profiles along x of an AdResS box: molecule (centre-of-mass) density and atom temperature."""
from __future__ import annotations

import numpy as np


class SlabProfiles:
    """Running sums over samples in bins of a given width along x (the box length divided evenly)."""

    def __init__(self, length: float, width: float, area: float):
        self.bins = max(int(round(length / width)), 1)
        self.length = float(length)
        self.edges = np.linspace(0.0, length, self.bins + 1)
        self.volume = area * length / self.bins
        self.count = np.zeros(self.bins)
        self.ke2 = np.zeros(self.bins)      # sum of m v^2 of atoms
        self.atoms = np.zeros(self.bins)
        self.samples = 0
        self.history = []                   # per-sample bin counts (block errors of the density)

    def _bin(self, x):
        xw = x - self.length * np.floor(x / self.length)
        return np.minimum((xw / self.length * self.bins).astype(int), self.bins - 1)

    def add(self, com_x, atom_x, mass, v) -> None:
        counts = np.bincount(self._bin(com_x), minlength=self.bins)
        self.count += counts
        self.history.append(counts)
        b = self._bin(atom_x)
        self.ke2 += np.bincount(b, weights=mass * (v ** 2).sum(1), minlength=self.bins)
        self.atoms += np.bincount(b, minlength=self.bins)
        self.samples += 1

    @property
    def centres(self):
        return 0.5 * (self.edges[1:] + self.edges[:-1])

    def density(self):
        return self.count / (self.samples * self.volume)

    def density_err(self, blocks: int = 10):
        """Standard error of every bin's density from `blocks` block means (NaN with < 2 samples)."""
        if self.samples < 2:
            return np.full(self.bins, np.nan)
        h = np.asarray(self.history, float) / self.volume
        nb = min(blocks, len(h))
        m = len(h) // nb
        means = h[: m * nb].reshape(nb, m, self.bins).mean(1)
        return means.std(0, ddof=1) / np.sqrt(nb)

    def kT(self):
        """Per-bin kT = sum m v^2 / (3 N) of the atoms (the total momentum is zero)."""
        return self.ke2 / (3.0 * np.maximum(self.atoms, 1))


class KTGuard:
    """Stop a run whose temperature profile runs away (H-AdResS in NVE heating where its drift
    force is unbalanced, a step too long for the hybrid forces): the kT of a bin, averaged over the
    last `window` samples, off the target by more than `limit` (relative) raises StabilityError."""

    def __init__(self, bins: int, target: float, limit: float, window: int, fix: str):
        self.target, self.limit, self.window, self.fix = float(target), float(limit), int(window), fix
        self.ke2 = np.zeros((self.window, bins))
        self.atoms = np.zeros((self.window, bins))
        self.k = 0

    def add(self, prof: "SlabProfiles", atom_x, mass, v, step: int) -> None:
        b = prof._bin(atom_x)
        row = self.k % self.window
        self.ke2[row] = np.bincount(b, weights=mass * (v ** 2).sum(1), minlength=prof.bins)
        self.atoms[row] = np.bincount(b, minlength=prof.bins)
        self.k += 1
        if self.k < self.window:
            return
        kT = self.ke2.sum(0) / (3.0 * np.maximum(self.atoms.sum(0), 1))
        dev = kT / self.target - 1.0
        worst = int(np.argmax(np.abs(dev)))
        if abs(dev[worst]) > self.limit:
            from couplet.solvers.particles.health import StabilityError

            raise StabilityError(
                f"the temperature profile ran away at step {step}: kT = {kT[worst]:.3g} in the bin at"
                f" x = {prof.centres[worst]:.3g} (mean of the last {self.window} samples) is"
                f" {100 * dev[worst]:+.0f}% off params.T = {self.target:g}, beyond params.kT_limit ="
                f" {self.limit:g}; {self.fix}")
