import logging
import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from gcs.mavlink.commands import CommandError, CommandQueue, CommandSpec, CommandState, CommandTransaction
from tests.support.wire import decode, fake_vehicle, packet

TAKEOFF = CommandSpec.make(mavlink2.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 10.0)


def ack(sysid: int, command: int, result: int, *, target_system: int = 255, compid: int = 1):
    mav = fake_vehicle(sysid, compid)
    (msg,) = decode(packet(mav, mav.command_ack_encode(command, result, 0, 0, target_system, 190)))
    return msg


def test_accepted_on_matching_ack():
    txn = CommandTransaction(3, TAKEOFF)
    msg = txn.start(0.0)
    assert (msg.get_type(), msg.target_system, msg.command, msg.param7) == ("COMMAND_LONG", 3, 22, 10.0)
    assert txn.on_message(ack(3, mavlink2.MAV_CMD_NAV_TAKEOFF, mavlink2.MAV_RESULT_ACCEPTED), 0.1)
    assert txn.accepted and txn.error is None
    txn.result_or_raise()


@pytest.mark.parametrize(
    "wrong",
    [
        ack(2, mavlink2.MAV_CMD_NAV_TAKEOFF, mavlink2.MAV_RESULT_ACCEPTED),  # other vehicle
        ack(3, mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, mavlink2.MAV_RESULT_ACCEPTED),  # other command
        ack(3, mavlink2.MAV_CMD_NAV_TAKEOFF, mavlink2.MAV_RESULT_ACCEPTED, target_system=245),  # other GCS
        ack(3, mavlink2.MAV_CMD_NAV_TAKEOFF, mavlink2.MAV_RESULT_ACCEPTED, compid=154),  # other component
    ],
    ids=["other-vehicle", "other-command", "other-gcs", "other-component"],
)
def test_foreign_ack_does_not_complete(wrong):
    txn = CommandTransaction(3, TAKEOFF)
    txn.start(0.0)
    assert not txn.on_message(wrong, 0.1)
    assert not txn.done


def test_retries_every_half_second_with_confirmation_then_times_out():
    txn = CommandTransaction(3, TAKEOFF)
    sent = [txn.start(0.0)]
    for now_s in (0.1, 0.2, 0.49):
        assert txn.poll(now_s) is None
    sent.append(txn.poll(0.5))
    assert txn.poll(0.7) is None
    sent.append(txn.poll(1.0))
    assert [m.confirmation for m in sent] == [0, 1, 2]
    assert txn.poll(1.4) is None and not txn.done
    assert txn.poll(1.5) is None
    assert txn.done and txn.state is CommandState.DONE
    with pytest.raises(CommandError) as err:
        txn.result_or_raise()
    assert err.value.timed_out and err.value.attempts == 3
    assert "vehicle 3" in str(err.value) and "MAV_CMD_NAV_TAKEOFF" in str(err.value)


def test_late_ack_on_retry_is_accepted():
    txn = CommandTransaction(3, TAKEOFF)
    txn.start(0.0)
    txn.poll(0.5)
    assert txn.on_message(ack(3, 22, mavlink2.MAV_RESULT_ACCEPTED), 0.8)
    assert txn.accepted and txn.attempts == 2


def test_refusal_names_vehicle_command_and_result():
    txn = CommandTransaction(5, TAKEOFF)
    txn.start(0.0)
    txn.on_message(ack(5, 22, mavlink2.MAV_RESULT_FAILED), 0.1)
    assert txn.done and not txn.accepted
    with pytest.raises(CommandError, match=r"vehicle 5: MAV_CMD_NAV_TAKEOFF failed: MAV_RESULT_FAILED"):
        txn.result_or_raise()
    assert txn.error.result_name == "MAV_RESULT_FAILED" and not txn.error.timed_out


