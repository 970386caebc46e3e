"""``vehicle_sim``: one simulated ArduCopter-like quadrotor speaking MAVLink 2 over UDP.

    vehicle_sim --sysid 2 --home -35.363262,149.165237,584,0 --speedup 5

Bad arguments, a port in use or a bad config file give a one-line error on stderr and exit
status 2; any other fatal error a one-line error and exit status 1. ``--debug`` adds the
traceback to either (and sets the log level to DEBUG). SIGINT and SIGTERM shut down cleanly
(exit 0). Log lines (stdlib ``logging``, default level WARNING, ``--log-level``) go to stderr.
"""

from __future__ import annotations

import argparse
import logging
import math
import os
import re
import signal
import socket
import sys
import textwrap
import time
import tomllib
from collections.abc import Sequence
from pathlib import Path
from types import FrameType
from typing import NoReturn

from mavwire import CMDLINE_WARNING, ENV_VAR, Signing, key_from_passphrase, loose_permissions, read_passphrase_file
from vehicle_sim import kernels
from vehicle_sim.endpoint import DEFERRABLE, Endpoint
from vehicle_sim.pacer import Pacer
from vehicle_sim.params import ParamStore
from vehicle_sim.px4.endpoint import Px4Endpoint
from vehicle_sim.px4.params import px4_store
from vehicle_sim.px4.vehicle import Px4Vehicle
from vehicle_sim.telemetry import Home
from vehicle_sim.udp import UdpSocket, serve
from vehicle_sim.vehicle import Vehicle

logger = logging.getLogger("vehicle_sim.cli")   # not __name__: that is "__main__" under python -m

DEFAULT_GCS = "127.0.0.1:14550"
LOG_LEVELS = ("DEBUG", "INFO", "WARNING", "ERROR", "CRITICAL")
LOG_FORMAT = "%(asctime)s vehicle_sim[{sysid}] %(levelname)s %(name)s: %(message)s"
PORT_BASE = 14560
SET_BY_FLAGS = {"MAV_SYSID": "--sysid", "SYSID_THISMAV": "--sysid", "MAV_SYS_ID": "--sysid", "SIM_SPEEDUP": "--speedup"}
AUTOPILOTS = ("ardupilot", "px4")

ARDUPILOT_HELP = (
    "--autopilot ardupilot (default): an ArduCopter 4.7 (HEARTBEAT autopilot 3, ArduCopter mode numbers, GUIDED "
    "velocity setpoints, ArduPilot's parameter names, SRn_* stream groups). Start-up as ArduCopter's: HEARTBEAT "
    "BOOT then STANDBY, EKF attitude alignment (EKF_STATUS_REPORT 0x0400 then 0x00a7, constant-position mode), GPS "
    "detected and 3D fix, EKF origin set (only then HOME_POSITION), pre-arm checks pass, then the position estimate "
    "('EKF3 IMU0 is using GPS', flags 0x033f), each with ArduCopter's STATUSTEXTs; before it, arming in "
    "GUIDED/LOITER/BRAKE is refused (MAV_RESULT_FAILED after 'Arm: Need Position Estimate'). --param "
    "SIM_EKF_WARMUP_S=S sets the sim time to the position estimate, the earlier stages at ArduCopter's proportions: "
    "default 2 s, 41.6 = ArduCopter 4.7 SITL as measured (attitude 5.9 s, GPS 9.8 s, origin 20 s, pre-arm 24 s). "
    "Not modelled: sensor calibration, the 30 s PreArm reminders, GPS glitches, EKF lane switches.")
