"""The fleet bus over the real ground station: a ``StateSource`` and a ``CommandSink``.

``StationBridge`` sits between ``gcs.bus.GcsBus`` and the ground station's ``Fleet`` and
``Mission`` (it runs on the station's event loop, as the bus calls the sink there):

* state: every configured vehicle as a ``VehicleState`` in the formation frame (NED about
  the leader's home, extrapolated to now) with its link statistics (message rate and age per
  wall second, loss from sequence gaps, TIMESYNC round trip); the mission as a
  ``FormationStatus`` (phase, each follower's ex, ey, eψ, convergence, RMS so far and desired
  slot); STATUSTEXT, the mission log and warnings as ``Event``\\ s;
* commands: fleet-wide verbs drive the mission (``Mission.operator_*``: arm, takeoff,
  start_formation, hold, land, RTL, set_shape); per-vehicle verbs (``sysid`` given) go to that
  vehicle's proxy as MAVLink commands. A vehicle taken over while the formation flies makes
  the mission hold the others first (so the formation law does not fight the operator).
  Replies carry the result or a clear error such as
  ``vehicle 3: MAV_CMD_NAV_TAKEOFF failed: MAV_RESULT_FAILED``.

The formatting pieces (``vehicle_state``, ``formation_status``, ``mode_spec``, ``shape_offsets``)
are plain functions of the fleet and mission.
"""

from __future__ import annotations

import asyncio
import math
import time
from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from formation.shapes import Offset, ShapeConfig, offsets_for
from gcs.bus.schema import (
    SEVERITY_ERROR,
    SEVERITY_INFO,
    SEVERITY_WARNING,
    CommandReply,
    CommandRequest,
    Event,
    FollowerStatus,
    FormationStatus,
    LinkInfo,
    VehicleState,
)
from gcs.mavlink.adapters import (
    ArduPilotAdapter,
    AutopilotAdapter,
    CopterMode,
    Px4AutoSubMode,
    Px4MainMode,
    Px4Mode,
)
from gcs.mavlink.commands import CommandError, CommandSpec
from gcs.mavlink.fleet import Fleet, VehicleProxy, hold_spec, takeoff_spec
from gcs.mission import ACTIVE_CONTROL, Mission, MissionRequestError, Phase

NAN = math.nan
COMMAND_WAIT_S = 8.0  # wall seconds a fleet-wide command waits for its ACKs before replying "in progress"
POLL_S = 0.02
SHAPE_ALIASES = {"vee": "v", "wedge": "v", "line": "line_abreast", "abreast": "line_abreast", "file": "column"}
SHAPE_KINDS = ("paper", "v", "line_abreast", "column", "diamond")
FAILSAFE_STATES = {mavlink2.MAV_STATE_CRITICAL: "critical", mavlink2.MAV_STATE_EMERGENCY: "emergency"}
TAKEOVER_VERBS = ("land", "rtl", "hold", "set_mode", "disarm")


class BridgeError(Exception):
    """A command the bridge refuses before anything is sent (the text says why)."""


# -- pure pieces ---------------------------------------------------------------------------------
def autopilot_name(proxy: VehicleProxy) -> str:
    if proxy.adapter is None:
        return "unknown"
    return "ardupilot" if isinstance(proxy.adapter, ArduPilotAdapter) else "px4"


