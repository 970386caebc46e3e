"""The fleet bus key space and JSON payloads (schema version 1). Pure: no zenoh, no IO.

Key space (``<fleet>`` defaults to ``default``; ``<sysid>`` is the MAVLink system id)::

    skein/<fleet>/vehicle/<sysid>/state     put, 10 Hz   VehicleState
    skein/<fleet>/formation/status          put, 10 Hz   FormationStatus
    skein/<fleet>/events                    put, as they happen   Event
    skein/<fleet>/cmd/<verb>                queryable    CommandRequest -> CommandReply
    skein/<fleet>/alive/gcs                 liveliness token of the ground station
    skein/<fleet>/alive/vehicle/<sysid>     liveliness token per vehicle link (while heard)

Every payload is one UTF-8 JSON object with ``"v": 1``. Units are in the field names; the
position, velocity and attitude are in the formation frame (NED metres about the leader's
home, yaw from north, clockwise positive). A non-finite number is sent as ``null`` and
decodes as NaN (unknown). Decoding validates types and required fields and
raises ``SchemaError`` (a ``ValueError``) naming the offending field; it never returns a
half-decoded object. Unknown fields are ignored (forward compatible within a version); a
different ``v`` is an error.

Command verbs: ``arm``, ``disarm``, ``takeoff`` (``alt_m`` optional), ``start_formation``,
``hold``, ``land``, ``rtl``, ``set_mode`` (``mode`` required), ``set_shape`` (``shape`` and/or
``offsets`` required), ``readmit`` (``sysid`` required). ``sysid`` null means fleet-wide. Every
request gets a ``CommandReply`` whose ``kind`` (``ReplyKind``) says what happened; a request on
an unknown ``cmd/<verb>`` key too (``ReplyKind.UNKNOWN_VERB``).

What the observers read is typed: the landed state (``LandedState``), the autopilot
(``Autopilot``), the mission phase (``MissionPhase``), whether a vehicle is airborne (decided by
the station, with the mission's one definition) and its auto-disarm countdown, and the event
kinds (``EventKind``, among them ``AUTO_DISARM``, which the station detects). Enums travel as
their string values; the flight mode is the autopilot's own name for it (an open vocabulary).
"""

from __future__ import annotations

import enum
import json
import math
import types
import typing
from dataclasses import MISSING, asdict, dataclass, field, fields, is_dataclass
from typing import Any, ClassVar, Self, Union, get_args, get_origin, get_type_hints

SCHEMA_VERSION = 1
ROOT = "skein"
DEFAULT_FLEET = "default"

VERBS = ("arm", "disarm", "takeoff", "start_formation", "hold", "land", "rtl", "set_mode", "set_shape", "readmit")

# MAV_SEVERITY values, for Event.severity
SEVERITY_EMERGENCY, SEVERITY_ALERT, SEVERITY_CRITICAL, SEVERITY_ERROR = 0, 1, 2, 3
SEVERITY_WARNING, SEVERITY_NOTICE, SEVERITY_INFO, SEVERITY_DEBUG = 4, 5, 6, 7
SEVERITY_NAMES = ("EMERG", "ALERT", "CRIT", "ERROR", "WARN", "NOTICE", "INFO", "DEBUG")



class EventKind(enum.StrEnum):
    STATUSTEXT = "statustext"  # a vehicle's STATUSTEXT, as it sent it
    COMMAND = "command"  # a command's result (every CommandReply the station gives)
    WARNING = "warning"  # the mission's warnings and failures
    INFO = "info"  # the mission's progress
    AUTO_DISARM = "auto_disarm"  # the station saw a vehicle disarm by itself, armed on the ground too long


EVENT_KINDS = tuple(EventKind)


class LandedState(enum.StrEnum):
    """MAV_LANDED_STATE by name (EXTENDED_SYS_STATE.landed_state; UNDEFINED: not reported)."""

    UNDEFINED = "UNDEFINED"
    ON_GROUND = "ON_GROUND"
    IN_AIR = "IN_AIR"
    TAKEOFF = "TAKEOFF"
    LANDING = "LANDING"


class Autopilot(enum.StrEnum):
    ARDUPILOT = "ardupilot"
    PX4 = "px4"
    UNKNOWN = "unknown"  # not heard yet, or no adapter speaks it


class MissionPhase(enum.StrEnum):
    """The mission's phase (``formation.mission.phases.Phase``'s values: a test keeps them equal)."""

    CONNECT = "connect"
    PREFLIGHT = "preflight"
    READY = "ready"
    ARM = "arm"
    ARMED = "armed"
    TAKEOFF = "takeoff"
    AIRBORNE = "airborne"
    FORM_UP = "form_up"
    FLY = "fly"
    HOLD = "hold"
    LAND = "land"
    DONE = "done"
    FAILED = "failed"


