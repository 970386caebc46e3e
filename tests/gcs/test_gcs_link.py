import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from gcs.mavlink.commands import CommandSpec
from gcs.mavlink.drops import DropKind
from gcs.mavlink.link import LinkConfig, LinkManager, UnknownVehicleError
from gcs.mavlink.streams import DEFAULT_STREAMS, STREAM_OFF, UNUSED_STREAMS, StreamMethod, StreamSpec
from tests.support.scripted_peer import ArduPilotPeer
from tests.support.wire import decode, decode_all, fake_vehicle, heartbeat, of_type, packet

GPI = mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
ATT = mavlink2.MAVLINK_MSG_ID_ATTITUDE


def _quiet_link(**overrides) -> LinkManager:
    """No stream requests, so the tests below see only what they cause."""
    return LinkManager(LinkConfig(streams=(), **overrides))


# -- discovery and demux ---------------------------------------------------------------------------
def test_vehicles_discovered_by_sysid_and_owner_peer():
    link = _quiet_link()
    v1, v2 = fake_vehicle(1), fake_vehicle(2)
    link.receive("A", heartbeat(v1), 0.0)
    link.receive("B", heartbeat(v2, autopilot=mavlink2.MAV_AUTOPILOT_PX4), 0.0)
    assert sorted(link.vehicles) == [1, 2]
    assert link.vehicle(1).peer_id == "A" and link.vehicle(2).peer_id == "B"
    assert link.vehicle(2).autopilot == mavlink2.MAV_AUTOPILOT_PX4


@pytest.mark.parametrize(
    ("sysid", "compid", "mav_type"),
    [
        (3, mavlink2.MAV_COMP_ID_CAMERA, mavlink2.MAV_TYPE_QUADROTOR),
        (3, 1, mavlink2.MAV_TYPE_GCS),
        (3, 1, mavlink2.MAV_TYPE_ONBOARD_CONTROLLER),
        (3, 1, mavlink2.MAV_TYPE_GIMBAL),
        (0, 1, mavlink2.MAV_TYPE_QUADROTOR),
    ],
)
def test_non_vehicle_heartbeats_ignored(sysid, compid, mav_type):
    link = _quiet_link()
    msgs = link.receive("A", heartbeat(fake_vehicle(sysid, compid), mav_type=mav_type), 0.0)
    assert [m.get_type() for m in msgs] == ["HEARTBEAT"]  # still delivered to the caller
    assert link.vehicles == {}


def test_demux_one_peer_carrying_two_vehicles():
    link = _quiet_link()
    v1, v2 = fake_vehicle(1), fake_vehicle(2)
    att = v2.attitude_encode(10, 0.1, 0.2, 0.3, 0, 0, 0)
    msgs = link.receive("router", heartbeat(v1) + heartbeat(v2) + packet(v2, att), 0.0)
    assert [(m.get_srcSystem(), m.get_type()) for m in msgs] == [(1, "HEARTBEAT"), (2, "HEARTBEAT"), (2, "ATTITUDE")]
    assert "ATTITUDE" in link.vehicle(2).latest and "ATTITUDE" not in link.vehicle(1).latest


def test_send_to_targets_only_the_owner_peer():
    link = _quiet_link()
    link.receive("A", heartbeat(fake_vehicle(1)), 0.0)
    link.receive("B", heartbeat(fake_vehicle(2)), 0.0)
    arm = mavlink2.MAVLink_command_long_message(2, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
    peer_id, data = link.send_to(2, arm)
    assert peer_id == "B"
    (msg,) = decode(data)
    assert (msg.target_system, msg.get_srcSystem(), msg.get_srcComponent()) == (2, 255, 190)
    with pytest.raises(UnknownVehicleError, match="sysid 9"):
        link.send_to(9, arm)


def test_a_live_vehicle_keeps_its_address_and_moves_only_after_a_silence():
    link = _quiet_link()
    v = fake_vehicle(1)
    hb = mavlink2.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)
    link.receive("A", heartbeat(v), 0.0)
    # The same sysid from elsewhere while it is alive (a spoofed or relayed HEARTBEAT): dropped.
    assert link.receive("B", heartbeat(v), 1.0) == []
    assert link.send_to(1, hb).peer_id == "A" and link.drop_log.totals[("B", DropKind.CLAIM)] == 1
    # Silent at A for longer than the link timeout: B is where it is now.
    assert link.receive("B", heartbeat(v), 1.0 + link.config.heartbeat_timeout_s + 0.1)
    assert link.send_to(1, hb).peer_id == "B"


