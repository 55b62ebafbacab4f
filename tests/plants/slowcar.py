"""The ShiftCar made slow: busy work of ``SLOW_US`` microseconds in every step (a slow third-party
plant, for the identification benchmark). ``$ULMLPV_SLOW_US`` sets it (default 145)."""

from __future__ import annotations

import os
import time

from plants.shiftcar import ShiftCar

SLOW_US = float(os.environ.get("ULMLPV_SLOW_US", "145"))


class SlowShiftCar(ShiftCar):
    """:class:`ShiftCar` at ``SLOW_US`` microseconds a step."""

    def step(self, u, dt):
        t_end = time.perf_counter() + SLOW_US * 1e-6
        while time.perf_counter() < t_end:
            pass
        return super().step(u, dt)
