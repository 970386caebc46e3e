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
decodes as NaN (unknown). Decoding (``gcs.bus.payload``) validates types and required fields
and raises ``SchemaError`` (a ``ValueError``) naming the offending field; it never returns a
half-decoded object. Unknown fields are ignored (forward compatible within a version); a
different ``v`` is an error.

Command verbs: ``arm``, ``disarm``, ``takeoff`` (``alt_m`` optional), ``start_formation``,
``hold``, ``land``, ``rtl``, ``set_mode`` (``mode`` required), ``set_shape`` (``shape`` and/or
``offsets`` required), ``readmit`` (``sysid`` required), ``nudge`` (the virtual stick: ``stick`` =
[forward, right, up m/s, yaw rate deg/s] for the leader, half a second). ``sysid`` null means fleet-wide. Every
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
import math
from dataclasses import dataclass, field
from typing import ClassVar

from gcs.bus.payload import SCHEMA_VERSION as SCHEMA_VERSION
from gcs.bus.payload import Payload, coerce_enum
from gcs.bus.payload import SchemaError as SchemaError

ROOT = "skein"
DEFAULT_FLEET = "default"

VERBS = ("arm", "disarm", "takeoff", "start_formation", "hold", "land", "rtl", "set_mode", "set_shape", "readmit",
         "nudge")
MAX_STICK_M_S = 20.0  # nudge: the stick's speeds (m/s) ...
MAX_STICK_DEG_S = 200.0  # ... and yaw rate (deg/s) at most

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
# payloads


@dataclass(frozen=True)
class LeaderEstimate:
    """A leader the station does not command (``[trajectory] kind = "external"``): its state as the
    station estimates it from its telemetry (formation frame NED m, m/s, m/s²; rad, rad/s) and how
    far ahead of its last sample that is (``age_s``, sim s)."""

    n_m: float
    e_m: float
    d_m: float
    vn_m_s: float
    ve_m_s: float
    vd_m_s: float
    an_m_s2: float
    ae_m_s2: float
    ad_m_s2: float
    yaw_rad: float
    yaw_rate_rad_s: float
    age_s: float


@dataclass(frozen=True)
class LinkInfo:
    """Link statistics of one vehicle as the ground station sees them."""

    rate_hz: float = 0.0  # messages per second received
    loss_pct: float = 0.0  # from MAVLink sequence gaps
    last_heard_s: float | None = None  # seconds since anything was heard (at snapshot time); None: never
    rtt_ms: float | None = None  # command round trip (last COMMAND_ACK), None if unknown
    # The vehicle's clock against the station's wall clock, from its telemetry stamps (1: real time;
    # a simulator asked for --speedup X runs at X when it keeps up); None until a few seconds heard
    rtf: float | None = None

    def __post_init__(self) -> None:
        if self.last_heard_s is not None and self.last_heard_s < 0:
            raise ValueError("last_heard_s must be >= 0")


@dataclass(frozen=True)
class VehicleState(Payload):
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
    estimate: LeaderEstimate | None = None  # an external leader's estimated state; None for the others

    def __post_init__(self) -> None:
        if not 1 <= self.sysid <= 255:
            raise ValueError(f"sysid {self.sysid} out of range 1..255")
        coerce_enum(self, "autopilot", Autopilot)
        coerce_enum(self, "landed_state", LandedState)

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
class ClosestPair:
    """Two vehicles (``a`` < ``b``) and their 3-D distance (m); ``t_s``: when (station clock)."""

    a: int
    b: int
    distance_m: float
    t_s: float = 0.0


@dataclass(frozen=True)
class FormationStatus(Payload):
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
    # Separation of the airborne vehicles (3-D, as the station observes them): the closest pair now
    # and the run's closest approach (None: fewer than two airborne), against the safety radius.
    closest: ClosestPair | None = None
    closest_run: ClosestPair | None = None
    safety_radius_m: float = 0.0
    # The safety filter's interventions per vehicle (sysid as a string -> setpoints it changed).
    interventions: dict[str, int] = field(default_factory=dict)

    def __post_init__(self) -> None:
        coerce_enum(self, "phase", MissionPhase)