PX4_HELP = (
    "--autopilot px4: a PX4 SITL SIH quadrotor (HEARTBEAT autopilot 12, PX4 custom modes: main mode in byte 2, sub "
    "mode in byte 3; PX4's parameter names, INT32 values bytewise; MAVLINK_MODE_NORMAL stream rates; no "
    "EKF_STATUS_REPORT but ESTIMATOR_STATUS and ALTITUDE). Start-up as measured on PX4 SITL: nothing on the wire "
    "until 1.6 s, then HEARTBEAT system_status UNINIT in AUTO.LOITER and HOME_POSITION, the position "
    "(GLOBAL_POSITION_INT) at 3.2 s, STANDBY with the SYS_STATUS pre-arm bit (only in _health) at 4.85 s; --param "
    "SIM_EKF_WARMUP_S=S scales it (default 4.85). Commander rules: mode changes always allowed disarmed, armed only "
    "into a mode that can run; DO_SET_MODE answered twice (ACCEPTED at once by the MAVLink receiver, then the "
    "commander's result); refusals TEMPORARILY_REJECTED with PX4's texts ('Arming denied: Resolve system health "
    "failures first', 'Switching to Offboard is currently not available'; STATUSTEXTs end in a tab, come in "
    "50-character chunks, only once a GCS HEARTBEAT was heard); OFFBOARD needs a setpoint within COM_OF_LOSS_T, "
    "its loss is a failsafe per COM_OBL_RC_ACT (no RC: NAV_RCL_ACT, Return by default; 'Failsafe activated'); "
    "NAV_TAKEOFF param7 AMSL (NaN: MIS_TAKEOFF_ALT) then Hold; NAV_LAND, RTL (cone altitude); auto-disarm "
    "COM_DISARM_LAND / COM_DISARM_PRFLT; GCS loss NAV_DLL_ACT after COM_DL_LOSS_T (Hold for COM_FAIL_ACT_T "
    "first). The flight itself is this simulator's airframe and "
    "the paper's cascade (MPC_* limits map onto it; PX4's controllers and their gains are not modelled), nor are "
    "RC, missions, geofence, battery failsafes, SIH's sensor noise, the land detector's stages or the events "
    "protocol.")


def default_port(sysid: int) -> int:
    """Local UDP port of vehicle ``sysid`` when --port is not given: 14560 + sysid
    (14561…14810), clear of QGC/MAVProxy's 14550 and ArduPilot SITL's TCP 5760+10·i."""
    return PORT_BASE + sysid


