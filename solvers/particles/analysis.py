"""Measurements on particle runs: block averages, radial distribution function, binned profiles.

The radial distribution function counts pairs in numba on a cell grid of its own (cells of at
least rmax / 2, whatever the solver's cut-off: it visits about 3.7 candidates per pair within
rmax); with `max_particles` a larger configuration is first thinned at random to about that many
rows (an independent thinning leaves g(r) unchanged, bonded chains included; the cost falls as
the square of the fraction kept). The binned profiles are one numba pass for all their sums.
Nothing here materialises the list of pairs.
"""
from __future__ import annotations

import numpy as np
from numba import njit

RDF_CELLS_PER_RMAX = 2        # the RDF's cells are >= rmax / 2 wide: its stencil reaches 2 cells
# What the DPD and MD solvers pass as max_particles: g(r) of a larger configuration counts the pairs
# of about this many rows, more pairs per configuration than the shipped DPD and MD boxes (about
# 3,000 particles) give. Measured at N = 24,000 (rmax = 3): 73 ms a configuration with all rows,
# about 10 steps' time; a third of the rows costs a ninth of that.
RDF_MAX_PARTICLES = 8000


def block_average(samples, blocks: int = 10):
    """(mean, standard error) from the means of `blocks` consecutive blocks of the samples.

    The error is std(block means, ddof=1) / sqrt(blocks); with fewer samples than blocks the
    samples themselves are the blocks. NaN error when fewer than two samples.
    """
    s = np.asarray(samples, float)
    if len(s) == 0:
        return float("nan"), float("nan")
    nb = min(int(blocks), len(s))
    if nb < 2:
        return float(s.mean()), float("nan")
    m = len(s) // nb
    means = s[: m * nb].reshape(nb, m).mean(axis=1)
    return float(s.mean()), float(means.std(ddof=1) / np.sqrt(nb))


class RDF:
    """Radial distribution function g(r) of a periodic box, accumulated over configurations."""

    def __init__(self, rmax: float, bins: int, max_particles: int | None = None):
        self.edges = np.linspace(0.0, rmax, bins + 1)
        self.counts = np.zeros(bins)
        self.norm = 0.0
        self.max_particles = max_particles

    def add(self, x, box) -> None:
        """One configuration: every pair at minimum-image distance r <= min(rmax, box / 2) counts twice.

        More than max_particles rows: a fixed random subset of the rows (row k kept with probability
        max_particles / rows, the same rows in every configuration of that size)."""
        box = np.asarray(box, float)
        rmax = min(self.edges[-1], 0.5 * box.min() - 1e-9)
        x = np.asarray(x, float)
        if self.max_particles and len(x) > self.max_particles:
            x = x[np.random.default_rng(len(x)).random(len(x)) < self.max_particles / len(x)]
        x = np.mod(x, box)
        hist = np.zeros(len(self.counts), np.int64)
        _rdf_pair_counts(np.ascontiguousarray(x), box, rmax, self.edges, hist)
        self.counts += 2.0 * hist
        n = len(x)
        self.norm += n * n / np.prod(box)          # N * rho
        self.rmax_used = rmax

    @property
    def r(self):
        return 0.5 * (self.edges[1:] + self.edges[:-1])

    @property
    def g(self):
        shell = 4.0 / 3.0 * np.pi * (self.edges[1:] ** 3 - self.edges[:-1] ** 3)
        with np.errstate(invalid="ignore", divide="ignore"):
            return self.counts / (self.norm * shell) if self.norm else np.zeros_like(shell)


