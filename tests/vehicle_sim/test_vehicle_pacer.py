"""Sim-time pacing, the process loop's decisions (Runner) and rate scheduling: pure, fake clocks."""

from __future__ import annotations

import itertools
import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from vehicle_sim.endpoint import Endpoint
from vehicle_sim.modes import Mode
from vehicle_sim.pacer import EPS_S, MIN_TICK_WALL_S, NEVER, Pacer, Runner, steps_due, steps_to
from vehicle_sim.streams import STOPPED, StreamSchedule, interval_from_request_us, next_slot
from vehicle_sim.vehicle import Vehicle

DT = 1.0 / 400


def test_steps_due_tracks_wall_time_times_speedup() -> None:
    assert steps_due(0, 0, 100.0, 100.0, DT, 1.0, 1000) == 0
    assert steps_due(0, 0, 100.0, 100.1, DT, 1.0, 1000) == 40
    assert steps_due(0, 0, 100.0, 100.1, DT, 10.0, 1000) == 400
    assert steps_due(40, 0, 100.0, 100.1, DT, 1.0, 1000) == 0
    assert steps_due(0, 0, 100.0, 200.0, DT, 1.0, 64) == 64            # burst limit
    assert steps_due(0, 0, 100.0, 100.0, DT, math.inf, 64) == 64       # as fast as possible


def test_pacer_runs_real_time_and_speedup() -> None:
    for speedup in (1.0, 5.0, 50.0):
        pacer = Pacer(DT, speedup, anchor_wall_s=0.0, max_burst=10_000)
        wall = 0.0
        while wall < 2.0:
            pacer.done(pacer.due(wall))
            wall += pacer.seconds_until_next(wall) or 1e-4
        assert pacer.steps_done * DT == pytest.approx(2.0 * speedup, abs=2 * DT)
        assert pacer.slips == 0


def test_pacer_forgives_a_stall_instead_of_racing() -> None:
    pacer = Pacer(DT, 1.0, anchor_wall_s=0.0, max_burst=100, max_lag_s=0.2)
    pacer.done(pacer.due(0.1))
    assert pacer.steps_done == 40
    n = pacer.due(10.0)                 # a 10 s stall
    assert pacer.slips == 1 and n == 0  # re-anchored: no burst of 4000 steps
    pacer.done(pacer.due(10.05))
    assert pacer.steps_done == 60
    assert pacer.seconds_until_next(10.05) == pytest.approx(DT, abs=1e-9)


def test_schedule_groups_overrides_and_no_bursts() -> None:
    M = mavlink2
    s = StreamSchedule({M.MAV_DATA_STREAM_EXTRA1: 4.0})
    assert s.interval_s(M.MAVLINK_MSG_ID_ATTITUDE) == 0.25
    assert s.interval_s(M.MAVLINK_MSG_ID_HEARTBEAT) == 1.0
    assert s.interval_s(M.MAVLINK_MSG_ID_VFR_HUD) == STOPPED
    extra1 = {M.MAVLINK_MSG_ID_ATTITUDE, M.MAVLINK_MSG_ID_SIMSTATE}  # SITL's truth rides with ATTITUDE
    assert set(s.due(0.0)) == {*extra1, M.MAVLINK_MSG_ID_HEARTBEAT}
    assert s.due(0.1) == []
    assert set(s.due(10.0)) == {*extra1, M.MAVLINK_MSG_ID_HEARTBEAT}
    assert s.due(10.0) == []
    assert s.next_due_s() > 10.0       # one message after a gap, not a burst
    s.set_interval(M.MAVLINK_MSG_ID_ATTITUDE, interval_from_request_us(100_000), 10.0)
    assert s.interval_s(M.MAVLINK_MSG_ID_ATTITUDE) == pytest.approx(0.1)
    s.set_group(M.MAV_DATA_STREAM_EXTRA1, 0, 10.0)
    assert s.interval_s(M.MAVLINK_MSG_ID_ATTITUDE) == pytest.approx(0.1)      # override wins
    s.set_interval(M.MAVLINK_MSG_ID_ATTITUDE, None, 10.0)
    assert s.interval_s(M.MAVLINK_MSG_ID_ATTITUDE) == STOPPED


def test_interval_request_limits() -> None:
    assert interval_from_request_us(0) is None
    assert interval_from_request_us(-1) == STOPPED
    assert interval_from_request_us(10) == 0.001
    assert interval_from_request_us(1e9) == 60.0


# --- the process loop's decisions (Runner), fake wall clock ---------------------------------

