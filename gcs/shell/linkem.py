"""``python -m gcs.shell.linkem``: a UDP link emulator (impairment proxy) to put between vehicles
and a ground station, because the kernel's netem is not available here.

    vehicle_sim --gcs 127.0.0.1:14551 ──► linkem --listen 127.0.0.1:14551 ──► gcs --listen udpin:127.0.0.1:14550
                                                 --to 127.0.0.1:14550

It listens on one UDP address for the vehicle side and forwards every datagram to the gcs
address; the gcs's replies go back to the vehicle that sent. Each vehicle source address gets its
own upstream socket (an ephemeral port), so the gcs sees one peer per vehicle, as on a real
network; at most ``--max-sources`` of them are kept, the least recently heard is closed first.
One ``gcs.mavlink.impairment.ImpairedPath`` per direction (``up``: vehicles → gcs, ``down``:
gcs → vehicles, shared by all vehicles of that direction) decides what is dropped, corrupted,
duplicated and when each datagram goes out. This module is the command (its flags and the
run); the sockets, the timers and the counters are ``gcs.shell.linkem_proxy``. Blackout windows
are in seconds since linkem started.

Counters (received, delivered, dropped, duplicated, corrupted, ... per direction) are printed to
stdout at exit (SIGINT, SIGTERM: exit 0), on SIGUSR1 and every ``--stats-every`` seconds.
"""

from __future__ import annotations

import argparse
import asyncio
import math
import signal
import sys
from collections.abc import Callable, Sequence
from typing import Any, NoReturn

from gcs.mavlink.impairment import Impairment, parse_blackout
from gcs.shell.linkem_proxy import DEFAULT_MAX_PENDING, DEFAULT_MAX_SOURCES, LinkEmulator, format_addr

DEFAULT_LISTEN = "127.0.0.1:14551"
DEFAULT_TO = "127.0.0.1:14550"


# --- the command -------------------------------------------------------------------------------

class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # one line, exit 2
        self.exit(2, f"linkem: error: {message} (see --help)\n")


def host_port(text: str, *, allow_zero: bool = False) -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    host = host.strip("[]")
    if not sep or not host:
        raise argparse.ArgumentTypeError(f"{text!r} is not HOST:PORT")
    try:
        number = int(port)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: port {port!r} is not a number") from None
    if not ((0 if allow_zero else 1) <= number <= 65535):
        raise argparse.ArgumentTypeError(f"{text!r}: port must be {0 if allow_zero else 1}-65535")
    return host, number


def _listen_address(text: str) -> tuple[str, int]:
    return host_port(text, allow_zero=True)


def _to_address(text: str) -> tuple[str, int]:
    return host_port(text)


def probability(text: str) -> float:
    """``0.2`` or ``20%``."""
    try:
        value = float(text[:-1]) / 100.0 if text.endswith("%") else float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a probability (0.2 or 20%)") from None
    if not (math.isfinite(value) and 0.0 <= value <= 1.0):
        raise argparse.ArgumentTypeError(f"{text!r} is not in [0, 1] (0-100%)")
    return value


