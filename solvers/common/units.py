"""Units matched once in the case file: each domain's unit scales relative to the case's units.

A case may give a domain its own units, `[domains.D.units]`: how long one of its length units, time
units and mass units are in case units (`length`, `time` or `velocity`, `mass`), where its origin
lies in case coordinates (`origin`), and, for a program with no viscosity among its inputs (a particle
fluid), its measured kinematic viscosity `nu` in its own units. The program then runs entirely in its
own units (MD in sigma, DPD in r_c, the continuum in the case's): the run table it sees
(`t_end`, `dt_comm`, `t_equil`) is converted to its time unit, and every interface field it sends or
receives is converted at the interface by the quantity its port declares (velocity, stress, ...):

    case value = own value * mass^a length^b time^c          (QUANTITIES: a, b, c per quantity)
    case point = origin + length * own point                  (interface points)
    case stamp = time * own time                              (commits, fetches, spans)

So the interface tables (sampler radii, temporal windows) and the case's [run] are in case units.
A solver supports units only by saying so (`SUPPORTS_UNITS = True` in its config module) and by
declaring a quantity on every port; any other program given a mapping is refused at load
(`check_units`). `[reference]` (solvers/common/reference.py: length, velocity, in case units) gives
the Reynolds number that `couplet check` prints per domain.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from couplet.interface.errors import ConfigError

from .params import Where, parse, require

# quantity -> exponents of (mass, length, time)
QUANTITIES = {
    "count": (0, 0, 0), "dimensionless": (0, 0, 0),
    "length": (0, 1, 0), "time": (0, 0, 1), "mass": (1, 0, 0),
    "velocity": (0, 1, -1), "acceleration": (0, 1, -2), "force": (1, 1, -2), "energy": (1, 2, -2),
    "stress": (1, -1, -2),              # force per area (3D), e.g. the shear stress eta du/dy
    "mass_density": (1, -3, 0), "number_density": (0, -3, 0),
    "kinematic_viscosity": (0, 2, -1), "dynamic_viscosity": (1, -1, -1),
}


def check_quantity(quantity, components: int, what: str) -> tuple[str, ...]:
    """A port's quantity as one name per component (a single name covers every component; a port that
    takes fields of different widths, such as a target that is a continuum's u or a peer's
    [mean, sem, samples], names the widest one's: a narrower field takes the first)."""
    names = (quantity,) * components if isinstance(quantity, str) else tuple(quantity)
    if len(names) < components:
        raise ValueError(f"{what}: {len(names)} quantities for {components} components")
    for q in names:
        if q not in QUANTITIES:
            raise ValueError(f"{what}: unknown quantity {q!r}; expected one of {sorted(QUANTITIES)}")
    return names


@dataclass
class Units:
    """One domain's units in case units (the [domains.D.units] table); the default is the identity."""

    length: float = 1.0                 # one own length unit, in case lengths
    time: float | None = None           # one own time unit, in case times (or give velocity)
    velocity: float | None = None       # one own velocity unit, in case velocities: time = length / velocity
    mass: float = 1.0
    origin: list[float] = ()            # where the domain's own origin lies, in case coordinates
    nu: float | None = None             # the domain's kinematic viscosity in its own units (a measured value)

    def __post_init__(self):
        require(self.length > 0, "length", f"must be > 0, got {self.length}")
        require(self.mass > 0, "mass", f"must be > 0, got {self.mass}")
        require(self.time is None or self.time > 0, "time", f"must be > 0, got {self.time}")
        require(self.velocity is None or self.velocity > 0, "velocity", f"must be > 0, got {self.velocity}")
        require(self.nu is None or self.nu > 0, "nu", f"must be > 0, got {self.nu}")
        if self.time is not None and self.velocity is not None:
            require(math.isclose(self.velocity, self.length / self.time, rel_tol=1e-12), "velocity",
                    f"give time or velocity, not both (velocity = length / time = {self.length / self.time:g},"
                    f" got {self.velocity})")
        if self.time is None:
            self.time = 1.0 if self.velocity is None else self.length / self.velocity
        if self.velocity is None:
            self.velocity = self.length / self.time
        self.origin = tuple(float(x) for x in self.origin)

    @property
    def identity(self) -> bool:
        return self.length == 1.0 and self.time == 1.0 and self.mass == 1.0 and not any(self.origin)

    def factor(self, quantity: str) -> float:
        """Case value of one own unit of `quantity`."""
        a, b, c = QUANTITIES[quantity]
        return self.mass ** a * self.length ** b * self.time ** c

    def factors(self, quantities: tuple[str, ...]) -> np.ndarray:
        return np.array([self.factor(q) for q in quantities])

    def run(self, run):
        """The [run] table in this domain's own time unit."""
        t = self.time
        return dataclasses.replace(run, t_end=run.t_end / t, t_equil=run.t_equil / t,
                                   dt_comm=None if run.dt_comm is None else run.dt_comm / t)

    def points_to_case(self, points, dim: int) -> np.ndarray:
        return self._origin(dim) + self.length * np.asarray(points, dtype=float)

    def points_to_own(self, points, dim: int) -> np.ndarray:
        return (np.asarray(points, dtype=float) - self._origin(dim)) / self.length

    def _origin(self, dim: int) -> np.ndarray:
        o = np.zeros(dim)
        o[: len(self.origin)] = self.origin
        return o


