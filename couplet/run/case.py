"""Case directories: load `cases/NAME/case.toml`, apply --set overrides, validate.

A Case is data: which solver programs run with how many ranks and which
parameters, which interfaces join them with which samplers, how long the run
lasts, and which metrics it must meet. Validation happens here, at load time,
and every error names the file and dotted key. Solver parameters are checked
against the solver's own `Params` dataclass (module `<solver>.config`): this
module is where a solver name becomes a program. `Case.resolved()` is the
plain data the launcher writes to RUN/case.json for the programs to read
(couplet.solvers.common.resolved).
"""
from __future__ import annotations

import ast
import copy
import dataclasses
import datetime
import importlib
import importlib.util
import math
import tomllib
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import couplet.solvers
from couplet.interface.errors import ConfigError
from couplet.solvers.common.params import Where, as_dict, check_keys, did_you_mean, parse, require
from couplet.solvers.common.checkpoint import check_run_features
from couplet.solvers.common.ports import check_case
from couplet.solvers.common.resolved import FORMAT, InterfaceConfig, RunConfig, parse_interface
from couplet.solvers.common.reference import Reference, parse_reference
from couplet.solvers.common.units import Units

REPO_CASES = Path(__file__).resolve().parents[2] / "cases"
SOLVERS_DIR = Path(couplet.solvers.__file__).resolve().parent
CASE_TABLES = ("problem", "coupling", "mesh")   # case-wide tables, merged into every domain's params taking them
DEFAULT_CASE = "heat-1d-split"


@dataclass
class DomainConfig:
    solver: str
    ranks: int = 1
    params: Any = field(default_factory=dict)   # the solver's Params instance once validated
    units: Units = field(default_factory=Units)  # its own units in case units (solvers/common/units.py)

    def __post_init__(self):
        require(self.ranks >= 1, "ranks", f"must be >= 1, got {self.ranks}")

    @property
    def module(self) -> str:
        """Python module run for this domain: 'fdm' -> couplet.solvers.fdm; dotted names as given."""
        return self.solver if "." in self.solver else f"couplet.solvers.{self.solver}"

    def program(self, case_dir: Path) -> list[str]:
        """Arguments after `python` that start this domain's program: `-m MODULE` or a script path."""
        if self.solver.endswith(".py"):
            return [str((case_dir / self.solver).resolve())]
        return ["-m", self.module]


@dataclass
class MetricCheck:
    """A tolerance a metric must meet: max, min, or value within rtol/atol.

    holds_for: the config keys (dotted, e.g. "domains.dpd.params.dt") at whose case values the
    reference holds; a run that overrides one of them (or a key inside or above it) cannot be
    judged by it (`overridden_by`)."""

    max: float | None = None
    min: float | None = None
    value: float | None = None
    rtol: float = 0.0
    atol: float = 0.0
    holds_for: list[str] = field(default_factory=list)

    def overridden_by(self, overrides: list[str]) -> str | None:
        """The first --set KEY=VALUE among `overrides` that changes a key the reference holds for."""
        for text in overrides:
            key = text.partition("=")[0].strip()
            for held in self.holds_for:
                if key == held or key.startswith(held + ".") or held.startswith(key + "."):
                    return text
        return None

    def passes(self, x: float) -> bool:
        ok = True
        if self.max is not None:
            ok &= x <= self.max
        if self.min is not None:
            ok &= x >= self.min
        if self.value is not None:
            ok &= abs(x - self.value) <= self.atol + self.rtol * abs(self.value)
        return bool(ok)


