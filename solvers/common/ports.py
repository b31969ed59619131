"""Declared ports: the interface fields a solver sends and receives, checked when a case loads.

Each solver's config module declares, next to its `Params`,

    def ports(params) -> list[Port]            # what this domain sends and receives
    def check(case, domain) -> None            # optional: cross-table checks (peers, dt_comm against dt)

`check_case(case, configs)` (called by the case loader, which knows each domain's config module) matches every field of `[interfaces.*.fields]` to the
ports of the domains on both ends: a field no port matches, a port used in the wrong direction or a
required port nothing feeds is a ConfigError at `couplet check`, naming the field and listing the
solver's ports. At run time a solver finds its fields through the same ports (`wire`), so no field
is ever silently ignored. Third-party programs (a script, or a module without `ports`) are not checked.
"""
from __future__ import annotations

import dataclasses
import fnmatch
from dataclasses import dataclass

from couplet.solvers.common.params import did_you_mean
from couplet.interface.errors import ConfigError

DIRECTIONS = ("send", "receive")


@dataclass(frozen=True)
class Port:
    name: str            # exact field name, or an fnmatch pattern such as "wall_*"
    direction: str       # "send" | "receive", seen from the solver that declares it
    meaning: str         # one line: what the values are (and at which points)
    components: int = 1
    required: bool = False
    quantity: str | tuple[str, ...] | None = None   # what converts it between units (solvers/common/units.py):
                                                    # one name, or one per component; None: not convertible

    def __post_init__(self):
        if self.direction not in DIRECTIONS:
            raise ValueError(f"Port {self.name!r}: direction must be one of {DIRECTIONS}, got {self.direction!r}")
        if self.quantity is not None:
            from couplet.solvers.common.units import check_quantity

            check_quantity(self.quantity, self.components, f"Port {self.name!r}")

    def matches(self, field: str) -> bool:
        return fnmatch.fnmatchcase(field, self.name)

    def describe(self) -> str:
        comp = f", {self.components} components" if self.components != 1 else ""
        req = ", required" if self.required else ""
        qty = "" if self.quantity is None else f" [{self.quantity if isinstance(self.quantity, str) else ', '.join(self.quantity)}]"
        return f"{self.direction} {self.name}{comp}{req}: {self.meaning}{qty}"


def port_of(ports: list[Port], field: str, direction: str) -> Port | None:
    """The first port of `direction` whose name or pattern matches `field` (exact names first)."""
    mine = [p for p in ports if p.direction == direction]
    for p in mine:
        if p.name == field:
            return p
    return next((p for p in mine if p.matches(field)), None)


def listing(solver: str, ports: list[Port]) -> str:
    if not ports:
        return f"solver {solver} has no ports (it couples through no interface)"
    return f"solver {solver} has ports: " + "; ".join(p.describe() for p in ports)


def check_ports(where: str, solver: str, ports: list[Port], sends: list[str], receives: list[str],
                keys: dict[str, str] | None = None) -> None:
    """Raise ConfigError for the first field of `sends` / `receives` no port of that direction takes
    (unknown or misspelled: did you mean; or a port of the other direction), then for a required port
    no field feeds. `keys` may map a field to its dotted key (e.g. interfaces.I.fields.F) for the message."""
    keys = keys or {}
    for direction, fields in (("send", sends), ("receive", receives)):
        verb = "sends" if direction == "send" else "receives"
        for field in fields:
            if port_of(ports, field, direction) is not None:
                continue
            at = f"{where}: {keys[field]}" if field in keys else f"{where}: field {field!r}"
            other = port_of(ports, field, DIRECTIONS[1 - DIRECTIONS.index(direction)])
            if other is not None:
                raise ConfigError(f"{at}: wrong direction: the case says this domain {verb} {field!r}, but"
                                  f" {field!r} is a {other.direction} port of solver {solver} ({other.meaning});"
                                  f" check the field's `from`. {listing(solver, ports)}")
            names = [p.name for p in ports if p.direction == direction]
            raise ConfigError(f"{at}: unknown field {field!r}{did_you_mean(field, names)}: this domain {verb} it,"
                              f" but no {direction} port of solver {solver} takes it. {listing(solver, ports)}")
    for p in ports:
        if p.required and not any(p.matches(f) for f in (sends if p.direction == "send" else receives)):
            verb = "send" if p.direction == "send" else "receive"
            add = (f"add a field named like {p.name!r}" if any(c in p.name for c in "*?[")
                   else f"add [interfaces.NAME.fields.{p.name}]")
            side = "from = this domain" if p.direction == "send" else "from = the peer"
            raise ConfigError(f"{where}: missing required port {p.name!r}: no interface field lets this domain"
                              f" {verb} it ({p.meaning}); {add} with {side}. {listing(solver, ports)}")