def parse_units(table, where: Where) -> Units:
    if table is None:
        return Units()
    return parse(Units, table, where)


def check_units(case, configs: dict) -> None:
    """At load: a domain given units of its own runs a solver that supports them (SUPPORTS_UNITS in its
    config module), declares a quantity on every port, has an origin no longer than its interfaces'
    dimension, and a `nu` that agrees with its solver's own viscosity where it has one."""
    from .ports import domain_ports

    for name, dom in case.domains.items():
        u = dom.units
        where = f"{case.file}: domains.{name}.units"
        config = configs[name]
        own_nu = fluid_properties(config, dom.params).get("nu")
        if u.nu is not None and own_nu is not None and not math.isclose(u.nu, own_nu, rel_tol=1e-9):
            raise ConfigError(f"{where}.nu = {u.nu:g}: the solver's own viscosity is {own_nu:g} (its params);"
                              " give one")
        if u.identity:
            continue
        if config is None or not getattr(config, "SUPPORTS_UNITS", False):
            raise ConfigError(f"{where}: solver {dom.solver!r} does not support units of its own (it would run"
                              " in case units regardless): remove the table's length/time/velocity/mass/origin"
                              " or use a solver whose config says SUPPORTS_UNITS")
        for p in domain_ports(config, dom.params) or []:
            if p.quantity is None:
                raise ConfigError(f"{where}: port {p.name!r} of solver {dom.solver!r} declares no quantity, so"
                                  " its values cannot be converted to case units: this domain cannot have units"
                                  " of its own")
        for iname, iface in case.interfaces.items():
            if name in iface.domains and len(u.origin) > iface.dim:
                raise ConfigError(f"{where}.origin: {len(u.origin)} coordinates, but interface {iname!r} has"
                                  f" dim = {iface.dim}")


def fluid_properties(config, params) -> dict:
    """{'nu': kinematic viscosity, 'rho': mass density} in the solver's own units, where its params give them."""
    if config is None or not hasattr(config, "fluid_properties"):
        return {}
    return {k: v for k, v in config.fluid_properties(params).items() if v is not None}


def describe_units(case, configs: dict) -> list[str]:
    """Lines for `couplet check`: each domain's units in case units, and its viscosity, density and
    Re = velocity length / nu (the case's [reference] scales) in case units."""
    ref = case.reference
    lines = []
    if ref.length is not None and ref.velocity is not None:
        lines.append(f"reference: length {ref.length:g}, velocity {ref.velocity:g} (case units): Re = velocity"
                     " length / nu")
    for name, dom in case.domains.items():
        u = dom.units
        scale = ("case units" if u.identity else
                 f"1 length = {u.length:.6g}, 1 time = {u.time:.6g}, 1 velocity = {u.velocity:.6g},"
                 f" 1 mass = {u.mass:.6g} case units" + (f", origin {list(u.origin)}" if any(u.origin) else ""))
        props = fluid_properties(configs[name], dom.params)
        if not props and u == Units():
            continue                      # not a fluid, no units: nothing to say
        nu = props.get("nu", u.nu)
        parts = [f"units {name}: {scale}"]
        if nu is not None:
            nu_case = nu * u.factor("kinematic_viscosity")
            src = "params" if "nu" in props else "units.nu"
            parts.append(f"nu = {nu:.6g} own ({src}) = {nu_case:.6g} case")
            if ref.length is not None and ref.velocity is not None:
                parts.append(f"Re = {ref.velocity * ref.length / nu_case:.6g}")
        else:
            parts.append("nu unknown (give units.nu, measured)")
        if "rho" in props:
            parts.append(f"rho = {props['rho']:.6g} own = {props['rho'] * u.factor('mass_density'):.6g} case")
        lines.append("; ".join(parts))
    return lines


