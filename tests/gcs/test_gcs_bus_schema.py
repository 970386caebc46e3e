"""Schema of the fleet bus: round trips, NaN handling, bad payloads give SchemaError, keys."""

from __future__ import annotations

import json
import math

import pytest

from gcs.bus.schema import (
    SCHEMA_VERSION,
    VERBS,
    CommandReply,
    CommandRequest,
    Event,
    FollowerStatus,
    FormationStatus,
    LinkInfo,
    SchemaError,
    VehicleState,
    alive_gcs_key,
    alive_vehicle_key,
    cmd_key,
    events_key,
    formation_key,
    parse_key,
    state_key,
)


def vehicle(**kw) -> VehicleState:
    base = dict(sysid=3, t_s=12.5, autopilot="ardupilot", mode="GUIDED", armed=True, landed_state="IN_AIR",
                n_m=1.5, e_m=-2.0, d_m=-10.0, vn_m_s=1.0, ve_m_s=0.5, yaw_rad=0.3, gps_fix=3, gps_sats=12,
                battery_v=15.2, battery_pct=80.0, prearm_ok=True,
                link=LinkInfo(rate_hz=40.0, loss_pct=1.5, last_heard_s=0.05, rtt_ms=12.0))
    base.update(kw)
    return VehicleState(**base)


def test_vehicle_state_round_trip_and_version():
    v = vehicle()
    data = json.loads(v.to_json())
    assert data["v"] == SCHEMA_VERSION
    assert data["link"]["rtt_ms"] == 12.0
    assert VehicleState.from_json(v.to_json()) == v
    assert VehicleState.from_json(v.to_json().encode()) == v
    assert v.alt_m == 10.0
    assert math.isclose(v.ground_speed_m_s, math.hypot(1.0, 0.5))


def test_other_payloads_round_trip():
    f = FormationStatus(t_s=3.0, phase="fly", leader=1, shape="vee", elapsed_s=2.0, rms_m=0.4,
                        followers=[FollowerStatus(2, 0.1, -0.2, 0.01, True, 0.3, 5.0, 5.0),
                                   FollowerStatus(3, 0.5, 0.2, -0.02)])
    assert FormationStatus.from_json(f.to_json()) == f
    e = Event(t_s=1.0, kind="statustext", text="PreArm: GPS", severity=4, sysid=2)
    assert Event.from_json(e.to_json()) == e
    c = CommandRequest("set_shape", offsets=[(5.0, 5.0), (-5.0, -5.0)], source="tui")
    c2 = CommandRequest.from_json(c.to_json())
    assert c2 == c and c2.offsets == [(5.0, 5.0), (-5.0, -5.0)]
    r = CommandReply(ok=False, verb="arm", sysid=1, error="PreArm failed")
    assert CommandReply.from_json(r.to_json()) == r
    for verb in VERBS:
        extra = {"mode": "GUIDED"} if verb == "set_mode" else {"shape": "line"} if verb == "set_shape" else {}
        extra = {"stick": (1.0, -0.5, 0.0, 15.0), "sysid": None} if verb == "nudge" else {"sysid": 2, **extra}
        req = CommandRequest(verb, **extra)
        assert CommandRequest.from_json(req.to_json()) == req
        assert verb in req.describe()


def test_non_finite_numbers_travel_as_null_and_come_back_nan():
    v = vehicle(n_m=math.nan, battery_v=math.inf)
    text = v.to_json()
    assert "NaN" not in text and "Infinity" not in text
    json.loads(text)  # strict JSON
    back = VehicleState.from_json(text)
    assert math.isnan(back.n_m)
    assert back.battery_v is None  # optional: null stays None


def test_unknown_fields_are_ignored_defaults_fill_in():
    back = VehicleState.from_json('{"v":1,"sysid":4,"t_s":0,"future_field":[1,2]}')
    assert back.sysid == 4 and back.mode == "" and back.link == LinkInfo()


@pytest.mark.parametrize(
    ("payload", "needle"),
    [
        (b"not json", "not valid JSON"),
        (b"\xff\xfe", "not valid JSON"),
        ("[1, 2]", "expected a JSON object"),
        ('{"sysid": 1, "t_s": 0}', "missing schema version"),
        ('{"v": 2, "sysid": 1, "t_s": 0}', "unsupported schema version 2"),
        ('{"v": 1, "t_s": 0}', "missing field 'sysid'"),
        ('{"v": 1, "sysid": "1", "t_s": 0}', "VehicleState.sysid: expected an integer"),
        ('{"v": 1, "sysid": true, "t_s": 0}', "VehicleState.sysid: expected an integer"),
        ('{"v": 1, "sysid": 1, "t_s": "x"}', "VehicleState.t_s: expected a number"),
        ('{"v": 1, "sysid": 300, "t_s": 0}', "out of range"),
        ('{"v": 1, "sysid": 1, "t_s": 0, "armed": 1}', "VehicleState.armed: expected a boolean"),
        ('{"v": 1, "sysid": 1, "t_s": 0, "link": {"rate_hz": "fast"}}', "VehicleState.link.rate_hz"),
        ('{"v": 1, "sysid": 1, "t_s": 0, "link": []}', "VehicleState.link: expected an object"),
    ],
)
def test_bad_vehicle_payloads_raise_schema_error(payload, needle):
    with pytest.raises(SchemaError) as info:
        VehicleState.from_json(payload)
    assert needle in str(info.value)
    assert isinstance(info.value, ValueError)


