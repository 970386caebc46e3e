"""The vehicle's hot kernels and the two ways they run: pure Python, or compiled by numba.

A kernel is written once, as a plain function of floats and tuples: the physics
(``dynamics.integrate``: n steps of eqs 1–2), the control cascade (``autopilot.update`` with
the mixer ``mixer.mix``/``limited`` and its helpers), and the control period that chains them
with the battery (``control_period.run``: one call per period of a flying vehicle, so that
compiled it crosses into compiled code once). ``PURE`` runs them as they are;
``compiled()`` hands the very same functions to ``numba.njit`` (no fastmath: the same IEEE
arithmetic and libm calls, so a flight is bit-identical) and returns wrappers with the same
signatures. A vehicle is given one ``Kernels`` at construction (``Vehicle(kernels=...)``).

When to compile (``select``): a vehicle at real time stays pure Python and never imports numba
(100 processes on one machine: numba adds ~65 MB resident and ~0.3 s of import per process);
the offline simulator and a vehicle_sim at ``--speedup`` >= ``JIT_SPEEDUP`` compile. The
environment variable ``SKEIN_JIT`` forces either way (``1``: compile, ``0``: pure Python), for
tests and benchmarks. Without numba (the ``fast`` extra) the code runs pure Python after one
warning.

Compiled code is cached (``cache=True``: numba's cache files beside the sources, or in its
user cache directory), so the JIT (~1–2 s) is paid once per machine and source version. numba's
cache does not notice a change in a callee's file (``update`` inlines ``mix``), so the compiled
functions are named after a digest of every kernel module's source: any edit compiles afresh.

The compiled functions are called through their compiled overload's entry point, which skips
numba's per-call type dispatch (~0.4 µs for these arguments); the signature is fixed here. What
crosses into compiled code costs by the value (~10 ns a float), so the control period's
constants (~60 floats, made once per parameter change) cross as one float array that compiled
code turns back into the tuples (``constants``, ``_unflatten``).
"""

from __future__ import annotations

import collections
import hashlib
import logging
import os
import types
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

from vehicle_sim import autopilot, battery, control_period, dynamics, environment, frame, mixer
from vehicle_sim.autopilot import AirframeConstants, AutopilotState, Estimate, Gains, Request
from vehicle_sim.battery import BatteryState
from vehicle_sim.control_period import PeriodConstants
from vehicle_sim.control_period import run as _period_run
from vehicle_sim.dynamics import RigidBodyState, StepConstants
from vehicle_sim.mixer import MixerConstants, Rotors

logger = logging.getLogger(__name__)
_tuple_new = tuple.__new__

ENV_VAR = "SKEIN_JIT"
JIT_SPEEDUP = 50.0   # vehicle_sim compiles from this --speedup on (below it, pure Python costs < ~10 % of a core)

Vec3 = tuple[float, float, float]
Integrate = Callable[[RigidBodyState, Rotors, StepConstants, Vec3, int], RigidBodyState]
Update = Callable[[AutopilotState, Request, Estimate, Any, AirframeConstants, float],
                  tuple[AutopilotState, Rotors, float]]
Period = Callable[[AutopilotState, Request, Estimate, Any, float, RigidBodyState, Vec3, int, BatteryState, bool],
                  tuple[AutopilotState, Rotors, float, BatteryState, RigidBodyState, Estimate]]


class Kernels(NamedTuple):
    """The kernels a vehicle calls: ``integrate`` as ``dynamics.integrate``, ``update`` as
    ``autopilot.update`` and ``period`` as ``control_period.run`` (same arguments, same results)
    but with the gains in the form that ``gains`` makes of a ``Gains`` and the period's
    constants in the form that ``constants`` makes of a ``PeriodConstants`` (both made once per
    parameter change), and whether they are compiled."""

    integrate: Integrate
    update: Update
    gains: Callable[[Gains], Any]
    compiled: bool
    period: Period
    constants: Callable[[PeriodConstants], Any]


def _same(g: Any) -> Any:
    return g


PURE = Kernels(dynamics.integrate, autopilot.update, _same, False, control_period.run, _same)
# The compiled kernel reads the gains as a namedtuple of the same fields (numba has no dataclasses;
# in Python a slots dataclass is read faster, so Gains stays one). A module attribute: numba's cache
# keys the compiled code on this class.
GAINS_FIELDS = tuple(Gains.__dataclass_fields__)
GainsTuple = collections.namedtuple("GainsTuple", GAINS_FIELDS)  # type: ignore[misc]
_compiled: Kernels | None = None   # once tried: the compiled kernels, or PURE
# The flat form of PeriodConstants (``constants``): gains, airframe (4 floats + mixer), step, then
# the five floats, in field order. Module attributes: compiled code reads them as constants.
N_GAINS = len(GAINS_FIELDS)
N_MIXER = len(MixerConstants._fields)
N_STEP = len(StepConstants._fields)
AT_MIXER = N_GAINS + 4
AT_STEP = AT_MIXER + N_MIXER
AT_FLOATS = AT_STEP + N_STEP
N_FLAT = AT_FLOATS + 5