def test_owner_follows_the_latest_heartbeat_when_configured_to():
    link = LinkManager(LinkConfig(streams=(), keep_address_while_alive=False))
    v = fake_vehicle(1)
    link.receive("A", heartbeat(v), 0.0)
    link.receive("B", heartbeat(v), 1.0)
    assert link.send_to(1, mavlink2.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)).peer_id == "B"


def test_only_configured_sysids_become_vehicles_and_strangers_get_nothing_back():
    link = LinkManager(LinkConfig(streams=DEFAULT_STREAMS, vehicle_sysids=frozenset({1, 2}), max_peers=8))
    link.receive("A", heartbeat(fake_vehicle(1)), 0.0)
    for i in range(100):  # 100 spoofed sysids from 100 source addresses
        link.receive(("spoof", i), heartbeat(fake_vehicle(10 + i)), 0.1)
    assert set(link.vehicles) == {1} and len(link.strangers) == 100
    assert len(link.peers) <= 8 and "A" in link.peers and link.evicted_peers >= 92  # bounded state
    out = link.tick(1.0)
    assert {o.peer_id for o in out} == {"A"}  # our HEARTBEAT and stream requests go to our vehicle only


def test_each_peer_has_its_own_seq():
    link = _quiet_link()
    link.receive("A", heartbeat(fake_vehicle(1)), 0.0)
    link.receive("B", heartbeat(fake_vehicle(2)), 0.0)
    hb = mavlink2.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)
    seqs = [decode(link.send_to(s, hb).data)[0].get_seq() for s in (1, 2, 1, 2)]
    assert seqs == [0, 0, 1, 1]


# -- statistics --------------------------------------------------------------------------------------
def test_loss_from_sequence_gaps_per_component():
    link = _quiet_link()
    ap, cam = fake_vehicle(1), fake_vehicle(1, mavlink2.MAV_COMP_ID_CAMERA)
    data = heartbeat(ap)  # seq 0
    att = ap.attitude_encode(0, 0, 0, 0, 0, 0, 0)
    data += packet(ap, att) + packet(cam, att) + packet(ap, att) + packet(cam, att)  # interleaved, no loss
    link.receive("A", data, 0.0)
    assert link.vehicle(1).stats.lost_messages == 0
    link.receive("A", packet(ap, att, seq=ap.seq + 3), 0.1)  # 3 lost
    link.receive("A", packet(ap, att, seq=254) + packet(ap, att) + packet(ap, att), 0.2)  # wrap 254,255,0
    stats = link.vehicle(1).stats
    assert stats.rx_messages == 9
    lost_before_254 = (254 - 6 - 1) % 256
    assert stats.lost_messages == 3 + lost_before_254
    assert stats.loss_ratio == pytest.approx(stats.lost_messages / (stats.lost_messages + 9))


def test_message_rate_and_last_heard():
    link = _quiet_link(rate_window_s=1.0)
    v = fake_vehicle(1)
    link.receive("A", heartbeat(v), 0.0)
    att = v.attitude_encode(0, 0, 0, 0, 0, 0, 0)
    for i in range(1, 41):
        link.receive("A", packet(v, att), i * 0.05)  # 20 Hz for 2 s
    assert link.message_rate_hz(1, 2.0) == pytest.approx(20.0)
    assert link.vehicle(1).stats.last_heard_s == pytest.approx(2.0)
    assert link.message_rate_hz(1, 10.0) == 0.0