def _at_least(text: str, minimum: float, noun: str, unit: str) -> float:
    """A finite number >= ``minimum`` (``noun`` and ``unit`` name it in the error)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of {noun}") from None
    if not (math.isfinite(value) and value >= minimum):
        raise argparse.ArgumentTypeError(f"{text!r} must be >= {minimum:g} {unit}")
    return value


def milliseconds(text: str) -> float:
    return _at_least(text, 0.0, "milliseconds", "ms")


def burst_length(text: str) -> float:
    return _at_least(text, 1.0, "datagrams", "datagram")


def blackout(text: str) -> tuple[float, float]:
    try:
        return parse_blackout(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text!r} must be >= 1")
    return value


def seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of seconds") from None
    if not (math.isfinite(value) and value >= 0.0):
        raise argparse.ArgumentTypeError(f"{text!r} must be >= 0 s")
    return value


# (flag, dest, type, metavar, help) of the settings that exist both ways and per direction.
_IMPAIRMENTS: list[tuple[str, str, Callable[[str], Any], str, str]] = [
    ("loss", "loss", probability, "P",
     "drop probability per datagram, 0-1 or a percentage (Bernoulli; see --loss-burst)"),
    ("loss-burst", "loss_burst", burst_length, "N",
     "make losses come in bursts of N datagrams on average (Gilbert model, same mean loss); "
     "N must be >= max(1, P/(1-P))"),
    ("delay-ms", "delay_ms", milliseconds, "MS", "one-way delay"),
    ("jitter-ms", "jitter_ms", milliseconds, "MS",
     "the delay varies uniformly within ±MS (jitter larger than the gap between datagrams reorders "
     "them, as netem does, unless --in-order)"),
    ("duplicate", "duplicate", probability, "P",
     "probability that a datagram is sent twice (the copy gets its own delay draw)"),
    ("reorder", "reorder", probability, "P",
     "probability that a datagram is held back --reorder-ms longer, so later ones overtake it"),
    ("reorder-ms", "reorder_ms", milliseconds, "MS", "extra delay of a reordered datagram (default 50)"),
    ("corrupt", "corrupt", probability, "P",
     "probability that one byte of a datagram is changed (XOR with a random non-zero value)"),
    ("seed", "seed", int, "N", "seed of the random streams (default 0; down uses seed + 1 unless --down-seed)"),
]


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="python -m gcs.shell.linkem",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description=(
            "skein's link emulator: a UDP proxy between vehicles and a ground station that loses,\n"
            "delays, jitters, duplicates, reorders and corrupts datagrams and goes dark in blackout\n"
            "windows, per direction (up: vehicles -> gcs, down: gcs -> vehicles), seeded and\n"
            "deterministic. Each vehicle source address gets its own upstream socket, so the gcs\n"
            "sees one peer per vehicle; replies go back to the vehicle that sent."),
        epilog=(
            "example (three vehicles through 20 % loss and 100 ± 30 ms each way):\n"
            "  python -m gcs.shell.linkem --listen 127.0.0.1:14551 --to 127.0.0.1:14550 \\\n"
            "      --loss 0.2 --delay-ms 100 --jitter-ms 30 --seed 1\n"
            "  gcs --headless --config configs/paper.toml --listen udpin:127.0.0.1:14550\n"
            "  vehicle_sim --sysid N --gcs 127.0.0.1:14551 --port 1456N --home ...   (N = 1, 2, 3)\n"
            "(gcs --spawn points its vehicles at the gcs itself, not at the proxy: start them by hand.)\n"
            "\n"
            "model: blackout, then loss, corruption, delay + uniform jitter, reordering, duplication;\n"
            "each concern has its own random stream, so adding a delay does not change which datagrams\n"
            "are lost. Blackout windows are seconds since linkem started.\n"
            "\n"
            "counters (received, delivered, dropped, duplicated, corrupted, reordered, pending, send\n"
            "errors per direction; sources) go to stdout at exit, on SIGUSR1 and every --stats-every s.\n"
            "\n"
            "exit status: 0 after SIGINT/SIGTERM (counters printed); 2 bad input (flags, an address\n"
            "that does not resolve, a port in use); 1 an unexpected error."),
    )
    p.add_argument("--listen", type=_listen_address, default=_listen_address(DEFAULT_LISTEN), metavar="HOST:PORT",
                   help=f"UDP address the vehicles send to (default {DEFAULT_LISTEN}; port 0: any free port, "
                        "printed at start)")
    p.add_argument("--to", type=_to_address, default=_to_address(DEFAULT_TO), metavar="HOST:PORT",
                   help=f"the ground station's UDP address (default {DEFAULT_TO})")
    both = p.add_argument_group("impairments, both directions")
    for flag, dest, kind, metavar, text in _IMPAIRMENTS:
        both.add_argument(f"--{flag}", dest=dest, type=kind, default=None, metavar=metavar, help=text)
    both.add_argument("--in-order", dest="in_order", action="store_true", default=None,
                      help="jitter never reorders: a datagram is not sent before the previous one "
                           "(only --reorder does)")
    both.add_argument("--blackout", dest="blackout", type=blackout, action="append", default=None,
                      metavar="START:END", help="drop everything from START to END seconds after start, "
                                                "repeatable (e.g. 30:35)")
    for direction, label in (("up", "vehicles -> gcs"), ("down", "gcs -> vehicles")):
        g = p.add_argument_group(f"{direction} only ({label}): each overrides the setting above")
        for flag, dest, kind, metavar, _ in _IMPAIRMENTS:
            g.add_argument(f"--{direction}-{flag}", dest=f"{direction}_{dest}", type=kind, default=None,
                           metavar=metavar, help=f"--{flag} for {direction} only")
        g.add_argument(f"--{direction}-in-order", dest=f"{direction}_in_order",
                       action=argparse.BooleanOptionalAction, default=None, help=f"--in-order for {direction} only")
        g.add_argument(f"--{direction}-blackout", dest=f"{direction}_blackout", type=blackout, action="append",
                       default=None, metavar="START:END",
                       help=f"--blackout for {direction} only (replaces the --blackout windows), repeatable")
    other = p.add_argument_group("the proxy")
    other.add_argument("--max-sources", type=positive_int, default=DEFAULT_MAX_SOURCES, metavar="N",
                       help=f"vehicle source addresses kept (each has an upstream socket); past N the least "
                            f"recently heard is closed (default {DEFAULT_MAX_SOURCES})")
    other.add_argument("--max-pending", type=positive_int, default=DEFAULT_MAX_PENDING, metavar="N",
                       help=f"datagrams waiting for their delivery time per direction; more are dropped "
                            f"and counted as 'queue full' (default {DEFAULT_MAX_PENDING})")
    other.add_argument("--stats-every", type=seconds, default=0.0, metavar="S",
                       help="also print the counters every S seconds (default 0: only at exit and on SIGUSR1)")
    return p


def impairments(args: argparse.Namespace) -> tuple[Impairment, Impairment]:
    """The two directions' models from the parsed flags (ValueError for combinations the model refuses)."""
    out = []
    for direction, seed_offset in (("up", 0), ("down", 1)):
        def get(dest: str, default: Any, direction: str = direction) -> Any:
            own = getattr(args, f"{direction}_{dest}")
            if own is not None:
                return own
            common = getattr(args, dest)
            return default if common is None else common
        seed = getattr(args, f"{direction}_seed")
        if seed is None:
            seed = (args.seed or 0) + seed_offset
        try:
            out.append(Impairment(
                loss=get("loss", 0.0), loss_burst=get("loss_burst", None),
                delay_s=get("delay_ms", 0.0) / 1e3, jitter_s=get("jitter_ms", 0.0) / 1e3,
                duplicate=get("duplicate", 0.0), reorder=get("reorder", 0.0),
                reorder_delay_s=get("reorder_ms", 50.0) / 1e3, corrupt=get("corrupt", 0.0),
                blackouts=get("blackout", []), in_order=bool(get("in_order", False)), seed=seed))
        except ValueError as e:
            raise ValueError(f"{direction}: {e}") from None
    return out[0], out[1]



