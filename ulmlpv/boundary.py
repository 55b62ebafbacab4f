"""The controller boundary: what a run-time controller reads, what it returns, and its protocol.

The simulator (:mod:`ulmlpv.simulation`) fills a measurement vector ``meas`` at every
controller sample and calls the controller's compiled kernel; the controllers
(:mod:`ulmlpv.design.scheduled`, :mod:`ulmlpv.simulation.drivers`) read it. Both import the
layout from here, so an index means the same signal on both sides.

Measurement layout::

    meas[M_T]      = 0   time t_k, s
    meas[M_VREF]   = 1   v_ref(t_k), m/s
    meas[M_AREF]   = 2   a_ref(t_k), m/s^2
    meas[M_VM]     = 3   measured speed v_m, m/s (CAN: delayed, noisy, quantised)
    meas[M_AM]     = 4   measured acceleration a_m, m/s^2 (accelerometer: includes g sin(grade))
    meas[M_GEAR]   = 5   gear
    meas[M_WE]     = 6   engine speed, rad/s
    meas[M_UPREV]  = 7   pedal applied over the previous sample (after saturation and the actuation layer), %
    meas[M_SHIFT]  = 8   1 while the gearbox shifts (TCU CAN flag), else 0
    meas[M_EXTRA:] = 9.. this sample's row of the controller's ``reference_extras``

The kernel writes ``out``: ``out[0]`` is the pedal command in % (saturated by the simulator
to +-:data:`PEDAL_LIMIT_PCT`; positive is throttle, negative brake), ``out[1:]`` are the
signals named by ``out_names``, logged at every controller sample.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np

__all__ = ["M_T", "M_VREF", "M_AREF", "M_VM", "M_AM", "M_GEAR", "M_WE", "M_UPREV", "M_SHIFT", "M_EXTRA",
           "PEDAL_LIMIT_PCT", "Controller"]

M_T, M_VREF, M_AREF, M_VM, M_AM, M_GEAR, M_WE, M_UPREV, M_SHIFT, M_EXTRA = range(10)
#: The pedal command's range is [-PEDAL_LIMIT_PCT, PEDAL_LIMIT_PCT] (% of full throttle / brake).
PEDAL_LIMIT_PCT = 100.0


@runtime_checkable
class Controller(Protocol):
    """A run-time controller as the simulator calls it.

    Attributes
    ----------
    name : str
        Label in logs, tables and figures.
    h : float
        Controller sample time, s (1e-3 .. 1e-2, a whole multiple of the plant step).
    kernel : numba dispatcher
        ``kernel(cstate, cparams, meas, out) -> None``, compiled with ``numba.njit``; updates
        ``cstate`` (f8[:]) in place and writes ``out`` (f8[1 + len(out_names)]).
    params : ndarray
        f8[:], passed to the kernel as ``cparams``.
    out_names : tuple of str
        Names of ``out[1:]``.
    """

    name: str
    h: float
    kernel: Any
    params: np.ndarray
    out_names: tuple[str, ...]

    def initial_state(self, v0: float) -> np.ndarray:
        """The kernel state at the start of a run from speed ``v0`` (m/s)."""
        ...

    def reference_extras(self, profile: Any) -> np.ndarray:
        """Extra reference channels, shape (n_samples, k) with k >= 0, for ``profile``
        resampled at ``h`` (one row per controller sample); row k lands in ``meas[M_EXTRA:]``."""
        ...
