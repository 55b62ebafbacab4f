"""The built-in truth plant: a thin Python wrapper over the compiled kernel.

>>> veh = Vehicle.from_preset("sedan", payload_kg=200)
>>> m = veh.reset(v0=20.0)
>>> m = veh.step(15.0, 1e-3)       # 15 % throttle for 1 ms
>>> round(m.v, 2), m.gear, round(m.engine_speed, 1)      # m/s (measured), gear, rad/s
(20.01, 6, 177.3)

Measured signals (see :mod:`ulmlpv.vehicle.sensors`): ``v`` is wheel-speed based, ``a``
is the accelerometer's specific force a_x + g sin(grade); both are delayed by the sensor
delay, carry white noise from this object's seeded generator and are quantised.
The simulator's compiled path uses :meth:`kernel_data` and its own pre-generated noise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ulmlpv.errors import ConfigError
from ulmlpv.vehicle import kernel as K
from ulmlpv.vehicle.presets import WRAPPER_KEYS, load_preset, validate
from ulmlpv.vehicle.sensors import measure


@dataclass(frozen=True)
class VehicleMeasurement:
    """Signals after one step. CAN signals: v, a, gear, engine_speed; the rest is truth."""

    t: float
    v: float               # measured speed, m/s
    a: float               # measured specific force (includes g sin(grade)), m/s^2
    gear: int
    engine_speed: float    # rad/s
    v_true: float          # m/s
    a_true: float          # dv/dt, m/s^2
    throttle: float        # %
    brake: float           # %
    brake_pressure: float  # fraction of maximum
    tyre_force: float      # N, sum over axles
    engine_torque: float   # N·m
    shift_in_progress: float = 0.0  # 1 while the gearbox shifts (TCU CAN flag)


class Vehicle:
    """Nonlinear longitudinal vehicle (the truth plant), implementing :class:`~ulmlpv.vehicle.interface.TruthPlant`.

    Parameters
    ----------
    cfg : dict
        Validated preset dict (:func:`~.presets.load_preset`).
    name : str
    mu : float
        Road friction scale (1 = dry asphalt).
    grade_pct : float
        Road grade in percent (+ uphill); may be changed through :attr:`grade`.
    wind_mps : float
        Head wind (+ against the car), m/s; attribute :attr:`wind`.
    gear_lock : int
        0 = automatic, k = hold gear k.
    seed : int
        Seed of the sensor-noise generator of :meth:`step`.
    """

    def __init__(self, cfg: dict, name: str = "custom", *, mu: float = 1.0, grade_pct: float = 0.0,
                 wind_mps: float = 0.0, gear_lock: int = 0, seed: int = 0):
        validate(cfg, where=f"vehicle {name!r}")
        if not 0.05 <= float(mu) <= 2.0:
            raise ConfigError(f"vehicle {name!r}: mu = {mu} outside [0.05, 2]")
        ng = len(cfg["gearbox"]["ratios"])
        if int(gear_lock) != gear_lock or not 0 <= int(gear_lock) <= ng:
            raise ConfigError(f"vehicle {name!r}: gear_lock must be 0 (automatic) or a gear 1..{ng}")
        self.name = name
        self.cfg = cfg
        self.p = K.pack_plant_params(cfg, mu_scale=float(mu), gear_lock=int(gear_lock))
        self.x = np.zeros(K.NX)
        self.grade = float(grade_pct) / 100.0
        self.wind = float(wind_mps)
        self._rng = np.random.default_rng(seed)
        self._seed = seed
        self._out = np.zeros(K.N_OUT)
        self.reset(0.0)

    @classmethod
    def from_preset(cls, name: str, **overrides) -> Vehicle:
        """Build preset ``name`` with overrides (see :mod:`~.presets` for the keys)."""
        cfg = load_preset(name, **overrides)
        kw = {k: overrides[k] for k in WRAPPER_KEYS if k in overrides}
        return cls(cfg, name=name, **kw)

    # ------------------------------------------------------------------ properties
    @property
    def mass(self) -> float:
        """Total mass incl. payload, kg."""
        return float(self.p[K.P_MASS])

    @property
    def v_max(self) -> float:
        """Published top speed, m/s (the simulator's divergence limit is 1.5 v_max)."""
        return float(self.p[K.P_V_MAX])

    @property
    def n_gears(self) -> int:
        return int(self.p[K.P_NG])

    def lock_gear(self, gear: int | None) -> None:
        """Hold ``gear`` (1..n_gears), or None for automatic shifting."""
        g = 0 if gear is None else int(gear)
        if not 0 <= g <= self.n_gears:
            raise ConfigError(f"gear {gear} outside 1..{self.n_gears}")
        self.p[K.P_GEAR_LOCK] = g

    # ------------------------------------------------------------------ plant interface
    def reset(self, v0: float = 0.0) -> VehicleMeasurement:
        """Start at speed v0 (m/s) in the gear the schedule picks for a light cruise."""
        if not (math.isfinite(v0) and 0.0 <= v0 <= 1.2 * self.v_max):
            raise ConfigError(f"reset speed v0 = {v0} m/s outside [0, {1.2 * self.v_max:.1f}]")
        K.plant_reset(self.x, self.p, float(v0), self.grade)
        self._rng = np.random.default_rng(self._seed)
        return self._measurement()

    def step(self, u: float, dt: float) -> VehicleMeasurement:
        """Advance by dt seconds under pedal u (%, clipped to [-100, 100])."""
        if not dt > 0.0:
            raise ConfigError(f"step dt must be positive, got {dt}")
        for delay, what in ((self.p[K.P_BRK_DEAD], "brake dead time"), (self.p[K.P_S_DELAY], "sensor delay")):
            if delay / dt > K.NBUF - 1:
                raise ConfigError(f"{what} {delay} s needs more than {K.NBUF - 1} steps of {dt} s")
        if not math.isfinite(u):
            raise ConfigError(f"pedal must be finite, got {u}")
        K.plant_step(self.x, self.p, float(u), float(dt), self.grade, self.wind)
        return self._measurement()

    def _measurement(self) -> VehicleMeasurement:
        o = self._out
        K.plant_outputs(self.x, self.p, o)
        z = self._rng.standard_normal(2)
        return VehicleMeasurement(
            t=float(o[K.O_T]),
            v=float(measure(o[K.O_VM], self.p[K.P_SV_STD], z[0], self.p[K.P_SV_Q])),
            a=float(measure(o[K.O_AM], self.p[K.P_SA_STD], z[1], self.p[K.P_SA_Q])),
            gear=int(o[K.O_GEAR]),
            engine_speed=float(o[K.O_WE]),
            v_true=float(o[K.O_V]),
            a_true=float(o[K.O_A]),
            throttle=float(o[K.O_THROTTLE]),
            brake=float(o[K.O_BRAKE]),
            brake_pressure=float(o[K.O_PB]),
            tyre_force=float(o[K.O_FX]),
            engine_torque=float(o[K.O_TENG]),
            shift_in_progress=float(o[K.O_SHIFT]),
        )

    # ------------------------------------------------------------------ for the simulator
    def kernel_data(self) -> tuple[np.ndarray, np.ndarray]:
        """(state, parameters) arrays for the compiled kernel; the state is a copy."""
        return self.x.copy(), self.p.copy()
