"""vehicle_sim.steer + udp: the kernel puts exactly the deferrable datagrams on the quiet socket
(real sockets on 127.0.0.1; skipped where the kernel cannot steer). That a datagram noted late
with its arrival time flies as if it had woken the loop: test_vehicle_pacer."""

from __future__ import annotations

import socket
import time
from collections.abc import Iterator

import pytest
from pymavlink.dialects.v10 import ardupilotmega as mavlink1
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from tests.support.wait import eventually
from vehicle_sim import steer
from vehicle_sim.endpoint import DEFERRABLE, Endpoint
from vehicle_sim.udp import UdpSocket
from vehicle_sim.vehicle import Vehicle

M = mavlink2


def _samples() -> list[bytes]:
    """Datagrams of every kind the classifier must tell apart."""
    mav = M.MAVLink(None, srcSystem=255, srcComponent=190)
    v1 = mavlink1.MAVLink(None, srcSystem=255, srcComponent=190)

    def p(msg: M.MAVLink_message) -> bytes:
        return bytes(msg.pack(mav))
    setpoint = p(mav.set_position_target_local_ned_encode(0, 1, 1, M.MAV_FRAME_LOCAL_NED, 1479, 0, 0, 0, 1, 0, 0,
                                                          0, 0, 0, 0, 0))
    hb = p(mav.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE))
    out = [setpoint, hb, p(mav.command_long_encode(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, 2, 0, 0, 0, 0, 0, 0)),
           p(mav.global_position_int_encode(1, 2, 3, 4, 5, 6, 7, 8, 9)),
           p(mav.follow_target_encode(1, 7, 1, 2, 3.0, [0.0] * 3, [0.0] * 3, [1.0, 0, 0, 0], [0.0] * 3, [0.0] * 3, 0)),
           p(mav.param_request_list_encode(1, 1)), p(mav.file_transfer_protocol_encode(0, 1, 1, [0] * 251)),
           b"", b"\xfd", b"\xfd\x09", b"garbage, not MAVLink", setpoint + hb, setpoint[:-1], setpoint + b"\0",
           hb[:11], bytes(v1.heartbeat_encode(6, 8, 0, 0, 4).pack(v1)),
           bytes(v1.command_long_encode(1, 1, 512, 0, 2, 0, 0, 0, 0, 0, 0).pack(v1))]
    sig = mav.signing
    sig.secret_key, sig.sign_outgoing, sig.link_id, sig.timestamp = b"k" * 32, True, 1, 5
    out += [p(mav.heartbeat_encode(6, 8, 0, 0, 4)), p(mav.command_long_encode(1, 1, 512, 0, 2, 0, 0, 0, 0, 0, 0))]
    return out


@pytest.fixture
def steered() -> Iterator[UdpSocket]:
    sock = UdpSocket("127.0.0.1", 0, quiet_ids=DEFERRABLE)
    try:
        if sock.quiet is None:
            pytest.skip("this kernel cannot steer datagrams between reuseport sockets (not Linux >= 4.5)")
        yield sock
    finally:
        sock.close()


Addr = tuple[str, int]


def _wait_for(sock: UdpSocket, n: int) -> tuple[list[tuple[bytes, Addr]], list[tuple[bytes, Addr, float]]]:
    main: list[tuple[bytes, Addr]] = []
    quiet: list[tuple[bytes, Addr, float]] = []

    def receive() -> None:
        time.sleep(0.01)
        main.extend(sock.recv_all())
        quiet.extend(sock.recv_quiet())
    eventually(lambda: len(main) + len(quiet) >= n, 5.0, f"{n} datagrams", between=receive,
               detail=lambda: (len(main), len(quiet)))
    return main, quiet


@pytest.mark.e2e
def test_kernel_steers_exactly_the_deferrable_frames_to_the_quiet_socket(steered: UdpSocket) -> None:
    ep = Endpoint(Vehicle(1), 1)
    samples = _samples()
    assert any(ep.deferrable(d) for d in samples) and any(not ep.deferrable(d) for d in samples)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
        # The first socket of a machine to ask for receive times makes the kernel stamp arrivals
        # a moment later (a deferred switch; until then it stamps at the read): warm up.
        tx.sendto(samples[1], steered.address)
        assert len(_wait_for(steered, 1)[1]) == 1
        time.sleep(0.1)  # the switch has no state to wait for: only later stamps tell (the assertion below)
        before = time.monotonic()
        for d in samples:
            tx.sendto(d, steered.address)
        after = time.monotonic()
        main, quiet = _wait_for(steered, len(samples))
    assert [d for d, _ in main] == [d for d in samples if not ep.deferrable(d)]   # each once, in order
    assert [d for d, _, _ in quiet] == [d for d in samples if ep.deferrable(d)]
    arrivals = [t for _, _, t in quiet]
    assert arrivals == sorted(arrivals) and before - 0.01 <= arrivals[0] and arrivals[-1] <= after + 0.01