def vehicle_state(fleet: Fleet, sysid: int, now_s: float, speedup: float = 1.0,
                  rate_window_s: float = 2.0) -> VehicleState:  # fmt: skip
    """One vehicle's bus state at ``now_s`` (sim seconds); link times and rates per wall second."""
    p = fleet[sysid]
    st = fleet.state(sysid, now_s)
    att = p.attitude
    stats = fleet.link_stats(sysid)
    link = LinkInfo()
    if stats is not None:
        heard = stats.last_heard_s
        rtt = stats.rtt_smoothed_s
        link = LinkInfo(
            rate_hz=stats.message_rate_hz(now_s, rate_window_s) * speedup,
            loss_pct=100.0 * stats.loss_ratio,
            last_heard_s=None if math.isinf(heard) else max(0.0, (now_s - heard) / speedup),
            rtt_ms=None if rtt is None else 1000.0 * rtt / speedup,
        )
    system_status = p.heartbeat.system_status if p.heartbeat is not None else None
    return VehicleState(
        sysid=sysid,
        t_s=now_s,
        autopilot=autopilot_name(p),
        mode=p.mode_name if p.heard else "",
        armed=p.armed,
        landed_state=p.landed_state_name if p.landed_state is not None else "UNDEFINED",
        n_m=st.north_m if st else NAN,
        e_m=st.east_m if st else NAN,
        d_m=st.down_m if st else NAN,
        vn_m_s=st.vn_m_s if st else NAN,
        ve_m_s=st.ve_m_s if st else NAN,
        vd_m_s=st.vd_m_s if st else NAN,
        roll_rad=att.roll_rad if att else NAN,
        pitch_rad=att.pitch_rad if att else NAN,
        yaw_rad=fleet.yaw(sysid, now_s) if att else NAN,  # type: ignore[arg-type]
        gps_fix=p.gps_fix_type or 0,
        gps_sats=p.satellites or 0,
        battery_v=p.battery_voltage_v,
        battery_pct=None if p.battery_remaining_pct is None else float(p.battery_remaining_pct),
        prearm_ok=p.prearm_ok,
        failsafe=FAILSAFE_STATES.get(system_status, "") if system_status is not None else "",
        link=link,
    )


def slot_ne(leader_ne: tuple[float, float], leader_yaw_rad: float, offset: Offset) -> tuple[float, float]:
    """A follower's desired position: the leader plus its body-frame offset rotated by the leader's yaw."""
    c, s = math.cos(leader_yaw_rad), math.sin(leader_yaw_rad)
    return (leader_ne[0] + offset.dx_m * c - offset.dy_m * s, leader_ne[1] + offset.dx_m * s + offset.dy_m * c)


class RmsTracker:
    """Running RMS of each follower's position error over a FlightRecord (incremental)."""

    def __init__(self) -> None:
        self._record: object | None = None
        self._n: dict[int, int] = {}
        self._sum_sq: dict[int, float] = {}

    def update(self, mission: Mission) -> dict[int, float]:
        rec = mission.record
        if rec is not self._record:  # a new formation flight
            self._record, self._n, self._sum_sq = rec, {}, {}
        out = {}
        for s, errs in rec.errors.items():
            n = self._n.get(s, 0)
            acc = self._sum_sq.get(s, 0.0)
            for ex, ey, _ in errs[n:]:
                acc += ex * ex + ey * ey
            self._n[s], self._sum_sq[s] = len(errs), acc
            if errs:
                out[s] = math.sqrt(acc / len(errs))
        return out


def formation_status(mission: Mission, fleet: Fleet, now_s: float, shape: str,
                     rms: dict[int, float]) -> FormationStatus:  # fmt: skip
    plan = mission.plan
    active = mission.phase in ACTIVE_CONTROL or mission.phase is Phase.HOLD
    leader_st = fleet.state(plan.leader, now_s)
    leader_yaw = fleet.yaw(plan.leader, now_s)
    followers = []
    for s in plan.followers:
        errs = mission.record.errors.get(s)
        ex, ey, epsi = errs[-1] if errs and active else (NAN, NAN, NAN)
        slot = (None, None)
        if leader_st is not None and leader_yaw is not None:
            slot = slot_ne((leader_st.north_m, leader_st.east_m), leader_yaw, plan.offsets[s])
        err = math.hypot(ex, ey)
        followers.append(FollowerStatus(
            sysid=s, ex_m=ex, ey_m=ey, epsi_rad=epsi, converged=err < plan.converge_threshold_m,
            rms_m=rms.get(s, 0.0), slot_n_m=slot[0], slot_e_m=slot[1],
        ))  # fmt: skip
    fleet_rms = math.sqrt(sum(r * r for r in rms.values()) / len(rms)) if rms else 0.0
    return FormationStatus(
        t_s=now_s,
        phase=mission.phase.value,
        leader=plan.leader,
        shape=shape,
        elapsed_s=0.0 if mission.fly_start_s is None else now_s - mission.fly_start_s,
        converged=active and bool(followers) and all(f.converged for f in followers),
        rms_m=fleet_rms,
        followers=followers,
    )