class UsageError(Exception):
    """A bad command line or configuration: one line on stderr, exit status 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # one line, no usage dump
        raise UsageError(message)


def _log_level(text: str) -> str:
    level = text.upper()
    if level not in LOG_LEVELS:
        raise argparse.ArgumentTypeError(f"expected one of {', '.join(LOG_LEVELS)}, got {text!r}")
    return level


def _host_port(text: str) -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise argparse.ArgumentTypeError(f"expected HOST:PORT, got {text!r}")
    return host, int(port)


def _home(text: str) -> Home:
    parts = text.split(",")
    try:
        lat, lon, alt, hdg = (float(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected LAT,LON,ALT,HDG (four numbers), got {text!r}") from None
    if not all(math.isfinite(v) for v in (lat, lon, alt, hdg)):
        raise argparse.ArgumentTypeError(f"home values must be finite, got {text!r}")
    if not -90.0 <= lat <= 90.0 or not -180.0 <= lon <= 180.0:
        raise argparse.ArgumentTypeError(f"home latitude/longitude out of range in {text!r}")
    if not -1000.0 <= alt <= 10000.0:
        raise argparse.ArgumentTypeError(f"home altitude {alt} m outside -1000..10000")
    if not 0.0 <= hdg < 360.0:
        raise argparse.ArgumentTypeError(f"home heading {hdg} outside [0, 360)")
    return Home(lat, lon, alt, hdg)


_NEGATIVE_LIST = re.compile(r"^-\d|^-\.\d")  # "-35.36,149.16,584,0": a value, not a flag


def _join_negative_values(argv: Sequence[str], options: tuple[str, ...] = ("--home",)) -> list[str]:
    """``--home -35.36,...`` as ``--home=-35.36,...``: argparse takes a value that starts with '-'
    for an unknown flag ("expected one argument"), so a negative latitude is joined to its option."""
    out: list[str] = []
    it = iter(argv)
    for arg in it:
        if arg in options:
            value = next(it, None)
            if value is not None and _NEGATIVE_LIST.match(value):
                out.append(f"{arg}={value}")
                continue
            out.append(arg)
            if value is not None:
                out.append(value)
            continue
        out.append(arg)
        if arg == "--":
            out.extend(it)
    return out


def resolve_output(host: str, port: int) -> tuple[str, int]:
    """A --gcs output as a numeric IPv4 address (resolved once, at start): a host that does not
    resolve is a usage error, not a vehicle that silently sends nowhere."""
    try:
        infos = socket.getaddrinfo(host, port, socket.AF_INET, socket.SOCK_DGRAM)
    except OSError as e:
        raise UsageError(f"--gcs {host}:{port}: cannot resolve host {host!r} ({e.strerror or e})") from None
    return str(infos[0][4][0]), port


def _param(text: str) -> tuple[str, float]:
    name, sep, value = text.partition("=")
    try:
        if not sep or not name:
            raise ValueError
        return name.strip(), float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE with a number, got {text!r}") from None


def build_parser() -> argparse.ArgumentParser:
    d = Home()
    p = _Parser(
        prog="vehicle_sim",
        description="A simulated ArduCopter-like quadrotor (6-DOF model + PID autopilot) speaking MAVLink 2 "
                    "over UDP: connect QGroundControl, MAVProxy, MAVSDK or skein's gcs to it.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="Telemetry goes to every --gcs output and to every address that has sent the vehicle a valid "
               "MAVLink packet; replies go to the asker.\n\n" + "\n\n".join(
                   textwrap.fill(t, 100) for t in (ARDUPILOT_HELP, PX4_HELP)))
    p.add_argument("--sysid", type=int, default=1, metavar="N", help="MAVLink system id, 1-250 (default 1)")
    p.add_argument("--autopilot", choices=AUTOPILOTS, default="ardupilot",
                   help="which autopilot the vehicle speaks as: ardupilot (ArduCopter 4.7, default) or px4 (PX4 SITL "
                        "SIH); same airframe and cascade, see below for what each models")
    p.add_argument("--gcs", type=_host_port, action="append", metavar="HOST:PORT",
                   help=f"ground-station output, repeatable (default {DEFAULT_GCS}); the host is resolved at "
                        "start (a name that does not resolve is an error)")
    p.add_argument("--port", type=int, metavar="PORT",
                   help=f"local UDP port (default {PORT_BASE} + sysid, i.e. {PORT_BASE + 1} for sysid 1)")
    p.add_argument("--bind", default="0.0.0.0", metavar="HOST", help="local address to bind (default 0.0.0.0)")
    p.add_argument("--home", type=_home, default=d, metavar="LAT,LON,ALT,HDG",
                   help=f"home: degrees, m above MSL, heading degrees (default ArduPilot SITL's CMAC: "
                        f"{d.lat_deg},{d.lon_deg},{d.alt_msl_m:g},{d.heading_deg:g}); a negative latitude "
                        "works as --home -35.36,... and as --home=-35.36,...")
    p.add_argument("--speedup", type=float, default=1.0, metavar="X",
                   help="sim time runs X times faster than wall time, like SITL --speedup (default 1; max 1000). "
                        f"From {kernels.JIT_SPEEDUP:g} on the physics and autopilot run compiled by numba (if "
                        "installed: the skein[fast] extra; the flight is the same); "
                        f"{kernels.ENV_VAR}=1 or 0 forces compiled or pure Python at any speedup")
    p.add_argument("--config", type=Path, metavar="FILE",
                   help="TOML file with a [params] table of parameter names and values")
    p.add_argument("--param", type=_param, action="append", default=[], metavar="NAME=VALUE",
                   help="set a parameter at start-up, repeatable; applied after --config")
    p.add_argument("--seed", type=int, default=0, metavar="N", help="seed for noise and wind (default 0)")
    p.add_argument("--signing-key", metavar="PASSPHRASE",
                   help="MAVLink 2 signing with key SHA-256(PASSPHRASE), as MAVProxy's 'signing setup': sign "
                        "everything sent, drop unsigned (except RADIO_STATUS) and badly signed packets")
    p.add_argument("--signing-key-env", metavar="VAR",
                   help="as --signing-key, with the passphrase taken from environment variable VAR (not "
                        "visible in ps; gcs --spawn uses this)")
    p.add_argument("--signing-key-file", metavar="FILE",
                   help=f"as --signing-key, with the passphrase on FILE's first line. With none of the three: "
                        f"${ENV_VAR} if set (--signing-key itself is visible in ps: warns)")
    p.add_argument("--log-level", type=_log_level, default="WARNING", metavar="LEVEL",
                   help=f"log to stderr at LEVEL and above: {', '.join(LOG_LEVELS)} (case-insensitive; default "
                        "WARNING). INFO adds each STATUSTEXT and UDP send/receive errors; dropped, malformed and "
                        "badly signed packets are WARNINGs (at most one line per kind per 5 s)")
    p.add_argument("--check", action="store_true",
                   help="only check the command line and the parameters (names in the personality's table, "
                        "ranges): exit 0, or 2 with the one-line error; nothing is started or bound "
                        "(gcs --spawn runs this before spawning)")
    p.add_argument("--debug", action="store_true",
                   help="log at DEBUG (handler tracebacks, ignored and unhandled messages) and show the traceback "
                        "of a fatal error")
    return p


def load_config(path: Path) -> dict[str, float]:
    """The [params] table of a TOML file; UsageError naming the file and key on any problem."""
    try:
        with path.open("rb") as f:
            doc = tomllib.load(f)
    except OSError as e:
        raise UsageError(f"{path}: cannot read: {e.strerror}") from None
    except tomllib.TOMLDecodeError as e:
        raise UsageError(f"{path}: invalid TOML: {e}") from None
    for key in doc:
        if key != "params":
            raise UsageError(f"{path}: unknown key {key!r} (only a [params] table is allowed)")
    table = doc.get("params", {})
    if not isinstance(table, dict):
        raise UsageError(f"{path}: 'params' must be a table")
    out: dict[str, float] = {}
    for name, value in table.items():
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise UsageError(f"{path}: params.{name}: expected a number, got {value!r}")
        out[name] = float(value)
    return out


def build_params(values: list[tuple[str, float, str]], sysid: int, speedup: float,
                 autopilot: str = "ardupilot") -> ParamStore:
    """values: (name, value, where) — ``where`` names the file or flag in error messages. Names are the
    personality's (ArduPilot's or PX4's table)."""
    store = px4_store() if autopilot == "px4" else ParamStore()
    for name, value, where in values:
        if name in SET_BY_FLAGS:
            raise UsageError(f"{where}: {name} is set by {SET_BY_FLAGS[name]}")
        if name not in store:
            raise UsageError(f"{where}: unknown parameter (not in the {autopilot} personality's table)")
        d = store.definition(name)
        if not (math.isfinite(value) and d.lo <= value <= d.hi):
            raise UsageError(f"{where}: value {value:g} outside [{d.lo:g}, {d.hi:g}]")
        store.force(name, value)
    store.force("MAV_SYS_ID" if autopilot == "px4" else "MAV_SYSID", sysid)
    store.force("SIM_SPEEDUP", speedup)
    return store