@njit(cache=True)
def _rdf_pair_counts(x, box, rmax, edges, hist):
    """hist[k] += the pairs i < j with r_ij <= rmax in [edges[k], edges[k+1]) (last bin closed).

    Cells of width >= rmax / RDF_CELLS_PER_RMAX on axes long enough for 2 reach + 1 of them,
    one cell on shorter axes; a half stencil of z-strips (the home column from the home cell
    up, then the forward columns) visits each pair once. Minimum image: the strip's shift on
    gridded axes, rint (as numpy.round) on one-cell axes, which give the same dx bit for bit
    for every pair within rmax. The bin is the one numpy.histogram's searchsorted finds."""
    n = x.shape[0]
    reach = np.zeros(3, np.int64)
    nc = np.ones(3, np.int64)
    for d in range(3):
        m = min(int(box[d] * RDF_CELLS_PER_RMAX / rmax), int((8.0 * n) ** (1.0 / 3.0)) + 5)   # <= ~8n cells
        if m >= 2 * RDF_CELLS_PER_RMAX + 1:
            nc[d], reach[d] = m, RDF_CELLS_PER_RMAX
    total = nc[0] * nc[1] * nc[2]
    cell = np.empty(n, np.int64)
    start = np.zeros(total + 1, np.int64)
    for i in range(n):                          # counting sort by cell
        c = 0
        for d in range(3):
            k = min(max(int(x[i, d] / box[d] * nc[d]), 0), nc[d] - 1)
            c = c * nc[d] + k
        cell[i] = c
        start[c + 1] += 1
    for c in range(total):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    px, py, pz = np.empty(n), np.empty(n), np.empty(n)
    for i in range(n):
        k = fill[cell[i]]
        px[k], py[k], pz[k] = x[i, 0], x[i, 1], x[i, 2]
        fill[cell[i]] += 1
    gridded = reach[0] > 0 and reach[1] > 0 and reach[2] > 0
    nb = len(edges) - 1
    inv_w = nb / (edges[nb] - edges[0])
    r2_cut = (rmax * (1.0 + 1e-12)) ** 2       # a safe first test; the exact one is on r
    r2 = np.empty(n + 1)                        # the candidates of one strip (one spare row)
    for cx in range(nc[0]):
        for cy in range(nc[1]):
            for cz in range(nc[2]):
                home = (cx * nc[1] + cy) * nc[2] + cz
                for ox in range(0, reach[0] + 1):
                    for oy in range(-reach[1], reach[1] + 1):
                        if ox == 0 and oy < 0:
                            continue
                        own_column = ox == 0 and oy == 0
                        bx, sx = cx + ox, 0.0
                        if bx >= nc[0]:
                            bx, sx = bx - nc[0], box[0]
                        by, sy = cy + oy, 0.0
                        if by >= nc[1]:
                            by, sy = by - nc[1], box[1]
                        elif by < 0:
                            by, sy = by + nc[1], -box[1]
                        col = (bx * nc[1] + by) * nc[2]
                        z0 = cz if own_column else cz - reach[2]
                        z1 = cz + reach[2]
                        # up to three runs of contiguous cells: below 0 (wrapped), inside, above nc
                        for run in range(3):
                            if run == 0:
                                lo, hi, sz = z0 + nc[2], nc[2] - 1, -box[2]
                                if z0 >= 0:
                                    continue
                            elif run == 1:
                                lo, hi, sz = max(z0, 0), min(z1, nc[2] - 1), 0.0
                            else:
                                lo, hi, sz = 0, z1 - nc[2], box[2]
                                if z1 < nc[2]:
                                    continue
                            if nc[2] == 1:
                                if run != 1:
                                    continue
                                lo, hi = 0, 0
                            jb, je = start[col + lo], start[col + hi + 1]
                            for i in range(start[home], start[home + 1]):
                                j0 = i + 1 if (own_column and run == 1) else jb
                                m = 0           # branch-free compaction of the candidates within rmax
                                if gridded:
                                    for j in range(j0, je):
                                        dx = px[i] - px[j] - sx
                                        dy = py[i] - py[j] - sy
                                        dz = pz[i] - pz[j] - sz
                                        d2 = dx * dx + dy * dy + dz * dz
                                        r2[m] = d2
                                        m += d2 <= r2_cut
                                else:
                                    for j in range(j0, je):
                                        dx = px[i] - px[j]
                                        dy = py[i] - py[j]
                                        dz = pz[i] - pz[j]
                                        dx = dx - sx if reach[0] else dx - box[0] * np.rint(dx / box[0])
                                        dy = dy - sy if reach[1] else dy - box[1] * np.rint(dy / box[1])
                                        dz = dz - sz if reach[2] else dz - box[2] * np.rint(dz / box[2])
                                        d2 = dx * dx + dy * dy + dz * dz
                                        r2[m] = d2
                                        m += d2 <= r2_cut
                                for q in range(m):
                                    r = np.sqrt(r2[q])
                                    if r > rmax or r < edges[0] or r > edges[nb]:
                                        continue
                                    k = min(int((r - edges[0]) * inv_w), nb - 1)
                                    while k > 0 and r < edges[k]:
                                        k -= 1
                                    while k < nb - 1 and r >= edges[k + 1]:
                                        k += 1
                                    hist[k] += 1