GCS = ("10.0.0.1", 14550)
GCS_STREAMS_US = {mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 50_000, mavlink2.MAVLINK_MSG_ID_ATTITUDE: 50_000,
                  mavlink2.MAVLINK_MSG_ID_SYS_STATUS: 1_000_000, mavlink2.MAVLINK_MSG_ID_GPS_RAW_INT: 1_000_000,
                  mavlink2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1_000_000,
                  mavlink2.MAVLINK_MSG_ID_HOME_POSITION: 1_000_000}


class _Station:
    """A scripted ground station: pre-packed datagrams at given wall times (speedup 1: = sim times)."""

    def __init__(self) -> None:
        self.mav = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)

    def pack(self, msg: mavlink2.MAVLink_message) -> bytes:
        buf = bytes(msg.pack(self.mav))
        self.mav.seq = (self.mav.seq + 1) & 0xFF
        return buf

    def script(self, fly_s: float, setpoint_phase_s: float = 0.0173) -> list[tuple[float, bytes]]:
        """Stream requests at 0.01 s, GUIDED/arm/takeoff at 3 s, 20 Hz setpoints from 8 s, HEARTBEAT 1 Hz."""
        m, M = self.mav, mavlink2
        out = [(0.01 + 0.001 * i, self.pack(m.command_long_encode(1, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0, mid, us,
                                                                  0, 0, 0, 0, 0)))
               for i, (mid, us) in enumerate(GCS_STREAMS_US.items())]
        out += [(3.0 + 0.01 * i, self.pack(msg)) for i, msg in enumerate((
            m.command_long_encode(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, Mode.GUIDED, 0, 0, 0, 0, 0),
            m.command_long_encode(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0),
            m.command_long_encode(1, 1, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 0, 10.0)))]
        hb = self.pack(m.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE))
        out += [(0.3 + i, hb) for i in range(int(8.0 + fly_s))]
        for i in range(int(fly_s * 20)):
            t = 8.0 + setpoint_phase_s + 0.05 * i
            out.append((t, self.pack(m.set_position_target_local_ned_encode(
                0, 1, 1, M.MAV_FRAME_LOCAL_NED, 1479, 0, 0, 0, 2 * math.cos(0.3 * t), 2 * math.sin(0.3 * t), 0,
                0, 0, 0, 0, 0.2))))
        return sorted(out, key=lambda e: e[0])


def _fly_runner(script: list[tuple[float, bytes]], end_s: float, speedup: float = 1.0, late_s: float = 30e-6,
                defer: bool = True, quiet: bool = False) -> tuple[Vehicle, Runner, list[tuple[float, bytes]], int]:
    """Drive a Runner as udp.serve does: sleep until wake_at() (woken ``late_s`` after it, as a real
    select() is), at most 0.1 s, or the next datagram; returns the vehicle, the runner, the
    (wall, packet)s sent and the number of wake-ups. ``quiet``: deferrable datagrams do not wake
    the loop but are read at the next wake-up with their arrival times (as steered by the kernel)."""
    v = Vehicle(1)
    runner = Runner(v, Endpoint(v, 1, outputs=[GCS]), Pacer(v.dt_s, speedup, anchor_wall_s=0.0), defer=defer)
    quiet_script = [(t, b) for t, b in script if quiet and runner.endpoint.deferrable(b)]
    script = [(t, b) for t, b in script if not (quiet and runner.endpoint.deferrable(b))]
    wall, wakes, i, q = 0.0, 0, 0, 0
    sent = [(wall, b) for b, _ in runner.catch_up(wall)]
    while wall < end_s:
        wake_s = runner.wake_at()
        nxt = max(wall, min(wake_s + late_s, wall + 0.1))
        readable = i < len(script) and script[i][0] <= nxt
        wall = script[i][0] if readable else nxt
        wakes += 1
        noted = []
        while q < len(quiet_script) and quiet_script[q][0] <= wall:
            noted.append((quiet_script[q][1], GCS, quiet_script[q][0]))
            q += 1
        sent += [(wall, b) for b, _ in runner.note(noted, wall)]
        if readable:
            batch = []
            while i < len(script) and script[i][0] <= wall:
                batch.append((script[i][1], GCS))
                i += 1
            sent += [(wall, b) for b, _ in runner.on_datagrams(batch, wall)]
        if not readable or wall >= wake_s:
            sent += [(wall, b) for b, _ in runner.catch_up(wall)]
    return v, runner, sent, wakes


def _decode_all(sent: list[tuple[float, bytes]]) -> list[tuple[float, mavlink2.MAVLink_message]]:
    p = mavlink2.MAVLink(None)
    return [(w, m) for w, b in sent for m in (p.parse_buffer(b) or [])]