def configure(argv: Sequence[str] | None) -> tuple[argparse.Namespace, int, list[tuple[str, int]], ParamStore]:
    args = build_parser().parse_args(_join_negative_values(sys.argv[1:] if argv is None else argv))
    if not 1 <= args.sysid <= 250:
        raise UsageError(f"--sysid {args.sysid} outside 1..250")
    if not (math.isfinite(args.speedup) and 0.01 <= args.speedup <= 1000.0):
        raise UsageError(f"--speedup {args.speedup} outside 0.01..1000")
    try:
        kernels.forced()
    except ValueError as e:
        raise UsageError(str(e)) from None
    port = default_port(args.sysid) if args.port is None else args.port
    if not 0 <= port < 65536:
        raise UsageError(f"--port {port} outside 0..65535")
    values: list[tuple[str, float, str]] = []
    if args.config is not None:
        values += [(n, v, f"{args.config}: params.{n}") for n, v in load_config(args.config).items()]
    values += [(n, v, f"--param {n}") for n, v in args.param]
    params = build_params(values, args.sysid, args.speedup, args.autopilot)
    given = [f for f, v in (("--signing-key", args.signing_key), ("--signing-key-env", args.signing_key_env),
                            ("--signing-key-file", args.signing_key_file)) if v is not None]
    if len(given) > 1:
        raise UsageError(f"{' and '.join(given)}: give one")
    if args.signing_key is not None:
        if not args.signing_key:
            raise UsageError("--signing-key needs a non-empty passphrase")
        print(f"vehicle_sim: warning: {CMDLINE_WARNING}", file=sys.stderr)
    elif args.signing_key_env is not None:
        args.signing_key = os.environ.get(args.signing_key_env)
        if not args.signing_key:
            raise UsageError(f"--signing-key-env: environment variable {args.signing_key_env} is not set or empty")
    elif args.signing_key_file is not None:
        try:
            args.signing_key = read_passphrase_file(args.signing_key_file)
            loose = loose_permissions(args.signing_key_file)
            if loose is not None:
                print(f"vehicle_sim: warning: {loose}", file=sys.stderr)
        except ValueError as exc:
            raise UsageError(f"--signing-key-file: {exc}") from None
    elif os.environ.get(ENV_VAR):
        args.signing_key = os.environ[ENV_VAR]
    outputs = [resolve_output(h, p) for h, p in (args.gcs or [_host_port(DEFAULT_GCS)])]
    return args, port, outputs, params


_handler: logging.Handler | None = None


