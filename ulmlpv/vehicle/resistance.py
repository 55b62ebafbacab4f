"""Road load: aerodynamic drag with wind, rolling resistance, road grade.

Conventions: v is the vehicle speed over ground (m/s, forward positive); ``wind`` is the
head-wind speed (m/s, + against the car), so the airspeed is v + wind; ``grade`` is the
road slope rise/run (0.05 = 5 %, + uphill), theta = atan(grade).
"""

from __future__ import annotations

import math

from ulmlpv.jit import njit


@njit(cache=True)
def aero_force(v, wind, rho, cd, area):
    """Drag force (N, + opposing forward motion) and dF/dv.

    Parameters
    ----------
    v : float
        Vehicle speed, m/s.
    wind : float
        Head wind, m/s (+ against the car).
    rho : float
        Air density, kg/m^3.
    cd : float
        Drag coefficient (-).
    area : float
        Frontal area, m^2.
    """
    va = v + wind
    k = 0.5 * rho * cd * area
    return k * va * abs(va), 2.0 * k * abs(va)


@njit(cache=True)
def rolling_force(v, normal_force, crr0, crr2, v_eps):
    """Rolling resistance (N, + opposing motion), crr = crr0 + crr2 v^2, and dF/dv.

    Smoothed through standstill with tanh(v / v_eps): no resistance without motion.

    Parameters
    ----------
    v : float
        Vehicle speed, m/s.
    normal_force : float
        Total normal load m g cos(grade), N.
    crr0, crr2 : float
        Rolling coefficient (-) and its speed-squared term (s^2/m^2).
    v_eps : float
        Speed of the smooth sign, m/s.
    """
    crr = crr0 + crr2 * v * v
    th = math.tanh(v / v_eps)
    f = crr * normal_force * th
    df = 2.0 * crr2 * v * normal_force * th + crr * normal_force * (1.0 - th * th) / v_eps
    return f, df


@njit(cache=True)
def grade_force(mass, g, sin_th):
    """Gravity component along the road (N, + opposing forward motion uphill).

    Parameters
    ----------
    mass : float
        Vehicle mass, kg.
    g : float
        Gravity, m/s^2.
    sin_th : float
        Sine of the road angle (atan of the grade).
    """
    return mass * g * sin_th