@pytest.mark.parametrize(
    ("payload", "needle"),
    [
        ('{"v": 1, "verb": "explode"}', "unknown verb"),
        ('{"v": 1, "verb": "set_mode"}', "set_mode needs 'mode'"),
        ('{"v": 1, "verb": "set_shape"}', "set_shape needs"),
        ('{"v": 1, "verb": "readmit"}', "readmit needs 'sysid'"),
        ('{"v": 1, "verb": "takeoff", "alt_m": -3}', "alt_m"),
        ('{"v": 1, "verb": "set_shape", "offsets": [[1, 2, 3]]}', "expected 2 items"),
        ('{"v": 1, "verb": "arm", "sysid": 0}', "out of range"),
    ],
)
def test_bad_command_requests(payload, needle):
    with pytest.raises(SchemaError, match=needle):
        CommandRequest.from_json(payload)


def test_bad_event_and_formation():
    with pytest.raises(SchemaError, match="kind"):
        Event.from_json('{"v":1,"t_s":0,"kind":"gossip","text":"x"}')
    with pytest.raises(SchemaError, match="followers\\[0\\]"):
        FormationStatus.from_json('{"v":1,"t_s":0,"phase":"fly","followers":[{"sysid":2}]}')


def test_key_space():
    assert state_key("f1", 3) == "skein/f1/vehicle/3/state"
    assert formation_key("f1") == "skein/f1/formation/status"
    assert events_key("f1") == "skein/f1/events"
    assert cmd_key("f1", "takeoff") == "skein/f1/cmd/takeoff"
    assert alive_gcs_key("f1") == "skein/f1/alive/gcs"
    assert alive_vehicle_key("f1", 7) == "skein/f1/alive/vehicle/7"
    assert parse_key("skein/f1/vehicle/3/state") == ("f1", "state", 3)
    assert parse_key("skein/f1/alive/vehicle/7") == ("f1", "alive_vehicle", 7)
    assert parse_key("skein/f1/cmd/land") == ("f1", "cmd:land", None)
    assert parse_key("skein/f1/alive/gcs") == ("f1", "alive_gcs", None)
    for bad in ("other/f1/events", "skein/f1/vehicle/x/state", "skein/f1/nothing"):
        with pytest.raises(SchemaError):
            parse_key(bad)
    for bad_fleet in ("", "a/b", "a*", "a b"):
        with pytest.raises(ValueError):
            state_key(bad_fleet, 1)
    with pytest.raises(ValueError, match="unknown command verb"):
        cmd_key("f1", "explode")


def test_formation_status_settled_rms_and_settle_s():
    st = FormationStatus(t_s=3.0, phase="fly", rms_m=1.5, settle_s=5.0, rms_settled_m=0.04,
                         followers=[FollowerStatus(2, 0.1, 0.0, 0.0, True, 1.5, rms_settled_m=0.04)])
    assert FormationStatus.from_json(st.to_json()) == st
    early = FormationStatus(t_s=1.0, phase="form_up", followers=[FollowerStatus(2, 0.1, 0.0, 0.0)])
    data = json.loads(early.to_json())
    assert data["rms_settled_m"] is None and data["followers"][0]["rms_settled_m"] is None  # not settled yet
    assert FormationStatus.from_json(early.to_json()) == early
    # a payload from before these fields still decodes (defaults: settle 5 s, nothing settled)
    del data["rms_settled_m"], data["settle_s"], data["followers"][0]["rms_settled_m"]
    old = FormationStatus.from_json(json.dumps(data))
    assert old.rms_settled_m is None and old.settle_s == 5.0 and old.followers[0].rms_settled_m is None


def test_hostile_command_payloads_get_a_clear_error_never_a_traceback():
    import json as _json

    import pytest as _pytest

    from gcs.bus.schema import CommandRequest as _Req
    from gcs.bus.schema import SchemaError as _SchemaError

    huge = '{"v": 1, "verb": "land", "source": ' + "[" * 100_000 + "]" * 100_000 + "}"
    with _pytest.raises(_SchemaError, match="at most"):  # refused unread
        _Req.from_json(huge)
    deep = '{"v": 1, "verb": "land", "source": ' + "[" * 30_000 + "]" * 30_000 + "}"
    with _pytest.raises(_SchemaError, match="nested too deep"):
        _Req.from_json(deep)
    with _pytest.raises(_SchemaError, match="not a JSON number"):
        _Req.from_json('{"v": 1, "verb": "takeoff", "alt_m": NaN}')
    bad = {"v": 1, "verb": "set_shape", "offsets": [[1e9, 0.0]]}
    with _pytest.raises(_SchemaError, match="finite and within"):
        _Req.from_json(_json.dumps(bad))
    with _pytest.raises(_SchemaError, match="longer than"):
        _Req.from_json(_json.dumps({"v": 1, "verb": "set_mode", "mode": "x" * 1000}))


