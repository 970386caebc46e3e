"""Strict TOML → frozen-dataclass configuration loader, shared by the whole project.

A configuration is a tree of frozen dataclasses. `from_mapping` builds that tree from the
plain dict that `tomllib` returns and refuses anything it does not understand: unknown keys,
missing required keys, wrong types and values that a dataclass's `__post_init__` rejects.
Every error is a `ConfigError` whose message names the file and the dotted key, e.g.

    configs/paper.toml: formation.shape: unknown key 'shpe'
    configs/paper.toml: follower.gain_kf: expected a number, got 'abc'

Supported field types: nested dataclasses (TOML tables), float (ints are accepted and
converted), int, bool, str, `Literal[...]`, `Enum` subclasses (by value), `X | None`,
`tuple[T, ...]`, fixed-length `tuple[T1, T2, ...]`, `list[T]` (stored as a tuple so the
result stays immutable) and `dict[str, T]`. Fields with defaults are optional.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import tomllib
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Literal, TypeVar

__all__ = ["ConfigError", "from_mapping", "load_toml"]

T = TypeVar("T")


class ConfigError(ValueError):
    """A configuration file is unreadable or does not match its dataclass schema."""


def load_toml(path: str | Path) -> dict[str, Any]:
    """Read a TOML file; missing files and syntax errors become `ConfigError` naming the file."""
    p = Path(path)
    try:
        with p.open("rb") as f:
            return tomllib.load(f)
    except FileNotFoundError:
        raise ConfigError(f"{p}: file not found") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: invalid TOML: {exc}") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{p}: not a TOML text file (not UTF-8)") from None
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read: {exc.strerror or exc}") from None


def from_mapping(cls: type[T], mapping: Any, *, source: str, prefix: str = "") -> T:
    """Build dataclass `cls` from `mapping`, strictly.

    `source` names the file (or other origin) in error messages; `prefix` is the dotted key
    of `mapping` inside that file (empty for the root table).
    """
    if not (isinstance(cls, type) and dataclasses.is_dataclass(cls)):
        raise TypeError(f"from_mapping needs a dataclass type, got {cls!r}")
    return _build_dataclass(cls, mapping, source, prefix)


# ---------------------------------------------------------------------------------------


def _fail(source: str, key: str, msg: str) -> ConfigError:
    return ConfigError(f"{source}: {key}: {msg}" if key else f"{source}: {msg}")


def _join(prefix: str, key: str) -> str:
    return f"{prefix}.{key}" if prefix else key


def _show(value: Any) -> str:
    # Quote strings so `got 'abc'` reads unambiguously; tables are summarised.
    if isinstance(value, Mapping):
        return "a table"
    return repr(value)


def _convert(tp: Any, value: Any, source: str, key: str) -> Any:
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)

    if tp is Any:
        return value
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        return _build_dataclass(tp, value, source, key)
    if origin is typing.Union or origin is types.UnionType:
        return _convert_optional(tp, args, value, source, key)
    if origin is Literal:
        if isinstance(value, bool) or value not in args:
            allowed = ", ".join(repr(a) for a in args)
            raise _fail(source, key, f"expected one of {allowed}, got {_show(value)}")
        return value
    if isinstance(tp, type) and issubclass(tp, enum.Enum):
        try:
            return tp(value)
        except ValueError:
            allowed = ", ".join(repr(m.value) for m in tp)
            raise _fail(source, key, f"expected one of {allowed}, got {_show(value)}") from None
    if origin is tuple or origin is list:
        return _convert_sequence(tp, origin, args, value, source, key)
    if origin is dict:
        return _convert_dict(args, value, source, key)
    if tp is bool:
        if not isinstance(value, bool):
            raise _fail(source, key, f"expected true or false, got {_show(value)}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise _fail(source, key, f"expected an integer, got {_show(value)}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise _fail(source, key, f"expected a number, got {_show(value)}")
        if not math.isfinite(value):
            raise _fail(source, key, f"expected a finite number, got {_show(value)}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise _fail(source, key, f"expected a string, got {_show(value)}")
        return value
    raise TypeError(f"{key}: unsupported config field type {tp!r}")


def _convert_optional(tp: Any, args: tuple[Any, ...], value: Any, source: str, key: str) -> Any:
    non_none = [a for a in args if a is not type(None)]
    if len(non_none) != 1:
        raise TypeError(f"{key}: only `X | None` unions are supported, got {tp!r}")
    # TOML has no null, so None only arrives from Python callers or field defaults.
    if value is None:
        return None
    return _convert(non_none[0], value, source, key)


def _convert_sequence(
    tp: Any, origin: Any, args: tuple[Any, ...], value: Any, source: str, key: str
) -> tuple[Any, ...]:
    if isinstance(value, str | bytes | Mapping) or not isinstance(value, list | tuple):
        raise _fail(source, key, f"expected an array, got {_show(value)}")
    if origin is list or (len(args) == 2 and args[1] is Ellipsis):
        item_types: list[Any] = [args[0] if args else Any] * len(value)
    else:
        if len(value) != len(args):
            raise _fail(source, key, f"expected an array of {len(args)} items, got {len(value)}")
        item_types = list(args)
    return tuple(
        _convert(it, v, source, f"{key}[{i}]") for i, (it, v) in enumerate(zip(item_types, value, strict=True))
    )


def _convert_dict(args: tuple[Any, ...], value: Any, source: str, key: str) -> dict[str, Any]:
    if not isinstance(value, Mapping):
        raise _fail(source, key, f"expected a table, got {_show(value)}")
    key_tp, val_tp = args if args else (str, Any)
    if key_tp is not str:
        raise TypeError(f"{key}: only dict[str, T] is supported")
    return {k: _convert(val_tp, v, source, _join(key, k)) for k, v in value.items()}


def _build_dataclass(cls: type[T], value: Any, source: str, key: str) -> T:
    if not isinstance(value, Mapping):
        raise _fail(source, key, f"expected a table, got {_show(value)}")
    assert dataclasses.is_dataclass(cls)  # both callers checked; this narrows the type for `fields`
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    for k in value:
        if k not in fields:
            raise _fail(source, key, f"unknown key {k!r}")
    hints = typing.get_type_hints(cls)
    kwargs: dict[str, Any] = {}
    for name, f in fields.items():
        if name in value:
            kwargs[name] = _convert(hints[name], value[name], source, _join(key, name))
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise _fail(source, key, f"missing key {name!r}")
    try:
        return cls(**kwargs)
    except (ValueError, TypeError) as exc:
        # Validation hooks (`__post_init__`) raise plain ValueError; attach the key + file.
        raise _fail(source, key, str(exc)) from exc
