"""The vehicle's kernels run the same flight pure and compiled (vehicle_sim.kernels).

The compiled kernels are numba's compilation of the very same functions, without fastmath: a
flight must be bit-identical, not close. When to compile: SKEIN_JIT forces it; vehicle_sim at
real time never imports numba; without numba everything runs pure Python after one warning.
"""

from __future__ import annotations

import importlib.util
import logging
import math
import os
import socket
import sys
import types
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from tests.support.procs import free_port
from tests.support.vsim_wire import start_vehicle
from vehicle_sim import autopilot as ap
from vehicle_sim import cli, control_period, kernels
from vehicle_sim.battery import battery_step
from vehicle_sim.control_period import PeriodConstants
from vehicle_sim.dynamics import RigidBodyState, integrate, step_constants
from vehicle_sim.environment import clean_estimate
from vehicle_sim.frame import FrameParams
from vehicle_sim.modes import Mode
from vehicle_sim.params import ParamStore
from vehicle_sim.setpoint import decode_local_ned
from vehicle_sim.vehicle import Vehicle

HAVE_NUMBA = importlib.util.find_spec("numba") is not None
numba_missing = pytest.mark.skipif(not HAVE_NUMBA, reason="numba is not installed (the fast extra)")
FRAME = FrameParams()
CONSTS = step_constants(FRAME, 1.0 / 400.0)
AIRFRAME = ap.airframe_constants(FRAME)
GAINS = ap.Gains.from_params(ParamStore())


def _fly(k: kernels.Kernels, noisy: bool) -> list[tuple[object, ...]]:
    """Take-off, GUIDED velocity + yaw rate, RTL (position control), LAND; every state on the way."""
    p = ParamStore()
    if noisy:
        for name, value in (("SIM_WIND_SPD", 3.0), ("SIM_WIND_TURB", 1.0), ("SIM_POS_NOISE", 0.1),
                            ("SIM_VEL_NOISE", 0.05), ("SIM_ATT_NOISE", 0.01)):
            p.set(name, value)
    v = Vehicle(1, params=p, seed=3, kernels=k)
    out: list[tuple[object, ...]] = []

    def run(periods: int, steps: int) -> None:
        for _ in range(periods):
            v.advance(steps)   # not a multiple of the control period: the command is held across calls
            out.append((v.truth, v._ap, v._rotors, v._throttle, v._est, v._battery))

    run(100, 25)
    v.set_mode(Mode.GUIDED)
    assert v.arm() == mavlink2.MAV_RESULT_ACCEPTED
    assert v.takeoff(10.0) == mavlink2.MAV_RESULT_ACCEPTED
    run(400, 7)
    v.guided_setpoint(decode_local_ned(mavlink2.MAV_FRAME_LOCAL_NED, 1479, (0, 0, 0), (3.0, -1.0, 0.5), (0, 0, 0),
                                       0.0, 0.4, (0, 0, 0), 0.0))
    run(600, 7)
    run(100, 20)   # whole control periods (as the offline simulator): each starts from the last one's estimate
    v.set_mode(Mode.RTL)
    run(2400, 10)
    v.set_mode(Mode.LAND)
    run(600, 10)
    assert not v.armed and v.landed
    return out


@numba_missing
@pytest.mark.parametrize("noisy", [False, True], ids=["calm", "wind-and-noise"])
def test_a_compiled_flight_is_bit_identical_to_the_pure_one(noisy: bool) -> None:
    k = kernels.compiled()
    assert k.compiled, "numba is installed but the kernels did not compile (see the warning logged)"
    pure, comp = _fly(kernels.PURE, noisy), _fly(k, noisy)
    assert len(pure) == len(comp)
    first = next((i for i, (a, b) in enumerate(zip(pure, comp, strict=True)) if a != b), None)
    assert first is None, f"period {first}: {pure[first]} != {comp[first]}"
    assert isinstance(comp[-1][0], RigidBodyState) and isinstance(comp[-1][1], ap.AutopilotState)