def test_in_progress_stops_resends_and_waits_for_final_ack():
    txn = CommandTransaction(1, TAKEOFF, in_progress_timeout_s=2.0)
    txn.start(0.0)
    txn.on_message(ack(1, 22, mavlink2.MAV_RESULT_IN_PROGRESS), 0.1)
    assert txn.poll(0.6) is None and txn.poll(1.2) is None and not txn.done
    txn.on_message(ack(1, 22, mavlink2.MAV_RESULT_ACCEPTED), 1.5)
    assert txn.accepted


def test_done_callback_fires_once():
    seen = []
    txn = CommandTransaction(1, TAKEOFF)
    txn.add_done_callback(seen.append)
    txn.start(0.0)
    txn.on_message(ack(1, 22, mavlink2.MAV_RESULT_ACCEPTED), 0.1)
    txn.on_message(ack(1, 22, mavlink2.MAV_RESULT_ACCEPTED), 0.2)
    assert seen == [txn]


def test_a_raising_done_callback_is_logged_and_the_others_still_run(caplog):
    seen = []
    txn = CommandTransaction(1, TAKEOFF)
    txn.add_done_callback(lambda t: [][0])
    txn.add_done_callback(seen.append)
    txn.start(0.0)
    assert txn.on_message(ack(1, 22, mavlink2.MAV_RESULT_ACCEPTED), 0.1)
    assert seen == [txn] and txn.accepted
    (record,) = [r for r in caplog.records if r.name == "gcs.mavlink.commands"]
    assert record.levelno == logging.ERROR and "done callback raised IndexError" in record.getMessage()


def test_command_int_encoding():
    spec = CommandSpec.make(mavlink2.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 12.5, use_int=True)
    msg = CommandTransaction(2, spec).start(0.0)
    assert msg.get_type() == "COMMAND_INT"
    assert (msg.frame, msg.command, msg.z) == (mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT, 22, 12.5)


def test_spec_fill_nan_for_px4_style():
    spec = CommandSpec.make(mavlink2.MAV_CMD_NAV_LAND, fill=math.nan)
    assert all(math.isnan(p) for p in spec.params)
    with pytest.raises(ValueError):
        CommandSpec(mavlink2.MAV_CMD_NAV_LAND, (0.0,) * 3)


def test_queue_serialises_same_vehicle_and_command():
    q = CommandQueue()
    interval = mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL
    a = CommandTransaction(1, CommandSpec.make(interval, 33, 50_000))
    b = CommandTransaction(1, CommandSpec.make(interval, 30, 50_000))
    other = CommandTransaction(2, CommandSpec.make(interval, 33, 50_000))
    assert [m.param1 for _, m in q.submit(a, 0.0)] == [33]
    assert q.submit(b, 0.0) == []
    assert [(s, m.param1) for s, m in q.submit(other, 0.0)] == [(2, 33)]
    nxt = q.on_message(ack(1, interval, mavlink2.MAV_RESULT_ACCEPTED), 0.1)
    assert a.accepted and not b.done
    assert [(s, m.param1) for s, m in nxt] == [(1, 30)]
    assert not other.done


def test_queue_poll_resends_and_times_out_then_starts_next():
    q = CommandQueue()
    arm = CommandSpec.make(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    first, second = CommandTransaction(1, arm), CommandTransaction(1, arm)
    q.submit(first, 0.0)
    q.submit(second, 0.0)
    assert [m.confirmation for _, m in q.poll(0.5)] == [1]
    assert [m.confirmation for _, m in q.poll(1.0)] == [2]
    started = q.poll(1.5)
    assert first.done and first.error.timed_out
    assert [m.confirmation for _, m in started] == [0] and not second.done


def test_cancel_vehicle_fails_pending():
    q = CommandQueue()
    txn = CommandTransaction(4, TAKEOFF)
    q.submit(txn, 0.0)
    q.cancel_vehicle(4, "link lost")
    assert txn.done and "link lost" in str(txn.error)
    assert q.in_flight() == []