def flat_constants(k: PeriodConstants) -> list[float]:
    """``k`` as the floats of its flat form (``_unflatten`` reads them back)."""
    c = k.airframe
    return [*(getattr(k.gains, f) for f in GAINS_FIELDS), c.mass_kg, c.max_thrust_n, c.ixx_kg_m2, c.iyy_kg_m2,
            *c.mixer, *k.step, *k[3:]]


def _to_fixed_tuple(a: Any, n: int) -> tuple[float, ...]:
    """The first ``n`` values of ``a`` as a tuple (compiled: numba's to_fixed_tuple, ``n`` a constant)."""
    return tuple(float(x) for x in a[:n])


def _unflatten(a: Any) -> PeriodConstants:
    """The PeriodConstants (gains as ``GainsTuple``) that ``flat_constants`` made ``a`` of; run
    compiled, as the glue of the compiled ``period`` (plain Python too, for the tests)."""
    g = GainsTuple(*_to_fixed_tuple(a[:N_GAINS], N_GAINS))
    c = AirframeConstants(a[N_GAINS], a[N_GAINS + 1], a[N_GAINS + 2], a[N_GAINS + 3],
                          MixerConstants(*_to_fixed_tuple(a[AT_MIXER:AT_STEP], N_MIXER)))
    return _tuple_new(PeriodConstants, (g, c, _to_fixed_tuple(a[AT_STEP:AT_FLOATS], N_STEP), a[AT_FLOATS],
                                        a[AT_FLOATS + 1], a[AT_FLOATS + 2], a[AT_FLOATS + 3], a[AT_FLOATS + 4]))


def _period_flat(s: AutopilotState, req: Request, est: Estimate, a: Any, dt: float, truth: RigidBodyState,
                 wind_ned_m_s: Vec3, n: int, batt: BatteryState,
                 armed: bool) -> tuple[AutopilotState, Rotors, float, BatteryState, RigidBodyState, Estimate]:
    """``control_period.run`` with its constants in their flat form (the compiled ``period``)."""
    return _period_run(s, req, est, _unflatten(a), dt, truth, wind_ned_m_s, n, batt, armed)



def forced() -> bool | None:
    """``SKEIN_JIT`` read: True (``1``), False (``0``) or None (unset or empty: the caller decides).

    Any other value is a usage error (ValueError naming the variable)."""
    value = os.environ.get(ENV_VAR, "").strip()
    if value in ("", "auto"):
        return None
    if value in ("0", "1"):
        return value == "1"
    raise ValueError(f"{ENV_VAR}={value!r}: expected 0, 1 or auto")


def select(default: bool) -> Kernels:
    """The kernels to use: compiled if ``SKEIN_JIT`` says so or, unset, if ``default``."""
    want = forced()
    return compiled() if (default if want is None else want) else PURE


def compiled() -> Kernels:
    """The kernels compiled by numba (once per process); ``PURE``, after one warning, if numba
    is not installed or cannot compile them."""
    global _compiled
    if _compiled is None:
        try:
            import numba  # noqa: F401  (imported here only: a vehicle at real time never loads it)
        except ImportError:
            logger.warning("numba is not installed (pip install 'skein[fast]'): the vehicle kernels run as "
                           "pure Python")
            _compiled = PURE
            return PURE
        try:
            _compiled = _compile()
        except Exception as e:   # e.g. no writable cache directory: the flight is the same without it
            logger.warning("numba could not compile the vehicle kernels (%s: %s): they run as pure Python",
                           type(e).__name__, e)
            _compiled = PURE
    return _compiled


def _digest() -> str:
    """A digest of the kernel modules' sources (the compiled functions' names carry it)."""
    h = hashlib.sha256()
    for path in (dynamics.__file__, autopilot.__file__, mixer.__file__, battery.__file__, environment.__file__,
                 control_period.__file__, frame.__file__, __file__):
        h.update(Path(str(path)).read_bytes())   # frame: GRAVITY_M_S2 is compiled in
    return h.hexdigest()[:12]


def _plain(cls: Any, values: tuple[Any, ...]) -> tuple[Any, ...]:
    """Stands in for ``tuple.__new__(cls, values)`` in compiled code: a plain tuple (the wrapper
    makes it the NamedTuple again)."""
    return values