def test_the_period_constants_cross_flat_and_back() -> None:
    """The compiled control period reads its constants from one float array (kernels.constants)."""
    p = ParamStore()
    k = PeriodConstants(GAINS, AIRFRAME, CONSTS, FRAME.k_thrust, 5.7, p["BATT_CAPACITY"], p["SIM_BATT_VOLTAGE"],
                        p["SIM_BATT_RES"])
    back = kernels._unflatten(kernels.flat_constants(k))
    assert back[1:] == k[1:]
    assert tuple(back.gains) == tuple(getattr(GAINS, f) for f in kernels.GAINS_FIELDS)


def test_the_control_period_is_update_battery_integrate() -> None:
    """control_period.run is the three kernels chained, and the clean estimate of where it ends."""
    v = Vehicle(1)
    v.run(3.0)
    v.set_mode(Mode.GUIDED)
    assert v.arm() == mavlink2.MAV_RESULT_ACCEPTED and v.takeoff(3.0) == mavlink2.MAV_RESULT_ACCEPTED
    v.run(2.0)
    req = ap.Request(vel_ne_m_s=(1.0, -0.5), vel_d_m_s=-0.2, yaw_rate_rad_s=0.1)
    s, est, truth, batt = v._ap, v._est, v.truth, v._battery
    k = v._period_consts
    new, rotors, throttle, b, t, clean = control_period.run(s, req, est, k, 0.01, truth, (0.5, 0.0, 0.0), 4, batt,
                                                            True)
    assert (new, rotors, throttle) == ap.update(s, req, est, GAINS, AIRFRAME, 0.01)
    w = truth.rotor_rad_s
    assert b == battery_step(batt, FRAME.k_thrust * (w[0] * w[0] + w[1] * w[1] + w[2] * w[2] + w[3] * w[3]),
                             k.hover_thrust_n, True, k.capacity_mah, k.full_v, k.resistance_ohm, 0.01)
    assert t == integrate(truth, rotors, CONSTS, (0.5, 0.0, 0.0), 4) and clean == clean_estimate(t)


finite = st.floats(-50.0, 50.0, allow_nan=False)
small = st.floats(-3.0, 3.0, allow_nan=False)
rotor = st.floats(0.0, 1100.0)


@numba_missing
@settings(max_examples=200, deadline=None)
@given(pos=st.tuples(finite, finite, st.floats(-50.0, 0.0)), vel=st.tuples(small, small, small),
       quat=st.tuples(small, small, small, small).filter(lambda q: sum(x * x for x in q) > 1e-3),
       rates=st.tuples(small, small, small), rotors=st.tuples(rotor, rotor, rotor, rotor),
       cmd=st.tuples(rotor, rotor, rotor, rotor), wind=st.tuples(small, small, small), on_ground=st.booleans(),
       n=st.integers(0, 9))
def test_compiled_integrate_is_the_pure_one(pos, vel, quat, rates, rotors, cmd, wind, on_ground, n) -> None:
    norm = math.sqrt(sum(x * x for x in quat))
    s = RigidBodyState(*pos, *vel, *(x / norm for x in quat), *rates, rotors, on_ground)
    assert kernels.compiled().integrate(s, cmd, CONSTS, wind, n) == integrate(s, cmd, CONSTS, wind, n)


optional_pair = st.none() | st.tuples(finite, finite)
optional = st.none() | finite


@numba_missing
@settings(max_examples=300, deadline=None)
@given(ref=st.tuples(*[small] * 18), est=st.tuples(*[small] * 12), pos_ne=optional_pair, vel_ne=st.tuples(small, small),
       pos_d=optional, vel_d=small, yaw=st.none() | st.floats(-7.0, 7.0), yaw_rate=small,
       speed=st.none() | st.floats(0.0, 20.0), accel_scale=st.floats(0.5, 3.0))
def test_compiled_update_is_the_pure_one(ref, est, pos_ne, vel_ne, pos_d, vel_d, yaw, yaw_rate, speed,
                                         accel_scale) -> None:
    s, e = ap.AutopilotState(*ref), ap.Estimate(*est)
    req = ap.Request(pos_ne, vel_ne, pos_d, vel_d, yaw, yaw_rate, speed, accel_scale)
    k = kernels.compiled()
    assert k.update(s, req, e, k.gains(GAINS), AIRFRAME, 0.01) == ap.update(s, req, e, GAINS, AIRFRAME, 0.01)


