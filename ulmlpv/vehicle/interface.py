"""The plant interface the simulator drives, and loading a user's own plant class.

A plant **must** provide

``reset(v0: float = 0.0) -> Measurement | None``
    start at speed v0 (m/s) in a steady condition (the identification bench uses
    ``reset`` as its roller: it must really set the speed); may return the initial
    measurement.
``step(u: float, dt: float) -> Measurement``
    advance dt seconds under the signed pedal u in [-100, 100] (%, > 0 throttle,
    < 0 brake) and return the signals at the end of the step.

A measurement has at least ``v`` (m/s, speed), ``a`` (m/s^2, longitudinal acceleration,
as an accelerometer: it includes g sin(grade)), ``gear`` and ``engine_speed`` (rad/s).
Return **exact** values: ulmlpv applies the scenario's sensor chain (``vehicle.sensors``:
delay, noise, quantisation) around every plant (:mod:`ulmlpv.vehicle.sensed`). It may add
``v_true`` (m/s), logged as the true speed, and ``shift_in_progress`` (1 while the gearbox
shifts, the TCU's CAN flag; default 0).

A plant **may** provide

``mass`` (kg)
    needed by the identification (force = m a); without it set ``nominal.mass_kg``.
``cd_area`` (m^2), ``rho_air`` (kg/m^3)
    the nominal's aerodynamic drag; without them the drag is fitted to the coast-down row.
``v_max`` (m/s)
    the divergence limit is 1.5 v_max and the bench speeds stop at 0.8 v_max.
``models_sensors = True`` (class attribute)
    the plant's measurements already carry its sensors (delay, noise, quantisation): ulmlpv
    then adds none, and a scenario whose ``vehicle.sensors`` adds some is refused
    (:func:`models_own_sensors`).
``grade``, ``wind`` attributes
    set by the simulator per controller sample (rise/run, m/s); zeroed on the bench.
constructor keywords ``payload_kg``, ``grade_pct``, ``wind_mps``, ``mu``
    the scenario's ``vehicle.payload_kg`` and ``vehicle.road`` values are passed to the
    keywords the class declares (or to ``**kwargs``); a non-default value for a keyword it
    does not declare is refused (``ConfigError``), never dropped.

Scenarios name a user plant as ``"package.module:ClassName"``. **Importing it runs that
module's code with your user rights**: only name modules you trust.

A plant call that does not return within ``vehicle.plant_timeout_s`` (off by default) is a
fault: the watchdog raises in the call (Python code stops at its next bytecode), and when it
has not returned :data:`HANG_GRACE_S` later (blocked in compiled code) the process ends through
:func:`set_hang_handler`'s handler (the CLI's records the run as failed, exit 3). A call that
holds the GIL in compiled code cannot be stopped from inside the process.
"""

from __future__ import annotations

import ctypes
import importlib
import logging
import math
import os
import threading
import time
import traceback
from collections.abc import Callable
from typing import Protocol, runtime_checkable

from ulmlpv.errors import EXIT_NUMERICAL, ConfigError, PlantError, PlantFault

#: Measurement fields the simulator reads (each must convert to a float; v and a finite).
MEASUREMENT_FIELDS = ("v", "a", "gear", "engine_speed")


@runtime_checkable
class Measurement(Protocol):
    v: float
    a: float
    gear: int
    engine_speed: float


@runtime_checkable
class TruthPlant(Protocol):
    """Truth plant as the simulator and the identification bench see it (see the module docstring)."""

    def reset(self, v0: float = 0.0) -> Measurement | None:
        """Start at speed ``v0`` (m/s) in a steady condition; may return the initial measurement.

        Parameters
        ----------
        v0 : float
            Start speed, m/s (the identification bench relies on it being set).
        """
        ...

    def step(self, u: float, dt: float) -> Measurement:
        """Advance ``dt`` seconds under the signed pedal ``u`` and return the signals at the end of the step.

        Parameters
        ----------
        u : float
            Signed pedal in [-100, 100] %, > 0 throttle, < 0 brake.
        dt : float
            Step, s.
        """
        ...


