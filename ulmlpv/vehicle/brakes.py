"""Brake hydraulics and friction brakes.

Chain: pedal u_b (%) -> transport dead time -> nonlinear pedal-to-pressure map
(booster characteristic, progressive) -> first-order lag (line and caliper fill) ->
pressure fraction p in [0, 1] -> axle torques T_max * p * (split, 1 - split).

The wheel-side friction torque is T tanh(w / w_eps): a Coulomb friction smoothed over
w_eps so the linearly implicit wheel update stays monotone near standstill; the plant
then latches standstill (see kernel). An idealised ABS limits each axle's brake torque
to ``abs_margin * mu * F_z * r`` (just below the tyre's peak force), which is how a
modern car reaches ~1 g on dry asphalt without locking wheels.
"""

from __future__ import annotations

from ulmlpv.jit import njit
from ulmlpv.vehicle.numerics import interp1, smooth_coulomb


@njit(cache=True)
def pedal_to_pressure(u_b, ped_tab, p_tab, n):
    """Normalised brake pressure request (0..1) for brake pedal u_b (%).

    Parameters
    ----------
    u_b : float
        Brake pedal, % (0..100).
    ped_tab, p_tab : ndarray
        Pedal breakpoints (%) and pressure fractions (0..1) of the pedal map; the first ``n`` entries are read.
    n : int
        Number of breakpoints in the map.
    """
    p, _ = interp1(ped_tab, p_tab, n, u_b)
    return p


@njit(cache=True)
def axle_torques(p_frac, t_max, front_share):
    """Front and rear brake torques (N·m) for pressure fraction p_frac.

    Parameters
    ----------
    p_frac : float
        Brake pressure as a fraction of the maximum (0..1).
    t_max : float
        Total brake torque at full pressure, N·m.
    front_share : float
        Share of the torque on the front axle (0..1).
    """
    t = p_frac * t_max
    return t * front_share, t * (1.0 - front_share)


@njit(cache=True)
def abs_limit(t_brake, mu, fz, radius, margin):
    """Idealised ABS: cap the axle brake torque below the tyre's peak force capacity.

    Parameters
    ----------
    t_brake : float
        Requested axle brake torque, N·m.
    mu : float
        Road-tyre peak friction coefficient.
    fz : float
        Axle normal load, N.
    radius : float
        Tyre rolling radius, m.
    margin : float
        Fraction of the peak capacity mu fz r the ABS allows (< 1).
    """
    cap = margin * mu * fz * radius
    return t_brake if t_brake < cap else cap


@njit(cache=True)
def friction_torque(t_brake, w, w_eps):
    """Brake torque opposing wheel speed w and its slope d/dw (N·m, N·m·s).

    Parameters
    ----------
    t_brake : float
        Available brake torque, N·m.
    w : float
        Wheel speed, rad/s.
    w_eps : float
        Speed over which the friction rises smoothly through standstill, rad/s.
    """
    return smooth_coulomb(t_brake, w, w_eps)