async def serve(args: argparse.Namespace, up: Impairment, down: Impairment) -> None:
    loop = asyncio.get_running_loop()
    em = LinkEmulator(loop, args.listen, args.to, up, down, max_sources=args.max_sources,
                      max_pending=args.max_pending)
    stop = asyncio.Event()

    def report() -> None:
        print("\n".join(em.summary()), flush=True)

    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)
    loop.add_signal_handler(signal.SIGUSR1, report)
    em.open()
    print(f"linkem: listening on {format_addr(em.listen_addr)} (vehicles), forwarding to "
          f"{format_addr(em.to_addr)} (gcs)", flush=True)
    print(f"linkem up (vehicles -> gcs): {up.describe()}", flush=True)
    print(f"linkem down (gcs -> vehicles): {down.describe()}", flush=True)
    try:
        while True:
            try:
                await asyncio.wait_for(stop.wait(), timeout=args.stats_every or None)
                break
            except TimeoutError:
                report()
    finally:
        report()  # pending: what was still waiting for its delivery time, now dropped
        em.close()


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        up, down = impairments(args)
    except ValueError as e:
        parser.error(str(e))
    try:
        asyncio.run(serve(args, up, down))
    except OSError as e:  # a port in use, a host that does not resolve
        print(f"linkem: error: {e}", file=sys.stderr, flush=True)
        return 2
    except KeyboardInterrupt:  # before the handlers were installed
        return 0
    return 0


if __name__ == "__main__":
    sys.exit(main())