def models_own_sensors(cls: type) -> bool:
    """Whether a plant class declares that its measurements carry its own sensors (``models_sensors``).

    Parameters
    ----------
    cls : type
        The plant class.

    Raises
    ------
    ConfigError
        ``models_sensors`` set to something that is not a bool.
    """
    value = getattr(cls, "models_sensors", False)
    if not isinstance(value, bool):
        raise ConfigError(f"plant {cls.__module__}:{cls.__name__}: models_sensors must be True or False, "
                          f"got {value!r}")
    return value


def check_sensors_once(cls: type, spec: str, sensors) -> bool:
    """A plant class that models its sensors (``models_sensors = True``) gets none from ulmlpv.

    Parameters
    ----------
    cls : type
        The plant class.
    spec : str
        How the scenario names it (``module:Class``), for the message.
    sensors : SensorConfig
        The scenario's ``vehicle.sensors``.

    Returns
    -------
    bool
        Whether the plant models its sensors (ulmlpv then adds no sensor chain).

    Raises
    ------
    ConfigError
        The plant models its sensors and ``vehicle.sensors`` adds some too.
    """
    if not models_own_sensors(cls):
        return False
    live = sensors.live_keys()
    if live:
        raise ConfigError(f"vehicle.plant: {spec} models its sensors (models_sensors = True), so "
                          f"vehicle.sensors must add none; set {', '.join('vehicle.sensors.' + k for k in live)} "
                          "to 0")
    return True


def load_plant_class(spec: str) -> type:
    """Import ``"module:Class"`` and return the class (not an instance).

    Raises
    ------
    ConfigError
        malformed spec, module not importable, no such class, or a class without
        callable ``reset`` and ``step``.
    """
    if not isinstance(spec, str) or spec.count(":") != 1:
        raise ConfigError(f"plant {spec!r} must look like 'package.module:ClassName'")
    mod_name, cls_name = spec.split(":")
    if not mod_name or not cls_name:
        raise ConfigError(f"plant {spec!r} must look like 'package.module:ClassName'")
    try:
        module = importlib.import_module(mod_name)
    except ImportError as exc:
        raise PlantError(
            f"plant {spec!r}: cannot import module {mod_name!r}: {exc}",
            hint="is the module on PYTHONPATH (or installed)?",
        ) from None
    except SyntaxError as exc:
        raise PlantError(f"plant {spec!r}: module {mod_name!r} has a syntax error: {exc.msg} "
                         f"({exc.filename}:{exc.lineno})") from None
    except BaseException as exc:  # user code at import time: any exception, sys.exit() included, is the user's
        raise PlantError(f"plant {spec!r}: importing module {mod_name!r} raised {_describe(exc)}") from None
    cls = getattr(module, cls_name, None)
    if cls is None:
        raise ConfigError(f"plant {spec!r}: module {mod_name!r} has no attribute {cls_name!r}")
    if not isinstance(cls, type):
        raise ConfigError(f"plant {spec!r}: {cls_name!r} is not a class")
    missing = [m for m in ("reset", "step") if not callable(getattr(cls, m, None))]
    if missing:
        raise ConfigError(f"plant {spec!r}: class {cls_name} lacks {' and '.join(missing)}()",
                          hint="a plant needs reset(v0) and step(u, dt); see ulmlpv.vehicle.interface")
    return cls


# ----------------------------------------------------------------------------- user-plant faults
def _describe(exc: BaseException) -> str:
    """``Type: message (file:line in function)`` of an exception from user code (innermost frame)."""
    tb = traceback.extract_tb(exc.__traceback__)
    where = f" ({tb[-1].filename}:{tb[-1].lineno} in {tb[-1].name})" if tb else ""
    return f"{type(exc).__name__}: {str(exc)[:300]}{where}"