@dataclass
class Case:
    name: str
    file: str
    run: RunConfig
    domains: dict[str, DomainConfig]
    interfaces: dict[str, InterfaceConfig]
    metrics: dict[str, MetricCheck]
    raw: dict                                    # the config as loaded, overrides applied
    dir: Path = Path(".")                        # the case directory (scripts and data beside case.toml)
    tables: dict[str, Any] = field(default_factory=dict)   # case-wide [problem], [coupling], [mesh] (merged into domains)
    overrides: list[str] = field(default_factory=list)     # the --set KEY=VALUE texts applied
    reference: Reference = field(default_factory=Reference)  # [reference]: length and velocity scales for Re

    def interfaces_of(self, domain: str) -> dict[str, InterfaceConfig]:
        return {n: i for n, i in self.interfaces.items() if domain in i.domains}

    def resolved(self) -> dict:
        """The full config, defaults included, as plain data: RUN/case.json, and summary.json's config.

        Each domain's params are its validated Params as plain data (case-wide tables merged in),
        so a program rebuilds exactly the same Params from them without this module."""
        return {"format": FORMAT, "case": self.name, "file": self.file, "case_dir": str(self.dir.resolve()),
                "run": as_dict(self.run), **self.tables,
                "domains": {n: {"solver": d.solver, "ranks": d.ranks, "params": as_dict(d.params),
                                **({"units": as_dict(d.units)} if d.units != Units() else {})}
                            for n, d in self.domains.items()},
                **({"reference": as_dict(self.reference)} if self.reference != Reference() else {}),
                "interfaces": self.raw.get("interfaces", {}),
                "metrics": self.raw.get("metrics", {})}


def find_case(name_or_path: str | Path | None) -> Path:
    """Path of a case.toml from a case name, a case directory or a file."""
    name = str(name_or_path or DEFAULT_CASE)
    candidates = [Path(name), Path(name) / "case.toml", Path("cases") / name / "case.toml", REPO_CASES / name / "case.toml"]
    for path in candidates:
        if path.is_file():
            return path.resolve()
    folder = next((d for d in (Path(name), Path("cases") / name, REPO_CASES / name) if d.is_dir()), None)
    if folder is not None:
        raise ConfigError(f"case {name!r}: the folder {folder} has no case.toml (its README says how it runs)")
    known = sorted(p.parent.name for p in REPO_CASES.glob("*/case.toml"))
    raise ConfigError(f"case {name!r}: no such case file or directory{did_you_mean(name, known)};"
                      f" known cases: {', '.join(known)}")


def parse_override(text: str) -> tuple[list[str], Any]:
    """'a.b.c=VALUE' -> (['a','b','c'], value parsed as TOML, or the raw string)."""
    key, sep, value = text.partition("=")
    if not sep or not key.strip():
        raise ConfigError(f"--set {text!r}: expected dotted.key=value")
    try:
        parsed = tomllib.loads(f"v = {value}")["v"]
    except tomllib.TOMLDecodeError:
        parsed = value
    if isinstance(parsed, float) and not math.isfinite(parsed):
        raise ConfigError(f"--set {text}: {key.strip()}: expected a finite number, found {value.strip()}")
    return key.strip().split("."), parsed


def apply_overrides(raw: dict, overrides: list[str], file: str) -> dict:
    raw = copy.deepcopy(raw)
    for text in overrides or []:
        keys, value = parse_override(text)
        table = raw
        for i, key in enumerate(keys[:-1]):
            nxt = table.get(key)
            if nxt is None:
                nxt = table[key] = {}
            if not isinstance(nxt, dict):
                raise ConfigError(f"{file}: --set {text}: {'.'.join(keys[:i + 1])} is a value, not a table")
            table = nxt
        table[keys[-1]] = value
    return raw


def load_case(path_or_name: str | Path | None = None, overrides: list[str] | None = None) -> Case:
    """Load and validate a case (a case.toml, a case directory or a case name)."""
    path = find_case(path_or_name)
    file = str(path)
    try:
        raw = tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{file}: not valid TOML: {exc}") from None
    return from_dict(raw, path.parent.name, file, overrides, path.parent)


