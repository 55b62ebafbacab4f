"""CAN-bus measurement chain: transport delay, additive white noise, quantisation.

The delay is realised in the plant state (a ring buffer written every plant step; see
``kernel``); noise and quantisation are applied where the signal is sampled
(:func:`measure`), with standard-normal draws supplied by the caller so that a seeded
simulation does not depend on anything else.

Measured signals:

* speed v_m: wheel-speed based (ABS sensors), r times the mean angular speed of the
  non-driven axle (both axles for all-wheel drive); it therefore shows wheel slip.
* acceleration a_m: a longitudinal accelerometer, i.e. the specific force
  a_x + g sin(grade). On a grade it is not dv/dt.
* gear and engine speed: exact (digital signals).
"""

from __future__ import annotations

import math

from ulmlpv.jit import njit


@njit(cache=True)
def quantise(x, q):
    """Round x to a multiple of q (q <= 0: no quantisation)."""
    if q <= 0.0:
        return x
    return q * math.floor(x / q + 0.5)


@njit(cache=True)
def measure(value, std, z, q):
    """value + std * z, quantised to q."""
    return quantise(value + std * z, q)