@pytest.mark.parametrize("defer", [True, False])
def test_runner_flight_is_bit_identical_to_stepping_once_per_step(defer: bool) -> None:
    """Batched steps between network events fly exactly the flight of one step per wake-up with
    each datagram handled at the step due when it arrived (what the loop did before batching),
    whether the setpoints are handled at once or at the next wake-up."""
    script = _Station().script(fly_s=6.0)
    v, runner, _sent, _wakes = _fly_runner(script, end_s=14.0, defer=defer)
    assert (runner.deferred > 100) is defer
    ref = Vehicle(1)
    ep = Endpoint(ref, 1, outputs=[GCS])
    for t, data in script:
        ref.advance(math.floor(t / DT + 1e-9) - round(ref.time_s / ref.dt_s))
        ep.receive(data, GCS, ref.time_s)
    ref.advance(runner.pacer.steps_done - round(ref.time_s / ref.dt_s))
    assert ref.time_s == v.time_s and ref.truth == v.truth and ref.estimate == v.estimate
    assert v.armed and -v.truth.d_m > 5.0


def test_runner_wakes_for_deadlines_and_datagrams_not_for_steps() -> None:
    script = _Station().script(fly_s=10.0)
    v, runner, sent, wakes = _fly_runner(script, end_s=18.0)
    datagrams = len(script)
    per_s = (wakes - datagrams) / 18.0
    assert per_s <= 21.0, f"{per_s:.1f} wake-ups per second besides datagrams (deadlines are 20 Hz)"
    assert runner.advances < 2 * wakes and runner.steps == round(v.time_s / DT)
    msgs = _decode_all(sent)
    gpi = [(w, m) for w, m in msgs if m.get_type() == "GLOBAL_POSITION_INT"]
    later = [(w, m) for w, m in gpi if w > 1.0]
    assert 20 * 16 <= len(later) <= 20 * 17 + 1
    # Built at exactly its instant (a multiple of 50 ms of sim time), sent when that step was due.
    assert all(min(m.time_boot_ms % 50, 50 - m.time_boot_ms % 50) <= 1 for _, m in later)   # int(ms) truncates
    assert all(0 <= w - m.time_boot_ms / 1000 <= 1.5e-3 for w, m in later)
    # 1 Hz messages ride on the same instants (one wake-up for all of them).
    sys_status = [w for w, m in msgs if m.get_type() == "SYS_STATUS" and w > 1.0]
    assert len(sys_status) >= 16 and all(0 <= w - round(w) <= 1.5e-3 for w in sys_status)


def test_runner_acks_commands_at_once_with_their_statustext() -> None:
    st = _Station()
    v = Vehicle(1)
    runner = Runner(v, Endpoint(v, 1, outputs=[GCS]), Pacer(v.dt_s, 1.0, anchor_wall_s=0.0))
    for k in range(5):   # the loop wakes at least every MAX_SELECT_S
        runner.catch_up(0.1 * k)
    arm = st.pack(st.mav.command_long_encode(1, 1, mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0))
    out = _decode_all([(0.5, b) for b, _ in runner.on_datagrams([(arm, GCS)], 0.5)])
    kinds = [m.get_type() for _, m in out]
    assert "COMMAND_ACK" in kinds and "STATUSTEXT" in kinds   # refused (no GPS yet), and why, in one go
    assert v.time_s == pytest.approx(0.5)                     # the steps due were run first


def test_runner_defers_only_what_is_never_answered() -> None:
    st = _Station()
    m, M = st.mav, mavlink2
    v = Vehicle(1)
    runner = Runner(v, Endpoint(v, 1, outputs=[GCS]), Pacer(v.dt_s, 1.0, anchor_wall_s=0.0))
    runner.catch_up(0.0)
    setpoint = st.pack(m.set_position_target_local_ned_encode(0, 1, 1, M.MAV_FRAME_LOCAL_NED, 1479, 0, 0, 0,
                                                                1, 0, 0, 0, 0, 0, 0, 0))
    hb = st.pack(m.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE))
    ping = st.pack(m.command_long_encode(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, M.MAVLINK_MSG_ID_SYSTEM_TIME,
                                         0, 0, 0, 0, 0, 0))
    ep = runner.endpoint
    assert ep.deferrable(setpoint) and ep.deferrable(hb)
    assert not ep.deferrable(ping) and not ep.deferrable(setpoint + hb) and not ep.deferrable(setpoint[:-1])
    assert runner.on_datagrams([(setpoint, GCS), (hb, GCS)], 0.0101) == [] and runner.deferred == 2
    assert v.time_s == 0.0 and ep.stats.rx_packets == 0                # noted, not handled yet
    out = _decode_all([(0.02, b) for b, _ in runner.on_datagrams([(ping, GCS)], 0.02)])
    assert [msg.get_type() for _, msg in out][:2] == ["COMMAND_ACK", "SYSTEM_TIME"]   # answered at once
    assert ep.stats.rx_packets == 3 and v.time_s == pytest.approx(0.02)   # the earlier two first, in order
    assert runner.deferred == 2