def _compile() -> Kernels:
    import numba
    import numpy as np
    from numba import types as nt
    from numba.np.unsafe.ndarray import to_fixed_tuple

    digest = _digest()
    jitted: dict[str, Any] = {}

    def jit(fn: Callable[..., Any], signature: Any = None) -> Any:
        """numba.njit of a copy of ``fn`` whose globals see the compiled kernels by name."""
        namespace = dict(fn.__globals__)
        namespace.update(jitted)
        namespace.update(_tuple_new=jitted["_plain"], RigidBodyState=0, AutopilotState=0, BatteryState=0,
                         PeriodConstants=0, Estimate=0)
        copy = types.FunctionType(fn.__code__, namespace, fn.__name__, fn.__defaults__)
        copy.__qualname__ = f"{fn.__qualname__}_{digest}"
        copy.__module__ = fn.__module__
        dispatcher = numba.njit(cache=True)(copy)
        jitted[fn.__name__] = dispatcher
        if signature is not None:
            dispatcher.compile(signature)
        return dispatcher

    jitted["_plain"] = numba.njit(cache=True)(_plain)
    for helper in (autopilot.wrap_pi, autopilot._sqrt_speed, autopilot._shape, mixer.limited, mixer.mix,
                   battery.battery_step, battery.battery_step_at_rotors, environment.clean_estimate):
        jit(helper)
    f8 = nt.float64
    state = nt.Tuple([f8] * 13 + [nt.UniTuple(f8, 4), nt.boolean])
    rotors = nt.UniTuple(f8, 4)
    vec3 = nt.UniTuple(f8, 3)
    integrate_sig = state(state, rotors, nt.UniTuple(f8, len(StepConstants._fields)), vec3, nt.intp)
    request = nt.Tuple([nt.Optional(nt.UniTuple(f8, 2)), nt.UniTuple(f8, 2), nt.Optional(f8), f8, nt.Optional(f8),
                        f8, nt.Optional(f8), f8])
    reference = nt.UniTuple(f8, len(AutopilotState._fields))
    gains_t = numba.typeof(GainsTuple(*([0.0] * len(GAINS_FIELDS))))
    airframe_t = numba.typeof(autopilot.airframe_constants(frame.FrameParams()))
    update_sig = nt.Tuple([reference, rotors, f8])(reference, request, nt.UniTuple(f8, len(Estimate._fields)),
                                                   gains_t, airframe_t, f8)
    integrate_entry = _entry(jit(dynamics.integrate, integrate_sig), integrate_sig)
    update_entry = _entry(jit(autopilot.update, update_sig), update_sig)
    jit(control_period.run)
    jitted["_period_run"] = jitted["run"]
    jitted["_to_fixed_tuple"] = to_fixed_tuple
    jit(_unflatten)
    battery_t = nt.UniTuple(f8, len(BatteryState._fields))
    est_t = nt.UniTuple(f8, len(Estimate._fields))
    period_sig = nt.Tuple([reference, rotors, f8, battery_t, state, est_t])(
        *update_sig.args[:3], nt.float64[::1], f8, state, vec3, nt.intp, battery_t, nt.boolean)
    period_entry = _entry(jit(_period_flat, period_sig), period_sig)
    array = np.array
    tuple_new = tuple.__new__

    def integrate(s: RigidBodyState, rotor_cmd_rad_s: Rotors, c: StepConstants, wind_ned_m_s: Vec3,
                  n: int) -> RigidBodyState:
        return tuple_new(RigidBodyState, integrate_entry(s, rotor_cmd_rad_s, c, wind_ned_m_s, n))

    def update(s: AutopilotState, req: Request, est: Estimate, g: Any, c: AirframeConstants,
               dt: float) -> tuple[AutopilotState, Rotors, float]:
        new, rotor_cmd, throttle = update_entry(s, req, est, g, c, dt)
        return tuple_new(AutopilotState, new), rotor_cmd, throttle

    def period(s: AutopilotState, req: Request, est: Estimate, k: Any, dt: float, truth: RigidBodyState,
               wind_ned_m_s: Vec3, n: int, batt: BatteryState,
               armed: bool) -> tuple[AutopilotState, Rotors, float, BatteryState, RigidBodyState, Estimate]:
        new, rotor_cmd, throttle, b, t, clean = period_entry(s, req, est, k, dt, truth, wind_ned_m_s, n, batt, armed)
        return (tuple_new(AutopilotState, new), rotor_cmd, throttle, tuple_new(BatteryState, b),
                tuple_new(RigidBodyState, t), tuple_new(Estimate, clean))

    def constants(k: PeriodConstants) -> Any:
        return array(flat_constants(k), dtype=np.float64)

    def gains(g: Gains) -> Any:
        return GainsTuple(*[getattr(g, f) for f in GAINS_FIELDS])

    integrate.__doc__ = dynamics.integrate.__doc__
    update.__doc__ = autopilot.update.__doc__
    period.__doc__ = control_period.run.__doc__
    return Kernels(integrate, update, gains, True, period, constants)


def _entry(dispatcher: Any, signature: Any) -> Callable[..., Any]:
    """The compiled overload's entry point (no per-call type dispatch); the dispatcher itself
    if this numba has none."""
    try:
        return dispatcher.overloads[signature.args].entry_point  # type: ignore[no-any-return]
    except (AttributeError, KeyError):
        return dispatcher  # type: ignore[no-any-return]
