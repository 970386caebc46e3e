"""GcsBus + BusClient over loopback zenoh TCP: state, commands, no-GCS, liveliness, remote process.

Every test picks a free port, closes every session in ``finally`` (async context managers) and
bounds every wait with a deadline, so a failure can never hang the run.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import math
import subprocess
import sys
import time
from collections.abc import AsyncIterator
from pathlib import Path

import pytest
import zenoh

from gcs.bus.node import BusClient, BusConfig, BusSnapshot, GcsBus, SnapshotBoard, normalize_result
from gcs.bus.schema import (
    CommandReply,
    CommandRequest,
    Event,
    FollowerStatus,
    FormationStatus,
    LinkInfo,
    ReplyKind,
    VehicleState,
    cmd_key,
    state_key,
)
from tests.support.bus import open_on_a_free_port
from tests.support.procs import free_port
from tests.support.wait import eventually_async

HERE = Path(__file__).parent
TEST_DEADLINE_S = 20.0


def vstate(sysid: int, *, mode: str = "GUIDED", heard_s: float = 0.05, t_s: float = 0.0) -> VehicleState:
    return VehicleState(sysid=sysid, t_s=t_s, autopilot="ardupilot", mode=mode, armed=True, landed_state="IN_AIR",
                        n_m=float(sysid), e_m=-float(sysid), d_m=-10.0,
                        link=LinkInfo(rate_hz=30.0, last_heard_s=heard_s))


class RecordingSink:
    """Records requests; replies per verb from ``script`` (a result value, an exception, or a callable)."""

    def __init__(self, script: dict | None = None) -> None:
        self.requests: list[CommandRequest] = []
        self.script = script or {}
        self.threads: list[str] = []

    def __call__(self, request: CommandRequest):
        import threading

        self.requests.append(request)
        self.threads.append(threading.current_thread().name)
        result = self.script.get(request.verb, f"{request.verb} done")
        if isinstance(result, Exception):
            raise result
        if callable(result):
            return result(request)
        return result


@contextlib.asynccontextmanager
async def running_gcs(board: SnapshotBoard, sink, port: int | None = None, fleet: str = "t",
                      **kw) -> AsyncIterator[tuple[GcsBus, int]]:
    """A running GcsBus listening on 127.0.0.1:``port`` and that port; without ``port``, on a free
    one (another if that one was taken before the bus could listen)."""
    def make(endpoint: str) -> GcsBus:
        return GcsBus(board, sink, BusConfig(fleet=fleet, listen=(endpoint,)), **kw)
    if port is None:
        bus, endpoint = open_on_a_free_port(make)
        port = int(endpoint.rsplit(":", 1)[1])
    else:
        bus = make(f"tcp/127.0.0.1:{port}")
        bus.open()
    task = asyncio.create_task(bus.run(0.02))
    try:
        yield bus, port
    finally:
        task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await task
        bus.close()


@contextlib.asynccontextmanager
async def client_for(port: int, fleet: str = "t") -> AsyncIterator[BusClient]:
    client = BusClient(BusConfig.client(f"tcp/127.0.0.1:{port}", fleet=fleet), source="test")
    client.open()
    try:
        yield client
    finally:
        client.close()


def with_deadline(fn):
    """Run the async test body under an overall deadline."""
    import functools

    @functools.wraps(fn)
    async def wrapper(*a, **kw):
        await asyncio.wait_for(fn(*a, **kw), TEST_DEADLINE_S)

    return wrapper


# ---------------------------------------------------------------------------------------------


def test_bus_config_defaults_and_validation():
    cfg = BusConfig()
    assert cfg.mode == "peer" and cfg.listen == ("tcp/127.0.0.1:7447",) and not cfg.multicast_scouting
    zc = cfg.to_zenoh()
    assert json.loads(zc.get_json("scouting/multicast/enabled")) is False
    assert json.loads(zc.get_json("listen/endpoints")) == ["tcp/127.0.0.1:7447"]
    cl = BusConfig.client("tcp/10.0.0.5:7447", fleet="blue", lease_ms=1000)
    assert cl.listen == () and cl.connect == ("tcp/10.0.0.5:7447",) and cl.fleet == "blue"
    assert json.loads(cl.to_zenoh().get_json("transport/link/tx/lease")) == 1000
    routed = BusConfig(mode="client", listen=(), connect=("tcp/router:7447",))
    assert routed.to_zenoh() is not None
    with pytest.raises(ValueError, match="endpoint"):
        BusConfig(listen=("127.0.0.1:7447",))
    with pytest.raises(ValueError, match="mode"):
        BusConfig(mode="server")
    with pytest.raises(ValueError, match="fleet"):
        BusConfig(fleet="a/b")


def test_normalize_result():
    req = CommandRequest("arm", sysid=1)
    assert normalize_result(req, None).ok
    assert normalize_result(req, "armed").message == "armed"
    assert not normalize_result(req, False).ok
    assert normalize_result(req, (False, "no GPS")).error == "no GPS"
    assert normalize_result(req, (True, "fine")).message == "fine"
    assert not normalize_result(req, 42).ok  # type: ignore[arg-type]


@pytest.mark.e2e
@pytest.mark.asyncio
@with_deadline
async def test_state_formation_and_events_arrive():
    board = SnapshotBoard()
    for i in (1, 2, 3):
        board.set_vehicle(vstate(i))
    followers = [FollowerStatus(2, 0.1, 0.2, 0.0), FollowerStatus(3, -0.1, 0.0, 0.0)]
    board.set_formation(FormationStatus(t_s=1.0, phase="fly", leader=1, followers=followers))
    board.add_event(Event(t_s=1.0, kind="statustext", text="EKF3 IMU0 is using GPS", sysid=2))
    async with running_gcs(board, RecordingSink()) as (bus, port), client_for(port) as client:
        await eventually_async(
            lambda: len(client.snapshot().vehicles) == 3 and client.snapshot().formation is not None, 10.0, poll_s=0.01)
        await eventually_async(lambda: client.snapshot().events_total >= 1, 10.0, poll_s=0.01)
        snap = client.snapshot()
        assert isinstance(snap, BusSnapshot)
        assert snap.vehicles[2].mode == "GUIDED" and snap.vehicles[3].n_m == 3.0
        assert snap.formation.phase == "fly" and [f.sysid for f in snap.formation.followers] == [2, 3]
        assert snap.events[0].text == "EKF3 IMU0 is using GPS"
        assert snap.age_s(1) < 1.0 and math.isinf(snap.age_s(9))
        # updates coalesce: the store holds only the newest state
        board.set_vehicle(vstate(2, mode="LAND"))
        await eventually_async(lambda: client.snapshot().vehicles[2].mode == "LAND", 10.0, poll_s=0.01)
        assert bus.published > 0
        assert client.snapshot().decode_errors == 0


@pytest.mark.e2e
@pytest.mark.asyncio
@with_deadline
async def test_commands_ok_error_and_async_sink_run_on_the_loop():
    board = SnapshotBoard()

    async def slow_takeoff(req: CommandRequest):
        await asyncio.sleep(0.05)
        return f"climbing to {req.alt_m:g} m"

    sink = RecordingSink({
        "arm": (False, "PreArm: Need 3D Fix"),
        "land": RuntimeError("vehicle 9 unknown"),
        "takeoff": slow_takeoff,
        "hold": CommandReply(ok=True, verb="hold", message="holding"),
    })
    async with running_gcs(board, sink) as (bus, port), client_for(port) as client:
        ok = await client.send(CommandRequest("takeoff", alt_m=12.0))
        assert ok.ok and ok.message == "climbing to 12 m" and ok.verb == "takeoff"
        refused = await client.send(CommandRequest("arm", sysid=1))
        assert not refused.ok and refused.error == "PreArm: Need 3D Fix" and refused.sysid == 1
        raised = await client.send(CommandRequest("land", sysid=9))
        assert not raised.ok and "RuntimeError: vehicle 9 unknown" in raised.error
        held = await client.send(CommandRequest("hold"))
        assert held.ok and held.message == "holding"
        shaped = await client.send(CommandRequest("set_shape", offsets=[(5.0, 5.0), (-5.0, -5.0)]))
        assert shaped.ok
        assert [r.verb for r in sink.requests] == ["takeoff", "arm", "land", "hold", "set_shape"]
        assert sink.requests[0].alt_m == 12.0 and sink.requests[0].source == "test"
        assert sink.requests[4].offsets == [(5.0, 5.0), (-5.0, -5.0)]
        assert set(sink.threads) == {"MainThread"}  # the sink ran on the event loop, not a zenoh thread
        # command results are also published as events
        await eventually_async(lambda: client.snapshot().events_total >= 5, 10.0, poll_s=0.01)
        texts = [e.text for e in client.snapshot().events if e.kind == "command"]
        assert any("arm → vehicle 1 FAILED: PreArm: Need 3D Fix" in t for t in texts)
        assert bus.commands_served == 5


async def raw_query(client: BusClient, key: str, payload: str) -> list[CommandReply]:
    """Every reply to a hand-made query (no CommandRequest: its checks would refuse these)."""

    def get() -> list[CommandReply]:
        replies = list(client.session.get(key, payload=payload, timeout=3.0))
        return [CommandReply.from_json((r.err or r.ok).payload.to_bytes()) for r in replies]

    return await asyncio.to_thread(get)


@pytest.mark.e2e
@pytest.mark.asyncio
@with_deadline
async def test_bad_request_payload_gets_clear_error_reply():
    sink = RecordingSink()
    key = cmd_key("t", "set_mode")
    async with running_gcs(SnapshotBoard(), sink) as (_, port), client_for(port) as client:
        (r1,) = await raw_query(client, key, "{not json")
        assert not r1.ok and r1.kind is ReplyKind.BAD_REQUEST and "not valid JSON" in r1.error
        (r2,) = await raw_query(client, key, '{"v":1,"verb":"set_mode"}')
        assert r2.kind is ReplyKind.BAD_REQUEST and "set_mode needs 'mode'" in r2.error
        (r3,) = await raw_query(client, key, '{"v":1,"verb":"arm"}')
        assert r3.kind is ReplyKind.BAD_REQUEST and "sent to the 'set_mode' key" in r3.error
        assert sink.requests == []


@pytest.mark.e2e
@pytest.mark.asyncio
@with_deadline
async def test_a_request_with_an_unknown_verb_gets_a_typed_answer_not_silence():
    sink = RecordingSink()
    async with running_gcs(SnapshotBoard(), sink) as (_, port), client_for(port) as client:
        payload = '{"v": 1, "verb": "selfdestruct"}'
        t0 = time.monotonic()
        (reply,) = await raw_query(client, "skein/t/cmd/selfdestruct", payload)
        assert not reply.ok and reply.kind is ReplyKind.UNKNOWN_VERB and reply.verb == "selfdestruct"
        assert time.monotonic() - t0 < 2.0  # answered, not waited out
        (on_known,) = await raw_query(client, cmd_key("t", "arm"), payload)  # the verb only in the body
        assert on_known.kind is ReplyKind.BAD_REQUEST
        ok = await client.send(CommandRequest("hold"))  # one queryable for every verb: one answer each
        assert ok.ok and ok.kind is ReplyKind.OK
        assert [r.verb for r in sink.requests] == ["hold"]


@pytest.mark.e2e
@pytest.mark.asyncio
@with_deadline
async def test_sink_slower_than_gcs_timeout_replies_error():
    async def stuck(req):
        await asyncio.sleep(30)

    async with running_gcs(SnapshotBoard(), RecordingSink({"rtl": stuck}), command_timeout_s=0.2) as (_, port), \
            client_for(port) as client:
        t0 = time.monotonic()
        r = await client.send(CommandRequest("rtl"), timeout_s=3.0)
        assert not r.ok and "timed out after 0.2 s" in r.error
        assert time.monotonic() - t0 < 2.0


@pytest.mark.e2e
@pytest.mark.asyncio
@with_deadline
async def test_no_ground_station_is_a_clear_error_quickly():
    port = free_port()
    async with client_for(port) as client:
        t0 = time.monotonic()
        r = await client.send(CommandRequest("arm"), timeout_s=3.0)
        assert not r.ok and r.error.startswith("no ground station")
        assert time.monotonic() - t0 < 1.0
        assert client.snapshot().gcs_alive is False
    closed = await client.send(CommandRequest("arm"))
    assert "closed" in closed.error


@pytest.mark.e2e
def test_sync_sink_without_loop_is_served_on_the_zenoh_thread():
    port = free_port()
    sink = RecordingSink()
    bus = GcsBus(SnapshotBoard(), sink, BusConfig(fleet="t", listen=(f"tcp/127.0.0.1:{port}",)))
    try:
        bus.open()
        with BusClient(BusConfig.client(f"tcp/127.0.0.1:{port}", fleet="t")) as client:
            r = client.command(CommandRequest("disarm", sysid=2), timeout_s=3.0)
            assert r.ok and r.message == "disarm done"
            assert sink.threads and sink.threads[0] != "MainThread"
    finally:
        bus.close()


@pytest.mark.e2e
@pytest.mark.asyncio
@with_deadline
async def test_liveliness_gcs_and_vehicles_appear_and_disappear():
    port = free_port()
    board = SnapshotBoard()
    board.set_vehicle(vstate(1))
    board.set_vehicle(vstate(2))
    async with client_for(port) as client:
        async with running_gcs(board, RecordingSink(), port):
            await eventually_async(
                lambda: client.snapshot().gcs_alive and client.snapshot().alive_vehicles == {1, 2}, 10.0, poll_s=0.01)
            board.set_vehicle(vstate(2, heard_s=9.0))  # link lost: its token goes
            await eventually_async(lambda: client.snapshot().alive_vehicles == {1}, 10.0, poll_s=0.01)
            board.remove_vehicle(1)
            await eventually_async(lambda: client.snapshot().alive_vehicles == frozenset(), 10.0, poll_s=0.01)
            board.set_vehicle(vstate(1))
            await eventually_async(lambda: client.snapshot().alive_vehicles == {1}, 10.0, poll_s=0.01)
        # the ground station closed its session: all tokens vanish
        await eventually_async(
            lambda: not client.snapshot().gcs_alive and not client.snapshot().alive_vehicles, 10.0, poll_s=0.01)


@pytest.mark.e2e
@pytest.mark.asyncio
@with_deadline
async def test_late_client_sees_existing_tokens_and_bad_payloads_are_counted():
    board = SnapshotBoard()
    board.set_vehicle(vstate(5))
    async with running_gcs(board, RecordingSink()) as (bus, port):
        await eventually_async(lambda: bus.published >= 1, 10.0, "the bus's first state put", poll_s=0.01)
        async with client_for(port) as client:
            # alive (liveliness token) and its state received (the 10 Hz put): both, before the junk
            await eventually_async(lambda: client.snapshot().gcs_alive and 5 in client.snapshot().alive_vehicles
                               and 5 in client.snapshot().vehicles, 10.0, poll_s=0.01)
            bus.session.put(state_key("t", 6), '{"v": 1, "sysid": "six"}')
            bus.session.put(state_key("t", 7), b"\x00garbage")
            await eventually_async(lambda: client.snapshot().decode_errors >= 2, 10.0, poll_s=0.01)
            snap = client.snapshot()
            assert "sysid" in snap.last_error or "JSON" in snap.last_error
            assert set(snap.vehicles) == {5}


@pytest.mark.e2e
@pytest.mark.asyncio
@with_deadline
async def test_remote_client_in_another_process_sees_fleet_and_commands():
    board = SnapshotBoard()
    for i in (1, 2, 3):
        board.set_vehicle(vstate(i, mode="GUIDED"))
    sink = RecordingSink({"land": lambda req: f"vehicle {req.sysid} landing"})
    async with running_gcs(board, sink, fleet="remote") as (_, port):
        proc = await asyncio.create_subprocess_exec(
            sys.executable, str(HERE / "bus_remote_client.py"), f"tcp/127.0.0.1:{port}", "remote", "3",
            stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        )
        try:
            out, err = await asyncio.wait_for(proc.communicate(), 15.0)
        finally:
            if proc.returncode is None:
                proc.kill()
                await proc.wait()
        assert proc.returncode == 0, err.decode()
        result = json.loads(out.decode().strip().splitlines()[-1])
        assert result["seen"] is True
        assert result["sysids"] == [1, 2, 3] and result["alive"] == [1, 2, 3]
        assert result["modes"] == {"1": "GUIDED", "2": "GUIDED", "3": "GUIDED"}
        assert result["reply"]["ok"] is True and result["reply"]["message"] == "vehicle 2 landing"
        assert [(r.verb, r.sysid, r.source) for r in sink.requests] == [("land", 2, "remote-test")]


class _FailingSource(SnapshotBoard):
    def __init__(self) -> None:
        super().__init__()
        self.calls = 0

    def vehicle_states(self):
        self.calls += 1
        raise RuntimeError("source bug")


@pytest.mark.asyncio
@with_deadline
async def test_a_failing_publish_round_is_logged_rate_limited_and_publishing_goes_on(caplog):
    """No zenoh: the source fails before the session is used (a stand-in session object)."""
    caplog.set_level(logging.WARNING, logger="gcs.bus.server")
    source = _FailingSource()
    bus = GcsBus(source, RecordingSink(), session=object())  # type: ignore[arg-type]
    task = asyncio.create_task(bus.run(0.005))
    await eventually_async(lambda: source.calls >= 5, 10.0, poll_s=0.01)
    bus.close()
    await asyncio.wait_for(task, 5.0)  # run() ends when the bus is closed, not with the first error
    assert bus.publish_errors >= 5
    (record,) = [r for r in caplog.records if r.name == "gcs.bus.server"]
    assert "1 publishing round(s) failed, the last with RuntimeError: source bug" in record.getMessage()


def test_zenoh_is_importable_and_version():
    assert hasattr(zenoh, "open")
