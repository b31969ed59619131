"""The resolved case as a solver program reads it: RUN/case.json, plain data the launcher validated.

`couplet run` (couplet.run) validates the whole case once, merges the case-wide tables into the
domains and fills in every default, then writes the result as JSON. Each program reads that file
and builds only what it needs: its own solver's Params and the samplers of its own interfaces.
It never imports another solver, and no rank re-validates the whole case.

    {"format": FORMAT, "case": NAME, "file": CASE_TOML, "case_dir": DIR,
     "run": {t_end, dt_comm, t_equil, seed, timeout, record, dt_comm_tol, dt_comm_min,
             checkpoint_every, stop_at, restart},
     "domains": {NAME: {"solver": ..., "ranks": R, "params": {...every default filled in...},
                        "units": {length, time, velocity, mass, origin, nu}  (only where given)}},
     "interfaces": {NAME: {"domains": [A, B], "dim": D, "fields": {F: {"from", "spatial", "temporal"}}}},
     ...}

The run, field and interface records here are shared with the run layer, which builds them from
the case file with the same functions.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from couplet.interface import spatial as spatial_mod
from couplet.interface import temporal as temporal_mod
from couplet.interface.errors import ConfigError

from .params import Where, check_keys, did_you_mean, parse, require

FORMAT = "couplet.resolved-case/1"


@dataclass
class RunConfig:
    """The [run] table: how long the run lasts and how long a program waits for its peers."""

    t_end: float
    dt_comm: float | None = None    # communication interval, where a case uses one
    t_equil: float = 0.0            # equilibration time before measuring (particle cases)
    seed: int = 1
    timeout: float = 120.0          # seconds a fetch may wait for a peer before CouplingTimeout
    record: bool = False            # log every frame each rank receives to RUN/record/ (couplet replay)
    dt_comm_tol: float | None = None    # adaptive dt_comm: the temporal error allowed (dt_comm the upper bound)
    dt_comm_min: float | None = None    # adaptive dt_comm: the lower bound (default: one step)
    checkpoint_every: float | None = None   # coupled time between checkpoints (RUN/DOMAIN/checkpoint.rank<R>.h5)
    stop_at: float | None = None    # end the job after the checkpoint at this time (continue it with restart)
    restart: str | None = None      # a run folder whose checkpoints this job continues from

    def __post_init__(self):
        require(self.t_end > 0, "t_end", f"must be > 0, got {self.t_end}")
        require(self.dt_comm is None or self.dt_comm > 0, "dt_comm", f"must be > 0, got {self.dt_comm}")
        require(self.t_equil >= 0, "t_equil", f"must be >= 0, got {self.t_equil}")
        require(self.timeout > 0, "timeout", f"must be > 0 seconds, got {self.timeout}")
        require(self.dt_comm_tol is None or (self.dt_comm_tol > 0 and self.dt_comm is not None), "dt_comm_tol",
                f"must be > 0 with run.dt_comm as the upper bound of the adaptive interval, got {self.dt_comm_tol}")
        require(self.dt_comm_min is None or (self.dt_comm_tol is not None and 0 < self.dt_comm_min <= self.dt_comm),
                "dt_comm_min", f"needs run.dt_comm_tol and 0 < dt_comm_min <= dt_comm, got {self.dt_comm_min}")
        require(self.checkpoint_every is None or self.dt_comm_tol is None, "checkpoint_every",
                "coupled checkpoints need the fixed run.dt_comm (the adaptive intervals of the sides differ)")
        require(self.checkpoint_every is None or self.checkpoint_every > 0, "checkpoint_every",
                f"must be > 0, got {self.checkpoint_every}")
        require(self.stop_at is None or self.checkpoint_every is not None, "stop_at",
                "needs run.checkpoint_every (the job stops after the checkpoint at stop_at)")


@dataclass
class FieldConfig:
    source: str          # the domain that pushes the field ("from" in the file)
    spatial: Any         # a couplet.interface.spatial sampler
    temporal: Any        # a couplet.interface.temporal sampler


@dataclass
class InterfaceConfig:
    domains: list[str]
    fields: dict[str, FieldConfig] = field(default_factory=dict)
    dim: int = 3


def parse_interface(table: Any, domains, where: Where) -> InterfaceConfig:
    """Validate one [interfaces.NAME] table against the case's domain names and build its samplers."""
    if not isinstance(table, dict):
        raise where.error("expected a table")
    check_keys(table, ["domains", "fields", "dim"], where)
    doms = table.get("domains")
    if not (isinstance(doms, list) and len(doms) == 2 and len(set(doms)) == 2):
        raise where.key("domains").error(f"expected a list of two different domain names, found {doms!r}")
    for i, d in enumerate(doms):
        if d not in domains:
            raise where.key("domains").key(i).error(f"unknown domain {d!r}{did_you_mean(str(d), domains)};"
                                                    f" expected one of {sorted(domains)}")
    dim = table.get("dim", 3)
    if not isinstance(dim, int) or isinstance(dim, bool) or dim < 1:
        raise where.key("dim").error(f"expected an integer >= 1, found {dim!r}")
    fields = {}
    for fname, ftable in table.get("fields", {}).items():
        fw = where.key("fields").key(fname)
        if not isinstance(ftable, dict):
            raise fw.error("expected a table")
        check_keys(ftable, ["from", "spatial", "temporal"], fw)
        source = ftable.get("from")
        if source not in doms:
            raise fw.key("from").error(f"expected one of the interface's domains {doms}, found {source!r}")
        for key in ("spatial", "temporal"):
            if key not in ftable:
                raise fw.key(key).error("missing sampler table, e.g. { kind = \"exact\" }")
        sp = spatial_mod.from_config(ftable["spatial"], f"{fw.file}: {fw.key('spatial').path}")
        tp = temporal_mod.from_config(ftable["temporal"], f"{fw.file}: {fw.key('temporal').path}")
        fields[fname] = FieldConfig(source, sp, tp)
    return InterfaceConfig(list(doms), fields, dim)