def domain_ports(config, params) -> list[Port] | None:
    """The ports a domain declares with its parameters, or None where its solver declares none
    (`config`: the solver's config module, None for a third-party program)."""
    if config is None or not hasattr(config, "ports"):
        return None
    return list(config.ports(params))


def fields_of(case, domain: str) -> tuple[dict[str, str], dict[str, str]]:
    """(sent, received): field name -> dotted key, over every interface of `domain`."""
    sends, receives = {}, {}
    for iname, iface in case.interfaces.items():
        if domain not in iface.domains:
            continue
        for fname, cfg in iface.fields.items():
            (sends if cfg.source == domain else receives)[fname] = f"interfaces.{iname}.fields.{fname}"
    return sends, receives


def check_case(case, configs: dict) -> None:
    """Every domain's fields against its ports, then its solver's `check(case, domain)` hook;
    `configs`: domain -> its solver's config module (None: a third-party program, not checked)."""
    for name, dom in case.domains.items():
        ports = domain_ports(configs[name], dom.params)
        if ports is not None:
            sends, receives = fields_of(case, name)
            check_ports(f"{case.file}: domain {name!r}", dom.solver, ports, list(sends), list(receives),
                        {**sends, **receives})
    from couplet.solvers.common.units import check_units

    check_units(case, configs)
    for name, dom in case.domains.items():
        if configs[name] is not None and hasattr(configs[name], "check"):
            # the hook sees the run in the domain's own time unit, as its program will
            own = case if dom.units.identity else dataclasses.replace(case, run=dom.units.run(case.run))
            configs[name].check(own, name)


def describe(case, configs: dict) -> list[str]:
    """Lines for `couplet check`: each domain's ports, then each field's wiring (interface, from -> to,
    the ports it joins, samplers)."""
    ports_of = {name: domain_ports(configs[name], dom.params) for name, dom in case.domains.items()}
    lines = []
    for name, dom in case.domains.items():
        ports = ports_of[name]
        note = ("" if ports else " no ports" if ports is not None
                else " ports not declared (a third-party program: its fields are not checked)")
        lines.append(f"domain {name} ({dom.solver} x{dom.ranks}):{note}")
        lines += [f"  {p.describe()}" for p in ports or []]
    for iname, iface in case.interfaces.items():
        for fname, cfg in iface.fields.items():
            dest = next(d for d in iface.domains if d != cfg.source)
            ends = []
            for dom_name, direction in ((cfg.source, "send"), (dest, "receive")):
                ports = ports_of[dom_name]
                port = port_of(ports, fname, direction) if ports else None
                ends.append(port.name if port else "-")
            lines.append(f"interface {iname}: {fname}: {cfg.source} [{ends[0]}] -> {dest} [{ends[1]}],"
                         f" spatial {cfg.spatial!r}, temporal {cfg.temporal!r}")
    return lines


@dataclass(frozen=True)
class Wired:
    """One interface field bound to one of this domain's ports."""

    uniface: object
    field: str
    config: object       # the case's FieldConfig (source, spatial, temporal)
    port: Port


def wire(ctx, ports: list[Port]) -> dict[str, list[Wired]]:
    """Port name -> the fields of this domain's interfaces bound to it (sent and received).

    The case loader has already refused fields no port takes; a field that still finds no port here
    (a case built past the loader) is a ConfigError, never skipped."""
    out: dict[str, list[Wired]] = {p.name: [] for p in ports}
    for iname, uniface in ctx.unifaces.items():
        for fname, cfg in ctx.fields(iname).items():
            direction = "send" if cfg.source == ctx.domain else "receive"
            port = port_of(ports, fname, direction)
            if port is None:
                check_ports(f"{ctx.case.file}: domain {ctx.domain!r}", ctx.case.domains[ctx.domain].solver, ports,
                            [fname] if direction == "send" else [], [fname] if direction == "receive" else [],
                            {fname: f"interfaces.{iname}.fields.{fname}"})
            out[port.name].append(Wired(uniface, fname, cfg, port))
    return out