def test_skein_jit_forces_either_way(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(kernels.ENV_VAR, "0")
    assert kernels.select(True) is kernels.PURE
    monkeypatch.setenv(kernels.ENV_VAR, "1")
    assert kernels.select(False) is kernels.compiled()
    monkeypatch.setenv(kernels.ENV_VAR, "")
    assert kernels.select(False) is kernels.PURE
    monkeypatch.setenv(kernels.ENV_VAR, "yes")
    with pytest.raises(ValueError, match="SKEIN_JIT='yes'"):
        kernels.select(False)


def test_a_bad_skein_jit_is_a_usage_error(monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setenv(kernels.ENV_VAR, "fast")
    assert cli.main(["--check"]) == 2
    assert "SKEIN_JIT='fast': expected 0, 1 or auto" in capsys.readouterr().err


def test_without_numba_the_kernels_are_pure_after_one_warning(monkeypatch: pytest.MonkeyPatch,
                                                              caplog: pytest.LogCaptureFixture) -> None:
    monkeypatch.setitem(sys.modules, "numba", None)    # import numba raises ImportError
    monkeypatch.setattr(kernels, "_compiled", None)
    with caplog.at_level(logging.WARNING, logger="vehicle_sim.kernels"):
        assert kernels.compiled() is kernels.PURE
        assert kernels.select(True) is kernels.PURE
    assert [r.getMessage() for r in caplog.records] == [
        "numba is not installed (pip install 'skein[fast]'): the vehicle kernels run as pure Python"]


def test_the_compiled_code_is_named_after_every_kernel_source(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    # numba's cache sees a change of the function's own file only; update inlines the mixer.
    from vehicle_sim import mixer
    before = kernels._digest()
    edited = tmp_path / "mixer.py"
    edited.write_bytes(Path(mixer.__file__).read_bytes() + b"\n# edited\n")
    monkeypatch.setattr(mixer, "__file__", str(edited))
    assert kernels._digest() != before


def _start_line_and_numba(speedup: str) -> tuple[str, bool]:
    env = {k: v for k, v in os.environ.items() if k != kernels.ENV_VAR}
    # --gcs: a port nobody listens on (what the vehicle sends there is lost: not read here)
    with start_vehicle("--port", "0", "--gcs", f"127.0.0.1:{free_port(socket.SOCK_DGRAM)}", "--speedup", speedup,
                       env=env) as proc:
        line = proc.wait_line(r"^vehicle_sim: sysid").string   # printed once the vehicle (and its kernels) exist
        maps = Path(f"/proc/{proc.pid}/maps").read_text()
        return line, "llvmlite" in maps


@pytest.mark.e2e
def test_vehicle_sim_at_real_time_never_loads_numba() -> None:
    line, loaded = _start_line_and_numba("1")
    assert line.startswith("vehicle_sim: sysid 1") and "compiled" not in line
    assert not loaded
    if HAVE_NUMBA:
        line, loaded = _start_line_and_numba(f"{kernels.JIT_SPEEDUP:g}")
        assert "compiled kernels" in line and loaded, line


def test_a_failed_compilation_falls_back_to_pure_python(monkeypatch: pytest.MonkeyPatch,
                                                        caplog: pytest.LogCaptureFixture) -> None:
    def fail() -> kernels.Kernels:
        raise RuntimeError("cannot cache function: no locator available")

    monkeypatch.setattr(kernels, "_compile", fail)
    monkeypatch.setattr(kernels, "_compiled", None)
    if not HAVE_NUMBA:  # the import must succeed for the compilation to be tried (and fail)
        monkeypatch.setitem(sys.modules, "numba", types.ModuleType("numba"))
    with caplog.at_level(logging.WARNING, logger="vehicle_sim.kernels"):
        assert kernels.compiled() is kernels.PURE
        assert kernels.compiled() is kernels.PURE
    assert len(caplog.records) == 1 and "RuntimeError: cannot cache function" in caplog.records[0].getMessage()
