"""Set up one SPH sub-domain from the case's [problem] and the domain's params: lattice, walls,
initial velocities, engine box, time step, and for a coupled sub-domain its constraint and mass
ledger (hybrid.py), handed to the system when it is made."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .config import Params, Problem, auto_dt, dt_limits
from .geometry import Region, cylinder_mask, fit_spacing, lattice, plane_wall
from .system import Fluid, SphSystem, WallGroup


@dataclass
class Setup:
    system: SphSystem
    region: Region
    spacing: tuple
    rc: float
    mass: float
    dt: float
    n_fluid: int          # fluid particles at t = 0 (all ranks)
    n_total: int          # fluid + wall particles at t = 0 (all ranks): the next free id
    walls: list           # WallGroup per group (group index = type - 1)
    wall_names: list      # "bottom", "top", "cylinder"
    constraint: object = None   # hybrid.LayerConstraint of a coupled sub-domain (None: single)
    ebc: object = None          # truncated.EbcBuffer of a truncated domain (params.ebc_width > 0)


def _spacings(problem: Problem, params: Params, walls_lo, walls_hi, region_lo, region_hi):
    dim = problem.dim
    sp = list(params.spacings(dim))
    for a in range(dim):
        if problem.periodic[a] and np.isclose(region_hi[a] - region_lo[a], problem.box[a]):
            sp[a] = fit_spacing(problem.box[a], sp[a])
        elif walls_lo[a] and walls_hi[a]:
            sp[a] = fit_spacing(region_hi[a] - region_lo[a], sp[a])
    if params.cell_area is not None:
        sp[-1] = params.cell_area / float(np.prod(sp[:-1]))
    return tuple(sp)


def build(problem: Problem, params: Params, comm=None, seed: int = 1, timeout: float = 120.0,
          dt: float | None = None, links=None, where: str = "", spatial: dict | None = None) -> Setup:
    """links (hybrid.LayerConstraint's): the interfaces of a coupled sub-domain; a region that ends
    inside the problem box gets its constraint from them. spatial: the measured correlations of a
    periodic run (zones.read_h5), for a kriged equilibrium buffer."""
    dim = problem.dim
    box = np.asarray(problem.box, float)
    periodic = np.asarray(problem.periodic, bool)
    lo = np.array([r[0] for r in params.region], float) if params.region else np.zeros(dim)
    hi = np.array([r[1] for r in params.region], float) if params.region else box.copy()
    if len(lo) != dim or (params.hole is not None and len(params.hole) != dim):
        raise ValueError(f"region/hole: need {dim} [lo, hi] pairs")
    if np.any(lo < -1e-12) or np.any(hi > box + 1e-12):
        raise ValueError(f"region: {np.c_[lo, hi].tolist()} must lie inside the problem box [0, {box.tolist()}]")
    tol = 1e-9 * float(box.max())
    has_walls = problem.kind in ("couette", "poiseuille", "cylinder")
    walls_lo = [has_walls and a == 1 and lo[a] <= tol for a in range(dim)]
    walls_hi = [has_walls and a == 1 and hi[a] >= box[a] - tol for a in range(dim)]
    sp = _spacings(problem, params, walls_lo, walls_hi, lo, hi)
    rc = params.default_rc_factor * max(sp) * (1.0 - 1e-12)   # so that a box of exactly 2 rc passes
    mass = problem.rho0 * float(np.prod(sp))
    hole = None if params.hole is None else ([h[0] for h in params.hole], [h[1] for h in params.hole])
    region = Region(lo, hi, np.zeros(dim), box, periodic, hole, params.buffer or rc)
    layers = params.wall_layers or int(math.ceil(2.0 * rc / sp[1] - 1e-9))

    # ---- fluid lattice, anchored at a wall where there is one so the first row sits at spacing/2
    anchor_lo = lo.copy()
    n_cells = np.zeros(dim, int)
    for a in range(dim):
        n_cells[a] = int(math.ceil((hi[a] - lo[a]) / sp[a] - 1e-9))
        if walls_hi[a] and not walls_lo[a]:
            anchor_lo[a] = hi[a] - n_cells[a] * sp[a]
    x = lattice(anchor_lo, anchor_lo + n_cells * np.asarray(sp), sp)
    x = x[np.all(x >= lo - 1e-12, axis=1) & np.all(x < hi + 1e-12, axis=1)]
    if region.coupled:      # no particle on a truncation line (it would leave at the first step)
        x = x[region.phi(x) > 1e-6 * min(sp)]

    # ---- walls
    walls, names, wall_x = [], [], []
    for a in range(dim):
        for side, present in ((+1, walls_lo[a]), (-1, walls_hi[a])):
            if not present:
                continue
            pos = 0.0 if side > 0 else box[a]
            vel = (problem.U, 0.0, 0.0) if (problem.kind == "couette" and side < 0) else (0.0, 0.0, 0.0)
            wlo = anchor_lo.copy()
            whi = anchor_lo + n_cells * np.asarray(sp)
            walls.append(WallGroup("plane", (a, pos, side), vel))
            names.append("bottom" if side > 0 else "top")
            wall_x.append(plane_wall(a, pos, side, layers, sp, wlo, whi))
    if problem.kind == "cylinder":
        cx, cy, radius = problem.cylinder
        inside_region = np.all([lo[0] <= cx - radius, cx + radius <= hi[0], lo[1] <= cy - radius,
                                cy + radius <= hi[1]])
        solid = np.hypot(x[:, 0] - cx, x[:, 1] - cy) < radius
        ring = cylinder_mask(x, (cx, cy), radius, 2.0 * rc)
        if inside_region and ring.any():
            walls.append(WallGroup("cylinder", (cx, cy, radius)))
            names.append("cylinder")
            wall_x.append(x[ring])
        x = x[~solid]

    # ---- initial velocities
    v = np.zeros_like(x)
    if problem.v0 is not None and problem.kind in ("perturbation", "periodic"):
        v += np.asarray(problem.v0, float)
    if problem.kind == "perturbation":
        k = 2.0 * np.pi * problem.wavenumber / box[1]
        comp = 0 if problem.perturbation == "transverse" else 1
        v[:, comp] = problem.amplitude * np.sin(k * x[:, 1])

    n_fluid = len(x)
    types = [np.zeros(n_fluid, np.int32)]
    vel = [v]
    for g, (w, xw) in enumerate(zip(walls, wall_x)):
        types.append(np.full(len(xw), g + 1, np.int32))
        vel.append(np.tile(np.asarray(w.velocity[:dim], float), (len(xw), 1)))
    x_all = np.concatenate([x] + wall_x) if wall_x else x
    v_all = np.concatenate(vel)
    t_all = np.concatenate(types)

    # ---- engine box: periodic axes exactly; otherwise the particles plus a margin of rc
    e_lo, e_hi = np.zeros(dim), box.copy()
    for a in range(dim):
        if not periodic[a]:
            e_lo[a] = min(x_all[:, a].min(), lo[a]) - rc
            e_hi[a] = max(x_all[:, a].max(), hi[a]) + rc
    fluid = Fluid(dim=dim, mass=mass, rho0=problem.rho0, eta=problem.eta, c=problem.c, gamma=problem.gamma,
                  p_back=problem.p_back, kernel=params.kernel, rc=rc, kT=problem.kT,
                  beta_max=problem.beta_max, viscous_form=problem.viscous_form,
                  body_force=tuple(problem.g), walls=walls)
    h = max(sp)
    step = dt or params.dt or auto_dt(h, problem.c, problem.nu, problem.g)
    if params.check_dt:
        for name, limit in dt_limits(h, problem.c, problem.nu, problem.g).items():
            if step > 2.0 * limit * (1 + 1e-9):
                raise ValueError(f"dt = {step:g} is {step / limit:.2g} times the {name} limit {limit:g} at spacing"
                                 f" h = {h:g}: explicit SPH is unstable there (measured: 2x runs, 4x does not);"
                                 " reduce dt, or set check_dt = false to try anyway")
    constraint = None
    if region.coupled and links:
        from .hybrid import LayerConstraint, MassLedger

        ledger = MassLedger(region, sp, mass, problem.rho0, len(x_all))
        constraint = LayerConstraint(region, links, where, ledger, rc, dim, problem.kT, params.pressure_correction,
                                     params.push_band)
    ebc = None
    if params.ebc_width:
        from .truncated import EbcBuffer

        ebc = EbcBuffer.make(problem, params, x_all, np.arange(len(x_all)), rc, mass, seed,
                             getattr(comm, "rank", 0) if comm is not None else 0, spatial)
    system = SphSystem(comm, e_hi - e_lo, periodic, fluid, step, seed, origin=e_lo, timeout=timeout,
                       constraint=constraint or ebc)
    system.add(x_all, v_all, np.arange(len(x_all)), t_all)
    if constraint is not None:
        constraint.ledger.open(system)
    return Setup(system, region, sp, rc, mass, step, n_fluid, len(x_all), walls, names, constraint, ebc)
