"""The mission's side of the safety filter (formation.mission.avoidance): what goes in (every
airborne vehicle observed, the commanded ones' setpoints), what comes out (the same objects when
nobody is near; NED setpoints where changed), and what is counted."""

from __future__ import annotations

import math
from dataclasses import replace

from formation.mission.avoidance import UNRESPONSIVE_S, SafetyLog, safe
from formation.mission.effects import Setpoint, SetpointFrame
from formation.mission.observation import FleetObs, LandedState, Pose, VehicleObs
from formation.mission.plan import MissionPlan
from formation.shapes import Offset

PLAN = MissionPlan(leader=1, followers=(2, 3), offsets={2: Offset(0.0, 5.0), 3: Offset(0.0, -5.0)},
                   takeoff_alt_m={1: 5.0, 2: 5.0, 3: 5.0}, takeoff_delay_s={1: 0.0, 2: 0.0, 3: 0.0})


def flying(sysid, n, e, vn=0.0, ve=0.0, *, armed=True, landed=LandedState.IN_AIR):
    return VehicleObs(sysid, heard=True, connected=True, armed=armed, in_velocity_control=True, landed_state=landed,
                      pose=Pose(n, e, -5.0, vn, ve, 0.0, 0.0, 0.0))


def test_nobody_near_passes_the_very_setpoints_on():
    obs = FleetObs({1: flying(1, 0, 0), 2: flying(2, 0, 30), 3: flying(3, 0, -30)})
    sps = [Setpoint(1, SetpointFrame.NED, 1.0, 0.0, 0.0, 0.0), Setpoint(2, SetpointFrame.BODY, 1.0, 0.2, 0.0, 0.1, 0.3),
           Setpoint(3, SetpointFrame.BODY, 0.9, -0.1, 0.0, 0.0, -0.2)]
    log = SafetyLog()
    out = safe(PLAN, obs, sps, log, 0.0)
    assert all(a is b for a, b in zip(out, sps, strict=True)) and log.interventions == {}


def test_an_uncommanded_vehicle_in_the_air_is_avoided_one_on_the_ground_is_not():
    """Vehicle 3 is not commanded (say, landing in a failsafe) and hovers 4 m east of follower 2,
    which its law sends east at 3 m/s (a BODY setpoint, yaw 0): 2's setpoint is changed (NED,
    slower towards 3, the law's yaw rate kept) and counted; the same vehicle 3 on the ground
    changes nothing."""
    sp = Setpoint(2, SetpointFrame.BODY, 0.0, 3.0, 0.0, 0.25, 0.0)
    obs = FleetObs({1: flying(1, 0, -20), 2: flying(2, 0, 0), 3: flying(3, 0, 4)})
    log = SafetyLog()
    (out,) = safe(PLAN, obs, [sp], log, 0.0)
    assert out.frame is SetpointFrame.NED and out.vy_m_s < 2.0 and out.yaw_rate_rad_s == 0.25
    assert log.interventions == {2: 1}
    grounded = FleetObs({1: flying(1, 0, -20), 2: flying(2, 0, 0), 3: flying(3, 0, 4, landed=LandedState.ON_GROUND)})
    assert safe(PLAN, grounded, [sp], SafetyLog(), 0.0)[0] is sp


def test_a_body_setpoint_is_rotated_by_its_yaw():
    """Heading east (yaw 90°), 'forward' is east: towards the obstacle 4 m east, so it is slowed."""
    sp = Setpoint(2, SetpointFrame.BODY, 3.0, 0.0, 0.0, 0.0, math.pi / 2)
    obs = FleetObs({1: flying(1, 0, -20), 2: flying(2, 0, 0), 3: flying(3, 0, 4)})
    (out,) = safe(PLAN, obs, [sp], SafetyLog(), 0.0)
    assert out.frame is SetpointFrame.NED and 0.0 <= out.vy_m_s < 2.0 and abs(out.vx_m_s) < 2.0


def test_with_the_filter_off_every_setpoint_goes_out_as_made():
    sp = Setpoint(2, SetpointFrame.NED, 0.0, 3.0, 0.0, 0.0)
    obs = FleetObs({2: flying(2, 0, 0), 3: flying(3, 0, 2.5)})
    log = SafetyLog()
    assert safe(replace(PLAN, safety_filter=False), obs, [sp], log, 0.0)[0] is sp and log.interventions == {}


def test_a_vehicle_that_does_not_fly_its_setpoints_is_avoided_as_an_obstacle():
    """Follower 3 has been sent 3 m/s north for longer than UNRESPONSIVE_S and flies 0.5 m/s: the
    filter stops counting on it (its setpoint passes unchanged) and follower 2, coming at it,
    does the avoiding alone."""
    log = SafetyLog()
    far = FleetObs({2: flying(2, 0, -40), 3: flying(3, 0, 0, vn=0.5)})
    north = Setpoint(3, SetpointFrame.NED, 3.0, 0.0, 0.0, 0.0)
    ticks = [k * 0.05 for k in range(int((UNRESPONSIVE_S + 1.0) / 0.05))]  # 20 Hz
    for t in ticks:
        assert safe(PLAN, far, [north, Setpoint(2, SetpointFrame.NED, 0.0, 0.0, 0.0, 0.0)], log, t)[0] is north
    now = ticks[-1] + 0.05
    assert log.unresponsive(3, (0.5, 0.0, 0.0), now)
    near = FleetObs({2: flying(2, 0.25, -3.5, ve=2.0), 3: flying(3, 0.25, 0, vn=0.5)})
    out = safe(PLAN, near, [north, Setpoint(2, SetpointFrame.NED, 0.0, 3.0, 0.0, 0.0)], log, now + 0.05)
    assert out[0] is north and out[1].vy_m_s < 3.0 and 2 in log.interventions and 3 not in log.interventions


def test_a_vehicle_turned_round_by_the_filter_is_not_unresponsive():
    """Sent 3 m/s south while flying 3 m/s north, a vehicle needs 2.4 s at 2.5 m/s² to get there:
    following at its acceleration limit it is doing what it was told (the velocity loop's
    reference model), however far its velocity is from the last setpoint."""
    log = SafetyLog()
    log.sent[3] = (-3.0, 0.0, 0.0)
    t, v = 0.0, 3.0
    while t < 2.4:
        assert not log.unresponsive(3, (v, 0.0, 0.0), t, 2.5), t
        t, v = t + 0.05, max(-3.0, v - 2.5 * 0.05 * 0.9)  # a little slower than the limit
    stuck = SafetyLog()
    stuck.sent[3] = (-3.0, 0.0, 0.0)
    flags = [stuck.unresponsive(3, (3.0, 0.0, 0.0), k * 0.05, 2.5) for k in range(70)]
    assert not flags[0] and flags[-1]  # not turning at all: unresponsive after UNRESPONSIVE_S