@pytest.mark.e2e
def test_socket_filters_keep_one_kind_each() -> None:
    """What a datagram delivered to both sockets (broadcast, multicast) meets: one of them keeps it."""
    ep = Endpoint(Vehicle(1), 1)
    samples = _samples()
    # Sent last, kept by the socket under test (each keeps its own kind): once it is read, every
    # sample before it was either kept (and read) or dropped by the filter.
    other = M.MAVLink(None, srcSystem=254, srcComponent=190)
    end = {False: b"end", True: bytes(other.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0,
                                                              M.MAV_STATE_ACTIVE).pack(other))}
    assert ep.deferrable(end[True]) and not ep.deferrable(end[False]) and end[True] not in samples
    got: dict[bool, list[bytes]] = {}
    socks = []
    try:
        for quiet in (False, True):
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            socks.append(s)
            s.bind(("127.0.0.1", 0))
            keep = steer.keep_filter(DEFERRABLE, quiet=quiet)
            try:
                s.setsockopt(socket.SOL_SOCKET, steer.SO_ATTACH_FILTER, keep.fprog)
            except OSError:
                pytest.skip("no socket filters here (not Linux)")
            s.setblocking(False)
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
                for d in samples:
                    tx.sendto(d, s.getsockname())
                tx.sendto(end[quiet], s.getsockname())
            got[quiet] = []

            def receive(s: socket.socket = s, into: list[bytes] = got[quiet]) -> None:
                try:
                    into.append(s.recv(65535))
                except BlockingIOError:
                    time.sleep(0.01)
            eventually(lambda into=got[quiet], marker=end[quiet]: into[-1:] == [marker], 5.0, "the end marker",
                       between=receive)
            got[quiet].pop()
    finally:
        for s in socks:
            s.close()
    assert got[True] == [d for d in samples if ep.deferrable(d)]
    assert got[False] == [d for d in samples if not ep.deferrable(d)]


@pytest.mark.e2e
def test_a_steered_port_in_use_is_still_refused(steered: UdpSocket) -> None:
    with pytest.raises(OSError):
        UdpSocket("127.0.0.1", steered.address[1], quiet_ids=DEFERRABLE)


class _Pair:
    """A steered pair's two queues with chosen arrival times; the clock reads ``read_s``."""

    def __init__(self, main: list, quiet: list) -> None:
        self.main, self.quiet, self.sent = main, quiet, []

    def recv_main(self, clock):
        out, self.main = self.main, []
        return out

    def recv_quiet(self, clock):
        out, self.quiet = self.quiet, []
        return out

    def send_all(self, packets):
        self.sent += packets


class _Runner:
    def __init__(self) -> None:
        self.calls: list[tuple[str, list[bytes]]] = []

    def on_datagrams(self, datagrams, now):
        self.calls.append(("handled", [d for d, _ in datagrams]))
        return []

    def note(self, datagrams, now):
        self.calls.append(("noted", [d for d, _, _ in datagrams]))
        return []


def test_the_two_sockets_are_handed_over_in_arrival_order() -> None:
    """Signed links only accept growing timestamps: a setpoint handled before a command that came
    first made the command a replay (seen in CI: a dropped COMMAND_LONG). Quiet datagrams that came
    after the main socket was read wait for the next wake-up."""
    from vehicle_sim.udp import _serve_in_arrival_order

    a = ("127.0.0.1", 1)
    pair = _Pair(main=[(b"C1", a, 1.0), (b"C2", a, 3.0)],
                 quiet=[(b"S0", a, 0.5), (b"S1", a, 2.0), (b"S2", a, 3.5), (b"late", a, 9.0)])
    runner = _Runner()
    held = _serve_in_arrival_order(runner, pair, [], True, 5.0, clock=lambda: 5.0)  # type: ignore[arg-type]
    assert runner.calls == [("noted", [b"S0"]), ("handled", [b"C1"]), ("noted", [b"S1"]), ("handled", [b"C2"]),
                            ("noted", [b"S2"])]
    assert held == [(b"late", a, 9.0)]
    runner.calls.clear()
    held = _serve_in_arrival_order(runner, pair, held, False, 10.0, clock=lambda: 10.0)  # type: ignore[arg-type]
    assert runner.calls == [("noted", [b"late"])] and held == []
