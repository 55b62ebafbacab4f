"""Engine torque: full-load curve times a pedal map, friction, idle governor, limiters.

Model (all torques in N·m at the crankshaft, speeds in rad/s)::

    T_brake = T_ind - T_fric(w)
    T_ind   = max(f_lim * T_ped, T_idle)              (fuel cut when f_lim -> 0)
    T_ped   = lag_tau( pedal_map(u, rpm) * (T_full(w) + T_fric(w)) )
    T_idle  = clip(T_fric(w_idle) + K_idle (w_idle - w), 0, T_idle_max)

so that at 100 % pedal the brake torque is exactly the published full-load curve and at
0 % pedal (above idle) the engine motors with -T_fric (closed-throttle friction and pumping).
``T_ped`` passes through a first-order lag (manifold filling, turbo spool); the idle path
acts through ignition timing and is taken as instantaneous.
"""

from __future__ import annotations

from numba import njit

from ulmlpv.vehicle.numerics import clip, interp1, interp2

RPM_PER_RADS = 60.0 / (2.0 * 3.141592653589793)


@njit(cache=True)
def friction_torque(w, c0, c1, c2):
    """Closed-throttle motoring torque T_fric(w) = c0 + c1 w + c2 w^2 (N·m) and its slope."""
    wa = abs(w)
    return c0 + c1 * wa + c2 * wa * wa, c1 + 2.0 * c2 * wa


@njit(cache=True)
def full_load_torque(w, w_tab, t_tab, n):
    """Full-load (WOT) brake torque at engine speed w (rad/s), clamped table lookup."""
    t, _ = interp1(w_tab, t_tab, n, w)
    return t


@njit(cache=True)
def pedal_fraction(u_t, w, ped_tab, n_ped, rpm_tab, n_rpm, frac_tab):
    """Pedal map: fraction of (T_full + T_fric) requested at throttle u_t (%) and speed w."""
    return clip(interp2(ped_tab, n_ped, rpm_tab, n_rpm, frac_tab, u_t, w * RPM_PER_RADS), 0.0, 1.0)


@njit(cache=True)
def idle_governor(w, w_idle, k_idle, t_max, t_fric_idle):
    """Idle speed governor (proportional with friction feed-forward).

    Returns
    -------
    T, dT_dw : float
        Indicated torque request (N·m) and its slope in w (0 when clipped).
    """
    t = t_fric_idle + k_idle * (w_idle - w)
    if t <= 0.0:
        return 0.0, 0.0
    if t >= t_max:
        return t_max, 0.0
    return t, -k_idle


@njit(cache=True)
def limiter_factor(x, x_limit, band):
    """Fuel-cut factor: 1 below x_limit - band, 0 at x_limit, linear in between."""
    if band <= 0.0:
        return 1.0 if x < x_limit else 0.0
    return clip((x_limit - x) / band, 0.0, 1.0)