class ReplyKind(enum.StrEnum):
    """What became of a command request (``CommandReply.kind``)."""

    OK = "ok"
    BAD_REQUEST = "bad_request"  # the payload does not decode, or its verb is not its key's
    UNKNOWN_VERB = "unknown_verb"  # a cmd/<verb> key that names no verb
    REFUSED = "refused"  # the station refused it before anything was sent
    FAILED = "failed"  # it was tried and failed (a vehicle's answer, the station raised)
    TIMEOUT = "timeout"  # the station gave up waiting for it
    SHUTTING_DOWN = "shutting_down"  # the station is closing
    NO_STATION = "no_station"  # (client) nobody serves the key
    NOT_SERVED = "not_served"  # (client) a station is there but serves this bus identity no commands
    BUS_ERROR = "bus_error"  # (client) the query itself failed, or the reply did not decode


class SchemaError(ValueError):
    """A payload that is not valid JSON or does not match the schema."""


# ---------------------------------------------------------------------------------------------
# key space


def _check_fleet(fleet: str) -> str:
    if not fleet or any(c in fleet for c in "/*?#$ "):
        raise ValueError(f"bad fleet name {fleet!r}: one key chunk without / * ? # $ or spaces")
    return fleet


def state_key(fleet: str, sysid: int) -> str:
    return f"{ROOT}/{_check_fleet(fleet)}/vehicle/{int(sysid)}/state"


def state_key_all(fleet: str) -> str:
    return f"{ROOT}/{_check_fleet(fleet)}/vehicle/*/state"


def formation_key(fleet: str) -> str:
    return f"{ROOT}/{_check_fleet(fleet)}/formation/status"


def events_key(fleet: str) -> str:
    return f"{ROOT}/{_check_fleet(fleet)}/events"


def cmd_key(fleet: str, verb: str) -> str:
    if verb not in VERBS:
        raise ValueError(f"unknown command verb {verb!r}; one of {', '.join(VERBS)}")
    return f"{ROOT}/{_check_fleet(fleet)}/cmd/{verb}"


def cmd_key_all(fleet: str) -> str:
    """Every command key (the station's one queryable: an unknown verb is answered too)."""
    return f"{ROOT}/{_check_fleet(fleet)}/cmd/**"


def alive_gcs_key(fleet: str) -> str:
    return f"{ROOT}/{_check_fleet(fleet)}/alive/gcs"


def alive_vehicle_key(fleet: str, sysid: int) -> str:
    return f"{ROOT}/{_check_fleet(fleet)}/alive/vehicle/{int(sysid)}"


def alive_key_all(fleet: str) -> str:
    return f"{ROOT}/{_check_fleet(fleet)}/alive/**"


def parse_key(key: str) -> tuple[str, str, int | None]:
    """``skein/f/vehicle/3/state`` -> ("f", "state", 3); ``skein/f/alive/gcs`` -> ("f", "alive_gcs", None).

    Kinds: state, formation, events, cmd:<verb>, alive_gcs, alive_vehicle. Raises SchemaError.
    """
    parts = str(key).split("/")
    if len(parts) < 3 or parts[0] != ROOT:
        raise SchemaError(f"not a {ROOT} key: {key!r}")
    fleet, rest = parts[1], parts[2:]
    try:
        if len(rest) == 3 and rest[0] == "vehicle" and rest[2] == "state":
            return fleet, "state", int(rest[1])
        if rest == ["formation", "status"]:
            return fleet, "formation", None
        if rest == ["events"]:
            return fleet, "events", None
        if len(rest) == 2 and rest[0] == "cmd":
            return fleet, f"cmd:{rest[1]}", None
        if rest == ["alive", "gcs"]:
            return fleet, "alive_gcs", None
        if len(rest) == 3 and rest[:2] == ["alive", "vehicle"]:
            return fleet, "alive_vehicle", int(rest[2])
    except ValueError as exc:
        raise SchemaError(f"bad sysid in key {key!r}") from exc
    raise SchemaError(f"unknown {ROOT} key: {key!r}")


# ---------------------------------------------------------------------------------------------
# generic validating codec for the dataclasses below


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


class _Payload:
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


# ---------------------------------------------------------------------------------------------
# payloads


_E = typing.TypeVar("_E", bound=enum.StrEnum)


def _coerce(obj: object, name: str, kind: type[_E]) -> None:
    """A frozen payload's enum field given as its string value (as code and tests may write it):
    stored as the member (an unknown value is a ValueError)."""
    value = getattr(obj, name)
    if not isinstance(value, kind):
        object.__setattr__(obj, name, kind(value))


