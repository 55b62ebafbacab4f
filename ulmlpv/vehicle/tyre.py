"""Longitudinal tyre force (Pacejka magic formula) and axle normal loads.

Slip ratio with a low-speed floor::

    kappa = (w r - v) / max(|v|, v_low)

The floor keeps kappa finite at standstill; with the linearly implicit update the tyre
then behaves as a stiff damper around zero relative speed instead of chattering.

Force (pure longitudinal slip)::

    Fx = mu Fz sin(C atan(B kappa - E (B kappa - atan(B kappa))))
"""

from __future__ import annotations

import math

from ulmlpv.jit import njit


@njit(cache=True)
def slip_ratio(w, radius, v, v_low):
    """Slip ratio and its partial derivatives (kappa, dk/dw, dk/dv).

    Parameters
    ----------
    w : float
        Wheel speed, rad/s.
    radius : float
        Tyre rolling radius, m.
    v : float
        Vehicle speed, m/s.
    v_low : float
        Speed below which the slip is taken relative to v_low (no division by zero), m/s.
    """
    av = abs(v)
    if av > v_low:
        d = av
        dk_dv = -w * radius / (v * av)
    else:
        d = v_low
        dk_dv = -1.0 / v_low
    return (w * radius - v) / d, radius / d, dk_dv


@njit(cache=True)
def magic_formula(kappa, fz, mu, b, c, e):
    """Longitudinal force Fx (N) and dFx/dkappa for normal load fz (N).

    Fx = mu fz sin(c atan(b kappa - e (b kappa - atan(b kappa)))) (Pacejka).

    Parameters
    ----------
    kappa : float
        Slip ratio (-).
    fz : float
        Normal load, N.
    mu : float
        Peak friction coefficient.
    b, c, e : float
        Stiffness, shape and curvature factors of the magic formula.
    """
    if fz <= 0.0:
        return 0.0, 0.0
    bk = b * kappa
    at = math.atan(bk)
    phi = bk - e * (bk - at)
    dphi = b - e * (b - b / (1.0 + bk * bk))
    ang = c * math.atan(phi)
    d = mu * fz
    return d * math.sin(ang), d * math.cos(ang) * c / (1.0 + phi * phi) * dphi


@njit(cache=True)
def normal_loads(mass, g, cos_th, specific_force, front_static, h_cg, wheelbase):
    """Front and rear axle loads (N) with longitudinal load transfer.

    ``specific_force`` is a_x + g sin(grade): what an accelerometer reads, and what
    shifts load to the front axle when braking or going downhill.

    Parameters
    ----------
    mass : float
        Vehicle mass, kg.
    g : float
        Gravity, m/s^2.
    cos_th : float
        Cosine of the road angle.
    specific_force : float
        a_x + g sin(grade), m/s^2.
    front_static : float
        Static share of the weight on the front axle (0..1).
    h_cg : float
        Height of the centre of gravity, m.
    wheelbase : float
        Wheelbase, m.
    """
    dz = mass * specific_force * h_cg / wheelbase
    w = mass * g * cos_th
    fzf = w * front_static - dz
    fzr = w * (1.0 - front_static) + dz
    if fzf < 0.0:
        fzf = 0.0
    if fzr < 0.0:
        fzr = 0.0
    return fzf, fzr
