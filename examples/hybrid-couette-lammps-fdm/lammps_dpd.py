"""A third-party program: the particle side of cases/hybrid-couette-dpd-fdm computed by LAMMPS.

LAMMPS (its Python module, `pip install lammps`; not a couplet dependency) runs the DPD fluid of
cases/hybrid-couette-dpd-fdm (pair_style dpd, the same a, gamma, kT, rc, dt) next to a frozen wall
at rest, up to a truncation line; couplet's FDM program computes the rest of the channel. This
program uses only the program contract (couplet.run.program) and the interface library: it
reimplements, in numpy on LAMMPS's own arrays, what couplet's hybrid DPD program does at the
boundaries, so the two particle programs differ only in the engine that computes the pair forces.

What LAMMPS does: the DPD pair forces (conservative, dissipative and random; its own neighbour
lists, ghost atoms and random stream), with the frozen wall atoms (type 2) in the pair forces.
What the fix external callback does every step (post_force, on LAMMPS's arrays through numpy):
  1. the boundary forces: at the truncation line the boundary pressure force F_w(h) of the fluid
     missing beyond it, F_w(h) = pi n int_h^rc g(r) F_C(r) (r^2 - h^2) dr with g(r) measured in a
     short periodic LAMMPS run of the same fluid; at both sides the adaptive slab force that
     flattens the near-boundary density (iterated during the equilibration at rest, then frozen);
  2. the constraint layer [line - layer, line): `relaxation` (O'Connell & Thompson 1995: a force
     m eps / dt (V - <v>) per sub-layer) or `least_constraint` (Nie, Chen, E & Robbins 2004:
     -<f> + m / dt (V - <v>)), on x and z, each of `sublayers` slabs driven to the continuum
     velocity V at its centre: forces added after the pair forces and before the second kick,
     where they belong (a per-step velocity rescale after the step would act once per step on v
     only, not as a force in the velocity-Verlet step);
  3. the velocity-Verlet step itself (second half kick, then the next step's first kick, drift and
     reflection), because the bottom wall reflects by bounce-back (v -> -v), which LAMMPS has no
     fix for, and a reflection must come between the drift and the force computation (the wheel
     has no PYTHON package, so no fix python/move). The truncation line reflects specularly.
The order of one step is then exactly that of couplet's DPD: kick + drift, reflect, pair forces
(LAMMPS), boundary and constraint forces, kick.

Exchange (lagged, as couplet's particle hybrids): at every interval boundary t_k, push the cell
means of v_x over the interval just ended as `u_particle` ([mean, standard error of 10 block
means, samples] at the cell centres, case coordinates y = 0 at the wall surface), commit t_k, and
fetch `u_continuum` at the layer's edges for the next interval (extrapolated linearly from the
last two frames within it). LAMMPS runs one `run` command per interval; the exchange happens
between them in plain Python, so an interface error raises as usual.
"""

import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from couplet.run.program import main, require

BLOCKS = 10              # blocks of an interval for the standard error of a cell mean
FLUID, FROZEN = 1, 2     # LAMMPS atom types


@dataclass
class Params:
    """The DPD fluid and the coupling of the hybrid DPD program's case (same names, same meaning)."""

    box: tuple[float, float, float] = (10.0, 11.0, 10.0)   # x, y (frozen wall + particle region), z
    rho: float = 3.0
    a: float = 25.0
    gamma: float = 4.5
    kT: float = 1.0
    rc: float = 1.0
    dt: float = 0.04
    wall_thickness: float = 1.0      # the frozen layer [0, w) at the bottom; the fluid in [w, box[1])
    wall_force_bins: int = 5         # adaptive slabs within rc of each side
    constraint: Literal["relaxation", "least_constraint"] = "relaxation"
    eps: float = 0.1                 # relaxation rate per step
    layer: float = 1.0               # the constraint layer below the truncation line
    sublayers: int = 4
    bin: float = 1.0                 # width of the cells whose means are pushed
    t_equil: float = 100.0           # at rest before the coupled time 0 (the adaptive force iterates)
    target_time: Literal["linear", "hold"] = "linear"
    skin: float = 0.3                # LAMMPS neighbour skin
    rdf_box: float = 6.0             # the periodic run that measures g(r)
    rdf_steps: int = 400

    def __post_init__(self):
        require(len(self.box) == 3 and all(b > 0 for b in self.box), "box", f"must be three lengths > 0, got {self.box}")
        for key in ("rho", "a", "kT", "rc", "dt", "layer", "bin", "skin"):
            require(getattr(self, key) > 0, key, f"must be > 0, got {getattr(self, key)}")
        require(self.gamma >= 0, "gamma", f"must be >= 0, got {self.gamma}")
        require(0.0 < self.eps <= 1.0, "eps", f"must be in (0, 1], got {self.eps}")
        require(self.wall_thickness >= self.rc, "wall_thickness", f"must be >= rc = {self.rc:g}")
        require(self.box[1] - self.wall_thickness >= self.rc + self.layer, "box",
                f"the particle region box[1] - wall_thickness must be at least rc + layer = {self.rc + self.layer:g}")
        require(self.sublayers >= 1 and self.wall_force_bins >= 1, "sublayers", "sublayers, wall_force_bins >= 1")
        require(self.t_equil >= 0, "t_equil", f"must be >= 0, got {self.t_equil}")
        require(self.rdf_box >= 2 * self.rc and self.rdf_steps >= 40, "rdf_box", "rdf_box >= 2 rc, rdf_steps >= 40")


