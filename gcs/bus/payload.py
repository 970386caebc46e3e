"""The fleet bus's JSON codec: strict encoding and validating decoding of frozen dataclasses. Pure.

Every payload is one UTF-8 JSON object with ``"v": SCHEMA_VERSION``. Decoding checks the JSON,
the version, every field's type (ints, floats, strings, booleans, string enums by value, lists,
tuples, dicts, nested dataclasses, optionals) and the required fields, and raises
``SchemaError`` (a ``ValueError``) naming the offending field; it never returns a half-decoded
object. Unknown fields are ignored (forward compatible within a version). Encoding writes a
non-finite number as ``null`` (decoded as NaN: unknown), an enum as its value. The payloads
themselves are ``gcs.bus.schema``'s.
"""

from __future__ import annotations

import enum
import json
import math
import types
import typing
from dataclasses import MISSING, asdict, fields, is_dataclass
from typing import Any, ClassVar, Self, Union, get_args, get_origin, get_type_hints

SCHEMA_VERSION = 1


class SchemaError(ValueError):
    """A payload that is not valid JSON or does not match the schema."""



def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", str(tp))


def _decode_value(tp: Any, value: Any, where: str) -> Any:
    origin = get_origin(tp)
    if origin in (Union, types.UnionType):
        args = get_args(tp)
        if value is None:
            if type(None) in args:
                return None
            raise SchemaError(f"{where}: must not be null")
        (inner,) = [a for a in args if a is not type(None)]
        return _decode_value(inner, value, where)
    if tp is Any:
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise SchemaError(f"{where}: expected a boolean, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise SchemaError(f"{where}: expected an integer, got {value!r}")
        return value
    if tp is float:
        if value is None:  # the encoder writes non-finite numbers as null: "unknown"
            return math.nan
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise SchemaError(f"{where}: expected a number, got {value!r}")
        return float(value)
    if isinstance(tp, type) and issubclass(tp, enum.StrEnum):
        if not isinstance(value, str):
            raise SchemaError(f"{where}: expected a string, got {value!r}")
        try:
            return tp(value)
        except ValueError:
            raise SchemaError(f"{where}: {value!r} is not one of {', '.join(tp)}") from None
    if tp is str:
        if not isinstance(value, str):
            raise SchemaError(f"{where}: expected a string, got {value!r}")
        return value
    if origin in (list, tuple):
        if not isinstance(value, (list, tuple)):
            raise SchemaError(f"{where}: expected a list, got {value!r}")
        args = get_args(tp)
        if origin is tuple and not (len(args) == 2 and args[1] is Ellipsis):
            if len(value) != len(args):
                raise SchemaError(f"{where}: expected {len(args)} items, got {len(value)}")
            return tuple(_decode_value(a, v, f"{where}[{i}]") for i, (a, v) in enumerate(zip(args, value, strict=True)))
        item = args[0]
        out = [_decode_value(item, v, f"{where}[{i}]") for i, v in enumerate(value)]
        return tuple(out) if origin is tuple else out
    if origin is dict:
        if not isinstance(value, dict):
            raise SchemaError(f"{where}: expected an object, got {value!r}")
        _, vt = get_args(tp)
        return {str(k): _decode_value(vt, v, f"{where}.{k}") for k, v in value.items()}
    if isinstance(tp, type) and is_dataclass(tp):
        return _decode_dataclass(tp, value, where)
    raise SchemaError(f"{where}: unsupported type {_type_name(tp)}")  # pragma: no cover


_HINTS: dict[type, dict[str, Any]] = {}


def _decode_dataclass(cls: type, data: Any, where: str) -> Any:
    if not isinstance(data, dict):
        raise SchemaError(f"{where}: expected an object, got {type(data).__name__}")
    hints = _HINTS.get(cls)
    if hints is None:
        hints = _HINTS[cls] = get_type_hints(cls)
    kwargs: dict[str, Any] = {}
    for f in fields(cls):
        if not f.init:
            continue
        if f.name not in data:
            has_default = f.default is not MISSING or f.default_factory is not MISSING
            if has_default:
                continue
            raise SchemaError(f"{where}: missing field {f.name!r}")
        kwargs[f.name] = _decode_value(hints[f.name], data[f.name], f"{where}.{f.name}")
    try:
        obj = cls(**kwargs)
    except (TypeError, ValueError) as exc:
        raise SchemaError(f"{where}: {exc}") from exc
    return obj



MAX_PAYLOAD_BYTES = 1 << 16  # no payload of ours is anywhere near this; a bigger one is refused unread


def _no_constant(name: str) -> Any:
    raise ValueError(f"{name} is not a JSON number")


def _loads(payload: bytes | str, what: str) -> dict[str, Any]:
    if len(payload) > MAX_PAYLOAD_BYTES:
        raise SchemaError(f"{what}: payload of {len(payload)} bytes (at most {MAX_PAYLOAD_BYTES})")
    try:
        text = payload.decode("utf-8") if isinstance(payload, (bytes, bytearray, memoryview)) else payload
        data = json.loads(text, parse_constant=_no_constant)  # NaN / Infinity are not JSON
    except (UnicodeDecodeError, ValueError) as exc:  # JSONDecodeError is a ValueError
        raise SchemaError(f"{what}: not valid JSON ({exc})") from exc
    except RecursionError:
        raise SchemaError(f"{what}: JSON nested too deep") from None
    if not isinstance(data, dict):
        raise SchemaError(f"{what}: expected a JSON object, got {type(data).__name__}")
    if "v" not in data:
        raise SchemaError(f"{what}: missing schema version field 'v'")
    if data["v"] != SCHEMA_VERSION:
        raise SchemaError(f"{what}: unsupported schema version {data['v']!r} (this build speaks {SCHEMA_VERSION})")
    return data


def _finite(obj: Any) -> Any:
    """Strict JSON: NaN and infinities become null (decoded back as NaN: "unknown")."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    return obj


_FIELD_NAMES: dict[type, tuple[str, ...]] = {}


def _json_value(obj: Any) -> Any:
    """``_finite(asdict(obj))`` in one pass without copies (what ``to_json`` serialises): a
    dataclass becomes a dict of its fields, tuples lists, NaN and infinities null. At 100
    vehicles and 10 Hz, ``asdict``'s deep copies were most of the bus publisher's CPU."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if obj is None or isinstance(obj, (str, int)):
        return obj
    cls = type(obj)
    names = _FIELD_NAMES.get(cls)
    if names is None and is_dataclass(obj) and not isinstance(obj, type):
        names = _FIELD_NAMES[cls] = tuple(f.name for f in fields(obj))
    if names is not None:
        return {n: _json_value(getattr(obj, n)) for n in names}
    if isinstance(obj, dict):
        return {k: _json_value(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_value(v) for v in obj]
    return obj


class Payload:
    """Mixin: ``to_json()`` / ``from_json()`` / ``to_dict()`` / ``from_dict()`` with ``"v": 1``."""

    WHAT: ClassVar[str] = "payload"

    def to_dict(self) -> dict[str, Any]:
        d = asdict(typing.cast(Any, self))
        return {"v": SCHEMA_VERSION, **d}

    def to_json(self) -> str:
        return json.dumps({"v": SCHEMA_VERSION, **_json_value(self)}, separators=(",", ":"), allow_nan=False)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Self:
        if not isinstance(data, dict):
            raise SchemaError(f"{cls.WHAT}: expected an object")
        if data.get("v") != SCHEMA_VERSION:
            raise SchemaError(f"{cls.WHAT}: unsupported or missing schema version {data.get('v')!r}")
        return typing.cast(Self, _decode_dataclass(cls, data, cls.WHAT))

    @classmethod
    def from_json(cls, payload: bytes | str) -> Self:
        return typing.cast(Self, _decode_dataclass(cls, _loads(payload, cls.WHAT), cls.WHAT))


_E = typing.TypeVar("_E", bound=enum.StrEnum)


def coerce_enum(obj: object, name: str, kind: type[_E]) -> None:
    """A frozen payload's enum field given as its string value (as code and tests may write it):
    stored as the member (an unknown value is a ValueError)."""
    value = getattr(obj, name)
    if not isinstance(value, kind):
        object.__setattr__(obj, name, kind(value))