@dataclass(frozen=True)
class LinkInfo:
    """Link statistics of one vehicle as the ground station sees them."""

    rate_hz: float = 0.0  # messages per second received
    loss_pct: float = 0.0  # from MAVLink sequence gaps
    last_heard_s: float | None = None  # seconds since anything was heard (at snapshot time); None: never
    rtt_ms: float | None = None  # command round trip (last COMMAND_ACK), None if unknown

    def __post_init__(self) -> None:
        if self.last_heard_s is not None and self.last_heard_s < 0:
            raise ValueError("last_heard_s must be >= 0")


@dataclass(frozen=True)
class VehicleState(_Payload):
    """``skein/<fleet>/vehicle/<sysid>/state``: one vehicle, 10 Hz."""

    WHAT: ClassVar[str] = "VehicleState"

    sysid: int
    t_s: float  # ground-station clock of the snapshot (sim time when simulated)
    autopilot: Autopilot = Autopilot.UNKNOWN
    mode: str = ""  # the autopilot's name for its flight mode ("" before the first HEARTBEAT)
    armed: bool = False
    landed_state: LandedState = LandedState.UNDEFINED
    airborne: bool = False  # heard, armed and not on the ground: the mission's definition, decided by the station
    n_m: float = 0.0  # formation frame, NED about the leader's home
    e_m: float = 0.0
    d_m: float = 0.0  # altitude is -d_m
    vn_m_s: float = 0.0
    ve_m_s: float = 0.0
    vd_m_s: float = 0.0
    roll_rad: float = 0.0
    pitch_rad: float = 0.0
    yaw_rad: float = 0.0
    gps_fix: int = 0  # GPS_FIX_TYPE: 0-1 none, 2 2D, 3 3D, 4 DGPS, 5/6 RTK
    gps_sats: int = 0
    battery_v: float | None = None
    battery_pct: float | None = None  # 0..100, None if unknown
    prearm_ok: bool | None = None  # SYS_STATUS pre-arm check bit, None if not reported
    failsafe: str = ""  # non-empty: active failsafe ("battery", "gcs", "ekf", ...)
    link: LinkInfo = field(default_factory=LinkInfo)
    # Armed on the ground: station seconds until the autopilot disarms itself (its auto-disarm
    # delay, e.g. ArduPilot's DISARM_DELAY, less the time it has been so); None otherwise.
    auto_disarm_in_s: float | None = None
    auto_disarm_delay_s: float | None = None  # the autopilot's auto-disarm delay; None: unknown

    def __post_init__(self) -> None:
        if not 1 <= self.sysid <= 255:
            raise ValueError(f"sysid {self.sysid} out of range 1..255")
        _coerce(self, "autopilot", Autopilot)
        _coerce(self, "landed_state", LandedState)

    @property
    def alt_m(self) -> float:
        return -self.d_m

    @property
    def ground_speed_m_s(self) -> float:
        return math.hypot(self.vn_m_s, self.ve_m_s)

    @property
    def heading_deg(self) -> float:
        return math.degrees(self.yaw_rad) % 360.0


@dataclass(frozen=True)
class FollowerStatus:
    """Tracking error of one follower in the leader's frame and its desired slot on the map."""

    sysid: int
    ex_m: float  # along-track error (leader body x)
    ey_m: float  # cross-track error (leader body y)
    epsi_rad: float  # heading error
    converged: bool = False
    rms_m: float = 0.0  # RMS of the position error since formation start (form-up included)
    slot_n_m: float | None = None  # desired position, formation frame
    slot_e_m: float | None = None
    # RMS of the position error from formation start + settle_s on: metrics.json's rms_m
    # (formation.metrics). None until settle_s has passed.
    rms_settled_m: float | None = None


@dataclass(frozen=True)
class FormationStatus(_Payload):
    """``skein/<fleet>/formation/status``: the mission and the formation law, 10 Hz."""

    WHAT: ClassVar[str] = "FormationStatus"

    t_s: float
    phase: MissionPhase
    leader: int | None = None
    shape: str = ""
    elapsed_s: float = 0.0  # since the fly phase started; stops when it ends (hold, land)
    converged: bool = False  # all followers converged
    rms_m: float = 0.0  # fleet RMS position error since formation start (form-up included)
    followers: list[FollowerStatus] = field(default_factory=list)
    settle_s: float = 5.0  # the metrics' settling time after formation start
    rms_settled_m: float | None = None  # fleet RMS from formation start + settle_s (metrics.json); None before

    def __post_init__(self) -> None:
        _coerce(self, "phase", MissionPhase)


