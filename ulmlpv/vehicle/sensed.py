"""The scenario's CAN measurement chain around any plant: delay, noise, quantisation.

For a plant that is not the built-in vehicle (whose kernel carries the chain itself),
:class:`SensedPlant` applies ``vehicle.sensors`` to the plant's own ``v`` and ``a``:

    v_m(t) = Q_qv( v(t - d) + s_v z_v ),   a_m(t) = Q_qa( a(t - d) + s_a z_a )

with d = ``delay_s`` rounded to whole plant steps (a ring buffer of past plant
measurements), z standard normal from a generator seeded by the run's noise seed, and
Q_q rounding to multiples of q (:func:`ulmlpv.vehicle.sensors.quantise`). Gear and
engine speed pass through undelayed (digital signals, as on the built-in vehicle);
``v_true`` is the plant's own speed now. So every plant is measured alike, and a run
depends only on (plant, controller, profile, seed). A plant should therefore return
exact signals; one that models its own sensors should run with zero ``vehicle.sensors``.
"""

from __future__ import annotations

import collections
import math

import numpy as np


class SensedMeasurement:
    """What the controller sees: ``v``, ``a`` (measured), ``gear``, ``engine_speed``; ``v_true``, ``a_true``."""

    __slots__ = ("v", "a", "gear", "engine_speed", "v_true", "a_true")

    def __init__(self, v, a, gear, engine_speed, v_true, a_true):
        self.v, self.a, self.gear, self.engine_speed = v, a, gear, engine_speed
        self.v_true, self.a_true = v_true, a_true


def _quantise(x: float, q: float) -> float:
    return x if q <= 0.0 else q * math.floor(x / q + 0.5)


class SensedPlant:
    """A plant seen through the sensor chain (module docstring); itself a :class:`~ulmlpv.vehicle.interface.TruthPlant`.

    Parameters
    ----------
    plant : TruthPlant
    speed_noise_std, accel_noise_std : float
        m/s, m/s^2 (white, per plant step).
    speed_quantum, accel_quantum : float
        m/s, m/s^2 (0 = none).
    delay_s : float
        Transport delay, s.
    seed : int
        Noise seed; ``reset`` restarts the noise stream.
    """

    _FORWARD = ("grade", "wind")

    def __init__(self, plant, speed_noise_std=0.0, accel_noise_std=0.0, speed_quantum=0.0, accel_quantum=0.0,
                 delay_s=0.0, seed: int = 0):
        object.__setattr__(self, "plant", plant)
        self.std = (float(speed_noise_std), float(accel_noise_std))
        self.q = (float(speed_quantum), float(accel_quantum))
        self.delay_s = float(delay_s)
        self.seed = int(seed)
        self._first = None
        self.reset_noise()

    def __getattr__(self, name):  # only plain data the simulator may read (v_max, mass, grade, wind)
        if name in ("v_max", "mass", "grade", "wind", "name"):
            return getattr(self.plant, name)
        raise AttributeError(name)

    def __setattr__(self, name, value):
        if name in self._FORWARD and hasattr(self.plant, name):
            setattr(self.plant, name, value)
        else:
            object.__setattr__(self, name, value)

    def reset_noise(self) -> None:
        """Restart the noise stream from ``seed`` and empty the delay line."""
        self._rng = np.random.default_rng(self.seed)
        self._z = np.empty((0, 2))
        self._iz = 0
        self._buf = None

    def _noise(self) -> np.ndarray:
        if self._iz >= len(self._z):
            self._z = self._rng.standard_normal((4096, 2))
            self._iz = 0
        z = self._z[self._iz]
        self._iz += 1
        return z

    def _sense(self, m, dt: float | None):
        v, a = float(m.v), float(m.a)
        if self._buf is None:  # the delay line starts full of the first measurement
            n = int(round(self.delay_s / dt)) if dt else 0
            self._buf = collections.deque([(v, a)] * (n + 1), maxlen=n + 1)
        self._buf.append((v, a))
        vd, ad = self._buf[0]
        z = self._noise()
        return SensedMeasurement(
            _quantise(vd + self.std[0] * z[0], self.q[0]), _quantise(ad + self.std[1] * z[1], self.q[1]),
            m.gear, m.engine_speed, float(getattr(m, "v_true", v)), float(getattr(m, "a_true", a)))

    def reset(self, v0: float = 0.0):
        """Reset the wrapped plant at speed ``v0`` (m/s) and the sensor chain; returns its first measurement, exact.

        Parameters
        ----------
        v0 : float
            Start speed, m/s.
        """
        self.reset_noise()
        m = self.plant.reset(v0)
        self._first = m
        return None if m is None else SensedMeasurement(m.v, m.a, m.gear, m.engine_speed,
                                                        float(getattr(m, "v_true", m.v)),
                                                        float(getattr(m, "a_true", m.a)))

    def step(self, u: float, dt: float):
        """Step the wrapped plant and return what the sensors report: delayed, noisy, quantised v and a.

        Parameters
        ----------
        u : float
            Signed pedal, %.
        dt : float
            Plant step, s.
        """
        m = self.plant.step(u, dt)
        if self._buf is None and self._first is not None:
            self._sense(self._first, dt)  # the delay line starts at the reset measurement
        return self._sense(m, dt)
