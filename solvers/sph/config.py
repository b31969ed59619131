"""Parameters of the SPH solver program (validated at case load; light: no numba here).

`[problem]` (class `Problem`) is shared by every SPH sub-domain of a case (the case loader merges it
into each domain's params): the flow, the box, the fluid. `[domains.NAME.params]` (class `Params`)
is one sub-domain's resolution, time step and region. A sub-domain whose region ends inside the
problem box (or has a hole) is coupled there to the other resolution through the case's interface
(fields state... = velocity and density, or v... and rho...).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

from couplet.solvers.common.params import require, require_above, require_at_least

KERNELS = ("quintic", "wendland_c2", "wendland_c4", "lucy")


@dataclass
class Problem:
    """The flow: geometry, fluid and the analytic reference the run is measured against.

    couette: walls y = 0 (rest) and y = box[1] (moving at U along x from t = 0), periodic in x.
    poiseuille: walls y = 0 and y = box[1] at rest, body force g, periodic in x.
    perturbation: fully periodic box with v_x = A sin(k y) ("transverse") or v_y = A sin(k y)
    ("longitudinal"), k = 2 pi wavenumber / box[1].
    cylinder: a cylinder (centre, radius) in the Poiseuille channel, driven by g.
    periodic: a fully periodic box at rest (thermal fluctuations: temperature check).
    """

    kind: Literal["couette", "poiseuille", "perturbation", "cylinder", "periodic"] = "couette"
    dim: int = 2
    box: tuple[float, ...] = (0.25, 1.0)      # the fluid fills [0, box); walls lie outside
    rho0: float = 1.0                          # reference mass density
    eta: float = 1.0                           # dynamic shear viscosity
    c: float = 10.0                            # artificial sound speed (p0 = rho0 c^2 / gamma)
    gamma: float = 7.0                         # Tait exponent
    p_back: float = 0.0                        # background pressure
    kT: float = 0.0                            # SDPD thermal energy (0: deterministic SPH)
    viscous_form: Literal["espanol", "morris"] = "espanol"   # Espanol-Revenga pair friction, or v_ij only
    beta_max: float = 4.0                      # cap of Morris' wall-velocity extrapolation factor
    U: float = 1.0                             # couette: plate velocity
    g: tuple[float, ...] = (0.0, 0.0)          # body force per unit mass
    times: tuple[float, ...] = ()              # measurement times (default: t_end only)
    perturbation: Literal["transverse", "longitudinal"] = "transverse"
    amplitude: float = 0.01
    v0: tuple[float, ...] | None = None        # perturbation/periodic: a uniform velocity added
    wavenumber: int = 1
    cylinder: tuple[float, float, float] = (0.5, 0.5, 0.1)   # centre x, centre y, radius
    drag_reference: float | None = None        # cylinder: drag of the single high-resolution run

    def __post_init__(self):
        require(self.dim in (2, 3), "dim", f"must be 2 or 3, got {self.dim}")
        require(len(self.box) == self.dim and all(b > 0 for b in self.box), "box",
                f"needs {self.dim} positive lengths, got {list(self.box)}")
        require_above(self, 0, "rho0", "c")
        require_at_least(self, 0, "eta", "kT")
        require_at_least(self, 1, "gamma", "beta_max")
        require(len(self.g) == self.dim, "g", f"needs {self.dim} components, got {list(self.g)}")
        require(all(t > 0 for t in self.times), "times", f"must be > 0, got {list(self.times)}")
        require_at_least(self, 0, "amplitude")
        require_at_least(self, 1, "wavenumber")
        require(self.cylinder[2] > 0, "cylinder", f"radius must be > 0, got {self.cylinder[2]}")
        require(self.kind != "cylinder" or self.dim == 2, "kind", "the cylinder case is 2D")
        require(self.v0 is None or len(self.v0) == self.dim, "v0", f"needs {self.dim} components, got {self.v0}")

    @property
    def periodic(self) -> tuple[bool, ...]:
        if self.kind in ("perturbation", "periodic"):
            return (True,) * self.dim
        return (True, False) + (True,) * (self.dim - 2)

    @property
    def nu(self) -> float:
        return self.eta / self.rho0


@dataclass
class Params:
    """One SPH sub-domain (or the single domain): resolution, time step, region; `problem` is the
    case-wide [problem] table (merged into every SPH domain's params by the case loader)."""

    problem: Problem = field(default_factory=Problem)

    spacing: float | tuple[float, ...] = 0.025  # initial lattice spacing (one value or one per axis)
    cell_area: float | None = None      # fix the area (volume) per particle: the last spacing is adjusted
    kernel: Literal["quintic", "wendland_c2", "wendland_c4", "lucy"] = "quintic"
    rc_factor: float | None = None      # support radius / spacing (default 3 quintic, 2.4 Wendland, 3 Lucy)
    dt: float | None = None             # default: min(0.25 h/c, 0.125 h^2/nu, 0.25 sqrt(h/|g|)), h = rc/3
    region: tuple[tuple[float, float], ...] | None = None   # this sub-domain's box (default: all)
    hole: tuple[tuple[float, float], ...] | None = None     # a box cut out of the region (coupled)
    report: tuple[tuple[float, float], ...] | None = None   # the part measured and combined (default all)
    buffer: float | None = None         # width of the constrained layer Gamma (default rc)
    push_band: float | None = None      # push own particles within this distance of c (default all)
    # the pressure correction at the truncation lines (hybrid.py): "density" = Gamma takes the other
    # domain's density; "normal" = Gamma keeps its own (truncated) density and the normal component
    # of its pressure force on free particles is kept only when it pushes them away from c; "none"
    pressure_correction: Literal["density", "normal", "none"] = "density"
    checkpoint_every: float | None = None   # single resolution: time between checkpoints (OUT/checkpoint.h5)
    restart: str | None = None          # single resolution: continue from this checkpoint file
    wall_layers: int | None = None      # default: enough for 2 rc
    snapshots: int = 1                  # particle snapshots written (the last at t_end)
    profile_bins: int = 40              # velocity profile bins written to fields.h5
    sample_every: int = 10              # perturbation: amplitude sampled every so many steps
    check_dt: bool = True               # refuse dt above twice the usual acoustic / viscous limits
    # Fourier modes for the fluctuation ACFs (modes.py; kind = "periodic", dim = 3, kT > 0), after run.t_equil
    modes_every: int = 0                # steps between samples (0: off)
    modes_k: tuple[tuple[int, int, int], ...] = ((1, 0, 0), (2, 0, 0))   # k = 2 pi (n_x/L_x, n_y/L_y, n_z/L_z)
    modes_max_lag: float = 30.0         # longest lag of the ACFs (time units)
    modes_blocks: int = 10              # blocks of time origins for the errors
    # truncated domain (truncated.py): the slab y in [box_y - ebc_width, box_y) is an equilibrium buffer (0: none)
    ebc_width: float = 0.0
    # the buffer's density: drawn from the fluid's Gaussian, kriged (conditioned on the fluid next to it, with
    # zone_reference's measured density correlation), or the fluid's mean
    ebc_density: Literal["gaussian", "kriging", "mean"] = "gaussian"
    # zone measurements (zones.py; kind = "periodic", dim = 3, kT > 0): zones y in [g, box_y - ebc_width - g)
    zone_every: int = 0                 # steps between samples (0: off); also uses modes_k, _max_lag, _blocks
    zone_gaps: tuple[float, ...] = (0.0,)
    zone_height: float | None = None    # the measured slab y in [0, zone_height) (default box[1] - ebc_width)
    zone_reference: str | None = None   # zones.h5 of a periodic run (path beside the case): the metrics compare

    def __post_init__(self):
        sp = self.spacing if isinstance(self.spacing, tuple) else (self.spacing,)
        require(all(s > 0 for s in sp), "spacing", f"must be > 0, got {self.spacing}")
        require(self.cell_area is None or self.cell_area > 0, "cell_area", f"must be > 0, got {self.cell_area}")
        require(self.rc_factor is None or self.rc_factor >= 1.5, "rc_factor",
                f"must be >= 1.5 (about 1.5 particles per support radius at least), got {self.rc_factor}")
        require(self.dt is None or self.dt > 0, "dt", f"must be > 0, got {self.dt}")
        for key in ("region", "hole", "report"):
            box = getattr(self, key)
            require(box is None or all(len(b) == 2 and b[0] < b[1] for b in box), key,
                    f"expected [[lo, hi], ...] with lo < hi per axis, got {box}")
        require(self.buffer is None or self.buffer > 0, "buffer", f"must be > 0, got {self.buffer}")
        require(self.push_band is None or (math.isfinite(self.push_band) and self.push_band > 0), "push_band",
                f"must be a finite distance > 0 (or absent: push all), got {self.push_band}")
        require(self.wall_layers is None or self.wall_layers >= 1, "wall_layers",
                f"must be >= 1, got {self.wall_layers}")
        require_at_least(self, 0, "snapshots")
        require_at_least(self, 1, "profile_bins", "sample_every")
        require(self.checkpoint_every is None or self.checkpoint_every > 0, "checkpoint_every",
                f"must be > 0, got {self.checkpoint_every}")
        require(self.modes_every >= 0, "modes_every", f"must be >= 0 (0: off), got {self.modes_every}")
        require(all(len(n) == 3 and any(n) and all(float(c).is_integer() for c in n) for n in self.modes_k),
                "modes_k", f"must be non-zero integer triples (n_x, n_y, n_z), got {list(self.modes_k)}")
        require_above(self, 0, "modes_max_lag")
        require_at_least(self, 2, "modes_blocks")
        pr = self.problem
        require(not (self.modes_every and self.restart), "restart",
                "the Fourier modes (modes_every) are not kept in checkpoints: set modes_every = 0 to restart")
        require(not self.modes_every or (pr.kind == "periodic" and pr.dim == 3 and pr.kT > 0 and not self.region),
                "modes_every", "Fourier modes are sampled in a fully periodic 3D SDPD box (problem.kind = 'periodic',"
                f" dim = 3, kT > 0, no region); got kind = {pr.kind!r}, dim = {pr.dim}, kT = {pr.kT:g}")

        thermal_box = pr.kind == "periodic" and pr.dim == 3 and pr.kT > 0 and not self.region
        require(self.ebc_width >= 0 and (not self.ebc_width or thermal_box), "ebc_width",
                "an equilibrium buffer needs a fully periodic 3D SDPD box (problem.kind = 'periodic', dim = 3,"
                f" kT > 0, no region) and a width >= 0; got {self.ebc_width:g}, kind = {pr.kind!r}, dim = {pr.dim},"
                f" kT = {pr.kT:g}")
        if self.ebc_width:
            require(self.ebc_width < pr.box[1], "ebc_width", f"must be below box[1] = {pr.box[1]:g}, got {self.ebc_width:g}")
            require(self.ebc_density != "kriging" or bool(self.zone_reference), "ebc_density",
                    "'kriging' takes its covariance from a periodic run's zones.h5: set zone_reference")
            require(not self.modes_every, "modes_every", "the box's Fourier modes are meaningless with an"
                    " equilibrium buffer (ebc_width > 0): measure the zones (zone_every) instead")
            require(self.restart is None and self.checkpoint_every is None, "restart",
                    "checkpoints do not keep the equilibrium buffer's state: no checkpoint_every or restart with ebc_width")
        require(self.zone_every >= 0 and (not self.zone_every or thermal_box), "zone_every",
                "zones are measured in a fully periodic 3D SDPD box (problem.kind = 'periodic', dim = 3, kT > 0,"
                f" no region), every >= 0 steps; got {self.zone_every}, kind = {pr.kind!r}, dim = {pr.dim},"
                f" kT = {pr.kT:g}")
        gaps = list(self.zone_gaps)
        fluid_y = pr.box[1] - self.ebc_width
        require(self.zone_height is None or 0 < self.zone_height <= fluid_y + 1e-12, "zone_height",
                f"must lie in (0, box[1] - ebc_width = {fluid_y:g}], got {self.zone_height}")
        fluid_y = fluid_y if self.zone_height is None else self.zone_height
        require(len(gaps) >= 1 and all(g >= 0 for g in gaps) and all(b > a for a, b in zip(gaps, gaps[1:]))
                and 2 * gaps[-1] < fluid_y, "zone_gaps", "must be increasing values >= 0 with 2 max(gaps) below the"
                f" measured slab's thickness (zone_height, or box[1] - ebc_width) {fluid_y:g}, got {gaps}")

    def spacings(self, dim: int) -> tuple[float, ...]:
        sp = self.spacing if isinstance(self.spacing, tuple) else (self.spacing,) * dim
        if len(sp) != dim:
            raise ValueError(f"spacing: needs 1 or {dim} values, got {list(sp)}")
        return tuple(float(s) for s in sp)

    @property
    def default_rc_factor(self) -> float:
        if self.rc_factor is not None:
            return self.rc_factor
        return {"quintic": 3.0, "lucy": 3.0}.get(self.kernel, 2.4)


def dt_limits(h: float, c: float, nu: float, g) -> dict:
    """The usual weakly compressible SPH limits: sound, viscosity, body force."""
    limits = {"sound (0.25 h / c)": 0.25 * h / c}
    if nu > 0:
        limits["viscosity (0.125 h^2 / nu)"] = 0.125 * h * h / nu
    gmag = math.sqrt(sum(x * x for x in g))
    if gmag > 0:
        limits["body force (0.25 sqrt(h / |g|))"] = 0.25 * math.sqrt(h / gmag)
    return limits


def auto_dt(h: float, c: float, nu: float, g) -> float:
    return min(dt_limits(h, c, nu, g).values())



def coupled(p: Params) -> bool:
    """Whether the sub-domain has truncation lines (a region face inside the problem box, or a hole):
    the same test as geometry.Region.coupled, on the parameters."""
    if p.hole is not None:
        return True
    if not p.region:
        return False
    box = p.problem.box
    tol = 1e-9 * max(box)
    return any(r[0] > tol or r[1] < b - tol for r, b in zip(p.region, box))


def ports(params: Params) -> list:
    """A coupled sub-domain sends its free particles' velocity and density and receives the other
    resolution's (names say which: state... both, v.../u... velocity, rho... density); a single
    resolution has none."""
    from couplet.solvers.common.ports import Port

    if not coupled(params):
        return []
    d = params.problem.dim
    out = []
    for direction, whose in (("send", "this sub-domain's free particles"), ("receive", "the other resolution's free particles")):
        out += [Port("state*", direction, f"velocity and mass density [v (dim), rho] of {whose}", components=d + 1),
                Port("v*", direction, f"velocity of {whose}", components=d),
                Port("u*", direction, f"velocity of {whose}", components=d),
                Port("rho*", direction, f"mass density of {whose}")]
    return out


def checkpoint_steps(p: Params, dt: float, where: str) -> int:
    """params.checkpoint_every in steps of dt (0: no checkpoints); a ConfigError unless whole. Checked at
    load where dt is given, by the program where dt is the automatic one."""
    from couplet.interface.errors import ConfigError

    if p.checkpoint_every is None:
        return 0
    every = p.checkpoint_every / dt
    if abs(every - round(every)) > 1e-6 * every or round(every) < 1:
        raise ConfigError(f"{where}.params.checkpoint_every = {p.checkpoint_every:g} must be a whole number"
                          f" of steps dt = {dt:g}")
    return int(round(every))


def schedule(p: Params, dt: float, run, file: str, dt_key: str):
    """dt (given or automatic) kept: t_end and run.dt_comm must be whole numbers of steps."""
    from couplet.solvers.common.schedule import Schedule

    return Schedule.make(run.t_end, dt, run.dt_comm, fit="given", where=file, dt_key=dt_key, rtol=1e-6)


def check(case, domain: str) -> None:
    """At load: an interface exactly when the region is coupled, with the velocity (and, for the
    density correction, the density) of the other resolution, run.dt_comm, no checkpoints when
    coupled, and the schedule when dt is given."""
    from couplet.interface.errors import ConfigError

    p, where = case.domains[domain].params, f"{case.file}: domains.{domain}"
    has_interface = bool(case.interfaces_of(domain))
    if coupled(p) and not has_interface:
        raise ConfigError(f"{where}.params.region: the region ends inside the problem box, so this domain"
                          " needs an interface to the other resolution")
    if has_interface and not coupled(p):
        raise ConfigError(f"{where}: has an interface but its region does not end inside the problem box")
    if p.dt is not None:
        schedule(p, p.dt, case.run, case.file, f"domains.{domain}.params.dt")
        checkpoint_steps(p, p.dt, where)
    if not coupled(p):
        return
    if case.run.dt_comm is None:
        raise ConfigError(f"{case.file}: run.dt_comm: a coupled SPH case needs the exchange interval")
    for key in ("checkpoint_every", "restart"):
        if getattr(p, key) is not None:
            raise ConfigError(f"{where}.params.{key}: checkpoints are implemented for a single-resolution SPH"
                              " domain (a coupled one also holds the other program's frames and its insertion"
                              " accounts)")
    received = [f for i in case.interfaces_of(domain).values() for f, cfg in i.fields.items() if cfg.source != domain]
    for iname, iface in case.interfaces_of(domain).items():
        for f, cfg in iface.fields.items():
            if cfg.source != domain and not getattr(cfg.temporal, "lagged", False):
                raise ConfigError(f"{case.file}: interfaces.{iname}.fields.{f}.temporal: an SPH sub-domain fetches"
                                  " the other's data between exchanges, so the temporal sampler must be one of"
                                  " explicit coupling: kind = 'extrapolate' (linear, from the last two exchanges)"
                                  f" or 'hold' (the last one); got {cfg.temporal!r}")
    senders = {kind: [f for f in received if f.startswith(pres)]
               for kind, pres in (("velocity", ("state", "v", "u")), ("density", ("state", "rho")))}
    for kind, fields in senders.items():
        if len(fields) > 1:
            raise ConfigError(f"{where}: two interface fields send this sub-domain its {kind}: {fields}")
    has = {kind: bool(fields) for kind, fields in senders.items()}
    if not has["velocity"]:
        raise ConfigError(f"{where}: a coupled SPH sub-domain needs the velocity of the other sub-domain"
                          " (an interface field named state... or v... with from = the other domain)")
    if p.pressure_correction == "density" and not has["density"]:
        raise ConfigError(f"{where}.params.pressure_correction = 'density' needs the other sub-domain's density"
                          " (an interface field named state... or rho... from the other domain); or set"
                          " pressure_correction = 'normal' or 'none'")
    if p.pressure_correction == "normal" and (p.problem.dim != 2 or p.problem.kT > 0):
        raise ConfigError(f"{where}.params.pressure_correction = 'normal' is implemented for deterministic"
                          " 2D SPH (problem.kT = 0)")