@dataclass(frozen=True)
class Event(_Payload):
    """``skein/<fleet>/events``: STATUSTEXT, command results, warnings, as they happen."""

    WHAT: ClassVar[str] = "Event"

    t_s: float
    kind: EventKind
    text: str
    severity: int = SEVERITY_INFO  # MAV_SEVERITY 0 (emergency) .. 7 (debug)
    sysid: int | None = None  # None: ground station / fleet-wide

    def __post_init__(self) -> None:
        _coerce(self, "kind", EventKind)
        if not 0 <= self.severity <= 7:
            raise ValueError(f"severity {self.severity} out of range 0..7")


MAX_OFFSET_M = 1000.0
MAX_OFFSETS = 255
MAX_TEXT = 64


@dataclass(frozen=True)
class CommandRequest(_Payload):
    """Query payload on ``skein/<fleet>/cmd/<verb>``. ``sysid`` None means fleet-wide."""

    WHAT: ClassVar[str] = "CommandRequest"

    verb: str
    sysid: int | None = None
    alt_m: float | None = None  # takeoff
    mode: str | None = None  # set_mode
    shape: str | None = None  # set_shape: a named shape from the config
    offsets: list[tuple[float, float]] | None = None  # set_shape: follower (x, y) offsets, leader body frame
    source: str = ""  # who sent it (for the log), e.g. "tui@host"

    def __post_init__(self) -> None:
        if self.verb not in VERBS:
            raise ValueError(f"unknown verb {self.verb!r}; one of {', '.join(VERBS)}")
        if self.sysid is not None and not 1 <= self.sysid <= 255:
            raise ValueError(f"sysid {self.sysid} out of range 1..255")
        if self.verb == "takeoff" and self.alt_m is not None and not (0.0 < self.alt_m <= 1000.0):
            raise ValueError(f"takeoff alt_m {self.alt_m} must be in (0, 1000]")
        if self.verb == "set_mode" and not self.mode:
            raise ValueError("set_mode needs 'mode'")
        if self.verb == "set_shape" and not self.shape and not self.offsets:
            raise ValueError("set_shape needs 'shape' or 'offsets'")
        if self.verb == "readmit" and self.sysid is None:
            raise ValueError("readmit needs 'sysid': the vehicle to take back into the formation")
        for x, y in self.offsets or ():
            if not (math.isfinite(x) and math.isfinite(y)) or max(abs(x), abs(y)) > MAX_OFFSET_M:
                raise ValueError(f"set_shape offset ({x}, {y}) must be finite and within ±{MAX_OFFSET_M:g} m")
        if self.offsets is not None and len(self.offsets) > MAX_OFFSETS:
            raise ValueError(f"set_shape: {len(self.offsets)} offsets (at most {MAX_OFFSETS})")
        if self.alt_m is not None and not math.isfinite(self.alt_m):
            raise ValueError("alt_m must be a finite number")
        for name in ("mode", "shape", "source"):
            value = getattr(self, name)
            if value is not None and len(value) > MAX_TEXT:
                raise ValueError(f"{name} longer than {MAX_TEXT} characters")

    def describe(self) -> str:
        target = "all" if self.sysid is None else f"vehicle {self.sysid}"
        extra = ""
        if self.alt_m is not None:
            extra += f" {self.alt_m:g} m"
        if self.mode:
            extra += f" {self.mode}"
        if self.shape:
            extra += f" {self.shape}"
        if self.offsets:
            extra += " " + " ".join(f"({x:g},{y:g})" for x, y in self.offsets)
        return f"{self.verb}{extra} → {target}"


@dataclass(frozen=True)
class CommandReply(_Payload):
    """Reply to a CommandRequest: ``ok`` with a message, or ``ok`` false with an ``error``; ``kind``
    says which failure (``ReplyKind.OK`` exactly when ``ok``; a failure without a kind is FAILED)."""

    WHAT: ClassVar[str] = "CommandReply"

    ok: bool
    verb: str  # the request's verb (an unknown one as it was sent)
    sysid: int | None = None
    message: str = ""
    error: str = ""
    kind: ReplyKind = ReplyKind.OK

    def __post_init__(self) -> None:
        _coerce(self, "kind", ReplyKind)
        if self.ok != (self.kind is ReplyKind.OK):
            if self.ok:
                raise ValueError(f"an ok reply of kind {self.kind}")
            object.__setattr__(self, "kind", ReplyKind.FAILED)

    @classmethod
    def failure(cls, request_or_verb: CommandRequest | str, error: str, sysid: int | None = None,
                kind: ReplyKind = ReplyKind.FAILED) -> CommandReply:
        if isinstance(request_or_verb, CommandRequest):
            return cls(ok=False, verb=request_or_verb.verb, sysid=request_or_verb.sysid, error=error, kind=kind)
        return cls(ok=False, verb=request_or_verb, sysid=sysid, error=error, kind=kind)