def test_runner_flies_the_same_when_deferrable_datagrams_do_not_wake_it() -> None:
    """Setpoints and heartbeats read at the next deadline with their arrival times (the kernel
    steering them to a quiet socket, vehicle_sim.steer): the same bytes sent at the same times,
    the same flight, far fewer wake-ups."""
    script = _Station().script(fly_s=6.0)
    v1, r1, sent1, wakes1 = _fly_runner(script, end_s=14.0)
    v2, r2, sent2, wakes2 = _fly_runner(script, end_s=14.0, quiet=True)
    assert [b for _, b in sent2] == [b for _, b in sent1]          # (a datagram may wake the loop a bit
    assert [round(w, 3) for w, _ in sent2] == [round(w, 3) for w, _ in sent1]   # before its late select)
    assert v2.truth == v1.truth and v2.estimate == v1.estimate
    assert r2.deferred == r1.deferred > 100 and wakes1 - wakes2 > 100   # one wake-up fewer for (nearly) each


def test_runner_spaces_ticks_at_high_speedup() -> None:
    script = [(t / 100.0, b) for t, b in _Station().script(fly_s=0.0)[:6]]   # the stream requests
    v, _, sent, _ = _fly_runner(script, end_s=0.1, speedup=100.0, late_s=0.0)
    times = sorted({m.time_boot_ms for _, m in _decode_all(sent) if m.get_type() == "ATTITUDE"})
    gaps = [b - a for a, b in itertools.pairwise(times)]
    assert v.time_s == pytest.approx(10.0, abs=0.01)
    assert gaps and min(gaps) >= 1000 * MIN_TICK_WALL_S * 100.0 - 1e-6 and max(gaps) <= 250


def test_pacer_at_a_slow_speedup_does_not_slip() -> None:
    pacer = Pacer(DT, 0.01, anchor_wall_s=0.0)     # one step per 0.25 s of wall time
    wall = 0.0
    while wall < 5.01:
        pacer.done(pacer.due(wall))
        wall += min(pacer.seconds_until_next(wall), 0.1) or 1e-4
    assert pacer.slips == 0 and pacer.steps_done == 20


def test_steps_to() -> None:
    assert steps_to(0.0, 0.0, DT) == 0
    assert steps_to(1.0, 1.0 - 1e-12, DT) == 0
    assert steps_to(0.0, 0.05, DT) == 20
    assert steps_to(0.0, 0.0501, DT) == 21
    assert steps_to(0.0, math.inf, DT) == NEVER
    for k in range(1, 2000):   # k·dt reached after exactly the steps computed, despite rounding
        assert steps_to(0.0, k * 0.05, DT) == 20 * k
        assert 20 * k * DT + EPS_S >= k * 0.05


def test_schedule_aligns_rates_on_sim_time_instants() -> None:
    M = mavlink2
    s = StreamSchedule({})
    s.set_interval(M.MAVLINK_MSG_ID_ATTITUDE, 0.05, 0.0123)
    s.set_interval(M.MAVLINK_MSG_ID_SYS_STATUS, 1.0, 0.0171)
    assert s.due(0.0171) == [M.MAVLINK_MSG_ID_HEARTBEAT, M.MAVLINK_MSG_ID_ATTITUDE, M.MAVLINK_MSG_ID_SYS_STATUS]
    sent: dict[int, list[float]] = {}
    t = 0.02
    while t < 3.0:
        for msg_id in s.due(t):
            sent.setdefault(msg_id, []).append(t)
        t = round(t + DT, 10)
    assert all(round(x / 0.05, 6).is_integer() for x in sent[M.MAVLINK_MSG_ID_ATTITUDE])
    assert sent[M.MAVLINK_MSG_ID_SYS_STATUS] == [1.0, 2.0] == sent[M.MAVLINK_MSG_ID_HEARTBEAT]
    assert len(sent[M.MAVLINK_MSG_ID_ATTITUDE]) == 59
    assert next_slot(1.0 - 1e-12, 0.05) == pytest.approx(1.05)