def _refuse_unsupported_values(table: Any, where: Where) -> None:
    """TOML dates and times, NaN and inf have no meaning in a case (and no JSON form): name the key."""
    if isinstance(table, dict):
        for key, value in table.items():
            _refuse_unsupported_values(value, where.key(key))
    elif isinstance(table, list):
        for i, value in enumerate(table):
            _refuse_unsupported_values(value, where.key(i))
    elif isinstance(table, (datetime.date, datetime.time)):   # datetime is a date
        raise where.error(f"a TOML date/time value ({table}) is not a case value; quote it as a string"
                          " if it is a label")
    elif isinstance(table, float) and not math.isfinite(table):
        raise where.error(f"expected a finite number, found {table}")


def from_dict(raw: dict, name: str, file: str, overrides: list[str] | None = None,
              case_dir: Path | None = None) -> Case:
    case_dir = Path(case_dir) if case_dir is not None else Path(file).parent
    raw = apply_overrides(raw, overrides or [], file)
    top = Where(file)
    _refuse_unsupported_values(raw, top)
    check_keys(raw, ["run", "domains", "interfaces", "metrics", "reference", *CASE_TABLES], top)
    for key in ("run", "domains"):
        if key not in raw:
            raise top.key(key).error("missing required table")
    run = parse(RunConfig, raw["run"], top.key("run"))
    merged = _merge_case_tables(raw, top)
    if not isinstance(raw["domains"], dict) or not raw["domains"]:
        raise top.key("domains").error("expected at least one [domains.NAME] table")
    domains = {n: _domain(n, t, top.key("domains").key(n), case_dir) for n, t in merged["domains"].items()}
    interfaces = {n: parse_interface(t, domains, top.key("interfaces").key(n))
                  for n, t in raw.get("interfaces", {}).items()}
    metrics = {n: parse(MetricCheck, t, top.key("metrics").key(n)) for n, t in raw.get("metrics", {}).items()}
    tables = {k: raw[k] for k in CASE_TABLES if k in raw}
    reference = parse_reference(raw.get("reference", {}), top.key("reference"))
    for dom_name in (reference.profile.owned if reference.profile else {}):
        if dom_name not in domains:
            raise top.key("reference").key("profile").key("owned").key(dom_name).error(
                f"unknown domain{did_you_mean(dom_name, domains)}; expected one of {sorted(domains)}")
    case = Case(name, file, run, domains, interfaces, metrics, raw, case_dir, tables, list(overrides or []),
                reference)
    _check_holds_for(case, top)
    check_case(case, solver_configs(case))    # fields against the solvers' ports, then their check hooks
    check_run_features(case)                  # checkpoints, adaptive dt_comm: only where a solver has them
    return case


def _check_holds_for(case: Case, top: Where) -> None:
    """Every key a metric's reference holds for names a value of the resolved config."""
    resolved = case.resolved()
    for name, check in case.metrics.items():
        for key in check.holds_for:
            node = resolved
            for part in key.split("."):
                node = node.get(part, _MISSING) if isinstance(node, dict) else _MISSING
            if node is _MISSING:
                raise top.key("metrics").key(name).key("holds_for").error(
                    f"{key!r} is not a key of this case (expected a dotted key such as domains.NAME.params.dt)")


_MISSING = object()


def _merge_case_tables(raw: dict, top: Where) -> dict:
    """Merge the case-wide [problem] / [coupling] / [mesh] tables into every domain that takes them.

    A domain takes a table when its solver's Params has a field of that name holding a table
    (a dataclass or dict); the domain's own values win. `--set coupling.tolerance=1e-10` thus
    reaches every participant at once. A case-wide table no domain takes is an error."""
    raw = copy.deepcopy(raw)
    for key in CASE_TABLES:
        if key not in raw:
            continue
        shared = raw[key]
        if not isinstance(shared, dict):
            raise top.key(key).error(f"expected a table, found {shared!r}")
        takers = []
        for name, table in raw.get("domains", {}).items():
            if not isinstance(table, dict) or not isinstance(table.get("solver"), str):
                continue
            if not _takes_table(DomainConfig(table["solver"]).module, key):
                continue
            params = table.setdefault("params", {})
            own = params.get(key, {})
            if not isinstance(own, dict):
                raise top.key("domains").key(name).key("params").key(key).error("expected a table")
            params[key] = {**shared, **own}
            takers.append(name)
        if not takers:
            raise top.key(key).error(f"no domain of this case has a {key!r} table among its parameters")
    return raw


