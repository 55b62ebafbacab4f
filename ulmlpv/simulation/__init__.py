"""Closed-loop simulation: reference profiles, the simulator, a reference driver, metrics.

* :mod:`.profiles` - :class:`Profile`, random / drive-cycle / constant / step profiles.
* :mod:`.closed_loop` - :func:`simulate`, :func:`simulate_batch`, :class:`SimResult` (the
  controller protocol is :class:`ulmlpv.boundary.Controller`).
* :mod:`.actuation` - the actuation layer between the controller and the plant.
* :mod:`.drivers` - :class:`PIDriver`, a PI reference driver.
* :mod:`.faults` - sensor faults injected into a controller's measurements.
* :mod:`.events` - events in the logs (shifts, switches between throttle and brake).
* :mod:`.metrics` - MAE / RMS / max and the drive-cycle tolerance band.
"""

from __future__ import annotations

from ulmlpv.simulation.closed_loop import SimResult, simulate, simulate_batch
from ulmlpv.simulation.drivers import PIDriver
from ulmlpv.simulation.metrics import mae, max_abs, rms, time_outside_band
from ulmlpv.simulation.profiles import (
    Profile,
    constant_profile,
    cycle_names,
    drive_cycle,
    load_cycle_csv,
    random_profile,
    step_profile,
)

__all__ = ["Profile", "constant_profile", "cycle_names", "drive_cycle", "load_cycle_csv", "random_profile",
           "step_profile", "mae", "max_abs", "rms", "time_outside_band", "simulate", "simulate_batch", "SimResult",
           "PIDriver"]
