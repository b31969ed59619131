"""Typed validation of nested parameter tables into dataclasses.

`parse(cls, table, where)` turns a dict (from TOML or JSON) into the dataclass
`cls`, checking every key and type. Errors name the file and dotted key path,
what was expected and what was found, and suggest the nearest key for typos.
Solvers describe their parameters as plain dataclasses (`<solver>/config.py`)
and the run layer (couplet.run) calls `parse` on them; it lives here, beside
the solvers, because the solver programs rebuild their own Params from the
resolved case too.
"""
from __future__ import annotations

import dataclasses
import types
import typing
from typing import Any, get_args, get_origin

from couplet.interface.errors import ConfigError, did_you_mean

__all__ = ["Where", "did_you_mean", "check_keys", "convert", "key_of", "parse", "require", "as_dict"]


@dataclasses.dataclass(frozen=True)
class Where:
    """Location of a table in a config file, for error messages."""

    file: str = "<config>"
    path: str = ""

    def key(self, name: str | int) -> "Where":
        sub = f"{self.path}[{name}]" if isinstance(name, int) else (f"{self.path}.{name}" if self.path else str(name))
        return Where(self.file, sub)

    def error(self, msg: str) -> ConfigError:
        return ConfigError(f"{self.file}: {self.path or '<top>'}: {msg}")


def check_keys(table: dict, allowed, where: Where) -> None:
    """Raise ConfigError for the first key of `table` not in `allowed`."""
    for key in table:
        if key not in allowed:
            raise where.key(key).error(
                f"unknown key{did_you_mean(key, allowed)}; expected one of {sorted(allowed)}")


def _type_name(tp) -> str:
    if get_origin(tp) is typing.Literal:
        return " | ".join(repr(a) for a in get_args(tp))
    return getattr(tp, "__name__", str(tp)).replace("NoneType", "none")


def convert(value: Any, tp, where: Where) -> Any:
    """Check `value` against the annotation `tp`, converting int->float and lists->tuples."""
    origin, args = get_origin(tp), get_args(tp)
    if tp is Any:
        return value
    if origin in (typing.Union, types.UnionType):
        errors = []
        for alt in args:
            try:
                return convert(value, alt, where)
            except ConfigError as exc:
                errors.append(exc)
        raise where.error(f"expected {' or '.join(_type_name(a) for a in args)}, found {value!r}")
    if tp is type(None):
        if value is None:
            return None
        raise where.error(f"expected none, found {value!r}")
    if origin is typing.Literal:
        if value in args:
            return value
        hint = did_you_mean(value, [str(a) for a in args]) if isinstance(value, str) else ""
        raise where.error(f"expected one of {list(args)}, found {value!r}{hint}")
    if dataclasses.is_dataclass(tp):
        return parse(tp, value, where)
    if tp is bool:
        if isinstance(value, bool):
            return value
    elif tp is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
    elif tp is float:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
    elif tp is str:
        if isinstance(value, str):
            return value
    elif origin in (list, tuple) or tp in (list, tuple):
        if isinstance(value, (list, tuple)):
            if origin is tuple and args and args[-1] is not Ellipsis and len(args) != len(value):
                raise where.error(f"expected a list of {len(args)} values, found {len(value)}: {value!r}")
            if origin is tuple and args and args[-1] is not Ellipsis:
                items = [convert(v, a, where.key(i)) for i, (v, a) in enumerate(zip(value, args))]
            else:
                item_tp = args[0] if args else Any
                items = [convert(v, item_tp, where.key(i)) for i, v in enumerate(value)]
            return tuple(items) if (origin is tuple or tp is tuple) else items
    elif origin is dict or tp is dict:
        if isinstance(value, dict):
            if len(args) == 2:
                return {k: convert(v, args[1], where.key(k)) for k, v in value.items()}
            return dict(value)
    else:
        raise TypeError(f"config.convert: unsupported annotation {tp!r}")
    raise where.error(f"expected {_type_name(origin or tp)}, found {type(value).__name__} {value!r}")


def key_of(field_name: str) -> str:
    """Config key of a dataclass field: a trailing '_' lets keywords be keys (lambda_ -> 'lambda')."""
    return field_name[:-1] if field_name.endswith("_") else field_name


def parse(cls, table: Any, where: Where = Where()):
    """Build dataclass `cls` from `table`, validating keys, types and `__post_init__` checks."""
    if isinstance(table, cls):
        return table
    if not isinstance(table, dict):
        raise where.error(f"expected a table, found {type(table).__name__} {table!r}")
    hints = typing.get_type_hints(cls)
    fields = {key_of(f.name): f for f in dataclasses.fields(cls) if f.init}
    check_keys(table, fields, where)
    kwargs = {}
    for key, field in fields.items():
        if key in table:
            kwargs[field.name] = convert(table[key], hints[field.name], where.key(key))
        elif field.default is dataclasses.MISSING and field.default_factory is dataclasses.MISSING:
            raise where.key(key).error(f"missing required value of type {_type_name(hints[field.name])}")
    try:
        return cls(**kwargs)
    except ConfigError:
        raise
    except ValueError as exc:  # __post_init__ range checks raise ValueError("key: msg")
        key, _, msg = str(exc).partition(": ")
        sub = where.key(key) if key in fields else where
        raise sub.error(msg if key in fields else str(exc)) from None


def require(cond: bool, key: str, msg: str) -> None:
    """Range check for dataclass __post_init__: raises ValueError('key: msg')."""
    if not cond:
        raise ValueError(f"{key}: {msg}")


def require_box(box) -> None:
    """The periodic box of a particle solver: three positive side lengths."""
    require(len(box) == 3 and all(b > 0 for b in box), "box", f"must be three positive lengths, got {list(box)}")


def require_grid(grid) -> None:
    """An optional rank grid of the particle decomposition: three counts >= 1."""
    require(grid is None or (len(grid) == 3 and all(g >= 1 for g in grid)), "grid",
            f"must be three positive rank counts, got {grid}")


def require_above(obj, bound, *keys: str) -> None:
    """Range check: each named field of `obj` is > bound (keys are field names and config keys)."""
    for key in keys:
        value = getattr(obj, key)
        require(value > bound, key, f"must be > {bound}, got {value}")


def require_at_least(obj, bound, *keys: str) -> None:
    """Range check: each named field of `obj` is >= bound."""
    for key in keys:
        value = getattr(obj, key)
        require(value >= bound, key, f"must be >= {bound}, got {value}")


def as_dict(obj) -> Any:
    """Plain-data (JSON/TOML-able) form of a parsed config."""
    if dataclasses.is_dataclass(obj):
        return {key_of(f.name): as_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, (list, tuple)):
        return [as_dict(v) for v in obj]
    if isinstance(obj, dict):
        return {k: as_dict(v) for k, v in obj.items()}
    return obj