def test_heartbeat_2hz_to_every_peer_as_gcs_on_a_grid_that_does_not_drift():
    link = _quiet_link()
    link.add_peer("udpout")
    link.receive("A", heartbeat(fake_vehicle(1)), 0.0)
    sent = link.tick(0.0) + link.tick(0.25) + link.tick(0.49) + link.tick(0.5)
    hbs = [(o.peer_id, m) for o in sent for m in decode(o.data) if m.get_type() == "HEARTBEAT"]
    assert sorted(p for p, _ in hbs) == ["A", "A", "udpout", "udpout"]
    # Ticks at 20 Hz that come a little late do not push the grid: 20 s give 40 HEARTBEATs each.
    t, n = 0.5, 0
    while t < 20.45:
        t += 0.05 + 0.004  # late ticks
        n += sum(1 for o in link.tick(t) for m in decode(o.data) if m.get_type() == "HEARTBEAT" and o.peer_id == "A")
    assert n in (round((t - 0.5) / 0.5) - 1, round((t - 0.5) / 0.5)), (n, t)
    _, msg = hbs[0]
    assert (msg.type, msg.autopilot) == (mavlink2.MAV_TYPE_GCS, mavlink2.MAV_AUTOPILOT_INVALID)


def test_timesync_rtt_and_foreign_replies_ignored():
    link = _quiet_link()
    v = fake_vehicle(1)
    link.receive("A", heartbeat(v), 0.0)
    (req,) = of_type(decode_all(link.tick(2.0)), "TIMESYNC")
    assert req.tc1 == 0
    link.receive("A", packet(v, v.timesync_encode(123, req.ts1 + 7)), 2.01)  # not one of ours
    assert link.vehicle(1).stats.rtt_s is None
    link.receive("A", packet(v, v.timesync_encode(123, req.ts1)), 2.04)
    assert link.vehicle(1).stats.rtt_s == pytest.approx(0.04)


def test_vehicle_timesync_request_is_answered_on_its_peer():
    link = _quiet_link()
    v = fake_vehicle(1)
    link.receive("A", heartbeat(v) + packet(v, v.timesync_encode(0, 555)), 3.0)
    (reply,) = of_type(decode_all(link.data_to_send()), "TIMESYNC")
    assert (reply.tc1, reply.ts1) == (3_000_000_000, 555)


def test_link_loss_cancels_commands():
    link = _quiet_link()
    link.receive("A", heartbeat(fake_vehicle(1)), 0.0)
    txn = link.submit_command(1, CommandSpec.make(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1), 0.0,
                              max_attempts=100)
    link.tick(3.0)
    assert link.is_connected(1, 3.0) and not txn.done
    link.tick(3.6)
    assert not link.is_connected(1, 3.6)
    assert txn.done and "link lost" in str(txn.error)


# -- streams -----------------------------------------------------------------------------------------
def _stream_link(**overrides) -> LinkManager:
    return LinkManager(LinkConfig(streams=(StreamSpec(GPI, 100_000), StreamSpec(ATT, 100_000)), **overrides))


def test_streams_requested_per_message_id(net):
    net.link = _stream_link()
    peer = net.attach("A", ArduPilotPeer(1))
    net.run(1.0)
    intervals = [(c.param1, c.param2) for c in peer.received_of("COMMAND_LONG")
                 if c.command == mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL]
    assert intervals == [(GPI, 100_000), (ATT, 100_000)]
    assert peer.intervals_us == {GPI: 100_000, ATT: 100_000}
    assert not peer.received_of("REQUEST_DATA_STREAM")
    streams = net.link.vehicle(1).streams
    assert streams[GPI].rx_count >= 5 and streams[ATT].method is StreamMethod.MESSAGE_INTERVAL


@pytest.mark.parametrize("refusal", [mavlink2.MAV_RESULT_UNSUPPORTED, mavlink2.MAV_RESULT_DENIED, None])
def test_fallback_to_request_data_stream(net, refusal):
    net.link = _stream_link()
    peer = net.attach("A", ArduPilotPeer(1, interval_result=refusal))
    net.run(4.0)
    groups = {r.req_stream_id: r.req_message_rate for r in peer.received_of("REQUEST_DATA_STREAM")}
    assert groups == {mavlink2.MAV_DATA_STREAM_POSITION: 10, mavlink2.MAV_DATA_STREAM_EXTRA1: 10}
    assert net.link.vehicle(1).streams[GPI].method is StreamMethod.DATA_STREAM
    assert net.link.vehicle(1).streams[GPI].rx_count > 0