class AssignCause(enum.StrEnum):
    """Why the followers were given slots (``formation.mission.effects.AssignCause``'s values)."""

    FORM_UP = "form_up"  # a new formation
    SHAPE_CHANGE = "shape_change"  # the plan's schedule ([[formation.changes]])
    OPERATOR = "operator"  # set_shape
    FAILOVER = "failover"  # a new leader, the slots recomputed
    READMIT = "readmit"  # a vehicle back in


@dataclass(frozen=True)
class SlotAssignment:
    """One follower's slot after an assignment: leader body frame (forward, right, up), m."""

    sysid: int
    dx_m: float
    dy_m: float
    dalt_m: float = 0.0
    moved: bool = False  # another slot than it was given (the config's order, the request's)


@dataclass(frozen=True)
class SlotsAssigned:
    """An assignment of slots (``[formation] assign_slots = "optimal"``): least total squared
    distance from where the followers were to the slots."""

    cause: AssignCause
    slots: list[SlotAssignment]
    cost_m2: float  # total squared distance to the slots assigned
    given_cost_m2: float  # ... to the slots as given

    def __post_init__(self) -> None:
        coerce_enum(self, "cause", AssignCause)


@dataclass(frozen=True)
class Event(Payload):
    """``skein/<fleet>/events``: STATUSTEXT, command results, warnings, as they happen."""

    WHAT: ClassVar[str] = "Event"

    t_s: float
    kind: EventKind
    text: str
    severity: int = SEVERITY_INFO  # MAV_SEVERITY 0 (emergency) .. 7 (debug)
    sysid: int | None = None  # None: ground station / fleet-wide
    notice: str = ""  # the mission's notice kind (run.json's event kind) for INFO/WARNING; else ""
    assignment: SlotsAssigned | None = None  # notice "slots_assigned": the slots, typed

    def __post_init__(self) -> None:
        coerce_enum(self, "kind", EventKind)
        if not 0 <= self.severity <= 7:
            raise ValueError(f"severity {self.severity} out of range 0..7")


MAX_OFFSET_M = 1000.0
MAX_OFFSETS = 255
MAX_TEXT = 64


@dataclass(frozen=True)
class CommandRequest(Payload):
    """Query payload on ``skein/<fleet>/cmd/<verb>``. ``sysid`` None means fleet-wide."""

    WHAT: ClassVar[str] = "CommandRequest"

    verb: str
    sysid: int | None = None
    alt_m: float | None = None  # takeoff
    mode: str | None = None  # set_mode
    shape: str | None = None  # set_shape: a named shape from the config
    offsets: list[tuple[float, float]] | None = None  # set_shape: follower (x, y) offsets, leader body frame
    stick: tuple[float, float, float, float] | None = None  # nudge: forward, right, up (m/s), yaw rate (deg/s)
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
        if self.verb == "nudge":
            if self.stick is None or self.sysid is not None:
                raise ValueError("nudge needs 'stick' [forward, right, up m/s, yaw rate deg/s] and no sysid "
                                 "(it flies the leader)")
            *speeds, yaw = self.stick
            if not all(math.isfinite(x) and abs(x) <= MAX_STICK_M_S for x in speeds) or not (
                    math.isfinite(yaw) and abs(yaw) <= MAX_STICK_DEG_S):
                raise ValueError(f"nudge: stick {self.stick} must be finite, speeds within ±{MAX_STICK_M_S:g} m/s "
                                 f"and the yaw rate within ±{MAX_STICK_DEG_S:g} deg/s")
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
        if self.stick:
            extra += " ({:g}, {:g}, {:g} m/s, {:g} deg/s)".format(*self.stick)
        return f"{self.verb}{extra} → {target}"


@dataclass(frozen=True)
class CommandReply(Payload):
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
        coerce_enum(self, "kind", ReplyKind)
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