@dataclass
class DomainEntry:
    """One domain of the resolved case; `params` is plain data (ResolvedCase.params builds the Params)."""

    solver: str
    ranks: int
    params: dict
    units: dict | None = None      # [domains.D.units] as validated (solvers/common/units.py); None: case units


@dataclass
class ResolvedCase:
    """RUN/case.json read back: the run table, every domain's entry, the interface tables as validated."""

    name: str
    file: str                     # the case file the launcher loaded (errors name it, not case.json)
    dir: Path                     # the case directory (scripts and data beside case.toml)
    run: RunConfig
    domains: dict[str, DomainEntry]
    interfaces: dict[str, dict]   # interface name -> its table, samplers as config tables
    reference_table: dict = field(default_factory=dict)   # [reference] as validated (solvers/common/reference.py)

    @property
    def reference(self):
        """The case's [reference] (scales for Re and errors, the steady profile), in case units."""
        from .reference import parse_reference

        return parse_reference(self.reference_table, Where(self.file).key("reference"))

    @classmethod
    def read(cls, path: str | Path) -> "ResolvedCase":
        """Read a resolved case file; a case.toml, a case directory or other JSON is a ConfigError."""
        path = Path(path)
        hint = ("a solver program reads the resolved case the launcher writes (RUN/case.json), not a case"
                " file: start the job with `couplet run CASE`, or write the file with"
                " `couplet check CASE --resolve RUN/case.json` and pass that")
        if not path.is_file():
            raise ConfigError(f"{path}: no such file; {hint}")
        if path.suffix != ".json":
            raise ConfigError(f"{path}: {hint}")
        try:
            data = json.loads(path.read_text())
        except json.JSONDecodeError as exc:
            raise ConfigError(f"{path}: not valid JSON: {exc}") from None
        if not isinstance(data, dict) or data.get("format") != FORMAT:
            raise ConfigError(f"{path}: not a resolved case (expected \"format\": {FORMAT!r}); {hint}")
        return cls.from_data(data)

    @classmethod
    def from_data(cls, data: dict) -> "ResolvedCase":
        """Build from the plain data of a resolved case (what the launcher writes)."""
        where = Where(data["file"])
        run = parse(RunConfig, data["run"], where.key("run"))
        domains = {n: DomainEntry(d["solver"], d["ranks"], d["params"], d.get("units"))
                   for n, d in data["domains"].items()}
        return cls(data["case"], data["file"], Path(data["case_dir"]), run, domains, data.get("interfaces", {}),
                   data.get("reference", {}))

    def domain(self, name: str) -> DomainEntry:
        if name not in self.domains:
            raise ConfigError(f"{self.file}: --domain {name!r} is not in the case; it has {sorted(self.domains)}")
        return self.domains[name]

    def params(self, domain: str, params_cls=None):
        """The domain's parameters validated into `params_cls` (a solver's Params); plain data without one."""
        table = self.domain(domain).params
        if params_cls is None:
            return table
        return parse(params_cls, table, Where(self.file).key("domains").key(domain).key("params"))

    def units(self, domain: str):
        """The domain's own units (couplet.solvers.common.units.Units; the identity where none given)."""
        from .units import parse_units

        return parse_units(self.domain(domain).units, Where(self.file).key("domains").key(domain).key("units"))

    def interfaces_of(self, domain: str) -> dict[str, InterfaceConfig]:
        """The interfaces that join `domain`, with their samplers built (no other interface is touched)."""
        where = Where(self.file).key("interfaces")
        return {n: parse_interface(t, self.domains, where.key(n))
                for n, t in self.interfaces.items() if domain in t.get("domains", ())}