def test_quiet_stream_is_rerequested_after_three_intervals(net):
    net.link = _stream_link()
    peer = net.attach("A", ArduPilotPeer(1))
    net.run(1.0)

    def gpi_requests():
        return [c for c in peer.received_of("COMMAND_LONG")
                if c.command == mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL and c.param1 == GPI]

    assert len(gpi_requests()) == 1
    peer.silenced.add(GPI)
    last_rx_s = net.link.vehicle(1).streams[GPI].last_rx_s
    net.run(last_rx_s + 0.29)
    assert len(gpi_requests()) == 1
    net.run(last_rx_s + 0.32)
    assert len(gpi_requests()) == 2
    assert len([c for c in peer.received_of("COMMAND_LONG") if c.param1 == ATT]) == 1  # the live one is left alone
    peer.silenced.clear()
    net.run(3.0)
    assert len(gpi_requests()) == 2


def test_accepted_but_never_delivered_falls_back_to_group(net):
    net.link = _stream_link()
    peer = net.attach("A", ArduPilotPeer(1))
    peer.silenced.add(GPI)  # ACKs SET_MESSAGE_INTERVAL but never sends the message
    net.run(2.0)
    assert peer.data_streams.get(mavlink2.MAV_DATA_STREAM_POSITION) == 10


def test_a_forgotten_vehicle_fails_its_commands_and_is_rediscovered():
    link = _quiet_link()
    v = fake_vehicle(1)
    link.receive("A", heartbeat(v), 0.0)
    txn = link.submit_command(1, CommandSpec.make(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1), 0.0)
    link.forget_vehicle(1, "gone")
    assert txn.done and not txn.accepted and "gone" in str(txn.error)
    assert link.vehicles == {} and not link.is_connected(1, 0.1)
    with pytest.raises(UnknownVehicleError):
        link.submit_command(1, CommandSpec.make(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1), 0.1)
    link.tick(0.2)
    link.receive("A", heartbeat(v), 0.3)
    assert link.is_connected(1, 0.3)


def test_a_vehicle_removed_from_the_table_does_not_break_tick():
    link = _quiet_link()
    link.receive("A", heartbeat(fake_vehicle(1)), 0.0)
    del link.vehicles[1]
    link.tick(0.1)  # no KeyError: it counts as lost
    assert not link.is_connected(1, 0.1)


def test_a_vehicle_whose_heartbeats_are_lost_but_whose_telemetry_flows_is_still_connected():
    link = _quiet_link()
    v = fake_vehicle(1)
    link.receive("A", heartbeat(v), 0.0)
    for k in range(1, 100):  # 5 s of 20 Hz telemetry, no HEARTBEAT (lost on a bad radio)
        link.receive("A", packet(v, v.attitude_encode(k * 50, 0, 0, 0, 0, 0, 0)), k * 0.05)
    assert link.is_connected(1, 5.0)
    assert not link.is_connected(1, 5.0 + link.config.heartbeat_timeout_s + 0.1)  # then silence: lost


# -- streams nobody reads: turned off ----------------------------------------------------------------
LPN = mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED
VFR = mavlink2.MAVLINK_MSG_ID_VFR_HUD


def _off_link(**overrides) -> LinkManager:
    return LinkManager(LinkConfig(streams=(StreamSpec(GPI, 100_000), StreamSpec(LPN, STREAM_OFF),
                                           StreamSpec(VFR, STREAM_OFF)), **overrides))


def _defaults_on(peer: ArduPilotPeer) -> ArduPilotPeer:
    """As a vehicle's SR0_* rates stream them before anyone asks."""
    peer.intervals_us.update({LPN: 100_000, VFR: 250_000})
    return peer


def _interval_requests(peer, msg_id: int) -> list[int]:
    return [int(c.param2) for c in peer.received_of("COMMAND_LONG")
            if c.command == mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL and c.param1 == msg_id]


