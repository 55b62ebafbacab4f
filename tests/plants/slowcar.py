"""The ShiftCar made slow: busy work of ``SLOW_US`` microseconds in every step (a slow third-party
plant, for the identification benchmark). ``$ULMLPV_SLOW_US`` sets it (default 145)."""

from __future__ import annotations

import os
import time

from plants.shiftcar import ShiftCar

SLOW_US = float(os.environ.get("ULMLPV_SLOW_US", "145"))


class SlowShiftCar(ShiftCar):
    """:class:`ShiftCar` at ``us`` microseconds a step (``SLOW_US`` unless a subclass says otherwise)."""

    us = SLOW_US

    def step(self, u, dt):
        t_end = time.perf_counter() + self.us * 1e-6
        while time.perf_counter() < t_end:
            pass
        return super().step(u, dt)