def import_lammps():
    """LAMMPS's `lammps` class, or a clear error: the module is optional (`pip install lammps`)."""
    try:
        from mpi4py import MPI  # noqa: F401  (loads libmpi before LAMMPS's library needs it)
        from lammps import lammps
    except ImportError as exc:
        raise RuntimeError(f"hybrid-couette-lammps-fdm needs LAMMPS's Python module, which did not import ({exc});"
                           " install it with `pip install lammps` (it is not a couplet dependency)") from None
    return lammps


def start_lammps(lammps, comm, P, box, periodic_y: bool, seed: int):
    lmp = lammps(cmdargs=["-log", "none", "-screen", "none", "-nocite"], comm=comm)
    lmp.commands_list([
        "units lj", "atom_style atomic", "comm_modify vel yes", "atom_modify map array",
        f"boundary p {'p' if periodic_y else 'f'} p",
        f"region box block 0 {box[0]} 0 {box[1]} 0 {box[2]}", "create_box 2 box", "mass * 1.0",
        f"pair_style dpd {P.kT} {P.rc} {seed}",
        f"pair_coeff 1 1 {P.a} {P.gamma} {P.rc}", f"pair_coeff 1 2 {P.a} {P.gamma} {P.rc}",
        f"pair_coeff 2 2 0.0 0.0 {P.rc}",
        f"neighbor {P.skin} bin", "neigh_modify delay 0 every 1 check yes exclude type 2 2",
        f"timestep {P.dt}", "thermo 0"])
    return lmp


def add_atoms(lmp, x, v, types, comm):
    """Create the atoms (the same list on every rank: each keeps those in its sub-domain)."""
    n = len(x)
    lmp.create_atoms(n, list(range(1, n + 1)), [int(t) for t in types], x.ravel().tolist(), v.ravel().tolist())