def test_streams_nobody_reads_are_turned_off_with_set_message_interval_minus_one(net):
    net.link = _off_link()
    peer = net.attach("A", _defaults_on(ArduPilotPeer(1)))
    net.run(2.0)
    assert _interval_requests(peer, GPI) == [100_000]
    assert _interval_requests(peer, LPN) == [STREAM_OFF] and _interval_requests(peer, VFR) == [STREAM_OFF]
    assert peer.intervals_us[LPN] == STREAM_OFF and peer.intervals_us[VFR] == STREAM_OFF
    assert not peer.received_of("REQUEST_DATA_STREAM")  # no group request: it could not stop one message
    streams = net.link.vehicle(1).streams
    heard = streams[LPN].rx_count
    assert heard >= 1  # it came until it was asked to stop
    net.run(5.0)
    assert streams[LPN].rx_count == heard and streams[VFR].rx_count <= 2  # stopped
    assert streams[GPI].rx_count > 30  # what the gcs reads still comes
    assert len(_interval_requests(peer, LPN)) == 1  # and it is not asked again while quiet


@pytest.mark.parametrize("refusal", [mavlink2.MAV_RESULT_DENIED, mavlink2.MAV_RESULT_FAILED, None])
def test_a_refused_stop_leaves_the_stream_on_and_is_not_asked_again(net, refusal):
    net.link = _off_link()
    peer = net.attach("A", _defaults_on(ArduPilotPeer(1, interval_result=refusal)))
    net.run(6.0)
    streams = net.link.vehicle(1).streams
    assert len(_interval_requests(peer, LPN)) <= 1 and streams[LPN].given_up
    assert streams[LPN].rx_count > 30  # still comes: nothing lost but bandwidth
    groups = {r.req_stream_id for r in peer.received_of("REQUEST_DATA_STREAM")}
    assert mavlink2.MAV_DATA_STREAM_EXTRA2 not in groups  # VFR_HUD's group is never asked for


def test_a_stream_that_comes_back_is_turned_off_again_but_not_forever(net):
    net.link = _off_link()
    peer = net.attach("A", _defaults_on(ArduPilotPeer(1)))
    net.run(2.0)
    assert peer.intervals_us[LPN] == STREAM_OFF
    peer.intervals_us[LPN] = 100_000  # on again (another station's REQUEST_DATA_STREAM, a reboot)
    net.run(5.0)
    assert _interval_requests(peer, LPN) == [STREAM_OFF, STREAM_OFF] and peer.intervals_us[LPN] == STREAM_OFF

    # A vehicle that ACKs the stop but keeps sending: asked stream_off_attempts times in a row, then left on.
    stubborn = _defaults_on(ArduPilotPeer(2))
    stubborn.set_message_interval = lambda msg_id, interval_us: (  # type: ignore[method-assign]
        mavlink2.MAV_RESULT_ACCEPTED if interval_us < 0 else ArduPilotPeer.set_message_interval(
            stubborn, msg_id, interval_us))
    net.attach("B", stubborn)
    net.run(20.0)
    attempts = net.link.config.stream_off_attempts
    assert len(_interval_requests(stubborn, LPN)) == attempts and net.link.vehicle(2).streams[LPN].given_up
    net.run(25.0)
    assert len(_interval_requests(stubborn, LPN)) == attempts


def test_the_station_turns_unused_streams_off_unless_out_stations_get_the_telemetry(tmp_path):
    from gcs.config import load_config
    from gcs.shell.station import GroundStation, RunOptions

    cfg = load_config()
    alone = GroundStation(cfg, RunOptions(speedup=1.0, log_dir=tmp_path, listen="udpin:127.0.0.1:0"))
    assert alone.link.config.streams == DEFAULT_STREAMS + UNUSED_STREAMS
    assert {s.msg_id for s in UNUSED_STREAMS} == {LPN, VFR, mavlink2.MAVLINK_MSG_ID_SYSTEM_TIME,
                                                  mavlink2.MAVLINK_MSG_ID_BATTERY_STATUS,
                                                  mavlink2.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED}
    assert all(s.off for s in UNUSED_STREAMS) and not any(s.off for s in DEFAULT_STREAMS)
    observed = GroundStation(cfg, RunOptions(speedup=1.0, log_dir=tmp_path, listen="udpin:127.0.0.1:0",
                                             out=("udp:127.0.0.1:14551",)))
    assert observed.link.config.streams == DEFAULT_STREAMS  # a QGC there wants them
