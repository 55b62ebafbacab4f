"""Closed-loop simulation: reference profiles, the simulator, a reference driver, metrics.

* :mod:`.profiles` - :class:`Profile`, random / drive-cycle / constant / step profiles.
* :mod:`.closed_loop` - the Controller protocol, :func:`simulate`, :func:`simulate_batch`,
  :class:`SimResult` (imports numba).
* :mod:`.drivers` - :class:`PIDriver`, a PI reference driver.
* :mod:`.metrics` - MAE / RMS / max and the drive-cycle tolerance band.
"""

from __future__ import annotations

from .._lazy import lazy_getattr
from .metrics import mae, max_abs, rms, time_outside_band
from .profiles import Profile, constant_profile, cycle_names, drive_cycle, load_cycle_csv, random_profile, step_profile

_LAZY = {
    "simulate": ("closed_loop", "simulate"),
    "simulate_batch": ("closed_loop", "simulate_batch"),
    "SimResult": ("closed_loop", "SimResult"),
    "PIDriver": ("drivers", "PIDriver"),
}

__all__ = ["Profile", "constant_profile", "cycle_names", "drive_cycle", "load_cycle_csv", "random_profile",
           "step_profile", "mae", "max_abs", "rms", "time_outside_band", *_LAZY]


__getattr__ = lazy_getattr(__name__, _LAZY)