def measured_rdf(lammps, comm, P, seed: int):
    """(r, g) of the bulk fluid (prepended r = 0, g = 0) from a short periodic LAMMPS run of it."""
    L = P.rdf_box
    lmp = start_lammps(lammps, comm, P, (L, L, L), True, seed + 7919)
    rng = np.random.default_rng([seed, 0x6D])
    n = int(round(P.rho * L ** 3))
    v = rng.normal(0.0, math.sqrt(P.kT), (n, 3))
    add_atoms(lmp, rng.random((n, 3)) * L, v - v.mean(axis=0), np.full(n, FLUID), comm)
    lmp.commands_list(["fix nve all nve", f"run {P.rdf_steps // 4}"])
    rmax = min(2.0 * P.rc, 0.5 * L)
    edges = np.linspace(0.0, rmax, 201)
    counts, norm, every = np.zeros(200), 0.0, 10
    for _ in range((P.rdf_steps - P.rdf_steps // 4) // every):
        lmp.command(f"run {every}")
        x = np.ctypeslib.as_array(lmp.gather_atoms("x", 1, 3)).reshape(-1, 3)   # every rank gets all atoms
        d = x[:, None, :] - x[None, :, :]
        d -= L * np.rint(d / L)
        r = np.sqrt((d * d).sum(-1))[np.triu_indices(len(x), 1)]
        counts += 2.0 * np.histogram(r[r <= rmax], edges)[0]
        norm += len(x) ** 2 / L ** 3
    lmp.close()
    shell = 4.0 / 3.0 * np.pi * (edges[1:] ** 3 - edges[:-1] ** 3)
    r = 0.5 * (edges[1:] + edges[:-1])
    return np.concatenate([[0.0], r]), np.concatenate([[0.0], counts / (norm * shell)])


def boundary_force_table(h, r, g, P):
    """F_w(h) = pi n int_h^rc g(r) F_C(r) (r^2 - h^2) dr (trapezoidal rule), F_C = a (1 - r/rc)."""
    fc = np.where(r < P.rc, P.a * (1.0 - r / P.rc), 0.0)
    out = np.zeros(len(h))
    for k, hk in enumerate(h[:-1]):          # 201 table points, once per run
        rr = np.concatenate([[hk], r[r > hk]])
        out[k] = np.pi * P.rho * np.trapezoid(np.interp(rr, r, g) * np.interp(rr, r, fc) * (rr * rr - hk * hk), rr)
    return out                               # F_w(rc) = 0


class Boundaries:
    """The bottom frozen wall's surface y_lo (bounce-back) and the truncation line y_hi (specular,
    F_w(h)), with the adaptive slab force next to each (fitted during the equilibration)."""

    def __init__(self, P, y_lo, y_hi, table_h, table_f, area):
        self.P, self.y_lo, self.y_hi, self.area = P, float(y_lo), float(y_hi), float(area)
        self.h, self.fw = table_h, table_f
        self.nb = P.wall_force_bins
        self.force = np.zeros((2, self.nb))          # [bottom, top] x slabs, along +y / -y
        self.potential = np.zeros((2, self.nb))
        self.counts = np.zeros((2, self.nb + 1))     # slab counts of each side, [0, nb] the bulk
        self.iterations = 0
        self.crossed = 0

    def slabs(self, y):
        """(bottom slab index or -1, top slab index or -1) of each fluid row."""
        w, nb = self.P.rc, self.nb
        d0, d1 = y - self.y_lo, self.y_hi - y
        bot = np.where((d0 >= 0) & (d0 < w), np.minimum((d0 / w * nb).astype(int), nb - 1), -1)
        top = np.where((d1 > 0) & (d1 <= w) & (bot < 0), np.minimum((d1 / w * nb).astype(int), nb - 1), -1)
        return bot, top

    def forces(self, y, fy):
        """fy += the adaptive slab forces and the line's F_w(h) (fluid rows)."""
        bot, top = self.slabs(y)
        fy += np.where(bot >= 0, self.force[0, bot], 0.0) - np.where(top >= 0, self.force[1, top], 0.0)
        hh = self.y_hi - y
        near = hh < self.P.rc
        fy[near] -= np.interp(hh[near], self.h, self.fw)

    def reflect(self, x, v):
        """Bounce-back below y_lo (v -> -v: the wall is at rest), specular above y_hi (fluid rows)."""
        y = x[:, 1]
        low = y < self.y_lo
        x[low, 1] = 2.0 * self.y_lo - y[low]
        v[low] = -v[low]
        high = x[:, 1] >= self.y_hi
        x[high, 1] = np.minimum(2.0 * self.y_hi - x[high, 1], np.nextafter(self.y_hi, -np.inf))
        v[high, 1] = -np.abs(v[high, 1])
        self.crossed += int(high.sum())
        return x, v

    def sample(self, y):
        """Slab counts (a slab within rc of a side, else the bulk), summed over the steps."""
        w, nb = self.P.rc, self.nb
        d0, d1 = y - self.y_lo, self.y_hi - y
        side = np.where(d0 < w, 0, np.where(d1 < w, 1, -1))
        k = np.where(side == 0, d0, d1) / w * nb
        k = np.clip(k.astype(int), 0, nb - 1)
        np.add.at(self.counts, (side[side >= 0], k[side >= 0]), 1.0)
        self.counts[0, nb] += float((side < 0).sum())

    def densities(self, counts):
        """rho_slab / rho_bulk - 1 per side and slab."""
        slab = self.area * self.P.rc / self.nb
        rho_bulk = counts[0, self.nb] / (self.area * (self.y_hi - self.y_lo - 2.0 * self.P.rc))
        return counts[:, : self.nb] / slab / rho_bulk - 1.0

    def adapt(self, counts):
        """One iteration of the adaptive force (the ideal-gas response of each slab to its density,
        smoothed; gain 2, decaying as 16 / k after 8 iterations): the rule of couplet's walls."""
        alpha = 2.0 * min(1.0, 8.0 / max(self.iterations, 1))
        lnr = np.log(np.maximum(self.densities(counts) + 1.0, 0.05))
        padded = np.concatenate([lnr[:, :1], lnr, lnr[:, -1:]], axis=1)
        smooth = 0.25 * padded[:, :-2] + 0.5 * padded[:, 1:-1] + 0.25 * padded[:, 2:]
        self.potential += self.P.kT * (alpha * smooth + 0.4 * alpha * (lnr - smooth))
        nxt = np.concatenate([self.potential[:, 1:], np.zeros((2, 1))], axis=1)
        self.force[:] = (self.potential - nxt) / (self.P.rc / self.nb)
        self.iterations += 1
        self.counts[:] = 0.0


class Layer:
    """The constraint layer [y1 - layer, y1): per sub-layer forces on x and z towards the target V."""

    def __init__(self, P, y1, allreduce):
        self.P, self.y0, self.y1, self.allreduce = P, float(y1) - P.layer, float(y1), allreduce
        self.u = np.zeros(2)                 # the target at the layer's lower and upper edges
        self.frac = (np.arange(P.sublayers) + 0.5) / P.sublayers

    def forces(self, y, v, f):
        """f[:, (x, z)] += the constraint force (rows: the fluid; v at the force time, f the pair forces)."""
        P = self.P
        k = np.floor((y - self.y0) / P.layer * P.sublayers).astype(int)
        inside = (y >= self.y0) & (y < self.y1)
        k = np.minimum(k[inside], P.sublayers - 1)
        n = P.sublayers
        sums = np.concatenate([np.bincount(k, minlength=n)] + [np.bincount(k, w[inside, d], minlength=n)
                                                               for w in (v, f) for d in (0, 2)])
        s = self.allreduce(sums).reshape(5, n)
        count = np.maximum(s[0], 1.0)
        target = self.u[0] + (self.u[1] - self.u[0]) * self.frac
        dv = np.stack([target - s[1] / count, -s[2] / count])            # (x, z) at each sub-layer
        if P.constraint == "relaxation":
            df = P.eps / P.dt * dv                                        # mass 1
        else:
            df = dv / P.dt - np.stack([s[3], s[4]]) / count
        df *= s[0] > 0
        rows = np.flatnonzero(inside)
        f[rows, 0] += df[0, k]
        f[rows, 2] += df[1, k]


class Hybrid:
    """LAMMPS's state stepped by the fix external callback: the velocity-Verlet step around
    LAMMPS's pair forces, with the boundaries, the constraint and the sampling."""

    def __init__(self, lmp, P, bounds, layer, n_total):
        self.lmp, self.P, self.bounds, self.layer = lmp, P, bounds, layer
        self.n_total = n_total
        self.step = 0                 # completed steps
        self.open = False             # a step is drifted and waits for its forces
        self.targets = (np.zeros(2), np.zeros(2), 0)   # (u at t_k, rate, first step of the interval)
        self.on_step = []             # callables(step, x, v) after each completed step (fluid rows)
        self.error = None
        self.callback_s = 0.0         # time in the callback: the program's numpy work per step

    def callback(self, caller, ntimestep, nlocal, tag, x, fext):
        if self.error is not None:
            return
        t0 = time.perf_counter()
        try:
            self._advance(nlocal, x)
        except Exception as exc:      # ctypes would print and drop it: keep it, end the run, re-raise after
            self.error = exc
            self.lmp.force_timeout()
        self.callback_s += time.perf_counter() - t0

    def _advance(self, nlocal, x):
        lmp, P = self.lmp, self.P
        v = lmp.numpy.extract_atom("v")[:nlocal]
        fluid = lmp.numpy.extract_atom("type")[:nlocal] == FLUID
        xf, vf = x[fluid], v[fluid]
        f = lmp.numpy.extract_atom("f")[:nlocal][fluid]
        self.bounds.forces(xf[:, 1], f[:, 1])
        if self.open or self.step > 0:       # the initial forces come before the constraint acts
            u0, rate, first = self.targets
            self.layer.u = u0 + rate * (self.step + 1 - first) * P.dt if P.target_time == "linear" else u0
            self.layer.forces(xf[:, 1], vf, f)
        half = 0.5 * P.dt
        if self.open:                          # the second half kick ends the step
            vf += half * f
            self.step += 1
            self.open = False
            for hook in self.on_step:
                hook(self.step, xf, vf)
        if self.step < self.n_total:           # the next step: kick, drift, reflect
            vf += half * f
            xf += P.dt * vf
            xf, vf = self.bounds.reflect(xf, vf)
            self.open = True
        x[fluid] = xf
        v[fluid] = vf

    def advance(self, steps: int):
        """Complete `steps` more steps (one LAMMPS run command)."""
        want = self.step + steps
        self.lmp.command(f"run {steps - 1 if self.open else steps} post no")
        if self.error is not None:
            raise self.error
        if self.step != want:
            raise RuntimeError(f"LAMMPS stepped to {self.step}, expected {want}")


def run(ctx):
    lammps = import_lammps()
    P, job = ctx.params, ctx.run
    comm = ctx.comm
    t0 = time.perf_counter()
    n_t = round(job.dt_comm / P.dt)
    if n_t < BLOCKS or abs(n_t * P.dt - job.dt_comm) > 1e-9 * job.dt_comm:
        raise ValueError(f"run.dt_comm = {job.dt_comm:g} must be a whole number (>= {BLOCKS}) of steps dt = {P.dt:g}")
    if P.constraint == "relaxation" and 1.0 / P.eps > n_t:
        raise ValueError(f"eps = {P.eps:g}: the relaxation time dt / eps is longer than run.dt_comm")
    windows = round(job.t_end / job.dt_comm)
    n_eq = int(round(P.t_equil / P.dt))

    def allreduce(a):
        a = np.asarray(a, float)
        return a if comm.size == 1 else comm.allreduce(a)

    r, g = measured_rdf(lammps, comm, P, job.seed)
    h = np.linspace(0.0, P.rc, 201)
    box = np.asarray(P.box, float)
    y_lo, y_hi = P.wall_thickness, box[1]
    area = box[0] * box[2]
    bounds = Boundaries(P, y_lo, y_hi, h, boundary_force_table(h, r, g, P), area)
    layer = Layer(P, y_hi, allreduce)
    lmp = start_lammps(lammps, comm, P, box, False, job.seed)
    rng = np.random.default_rng([job.seed, 0xD0D])
    n = int(round(P.rho * area * (y_hi - y_lo)))
    x = rng.random((n, 3)) * [box[0], y_hi - y_lo, box[2]] + [0.0, y_lo, 0.0]
    v = rng.normal(0.0, math.sqrt(P.kT), (n, 3))
    nw = int(round(P.rho * area * y_lo))
    xw = rng.random((nw, 3)) * [box[0], y_lo, box[2]]
    add_atoms(lmp, np.concatenate([x, xw]), np.concatenate([v - v.mean(axis=0), np.zeros((nw, 3))]),
              np.r_[np.full(n, FLUID), np.full(nw, FROZEN)], comm)
    lmp.command("fix couple all external pf/callback 1 1")
    hy = Hybrid(lmp, P, bounds, layer, n_eq + windows * n_t)
    lmp.set_fix_external_callback("couple", hy.callback)

    # the coupled time's geometry: cells of the pushed means, the layer's edges (case coordinates)
    link = ctx.unifaces["hybrid"]
    ucfg = ctx.fields("hybrid")["u_continuum"]
    nb = max(1, int(round((y_hi - y_lo) / P.bin)))
    width = (y_hi - y_lo) / nb
    centres = (np.arange(nb) + 0.5) * width
    edges = np.array([[y_hi - y_lo - P.layer], [y_hi - y_lo]])
    sums = []

    def cells(step, xf, vf):
        """This step's cell sums [count, sum v_x] (own fluid atoms)."""
        if not np.isfinite(vf).all():
            raise FloatingPointError(f"lammps: non-finite velocities at step {step} (dt = {P.dt:g} too long?)")
        k = np.floor((xf[:, 1] - y_lo) / width).astype(int)
        ok = (k >= 0) & (k < nb)
        sums.append(np.stack([np.bincount(k[ok], minlength=nb), np.bincount(k[ok], vf[ok, 0], minlength=nb)]))

    # the equilibration at rest: the adaptive force iterates (windows of 150 steps, then 1.3x longer)
    schedule = {"next": 150, "window": 150.0}

    def adapt(step, xf, vf):
        bounds.sample(xf[:, 1])
        if step == schedule["next"] and step <= n_eq:
            if bounds.iterations >= 8:
                schedule["window"] *= 1.3
            schedule["next"] = step + int(schedule["window"])
            bounds.adapt(allreduce(bounds.counts))
        if step == n_eq:
            cells(step, xf, vf)            # the snapshot pushed at t = 0
    hy.on_step = [adapt]
    if n_eq:
        hy.advance(n_eq)
    else:
        xf = lmp.numpy.extract_atom("x")[: lmp.extract_global("nlocal")]
        fl = lmp.numpy.extract_atom("type")[: len(xf)] == FLUID
        cells(0, xf[fl], lmp.numpy.extract_atom("v")[: len(xf)][fl])
    bounds.counts[:] = 0.0

    def sample(step, xf, vf):
        cells(step, xf, vf)
        bounds.sample(xf[:, 1])

    history, coupling_s = [], 0.0

    def push(t):
        s = allreduce(np.array(sums))
        sums.clear()
        count = s[:, 0].sum(axis=0)
        mean = s[:, 1].sum(axis=0) / np.maximum(count, 1.0)
        per_step = s[:, 1] / np.maximum(s[:, 0], 1.0)
        if len(per_step) < 2:
            sem = np.full(nb, -1.0)           # the t = 0 snapshot: no error estimate
        else:
            m = len(per_step) // BLOCKS
            blocks = per_step[: m * BLOCKS].reshape(BLOCKS, m, nb).mean(axis=1)
            sem = blocks.std(axis=0, ddof=1) / math.sqrt(BLOCKS)
        if comm.rank == 0:
            link.push("u_particle", centres[:, None], np.stack([mean, sem, count], axis=1))
        link.commit(t)
        history.append((t, mean, sem))

    last = None

    def fetch(t):
        nonlocal last
        u = np.asarray(link.fetch("u_continuum", edges, t, ucfg.spatial, ucfg.temporal), float)
        u = u[:, 0] if u.ndim == 2 else u
        rate = np.zeros(2) if last is None else (u - last[1]) / (t - last[0])
        last = (t, u)
        hy.targets = (u, rate, hy.step)

    push(0.0)
    n_before = lmp.get_natoms()
    hy.on_step = [sample]
    setup_s = time.perf_counter() - t0
    hy.callback_s = 0.0
    ctx.started()
    t_loop = time.perf_counter()
    for k in range(windows):
        tc = time.perf_counter()
        fetch(k * job.dt_comm)
        coupling_s += time.perf_counter() - tc
        hy.advance(n_t)
        tc = time.perf_counter()
        push((k + 1) * job.dt_comm)
        coupling_s += time.perf_counter() - tc
        ctx.progress((k + 1) * job.dt_comm, (k + 1) * n_t)
    loop_s = time.perf_counter() - t_loop
    n_after = lmp.get_natoms()
    counts = allreduce(bounds.counts)
    crossed = allreduce([bounds.crossed])[0]
    lmp.close()
    if comm.rank != 0:
        return {}
    out = Path(ctx.out)
    times = np.array([t for t, _, _ in history])
    np.savez(out / "history.npz", t=times, y=centres, u=np.array([m for _, m, _ in history]),
             sem=np.array([s for _, _, s in history]))
    steps = windows * n_t
    return {"density_flatness": float(np.max(np.abs(bounds.densities(counts)[1]))),
            "mass_mismatch": float(n_before - n_after), "n_particles": float(n_after),
            "truncation_crossings": float(crossed), "wall_force_iterations": float(bounds.iterations),
            "setup_s": setup_s, "loop_s": loop_s, "coupling_s": coupling_s, "coupling_share": coupling_s / loop_s,
            "callback_share": hy.callback_s / loop_s,       # the numpy step, boundaries and constraint
            "particle_steps_per_s": steps * n_after / loop_s}


if __name__ == "__main__":
    main(run, Params)