def setup_logging(level: str, sysid: int | None = None) -> None:
    """Log records of the ``vehicle_sim`` package at ``level`` and above to stderr (replacing the
    handler of an earlier call in the same process)."""
    global _handler
    root = logging.getLogger("vehicle_sim")
    if _handler is not None:
        root.removeHandler(_handler)
    _handler = logging.StreamHandler(sys.stderr)
    _handler.setFormatter(logging.Formatter(LOG_FORMAT.replace("{sysid}", "-" if sysid is None else str(sysid))))
    root.addHandler(_handler)
    root.setLevel(level)


def _fatal(message: str, debug: bool, status: int) -> int:
    """One line on stderr (the traceback too with --debug); returns the exit status."""
    if debug:
        import traceback
        traceback.print_exc(file=sys.stderr)
    print(f"vehicle_sim: error: {message}", file=sys.stderr, flush=True)
    return status


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv   # known before parsing, so that a bad command line can show its traceback
    try:
        args, port, outputs, params = configure(argv)
        if args.check:
            return 0   # the command line and the parameters are valid; nothing is started
        setup_logging("DEBUG" if args.debug else args.log_level, args.sysid)
        try:
            sock = UdpSocket(args.bind, port, quiet_ids=DEFERRABLE)
        except OSError as e:
            raise UsageError(f"cannot bind UDP {args.bind}:{port}: {e.strerror or e}") from e
    except UsageError as e:
        return _fatal(str(e), debug, 2)
    try:
        return _run(args, sock, outputs, params)
    except Exception as e:
        return _fatal(f"{type(e).__name__}: {e}" + ("" if debug else " (--debug shows the traceback)"), debug, 1)


def _run(args: argparse.Namespace, sock: UdpSocket, outputs: list[tuple[str, int]], params: ParamStore) -> int:
    stop = False

    def on_signal(signum: int, frame: FrameType | None) -> None:
        nonlocal stop
        stop = True

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    try:
        signing = None if args.signing_key is None else Signing(key_from_passphrase(args.signing_key))
        vehicle: Vehicle | Px4Vehicle
        endpoint: Endpoint
        # At real time the vehicle stays pure Python and never imports numba (memory, start-up).
        k = kernels.select(args.speedup >= kernels.JIT_SPEEDUP)
        if args.autopilot == "px4":
            vehicle = Px4Vehicle(args.sysid, home=args.home, params=params, seed=args.seed, kernels=k)
            endpoint = Px4Endpoint(vehicle, args.sysid, outputs=outputs, unix_epoch_s=time.time(), signing=signing)
        else:
            vehicle = Vehicle(args.sysid, home=args.home, params=params, seed=args.seed, kernels=k)
            endpoint = Endpoint(vehicle, args.sysid, outputs=outputs, unix_epoch_s=time.time(), signing=signing)
        pacer = Pacer(vehicle.dt_s, args.speedup, anchor_wall_s=time.monotonic())
        bound_host, bound_port = sock.address
        outs = ", ".join(f"{h}:{p}" for h, p in outputs)
        print(f"vehicle_sim: sysid {args.sysid} ({args.autopilot}) on udp {bound_host}:{bound_port} -> {outs} "
              f"(speedup {args.speedup:g}x, {1.0 / vehicle.dt_s:g} Hz"
              f"{', compiled kernels' if k.compiled else ''}{', signing on' if signing is not None else ''})",
              flush=True)
        runner = serve(vehicle, endpoint, sock, pacer, should_stop=lambda: stop)
        logger.info("sysid %d: %d wake-ups, %d steps in %d advance() calls, %d endpoint ticks, %d datagrams "
                    "handled at the next wake-up, %d pacer slips", args.sysid, runner.wakeups, runner.steps,
                    runner.advances, runner.ticks, runner.deferred, pacer.slips)
        endpoint.drop_log.flush()
        sock.log.flush()
        st = endpoint.stats
        if st.handler_errors:
            logger.error("sysid %d: %d handler errors (bugs; --debug shows their tracebacks)", args.sysid,
                         st.handler_errors)
        rejected = (f", dropped {st.rx_unsigned} unsigned, {st.rx_bad_signature} badly signed, "
                    f"{st.rx_replayed} replayed packets") if signing is not None or endpoint.signing is not None else ""
        print(f"vehicle_sim: sysid {args.sysid} stopped at sim time {vehicle.time_s:.1f} s{rejected}", flush=True)
    finally:
        sock.close()
        sys.stdout.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main())