def check_measurement(m) -> None:
    """Raise ValueError unless ``m`` has the :data:`MEASUREMENT_FIELDS` as numbers (v, a finite);
    the caller's message names the call.

    Parameters
    ----------
    m : object
        What the plant's ``reset`` or ``step`` returned.
    """
    if m is None:
        raise ValueError("returned None instead of a measurement")
    for f in MEASUREMENT_FIELDS:
        if not hasattr(m, f):
            raise ValueError(f"returned a {type(m).__name__} without the field {f!r}")
        val = getattr(m, f)
        try:
            x = float(val)
        except (TypeError, ValueError):
            raise ValueError(f"returned {f} = {str(val)[:40]!r} ({type(val).__name__}), not a number") from None
        if f in ("v", "a") and not math.isfinite(x):
            raise ValueError(f"returned {f} = {x}")


#: How long a timed-out plant call may take to stop after the watchdog raised in it (s).
HANG_GRACE_S = 2.0


class _Hung(BaseException):
    """Raised by the watchdog inside a plant call that overran its time limit."""


def _default_hang(message: str) -> None:
    logging.getLogger("ulmlpv").critical(message)  # stderr through logging's last resort without a handler
    os._exit(EXIT_NUMERICAL)


#: Called with the message when a timed-out call did not stop; must not return.
_hang_handler: Callable[[str], None] = _default_hang


def set_hang_handler(handler: Callable[[str], None] | None) -> None:
    """Set what ends the process when a timed-out plant call does not stop (None: the default,
    which prints the message and exits with code 3).

    Parameters
    ----------
    handler : callable or None
        ``handler(message)``; it must end the process (it runs on the watchdog thread).
    """
    global _hang_handler
    _hang_handler = handler or _default_hang


class _Watchdog:
    """One thread per process watching the plant calls in progress (armed only with a time limit)."""

    def __init__(self):
        self.calls: dict[int, list] = {}  # thread id -> [deadline, guarded plant, (method, args), raised_at]
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()

    def arm(self, timeout_s: float, guard: GuardedPlant, call: tuple) -> None:
        self.calls[threading.get_ident()] = [time.monotonic() + timeout_s, guard, call, None]
        if self._thread is None:
            with self._lock:
                if self._thread is None:
                    self._thread = threading.Thread(target=self._watch, name="ulmlpv-plant-watchdog", daemon=True)
                    self._thread.start()

    def disarm(self) -> None:
        self.calls.pop(threading.get_ident(), None)

    def _watch(self) -> None:
        while True:
            time.sleep(0.05)
            now = time.monotonic()
            for tid, call in list(self.calls.items()):
                deadline, guard, what, raised_at = call
                if now < deadline:
                    continue
                if raised_at is None:
                    call[3] = now
                    ctypes.pythonapi.PyThreadState_SetAsyncExc(ctypes.c_ulong(tid), ctypes.py_object(_Hung))
                elif now > raised_at + HANG_GRACE_S and self.calls.get(tid) is call:
                    _hang_handler(guard._fault(_label(*what), guard._late(), "").message)


_WATCHDOG = _Watchdog()


def _label(method: str, args: tuple) -> str:
    """A plant call as the messages name it, e.g. ``step(u=12.5, dt=0.001)`` (made only for a message)."""
    if method == "reset":
        return f"reset(v0={args[0]:g})"
    return f"step(u={args[0]:g}, dt={args[1]:g})"