def test_to_json_is_the_finite_asdict_it_always_was():
    """``to_json`` serialises in one pass (no ``asdict`` copies): byte for byte what
    ``_finite(to_dict())`` gives, NaN and infinities as null, tuples as lists, nested payloads."""
    from gcs.bus.payload import _finite

    nan, inf = float("nan"), float("inf")
    payloads = [
        vehicle(), vehicle(n_m=nan, battery_pct=inf, link=LinkInfo(rate_hz=nan, loss_pct=-inf, last_heard_s=None,
                                                                     rtt_ms=nan)),
        FormationStatus(t_s=3.0, phase="fly", leader=1, shape="vee", elapsed_s=nan, rms_m=inf,
                        followers=[FollowerStatus(2, nan, -0.2, 0.01, True, 0.3, 5.0, nan),
                                   FollowerStatus(3, 0.5, 0.2, 0)]),
        Event(t_s=1.0, kind="statustext", text="PreArm: GPS", severity=4, sysid=2),
        CommandRequest("set_shape", offsets=[(5.0, 5.0), (-5.0, -5.0)], source="tui"),
        CommandReply(ok=False, verb="arm", sysid=1, error="PreArm failed"),
    ]
    for p in payloads:
        old = json.dumps(_finite(p.to_dict()), separators=(",", ":"), allow_nan=False)
        assert p.to_json() == old


def test_the_typed_fields_decode_as_their_enums_and_refuse_unknown_values():
    from formation.mission.phases import Phase
    from gcs.bus.schema import Autopilot, EventKind, LandedState, MissionPhase, ReplyKind

    assert {p.value for p in MissionPhase} == {p.value for p in Phase}  # the bus says every phase the mission has
    v = VehicleState.from_json(VehicleState(sysid=1, t_s=0.0, autopilot="px4", landed_state="IN_AIR").to_json())
    assert v.autopilot is Autopilot.PX4 and v.landed_state is LandedState.IN_AIR
    with pytest.raises(SchemaError, match="landed_state"):
        VehicleState.from_json('{"v":1,"sysid":1,"t_s":0,"landed_state":"HOVERING"}')
    assert Event.from_json(Event(t_s=0.0, kind="auto_disarm", text="").to_json()).kind is EventKind.AUTO_DISARM
    assert CommandReply(ok=False, verb="arm").kind is ReplyKind.FAILED  # a failure without a kind (older station)
    assert CommandReply.from_json('{"v":1,"ok":true,"verb":"arm"}').kind is ReplyKind.OK
    with pytest.raises(ValueError):
        CommandReply(ok=True, verb="arm", kind=ReplyKind.TIMEOUT)


def test_a_slot_assignment_travels_typed_and_its_causes_are_the_missions():
    from formation.mission.effects import AssignCause as MissionCause
    from formation.mission.effects import Notice, NoticeKind
    from gcs.bus.bridge import slots_assigned
    from gcs.bus.schema import AssignCause, SlotAssignment

    assert {c.value for c in AssignCause} == {c.value for c in MissionCause}
    n = Notice(NoticeKind.SLOTS_ASSIGNED, data={"cause": MissionCause.READMIT, "moved": [3],
                                                "slots": {3: (0.0, -5.0, 1.0), 2: (0.0, 5.0, 0.0)},
                                                "cost_m2": 2.0, "given_cost_m2": 200.0})
    e = Event(t_s=3.0, kind="info", text="slots", notice="slots_assigned", assignment=slots_assigned(n))
    back = Event.from_json(e.to_json())
    assert back == e and back.assignment is not None and back.assignment.cause is AssignCause.READMIT
    assert back.assignment.slots == [SlotAssignment(2, 0.0, 5.0, 0.0, False), SlotAssignment(3, 0.0, -5.0, 1.0, True)]
    assert Event.from_json('{"v":1,"t_s":0,"kind":"info","text":"x"}').assignment is None  # an older station
    with pytest.raises(SchemaError, match="cause"):
        Event.from_json('{"v":1,"t_s":0,"kind":"info","text":"x","assignment":{"cause":"luck","slots":[],'
                        '"cost_m2":0,"given_cost_m2":0}}')


def test_a_nudge_is_the_leaders_and_bounded():
    req = CommandRequest.from_json(CommandRequest("nudge", stick=(2.0, 0.0, -0.5, 30.0)).to_json())
    assert req.stick == (2.0, 0.0, -0.5, 30.0) and "(2, 0, -0.5 m/s, 30 deg/s)" in req.describe()
    for bad in ({"stick": None}, {"stick": (1.0, 0.0, 0.0, 0.0), "sysid": 2}, {"stick": (25.0, 0.0, 0.0, 0.0)},
                {"stick": (0.0, 0.0, 0.0, 500.0)}, {"stick": (math.nan, 0.0, 0.0, 0.0)}):
        with pytest.raises(ValueError, match="nudge"):
            CommandRequest("nudge", **bad)
