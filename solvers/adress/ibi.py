"""The CG potential of the tetrahedral liquid by iterative Boltzmann inversion of its atomistic COM RDF.

    python -m couplet.solvers.adress.ibi --out cases/adress-tetrahedral-liquid [--quick]

1. An all-atomistic run of the liquid (the AdResS system with every molecule atomistic, Langevin
   at kT) gives the centre-of-mass RDF g_ref(r).
2. U_0(r) = -kT ln g_ref(r) (the potential of mean force); then U_{k+1} = U_k + alpha kT ln(g_k / g_ref)
   (Reith, Puetz & Mueller-Plathe, J. Comput. Chem. 24, 1624, 2003), g_k from a run of the CG
   liquid alone (cgmodel.CGLiquid: beads of the molecule's mass, DPD thermostat) with U_k.
   Where g_ref is ~0 (the core) U is continued linearly with the slope at the first sampled
   distance; U is smoothed, shifted to 0 at the cut-off and tapered over its last 0.4.
Writes cg_table.txt (r U F, header: how it was made) and com_rdf.txt (r, g_atomistic, g_cg of the
final table), and com_rdf.png.
"""
from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np
from numba import njit

from couplet.solvers.common.plots import save, subplots
from couplet.solvers.md.potentials import WCA_RC, lj_params

from .build import TETRA_BONDS, tetra_liquid
from .cgmodel import CGLiquid
from .cgtable import CGTable
from .integrate import Integrator
from .system import AdresSystem, Regions

TAPER = 0.4         # width over which U is switched smoothly to 0 at the cut-off
G_MIN = 0.02        # g below this is the core: U is extrapolated there


@njit(cache=True)
def _pair_histogram(x, box, rmax, dr, hist):
    n = x.shape[0]
    r2max = rmax * rmax
    for i in range(n - 1):
        for j in range(i + 1, n):
            r2 = 0.0
            for d in range(3):
                s = x[i, d] - x[j, d]
                s -= box[d] * np.floor(s / box[d] + 0.5)
                r2 += s * s
            if r2 < r2max:
                hist[int(math.sqrt(r2) / dr)] += 1.0


class RDF:
    """Radial distribution function of points in a periodic box, accumulated over samples."""

    def __init__(self, box, rmax: float, dr: float):
        self.box = np.asarray(box, float)
        self.bins = int(round(rmax / dr))
        self.dr, self.rmax = float(dr), self.bins * float(dr)
        self.hist = np.zeros(self.bins)
        self.samples, self.n = 0, 0

    def add(self, x) -> None:
        _pair_histogram(np.ascontiguousarray(x, float), self.box, self.rmax, self.dr, self.hist)
        self.samples += 1
        self.n = len(x)

    @property
    def r(self):
        return (np.arange(self.bins) + 0.5) * self.dr

    def g(self):
        edges = np.arange(self.bins + 1) * self.dr
        shell = 4.0 / 3.0 * np.pi * (edges[1:] ** 3 - edges[:-1] ** 3)
        pairs_ideal = 0.5 * self.n * (self.n - 1) / self.box.prod() * shell
        return self.hist / (self.samples * pairs_ideal)


def atomistic_rdf(box, rho: float, kT: float, rmax: float, dr: float, t_equil: float, t_run: float,
                  dt: float = 0.004, every: int = 25, seed: int = 1) -> RDF:
    """COM RDF of the all-atomistic tetrahedral liquid (the case's atoms, Langevin gamma = 0.5)."""
    rng = np.random.default_rng(seed)
    n_mol = int(round(rho * np.prod(box)))
    x, v = tetra_liquid(n_mol, box, 0.97, kT, rng)
    everywhere = Regions(0.5 * box[0], box[0], 1.0)              # every centre of mass has w = 1
    s = AdresSystem(box, x, np.ones(len(x)), TETRA_BONDS, 4, everywhere, "product",
                    lj_params(1.0, 1.0, WCA_RC, True), WCA_RC, CGTable.from_morse(0.0, 1.0, 1.0), (30.0, 1.5))
    it = Integrator(s, v, dt, kT, 0.5, rng)
    it.run(int(round(t_equil / dt)), True)
    rdf = RDF(box, rmax, dr)
    it.run(int(round(t_run / dt)), True, lambda k: rdf.add(s.com_wrapped) if k.step_count % every == 0 else None)
    return rdf


def cg_rdf(table: CGTable, box, rho: float, kT: float, mass: float, rmax: float, dr: float, t_equil: float,
           t_run: float, dt: float = 0.01, gamma: float = 5.0, every: int = 10, seed: int = 2) -> RDF:
    """COM RDF of the CG liquid with this table (DPD thermostat)."""
    n = int(round(rho * np.prod(box)))
    from .build import lattice

    liquid = CGLiquid(box, lattice(n, box), mass, table, kT, gamma, dt, seed)
    liquid.run(int(round(t_equil / dt)))
    rdf = RDF(box, rmax, dr)
    liquid.run(int(round(t_run / dt)), lambda k: rdf.add(k.x) if k.step_count % every == 0 else None)
    return rdf


def _smooth(y, passes: int = 2):
    for _ in range(passes):
        y = np.concatenate([[y[0]], (y[:-2] + 2 * y[1:-1] + y[2:]) / 4, [y[-1]]])
    return y


