"""A small pure-Python vehicle that is not the built-in kernel: the suite's second plant.

Traits (those of a typical third-party plant): a fast force actuator (first-order
lag ``T_ACT`` = 20 ms), a 6-speed automatic whose every shift interrupts the drive force
for ``SHIFT_S`` = 0.15 s, and a brake gain about 5x the throttle gain in top gear.

    m dv/dt = F - 0.5 rho c_d A v|v| - crr m g cos(theta) - m g sin(theta)
    T_ACT dF/dt = F_cmd(u, v, gear) - F

F_cmd = u/100 * T_eng(w_e) * i_g i_f / r - c_eb w_e i_g i_f / r (throttle, engine braking)
or -u_b/100 * F_BRAKE_MAX (brake); zero drive force while a shift is in progress. Upshift
above the throttle-dependent engine speed ``200 + 2.5 u`` rad/s, downshift below 45 % of
it, at least ``MIN_IN_GEAR_S`` in a gear. Explicit Euler at the step the simulator gives.

It accepts ``payload_kg`` and ``grade_pct`` (constructor keywords) but not wind or mu,
so a scenario with wind is refused for it. It returns exact signals (the sensor chain
of the scenario is applied around it) and declares ``mass`` but not ``cd_area``, so the
identification fits the drag from its coast-down row.
"""

from __future__ import annotations

import math

G = 9.81
RATIOS = (3.6, 2.2, 1.5, 1.12, 0.88, 0.72)
FINAL = 3.7
R_WHEEL = 0.31
T_ACT = 0.02  # s, force actuator lag
SHIFT_S = 0.15  # s, torque interruption per shift
MIN_IN_GEAR_S = 0.6
F_BRAKE_MAX = 12000.0  # N at 100 % brake
W_IDLE, W_MAX = 80.0, 620.0  # rad/s
C_ENGINE_BRAKE = 0.12  # N m per rad/s


class Measurement:
    __slots__ = ("v", "a", "gear", "engine_speed", "v_true")

    def __init__(self, v, a, gear, engine_speed):
        self.v, self.a, self.gear, self.engine_speed, self.v_true = v, a, gear, engine_speed, v


def engine_torque(w):
    """Full-load torque (N m) at engine speed w (rad/s): 240 N m plateau, power-limited above."""
    w = min(max(w, W_IDLE), W_MAX)
    return 240.0 if w < 420.0 else 240.0 * 420.0 / w


class ShiftCar:
    """Pedal-driven longitudinal car, signed pedal u in [-100, 100] %."""

    v_max = 55.0
    cd_rho_area = 0.5 * 1.2 * 0.30 * 2.2  # N s^2/m^2, not declared to ulmlpv

    def __init__(self, payload_kg: float = 0.0, grade_pct: float = 0.0):
        self._m = 1350.0 + float(payload_kg)
        self.grade = float(grade_pct) / 100.0
        self.reset(0.0)

    @property
    def mass(self) -> float:
        """kg, payload included."""
        return self._m

    def _gear_for(self, v, u):
        w_up = 200.0 + 2.5 * max(u, 0.0)
        for g, r in enumerate(RATIOS):
            if v / R_WHEEL * r * FINAL < w_up:
                return g + 1
        return len(RATIOS)

    def reset(self, v0: float = 0.0):
        self.v = float(v0)
        self.gear = self._gear_for(self.v, 20.0)
        self.F = self._drive_force(0.0)
        self.t_shift = -1.0  # end of the shift in progress
        self.t_gear = 0.0
        self.t = 0.0
        self.a = 0.0
        return self._measure()

    def _w_engine(self):
        return max(W_IDLE, self.v / R_WHEEL * RATIOS[self.gear - 1] * FINAL)

    def _drive_force(self, u):
        if u < 0.0:
            return u / 100.0 * F_BRAKE_MAX if self.v > 0.05 else 0.0
        k = RATIOS[self.gear - 1] * FINAL / R_WHEEL
        w = self._w_engine()
        return k * (u / 100.0 * engine_torque(w) - C_ENGINE_BRAKE * w * (1.0 - u / 100.0))

    def _shift_logic(self, u):
        if self.t < self.t_shift or self.t - self.t_gear < MIN_IN_GEAR_S:
            return
        w = self._w_engine()
        w_up = 200.0 + 2.5 * max(u, 0.0)
        if w > w_up and self.gear < len(RATIOS):
            self.gear += 1
        elif w < 0.45 * w_up and self.gear > 1:
            self.gear -= 1
        else:
            return
        self.t_gear = self.t
        self.t_shift = self.t + SHIFT_S

    def step(self, u: float, dt: float):
        u = min(max(float(u), -100.0), 100.0)
        self._shift_logic(u)
        f_cmd = self._drive_force(u)
        if self.t < self.t_shift and u >= 0.0:
            f_cmd = 0.0  # torque interruption
        self.F += dt / T_ACT * (f_cmd - self.F)
        c = math.cos(math.atan(self.grade))
        s = math.sin(math.atan(self.grade))
        resist = self.cd_rho_area * self.v * abs(self.v) + (0.012 * self._m * G * c if self.v > 0.01 else 0.0)
        a = (self.F - resist) / self._m - G * s
        if self.v <= 0.0 and a < 0.0:
            a = 0.0
        self.v = max(self.v + dt * a, 0.0)
        self.a = a + G * s  # an accelerometer's specific force
        self.t += dt
        return self._measure()

    def _measure(self):
        return Measurement(self.v, self.a, self.gear, self._w_engine())


class ShiftCarNoMass(ShiftCar):
    """The same car without a declared mass (the identification must say what it lacks)."""

    mass = None


class SensedShiftCar(ShiftCar):
    """:class:`ShiftCar` whose measurements already carry its sensors (a plant with its own sensor models)."""

    models_sensors = True
