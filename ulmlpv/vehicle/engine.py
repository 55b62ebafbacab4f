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

from ulmlpv.jit import njit
from ulmlpv.vehicle.numerics import clip, interp1, interp2
from ulmlpv.vehicle.units import RPM_PER_RADS


@njit(cache=True)
def friction_torque(w, c0, c1, c2):
    """Closed-throttle motoring torque T_fric(w) = c0 + c1 w + c2 w^2 (N·m) and its slope.

    Parameters
    ----------
    w : float
        Engine speed, rad/s.
    c0, c1, c2 : float
        Coefficients, N·m, N·m per rad/s, N·m per (rad/s)^2.
    """
    wa = abs(w)
    return c0 + c1 * wa + c2 * wa * wa, c1 + 2.0 * c2 * wa


@njit(cache=True)
def full_load_torque(w, w_tab, t_tab, n):
    """Full-load (WOT) brake torque at engine speed w (rad/s), clamped table lookup.

    Parameters
    ----------
    w : float
        Engine speed, rad/s.
    w_tab, t_tab : ndarray
        Full-load curve: speeds (rad/s) and brake torques (N·m); the first ``n`` entries are read.
    n : int
        Number of points of the curve.
    """
    t, _ = interp1(w_tab, t_tab, n, w)
    return t


@njit(cache=True)
def pedal_fraction(u_t, w, ped_tab, n_ped, rpm_tab, n_rpm, frac_tab):
    """Pedal map: fraction of (T_full + T_fric) requested at throttle u_t (%) and speed w.

    Parameters
    ----------
    u_t : float
        Throttle pedal, %.
    w : float
        Engine speed, rad/s.
    ped_tab : ndarray
        Pedal breakpoints of the map, % (first ``n_ped`` entries).
    n_ped : int
        Number of pedal breakpoints.
    rpm_tab : ndarray
        Engine-speed breakpoints of the map, rpm (first ``n_rpm`` entries).
    n_rpm : int
        Number of engine-speed breakpoints.
    frac_tab : ndarray
        Requested fractions (0..1), row-major (pedal, speed).
    """
    return clip(interp2(ped_tab, n_ped, rpm_tab, n_rpm, frac_tab, u_t, w * RPM_PER_RADS), 0.0, 1.0)


@njit(cache=True)
def idle_governor(w, w_idle, k_idle, t_max, t_fric_idle):
    """Idle speed governor (proportional with friction feed-forward).

    Parameters
    ----------
    w : float
        Engine speed, rad/s.
    w_idle : float
        Idle speed set point, rad/s.
    k_idle : float
        Proportional gain, N·m per rad/s.
    t_max : float
        Largest torque the governor may request, N·m.
    t_fric_idle : float
        Friction torque at idle speed (the feed-forward), N·m.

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
    """Fuel-cut factor: 1 below x_limit - band, 0 at x_limit, linear in between.

    Parameters
    ----------
    x : float
        Limited signal (engine speed in rad/s, or vehicle speed in m/s).
    x_limit : float
        Value at which the fuel is cut completely (same unit as ``x``).
    band : float
        Width of the linear fade below ``x_limit`` (same unit; <= 0: a hard cut).
    """
    if band <= 0.0:
        return 1.0 if x < x_limit else 0.0
    return clip((x_limit - x) / band, 0.0, 1.0)