def _finish(r_grid, r_bins, u_bins, rc: float) -> np.ndarray:
    """U on the table grid from U at the RDF bins: core extrapolated, shifted, tapered to 0 at rc."""
    u = np.interp(r_grid, r_bins, u_bins)
    first = r_bins[0]
    slope = (u_bins[1] - u_bins[0]) / (r_bins[1] - r_bins[0])
    core = r_grid < first
    u[core] = u_bins[0] + slope * (r_grid[core] - first)
    u -= np.interp(rc, r_bins, u_bins)
    t = np.clip((r_grid - (rc - TAPER)) / TAPER, 0.0, 1.0)
    u *= 1.0 - t * t * (3.0 - 2.0 * t)                              # smoothstep: U and U' -> 0 at rc
    return u


def invert(g_ref, r_bins, kT: float, rc: float, h: float, u_prev=None, g_now=None, alpha: float = 1.0):
    """U_0 = -kT ln g_ref, or the IBI update of u_prev (on the bins) by alpha kT ln(g_now / g_ref)."""
    ok = g_ref > G_MIN
    if u_prev is None:
        u_bins = -kT * np.log(np.where(ok, g_ref, G_MIN))
    else:
        ratio = np.where(ok & (g_now > G_MIN), g_now / np.where(ok, g_ref, 1.0), 1.0)
        u_bins = u_prev + alpha * kT * _smooth(np.log(ratio))
    keep = ok & (r_bins <= rc)
    r_grid = np.arange(int(round(rc / h)) + 1) * h
    return u_bins, CGTable.from_potential(r_grid, _finish(r_grid, r_bins[keep], _smooth(u_bins[keep]), rc))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, required=True, help="folder for cg_table.txt, com_rdf.txt, com_rdf.png")
    ap.add_argument("--box", type=float, nargs=3, default=(30.0, 10.0, 10.0))
    ap.add_argument("--rho", type=float, default=0.1)
    ap.add_argument("--kT", type=float, default=1.0)
    ap.add_argument("--rc", type=float, default=3.3, help="CG cut-off (at most a third of the smallest box side)")
    ap.add_argument("--iterations", type=int, default=8)
    ap.add_argument("--t-md", type=float, default=200.0, help="atomistic run length")
    ap.add_argument("--t-cg", type=float, default=200.0, help="CG run length per iteration")
    ap.add_argument("--alpha", type=float, default=0.8)
    args = ap.parse_args(argv)
    dr, h, mass = 0.05, 0.01, 4.0
    rmax = args.rc + 0.5
    ref = atomistic_rdf(args.box, args.rho, args.kT, rmax, dr, 10.0, args.t_md)
    r, g_ref = ref.r, ref.g()
    u_bins, table = invert(g_ref, r, args.kT, args.rc, h)
    log = []
    for k in range(args.iterations + 1):
        g = cg_rdf(table, args.box, args.rho, args.kT, mass, rmax, dr, 10.0, args.t_cg).g()
        dev = float(np.abs(g - g_ref)[r < args.rc].max())
        log.append(dev)
        print(f"IBI iteration {k}: max |g_cg - g_atomistic| (r < {args.rc:g}) = {dev:.4f}", flush=True)
        if k == args.iterations:
            break
        u_bins, table = invert(g_ref, r, args.kT, args.rc, h, u_bins, g, args.alpha)
    args.out.mkdir(parents=True, exist_ok=True)
    how = (f"CG pair potential of the tetrahedral liquid (4 WCA atoms, 6 FENE bonds k=30 R0=1.5) at molecule density"
           f" {args.rho:g}, kT={args.kT:g}: iterative Boltzmann inversion of the centre-of-mass RDF of an"
           f" all-atomistic run (box {list(args.box)}, Langevin gamma=0.5, dt=0.004, {args.t_md:g} time units),"
           f" {args.iterations} IBI iterations (alpha={args.alpha:g}) of CG runs with a DPD thermostat (gamma=5,"
           f" dt=0.01, {args.t_cg:g} time units each), cut-off {args.rc:g}. Max |g_cg - g_atomistic| per"
           f" iteration: {', '.join(f'{d:.3f}' for d in log)}.\n"
           f"Regenerate: python -m couplet.solvers.adress.ibi --out <case dir> --iterations {args.iterations}"
           f" --t-md {args.t_md:g} --t-cg {args.t_cg:g} --alpha {args.alpha:g} --rc {args.rc:g}")
    table.save(args.out / "cg_table.txt", how)
    np.savetxt(args.out / "com_rdf.txt", np.column_stack([r, g_ref, g]), fmt="%.6g",
               header=f"centre-of-mass RDF, bins of {dr:g}: r g_atomistic g_cg (the final table)\n" + how)
    fig, ax = subplots(2, 1, figsize=(6, 6), sharex=True)
    ax[0].plot(r, g_ref, "k-", label="atomistic")
    ax[0].plot(r, g, "r--", label="CG (IBI table, DPD)")
    ax[0].set_ylabel("g(r) of the centres of mass")
    ax[0].legend()
    ax[1].plot(table.r, table.u)
    ax[1].set_ylim(-1.0, 3.0)
    ax[1].set_ylabel("U_CG / kT")
    ax[1].set_xlabel("r")
    save(fig, args.out / "com_rdf.png", dpi=100)


if __name__ == "__main__":
    main()