def _px4_modes() -> dict[str, Px4Mode]:
    out = {m.name: Px4Mode(m) for m in Px4MainMode if m is not Px4MainMode.AUTO}
    out.update({Px4Mode(Px4MainMode.AUTO, sub).name: Px4Mode(Px4MainMode.AUTO, sub) for sub in Px4AutoSubMode})
    for alias, sub in (("HOLD", "LOITER"), ("LOITER", "LOITER"), ("LAND", "LAND"), ("RTL", "RTL"),
                       ("TAKEOFF", "TAKEOFF"), ("MISSION", "MISSION")):  # fmt: skip
        out.setdefault(alias, out[f"AUTO.{sub}"])
    return out


PX4_MODES = _px4_modes()


def mode_spec(adapter: AutopilotAdapter, name: str) -> CommandSpec:
    """DO_SET_MODE for a mode name (ArduCopter: GUIDED, LOITER, …; PX4: OFFBOARD, AUTO.LOITER, HOLD, …)."""
    key = name.strip().upper()
    if isinstance(adapter, ArduPilotAdapter):
        try:
            return adapter.set_mode(CopterMode[key])
        except KeyError:
            names = ", ".join(m.name for m in CopterMode)
            raise BridgeError(f"unknown ArduCopter mode {name!r}; one of {names}") from None
    mode = PX4_MODES.get(key)
    if mode is None:
        raise BridgeError(f"unknown PX4 mode {name!r}; one of {', '.join(sorted(PX4_MODES))}")
    return adapter.set_mode(mode)  # type: ignore[attr-defined]


def shape_offsets(request: CommandRequest, base: ShapeConfig, n_followers: int,
                  current: list[Offset]) -> tuple[str, list[Offset]]:  # fmt: skip
    """(shape label, offsets per follower slot) for a set_shape request."""
    if request.offsets:
        if len(request.offsets) != n_followers:
            raise BridgeError(f"set_shape: {len(request.offsets)} offsets for {n_followers} followers")
        offs = [Offset(x, y, cur.dalt_m) for (x, y), cur in zip(request.offsets, current, strict=True)]
        if any(o.dx_m == 0.0 and o.dy_m == 0.0 for o in offs):
            raise BridgeError("set_shape: an offset of (0, 0) puts a follower on the leader")
        return "explicit", offs
    name = (request.shape or "").strip().lower()
    kind = SHAPE_ALIASES.get(name, name)
    if kind not in SHAPE_KINDS:
        raise BridgeError(f"set_shape: unknown shape {request.shape!r}; one of {', '.join(SHAPE_KINDS)} "
                          f"(or offsets x,y per follower)")  # fmt: skip
    cfg = ShapeConfig(kind=kind, spacing_m=base.spacing_m, dalt_m=base.dalt_m)  # type: ignore[arg-type]
    return kind, offsets_for(cfg, n_followers)