class ScaledUniface:
    """A uniface seen in a domain's own units: points, values (by each field's quantities) and time
    stamps are converted to case units on the way out and back on the way in.

    `quantities`: field name -> one quantity name per component (from the domain's ports). A field
    with no entry, or a method this class does not convert, is an error, never passed unconverted."""

    def __init__(self, uniface, units: Units, quantities: dict[str, tuple[str, ...]]):
        self._u, self._units, self._q = uniface, units, quantities
        self.dim = uniface.dim
        self.name = getattr(uniface, "name", "")

    def _f(self, name: str) -> np.ndarray:
        if name not in self._q:
            raise ConfigError(f"interface {self.name!r}: field {name!r} has no declared quantity; it cannot be"
                              " converted to case units")
        return self._units.factors(self._q[name])

    def _t(self, t: float) -> float:
        return float(t) * self._units.time

    def _columns(self, name, values) -> np.ndarray:
        """The factors of the value columns: a field with fewer columns than its port's quantities takes
        the first ones (a target port that takes a peer's [mean, sem, samples] or a continuum's u)."""
        f = self._f(name)
        k = values.shape[1] if np.ndim(values) == 2 else 1
        if k > len(f):
            raise ConfigError(f"interface {self.name!r}: field {name!r} has {k} components, its port declares"
                              f" {len(f)} quantities")
        return f[:k] if np.ndim(values) == 2 else f[0]

    def _values_out(self, name, values):
        v = np.asarray(values, dtype=float)
        return v * self._columns(name, v)

    def _values_in(self, name, values):
        return values / self._columns(name, values)

    def push(self, name: str, points, values) -> None:
        pts = np.asarray(points, dtype=float)
        if pts.ndim == 1 and pts.size == self.dim:
            pts = pts.reshape(1, self.dim)
        self._u.push(name, self._units.points_to_case(pts, self.dim), self._values_out(name, values))

    def commit(self, t: float, iteration: int = 0) -> None:
        self._u.commit(self._t(t), iteration)

    def forecast(self, t: float) -> None:
        self._u.forecast(self._t(t))

    def fetch(self, name: str, points, t: float, spatial, temporal, iteration: int = 0):
        pts = np.asarray(points, dtype=float)
        if pts.ndim == 1 and pts.size == self.dim:
            pts = pts.reshape(1, self.dim)
        out = self._u.fetch(name, self._units.points_to_case(pts, self.dim), self._t(t), spatial, temporal,
                            iteration)
        return self._values_in(name, out)

    def fetch_points(self, name: str, t: float, temporal=None, iteration: int = 0):
        return self._units.points_to_own(self._u.fetch_points(name, self._t(t), temporal, iteration), self.dim)

    def fetch_values(self, name: str, t: float, temporal=None, iteration: int = 0):
        return self._values_in(name, self._u.fetch_values(name, self._t(t), temporal, iteration))

    def next_commit(self, t: float, iteration: int = 0):
        tc, k = self._u.next_commit(self._t(t), iteration)
        return tc / self._units.time, k

    def barrier(self, t: float) -> None:
        self._u.barrier(self._t(t))

    def forget(self, t: float, keep_latest: bool = False) -> None:
        self._u.forget(self._t(t), keep_latest)

    def set_memory(self, n) -> None:
        self._u.set_memory(n)

    def set_periodic(self, lo, hi, periodic) -> None:
        self._u.set_periodic(self._units.points_to_case(lo, self.dim), self._units.points_to_case(hi, self.dim),
                             periodic)

    def _box(self, box):
        from couplet.interface.geometry import Box

        box = box if isinstance(box, Box) else Box(*box)
        return Box(tuple(self._units.points_to_case(box.lo, self.dim)), tuple(self._units.points_to_case(box.hi, self.dim)))

    def announce_send_span(self, t0: float, t1: float, box) -> None:
        self._u.announce_send_span(self._t(t0), self._t(t1), self._box(box))

    def announce_recv_span(self, t0: float, t1: float, box) -> None:
        self._u.announce_recv_span(self._t(t0), self._t(t1), self._box(box))

    @property
    def coupling_seconds(self) -> float:
        return self._u.coupling_seconds

    @property
    def seconds(self) -> dict:
        return self._u.seconds

    def close(self) -> None:
        self._u.close()


def scale_unifaces(unifaces: dict, units: Units, domain: str, ports, fields_of) -> dict:
    """The unifaces of `domain` in its own units (unchanged for the identity): `ports` are its declared
    ports, `fields_of(interface)` its fields there ({name: FieldConfig})."""
    if units.identity:
        return unifaces
    from .ports import port_of

    out = {}
    for iname, uni in unifaces.items():
        quantities = {}
        for fname, cfg in fields_of(iname).items():
            port = port_of(ports or [], fname, "send" if cfg.source == domain else "receive")
            if port is None or port.quantity is None:
                raise ConfigError(f"interface {iname!r}: field {fname!r} has no port with a quantity; it cannot"
                                  " be converted to case units")
            quantities[fname] = check_quantity(port.quantity, port.components, f"port {port.name!r}")
        out[iname] = ScaledUniface(uni, units, quantities)
    return out
