"""Round trips from TIMESYNC, both ways. Sans-IO.

Our request carries ``ts1`` = our clock in nanoseconds and ``tc1`` = 0; a vehicle's reply echoes
``ts1``, so ``now − ts1`` is the round trip (in our clock: sim seconds when simulated). Only
replies to our own recent requests count (another station's share the key). A vehicle's own
request (PX4 sends them) is answered with our clock.
"""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from gcs.mavlink.codec import Message

NS_PER_S = 1_000_000_000


def _ns(now_s: float) -> int:
    return round(now_s * NS_PER_S)


class Timesync:
    """Our TIMESYNC requests, remembered for ``max_age_s`` so that their replies can be told apart."""

    def __init__(self, max_age_s: float) -> None:
        self.max_age_s = max_age_s
        self._sent: dict[int, float] = {}  # ts1 ns -> sent at (s)

    def request(self, now_s: float) -> Message:
        """The request to send every vehicle now (one for all)."""
        cutoff_s = now_s - self.max_age_s
        self._sent = {ts: t for ts, t in self._sent.items() if t >= cutoff_s}
        ts1 = _ns(now_s)
        self._sent[ts1] = now_s
        return mavlink2.MAVLink_timesync_message(0, ts1)

    @staticmethod
    def is_request(msg: Message) -> bool:
        return bool(msg.tc1 == 0)

    @staticmethod
    def answer(msg: Message, now_s: float) -> Message:
        """The reply to a vehicle's own request."""
        return mavlink2.MAVLink_timesync_message(_ns(now_s), msg.ts1)

    def round_trip_s(self, msg: Message, now_s: float) -> float | None:
        """The round trip a reply to one of our requests measures; None for somebody else's (or
        one from before a clock step)."""
        if msg.ts1 not in self._sent:
            return None
        rtt_s = float(now_s - msg.ts1 / NS_PER_S)
        return rtt_s if rtt_s >= 0 else None