# -- the bridge ----------------------------------------------------------------------------------
class StationBridge:
    """StateSource + CommandSink over one ground station (see the module docstring)."""

    def __init__(
        self,
        fleet: Fleet,
        mission: Mission,
        clock: Callable[[], float],
        *,
        speedup: float = 1.0,
        shape: ShapeConfig | None = None,
        command_options: dict[str, Any] | None = None,
        command_wait_s: float = COMMAND_WAIT_S,
        rate_window_s: float = 2.0,
    ) -> None:
        self.fleet = fleet
        self.mission = mission
        self.clock = clock
        self.speedup = speedup
        self.base_shape = shape or ShapeConfig()
        self.shape = self.base_shape.kind
        self.command_options = command_options or {}
        self.command_wait_s = command_wait_s
        self.rate_window_s = rate_window_s
        self._rms = RmsTracker()
        self._mission_events_seen = 0
        self._texts_seen: dict[int, int] = {}
        self._pending: list[Event] = []

    @classmethod
    def for_station(cls, station: Any, **kwargs: Any) -> StationBridge:
        """Bridge a ``gcs.shell.station.GroundStation``."""
        return cls(
            station.fleet, station.mission, station.clock, speedup=station.opts.speedup,
            shape=station.cfg.formation.shape, command_options={"retry_interval_s": station._retry_interval_s()},
            rate_window_s=station.link.config.rate_window_s, **kwargs,
        )  # fmt: skip

    # StateSource -----------------------------------------------------------------------------
    def vehicle_states(self) -> list[VehicleState]:
        now = self.clock()
        return [vehicle_state(self.fleet, s, now, self.speedup, self.rate_window_s) for s in self.fleet.sysids]

    def formation_status(self) -> FormationStatus:
        return formation_status(self.mission, self.fleet, self.clock(), self.shape, self._rms.update(self.mission))

    def drain_events(self) -> list[Event]:
        out, self._pending = self._pending, []
        events = self.mission.events
        for t, text in events[self._mission_events_seen:]:
            bad = text.startswith(("FAILED", "stopped:")) or "lost" in text or "not complete" in text
            out.append(Event(t_s=t, kind="warning" if bad else "info", text=text,
                             severity=SEVERITY_ERROR if text.startswith("FAILED") else
                             SEVERITY_WARNING if bad else SEVERITY_INFO))  # fmt: skip
        self._mission_events_seen = len(events)
        for p in self.fleet:
            new = p.status_text_count - self._texts_seen.get(p.sysid, 0)
            if new > 0:
                for t, severity, text in list(p.status_texts)[-min(new, len(p.status_texts)):]:
                    out.append(Event(t_s=t, kind="statustext", text=text,
                                     severity=min(max(int(severity), 0), 7), sysid=p.sysid))  # fmt: skip
            self._texts_seen[p.sysid] = p.status_text_count
        return out

    def note(self, text: str, severity: int = SEVERITY_INFO, sysid: int | None = None) -> None:
        self._pending.append(Event(t_s=self.clock(), kind="info" if severity >= SEVERITY_INFO else "warning",
                                   text=text, severity=severity, sysid=sysid))  # fmt: skip

    # CommandSink -----------------------------------------------------------------------------
    async def __call__(self, request: CommandRequest) -> CommandReply:
        try:
            if request.sysid is not None:
                message = await self._vehicle_command(request)
            else:
                message = await self._fleet_command(request)
        except (CommandError, MissionRequestError, BridgeError, RuntimeError, ValueError) as exc:
            return CommandReply.failure(request, str(exc))
        return CommandReply(ok=True, verb=request.verb, sysid=request.sysid, message=message)

    def _proxy(self, sysid: int) -> VehicleProxy:
        if sysid not in self.fleet.proxies:
            known = ", ".join(map(str, self.fleet.sysids))
            raise BridgeError(f"vehicle {sysid} is not in this fleet (vehicles {known})")
        p = self.fleet[sysid]
        if not p.heard:
            raise BridgeError(f"vehicle {sysid}: not heard yet (no HEARTBEAT)")
        if p.adapter is None:
            raise BridgeError(f"vehicle {sysid}: {p.adapter_error or 'unknown autopilot'}")
        if not self.fleet.is_connected(sysid, self.clock()):
            raise BridgeError(f"vehicle {sysid}: link lost (no HEARTBEAT)")
        return p

    async def _send(self, p: VehicleProxy, spec: CommandSpec) -> None:
        await p.command(spec, **self.command_options)

    async def _vehicle_command(self, req: CommandRequest) -> str:
        assert req.sysid is not None
        if req.verb in ("start_formation", "set_shape"):
            raise BridgeError(f"{req.verb} is fleet-wide: send it without a sysid")
        p = self._proxy(req.sysid)
        adapter = p.adapter
        assert adapter is not None
        if req.verb in TAKEOVER_VERBS and self.mission.phase in ACTIVE_CONTROL:
            self.mission.operator_hold(self.clock(), f"vehicle {p.sysid} taken over by the operator ({req.verb})",
                                       exclude=[p.sysid])  # fmt: skip
        if req.verb == "arm":
            if (mode := adapter.takeoff_mode()) is not None:
                await self._send(p, mode)
            await self._send(p, adapter.arm())
            return "armed"
        if req.verb == "disarm":
            await self._send(p, adapter.disarm())
            return "disarmed"
        if req.verb == "takeoff":
            alt = req.alt_m if req.alt_m is not None else self.mission.plan.takeoff_alt_m.get(p.sysid, 5.0)
            if (mode := adapter.takeoff_mode()) is not None:
                await self._send(p, mode)
            if not p.armed:
                await self._send(p, adapter.arm())
            await self._send(p, takeoff_spec(adapter, alt, p.home))
            return f"taking off to {alt:g} m"
        if req.verb == "hold":
            await self._send(p, hold_spec(adapter))
            return "holding"
        if req.verb == "land":
            await self._send(p, adapter.land())
            return "landing"
        if req.verb == "rtl":
            await self._send(p, adapter.return_to_launch())
            return "returning to launch"
        if req.verb == "set_mode":
            assert req.mode is not None
            await self._send(p, mode_spec(adapter, req.mode))
            return f"mode {req.mode.upper()}"
        raise BridgeError(f"verb {req.verb!r} not handled")  # pragma: no cover

    async def _fleet_command(self, req: CommandRequest) -> str:
        m = self.mission
        now = self.clock()
        if req.verb == "arm":
            msg = m.operator_arm(now)
            return await self._wait(msg, lambda: m.phase is not Phase.ARM, done_text="all vehicles armed")
        if req.verb == "takeoff":
            msg = m.operator_takeoff(now, req.alt_m)
            return await self._wait(msg, lambda: (m.phase is Phase.TAKEOFF and self._chains_done())
                                    or m.phase is Phase.AIRBORNE, done_text="NAV_TAKEOFF accepted by every vehicle")
        if req.verb == "start_formation":
            return m.operator_start_formation(now)
        if req.verb == "hold":
            msg = m.operator_hold(now)
            return await self._wait(msg, self._chains_done, done_text="every vehicle holds")
        if req.verb in ("land", "rtl"):
            msg = m.operator_land(now, rtl=req.verb == "rtl")
            landed = lambda: m.phase is not Phase.LAND or (m.land_commanded and self._chains_done())  # noqa: E731
            return await self._wait(msg, landed,
                                    done_text=f"{'RTL' if req.verb == 'rtl' else 'LAND'} accepted by every vehicle")
        if req.verb == "set_shape":
            current = [m.plan.offsets[s] for s in m.plan.followers]
            label, offsets = shape_offsets(req, self.base_shape, len(m.plan.followers), current)
            m.set_offsets(dict(zip(m.plan.followers, offsets, strict=True)), now)
            self.shape = label
            return f"shape {label}: " + ", ".join(f"{s}→({o.dx_m:g}, {o.dy_m:g})"
                                                   for s, o in zip(m.plan.followers, offsets, strict=True))
        if req.verb in ("disarm", "set_mode"):
            return await self._each_vehicle(req)
        raise BridgeError(f"verb {req.verb!r} not handled")  # pragma: no cover

    async def _each_vehicle(self, req: CommandRequest) -> str:
        heard = [p.sysid for p in self.fleet if p.heard]
        if not heard:
            raise BridgeError(f"{req.verb}: no vehicle heard yet")
        if self.mission.phase in ACTIVE_CONTROL:
            self.mission.operator_hold(self.clock(), f"{req.verb} for every vehicle by the operator", exclude=heard)
        results = await asyncio.gather(*(self._vehicle_command(CommandRequest(
            req.verb, sysid=s, mode=req.mode, source=req.source)) for s in heard), return_exceptions=True)  # fmt: skip
        errors = [str(r) for r in results if isinstance(r, BaseException)]
        if errors:
            raise BridgeError("; ".join(errors))
        return f"{req.verb} accepted by vehicles {', '.join(map(str, heard))}"

    def _chains_done(self) -> bool:
        return all(c.done for c in self.mission.chains.values())

    async def _wait(self, started: str, done: Callable[[], bool], *, done_text: str) -> str:
        """Wait (wall clock) until ``done()`` or the mission fails; the reply's text."""
        deadline = time.monotonic() + self.command_wait_s
        await asyncio.sleep(0)
        while time.monotonic() < deadline:
            if self.mission.phase is Phase.FAILED:
                r = self.mission.result
                raise BridgeError(r.reason if r is not None else "the mission failed")
            failed = next((c for c in self.mission.chains.values() if c.failed), None)
            if failed is not None:
                raise BridgeError(str(failed.error))
            if done():
                return f"{started}: {done_text}"
            await asyncio.sleep(POLL_S)
        return f"{started} (in progress)"