def _takes_table(module: str, key: str) -> bool:
    try:
        cls = solver_params_class(module)
    except ImportError:
        return False
    if cls is None or key not in {f.name for f in dataclasses.fields(cls)}:
        return False
    hint = typing.get_type_hints(cls)[key]
    return dataclasses.is_dataclass(hint) or typing.get_origin(hint) is dict or hint is dict


def solver_configs(case: Case) -> dict:
    """Domain name -> its solver's config module (ports, check), or None for a third-party program."""
    return {name: None if dom.solver.endswith(".py") or isinstance(dom.params, dict)
            else importlib.import_module(f"{dom.module}.config") for name, dom in case.domains.items()}


def solver_params_class(module: str):
    """The Params dataclass of a solver module (from `<module>.config`), or None for third-party programs."""
    try:
        return importlib.import_module(f"{module}.config").Params
    except ModuleNotFoundError as exc:
        if exc.name and (exc.name == f"{module}.config" or module.startswith(exc.name)):
            return None
        raise


def script_params_class(script: Path, where: Where):
    """The `Params` dataclass a program script declares, or None when it declares none.

    The source is read first (nothing runs): only a script with a top-level `class Params` is
    imported, as a module named after the file rather than `__main__`, so a program written to the
    contract (couplet.run.program) does not start. Raw interface programs are never imported."""
    try:
        tree = ast.parse(script.read_text(), str(script))
    except SyntaxError as exc:
        raise where.error(f"program {str(script)!r} is not valid Python: {exc}") from None
    if not any(isinstance(node, ast.ClassDef) and node.name == "Params" for node in tree.body):
        return None
    guarded = any(isinstance(node, ast.If) and "__main__" in ast.unparse(node.test) for node in tree.body)
    if not guarded:
        raise where.error(f"program {str(script)!r} defines Params but starts at import: put its start under"
                          " `if __name__ == \"__main__\":` so `couplet check` can read Params without running it")
    spec = importlib.util.spec_from_file_location(f"couplet_program_{script.stem}", script)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    cls = module.Params
    if not dataclasses.is_dataclass(cls):
        raise where.error(f"program {str(script)!r}: Params must be a dataclass")
    return cls


def known_solvers() -> list[str]:
    """The solver programs of couplet (folders of couplet.solvers with a __main__)."""
    return sorted(p.name for p in SOLVERS_DIR.iterdir() if (p / "__main__.py").is_file())


def _domain(name: str, table: dict, where: Where, case_dir: Path) -> DomainConfig:
    if "/" in name:
        raise where.error("domain names may not contain '/'")
    dom = parse(DomainConfig, table, where)
    if dom.solver.endswith(".py"):   # a third-party program given as a script beside the case file
        script = case_dir / dom.solver
        if not script.is_file():
            raise where.key("solver").error(f"program {str(script)!r} does not exist")
        if not isinstance(dom.params, dict):
            raise where.key("params").error("expected a table")
        params_cls = script_params_class(script, where.key("solver"))
        if params_cls is not None:
            dom.params = parse(params_cls, dom.params, where.key("params"))
        return dom
    if dom.solver.startswith("couplet.solvers.") or "." not in dom.solver:
        base = dom.module
        try:
            importlib.import_module(base)
        except ModuleNotFoundError:
            known = known_solvers()
            raise where.key("solver").error(f"unknown solver {dom.solver!r}{did_you_mean(dom.solver, known)};"
                                            f" expected one of {known}") from None
    params_cls = solver_params_class(dom.module)
    if params_cls is not None:
        dom.params = parse(params_cls, dom.params, where.key("params"))
    elif not isinstance(dom.params, dict):
        raise where.key("params").error("expected a table")
    return dom