def load_kernels() -> None:
    """Load the compiled g(r) and profile kernels now (numba's on-disk cache: 20-100 ms each in a
    fresh process), so that the first sample of a timed production phase does not pay it."""
    x = np.full((2, 3), 0.5)
    _rdf_pair_counts(x, np.ones(3), 0.25, np.linspace(0.0, 0.25, 3), np.zeros(2, np.int64))
    _profile_sums(np.zeros(2), x, np.zeros((0, 6)), False, 0.0, 1.0, 2)


class Profiles:
    """Time-averaged profiles in bins along one axis: density, velocity, kinetic temperature, stress.

    `add` takes one sample of own particles (positions, velocities, per-particle virial or None);
    the per-bin sums are reduced over ranks by the caller-supplied `reduce` (a sum).
    """

    # per-bin sums: count, momentum / m (3), v_a v_b (xx yy zz xy xz yz), pair virial (same 6)
    PAIRS = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))
    STRESS = ("sxx", "syy", "szz", "sxy", "sxz", "syz")

    def __init__(self, axis: int, length: float, bins: int, area: float, mass: float, lo: float = 0.0):
        self.axis, self.length, self.bins, self.area, self.mass = axis, float(length), int(bins), float(area), mass
        self.lo = float(lo)
        self.sums = np.zeros((16, self.bins))
        self.samples = 0

    def add(self, x, v, virial=None) -> None:
        """One sample; virial [n, 6] is each particle's share of sum r_ij F_ij (xx yy zz xy xz yz)."""
        x, v = np.asarray(x, float), np.ascontiguousarray(v, dtype=float)
        has_virial = virial is not None
        virial = np.ascontiguousarray(virial, dtype=float) if has_virial else np.zeros((0, 6))
        sample = _profile_sums(np.ascontiguousarray(x[:, self.axis]), v, virial, has_virial,
                               self.lo, self.length, self.bins)
        rows = 16 if has_virial else 10
        self.sums[:rows] += sample[:rows]
        self.samples += 1

    def result(self, sums=None):
        """Bin centres and a dict of profiles from (rank-reduced) sums.

        density; mean velocity vx, vy, vz; kinetic temperature (peculiar velocities, per
        degree of freedom); stress sigma_ab = -(m n <u_a u_b> + virial_ab / V_bin) per bin.
        """
        s = self.sums if sums is None else sums
        ns = max(self.samples, 1)
        vol = self.area * self.length / self.bins
        n = s[0]
        with np.errstate(invalid="ignore", divide="ignore"):
            u = s[1:4] / n
            out = {"density": n / (ns * vol), "vx": u[0], "vy": u[1], "vz": u[2]}
            kin = []
            for c, (a, b) in enumerate(self.PAIRS):
                flux = self.mass * (s[4 + c] - n * u[a] * u[b]) / (ns * vol)   # m sum u_a u_b / V
                out[self.STRESS[c]] = -(flux + s[10 + c] / (ns * vol))
                if a == b:
                    kin.append(self.mass * (s[4 + c] / n - u[a] ** 2))
            out["temperature"] = np.mean(kin, axis=0)
        centres = self.lo + (np.arange(self.bins) + 0.5) * self.length / self.bins
        return centres, out


@njit(cache=True)
def _profile_sums(xa, v, virial, has_virial, lo, length, bins):
    """One sample's per-bin sums [16, bins] (Profiles.sums' rows) in one pass.

    Each bin's sums run in particle order, as numpy.bincount's do."""
    out = np.zeros((16, bins))
    for i in range(xa.shape[0]):
        k = np.floor((xa[i] - lo) / length * bins)
        if not (k >= 0 and k < bins):
            continue
        b = int(k)
        vx, vy, vz = v[i, 0], v[i, 1], v[i, 2]
        out[0, b] += 1.0
        out[1, b] += vx
        out[2, b] += vy
        out[3, b] += vz
        out[4, b] += vx * vx        # the pairs of PAIRS: xx yy zz xy xz yz
        out[5, b] += vy * vy
        out[6, b] += vz * vz
        out[7, b] += vx * vy
        out[8, b] += vx * vz
        out[9, b] += vy * vz
        if has_virial:
            for c in range(6):
                out[10 + c, b] += virial[i, c]
    return out