class GuardedPlant:
    """A user plant with its faults named as the user's: every ``reset``/``step`` call is
    checked, and an exception or a bad measurement becomes :class:`~ulmlpv.errors.PlantFault`
    (exit 3) naming the class, the method, the plant time and the cause; the user code's
    traceback travels in ``details["traceback"]`` (saved in the run folder, not printed).

    Attributes are read from and written to the wrapped plant (``grade``, ``wind``, ``v_max``).

    Parameters
    ----------
    plant : object
        The user plant (``reset``, ``step``).
    spec : str
        Its ``module:Class``, first in every message.
    timeout_s : float, optional
        Time limit of each call (``vehicle.plant_timeout_s``); None: none.
    """

    def __init__(self, plant, spec: str, timeout_s: float | None = None):
        object.__setattr__(self, "_plant", plant)
        object.__setattr__(self, "_spec", spec)
        object.__setattr__(self, "_t", 0.0)
        object.__setattr__(self, "_timeout", timeout_s)

    def __getattr__(self, name):
        return getattr(self._plant, name)

    @property
    def name(self) -> str:
        """The plant's own name if it has one, else its ``module:Class`` spec (never this wrapper's)."""
        return getattr(self._plant, "name", self._spec)

    def __setattr__(self, name, value):
        setattr(self._plant, name, value)

    def _fault(self, call: str, cause: str, tb: str, error=PlantFault):
        return error(f"plant {self._spec}: {call} at t = {self._t:.3f} s {cause}",
                     hint="a fault of the user plant class, not of ulmlpv",
                     details={"traceback": tb, "plant": self._spec, "time_s": self._t})

    def _late(self) -> str:
        return f"did not return within vehicle.plant_timeout_s = {self._timeout:g} s"

    def _call(self, method: str, args: tuple, optional: bool):
        # the call's name (_label) is made only for a message, not at every step
        if self._timeout is not None:
            _WATCHDOG.arm(self._timeout, self, (method, args))
        try:
            m = getattr(self._plant, method)(*args)
        except _Hung:
            raise self._fault(_label(method, args), self._late(), traceback.format_exc()) from None
        except BaseException as exc:  # sys.exit() or KeyboardInterrupt in user code is a fault, not an exit
            raise self._fault(_label(method, args), f"raised {_describe(exc)}", traceback.format_exc()) from None
        finally:
            if self._timeout is not None:
                _WATCHDOG.disarm()
        if m is None and optional:
            return m
        try:
            check_measurement(m)
        except ValueError as exc:
            raise self._fault(_label(method, args), str(exc), "") from None
        return m

    def reset(self, v0: float = 0.0):
        """The wrapped plant's ``reset(v0)``, its faults named as the user's (:class:`~ulmlpv.errors.PlantFault`).

        Parameters
        ----------
        v0 : float
            Start speed, m/s.
        """
        object.__setattr__(self, "_t", 0.0)
        return self._call("reset", (v0,), optional=True)

    def step(self, u: float, dt: float):
        """The wrapped plant's ``step(u, dt)``, its measurement checked and its faults named as the user's.

        Parameters
        ----------
        u : float
            Signed pedal, %.
        dt : float
            Step, s.
        """
        m = self._call("step", (u, dt), optional=False)
        object.__setattr__(self, "_t", self._t + dt)
        return m


def probe_plant(spec: str, dt: float, v0: float = 0.0, timeout_s: float | None = None) -> None:
    """The pre-flight of a user plant: import, instantiate, ``reset(v0)`` and one ``step(0, dt)``.

    Parameters
    ----------
    spec : str
        ``"package.module:ClassName"`` of the plant.
    dt : float
        Plant step of the probe, s.
    v0 : float
        Start speed of the probe, m/s.
    timeout_s : float, optional
        The time limit of each call (``vehicle.plant_timeout_s``).

    Raises
    ------
    PlantError
        (exit 2) naming the class, the method and the exception, before any work starts.
    """
    cls = load_plant_class(spec)
    try:
        plant = cls()
    except BaseException as exc:
        raise PlantError(f"plant {spec}: {cls.__name__}() raised {_describe(exc)}") from None
    guard = GuardedPlant(plant, spec, timeout_s)
    try:
        guard.reset(v0)
        guard.step(0.0, dt)
    except PlantFault as exc:
        raise PlantError(exc.message.replace(" at t = ", " (pre-flight probe) at t = ", 1)) from None
