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

from numba import njit

from ulmlpv.vehicle.numerics import interp1, smooth_coulomb


@njit(cache=True)
def pedal_to_pressure(u_b, ped_tab, p_tab, n):
    """Normalised brake pressure request (0..1) for brake pedal u_b (%)."""
    p, _ = interp1(ped_tab, p_tab, n, u_b)
    return p


@njit(cache=True)
def axle_torques(p_frac, t_max, front_share):
    """Front and rear brake torques (N·m) for pressure fraction p_frac."""
    t = p_frac * t_max
    return t * front_share, t * (1.0 - front_share)


@njit(cache=True)
def abs_limit(t_brake, mu, fz, radius, margin):
    """Idealised ABS: cap the axle brake torque below the tyre's peak force capacity."""
    cap = margin * mu * fz * radius
    return t_brake if t_brake < cap else cap


@njit(cache=True)
def friction_torque(t_brake, w, w_eps):
    """Brake torque opposing wheel speed w and its slope d/dw (N·m, N·m·s)."""
    return smooth_coulomb(t_brake, w, w_eps)
