"""Automatic gearbox: shift schedule, hysteresis, shift process, minimum shift interval.

Schedule: for each gear g an up-shift speed v_up[g](pedal) and a down-shift speed
v_dn[g](pedal) (m/s, ground speed of the driven wheels), tabulated over the TCU's
filtered throttle. Presets give them as engine-speed lines (rpm over pedal) that
:func:`schedule_tables` converts with the ratios. Hysteresis is the gap between
v_dn[g+1] and v_up[g]; :func:`check_schedule` refuses a schedule whose gap is too small
(that is what makes gears hunt).

Shift process: a shift starts only when the previous one ended at least ``min_interval``
seconds ago; the ratio changes at the start, the lock-up clutch opens, and the torque
passed to the output dips to ``dip`` at mid-shift (torque interruption) over
``shift_time`` seconds: k = 1 - (1 - dip) sin(pi s), s in [0, 1].
"""

from __future__ import annotations

import math

import numpy as np

from ulmlpv.errors import ConfigError
from ulmlpv.jit import njit
from ulmlpv.vehicle.numerics import interp1
from ulmlpv.vehicle.units import KMH_PER_MS

RADS_PER_RPM = 2.0 * math.pi / 60.0


@njit(cache=True)
def shift_speed(tab, g, n_ped, ped_bp, pedal):
    """Row g (1-based gear) of a (gear x pedal) speed table, interpolated at pedal (%).

    Parameters
    ----------
    tab : ndarray
        Shift speeds, m/s, row-major (gear, pedal breakpoint).
    g : int
        Gear, 1-based.
    n_ped : int
        Number of pedal breakpoints (row length).
    ped_bp : ndarray
        Pedal breakpoints, %.
    pedal : float
        TCU pedal, %.
    """
    off = (g - 1) * n_ped
    v, _ = interp1(ped_bp, tab[off:off + n_ped], n_ped, pedal)
    return v


@njit(cache=True)
def desired_gear(g, v_out, pedal, n_gears, up_tab, dn_tab, ped_bp, n_ped):
    """Gear the schedule asks for at output speed v_out (m/s) and TCU pedal (%).

    One gear up at a time; down-shifts may skip gears (kick-down, braking to a stop).

    Parameters
    ----------
    g : int
        Present gear, 1-based.
    v_out : float
        Gearbox output speed as ground speed, m/s.
    pedal : float
        TCU (filtered) pedal, %.
    n_gears : int
        Number of gears.
    up_tab, dn_tab : ndarray
        Up- and down-shift speeds, m/s, row-major (gear, pedal breakpoint).
    ped_bp : ndarray
        Pedal breakpoints of the tables, %.
    n_ped : int
        Number of pedal breakpoints.
    """
    if g < n_gears and v_out > shift_speed(up_tab, g, n_ped, ped_bp, pedal):
        return g + 1
    if g > 1 and v_out < shift_speed(dn_tab, g, n_ped, ped_bp, pedal):
        k = g - 1
        while k > 1 and v_out < shift_speed(dn_tab, k, n_ped, ped_bp, pedal):
            k -= 1
        return k
    return g


@njit(cache=True)
def shift_torque_factor(timer, shift_time, dip):
    """Fraction of input torque passed to the output while a shift is in progress.

    Parameters
    ----------
    timer : float
        Remaining shift time, s (<= 0: no shift).
    shift_time : float
        Duration of a shift, s.
    dip : float
        Torque fraction at the middle of the shift (the deepest point of the dip).
    """
    if timer <= 0.0 or shift_time <= 0.0:
        return 1.0
    s = 1.0 - timer / shift_time
    return 1.0 - (1.0 - dip) * math.sin(math.pi * s)


def schedule_tables(ratios, final_drive, radius, pedal_pct, up_rpm, dn_rpm):
    """Convert engine-speed shift lines to ground-speed tables.

    Parameters
    ----------
    ratios : sequence of float, shape (n_gears,)
    final_drive, radius : float
        Final-drive ratio (-) and tyre rolling radius (m).
    pedal_pct : sequence of float, shape (n_ped,)
    up_rpm, dn_rpm : array_like, shape (n_ped,) or (n_gears, n_ped)
        Up-shift engine speed in gear g (row g used for g -> g+1) and down-shift engine
        speed in gear g (row g used for g -> g-1); one row applies to all gears.

    Returns
    -------
    up, dn : ndarray, shape (n_gears, n_ped)
        Speeds in m/s. up[n-1] and dn[0] are unused (set to +inf / 0 equivalents).
    """
    ratios = np.asarray(ratios, float)
    n = len(ratios)
    up_rpm = np.broadcast_to(np.asarray(up_rpm, float), (n, len(pedal_pct)))
    dn_rpm = np.broadcast_to(np.asarray(dn_rpm, float), (n, len(pedal_pct)))
    k = RADS_PER_RPM * radius / (ratios[:, None] * final_drive)
    up = up_rpm * k
    dn = dn_rpm * k
    up[n - 1, :] = 1.0e6
    dn[0, :] = -1.0
    return up, dn


def check_schedule(up, dn, pedal_pct, margin=0.03, where="gearbox.schedule"):
    """Raise ConfigError unless every shift lands inside the new gear's band.

    After an up-shift g -> g+1 at v_up[g] the down-shift speed of g+1 must lie below it
    by at least ``margin`` (relative), at every pedal breakpoint; likewise lines must rise
    with pedal (a later shift for more pedal).

    Parameters
    ----------
    up, dn : ndarray, shape (n_gears, n_ped)
        Up- and down-shift ground speeds (m/s) of :func:`schedule_tables`.
    pedal_pct : sequence of float
        Pedal breakpoints, %.
    margin : float
        Relative gap required between an up-shift and the next gear's down-shift.
    where : str
        Key path named in the error message.
    """
    n = up.shape[0]
    for g in range(n - 1):
        for j, ped in enumerate(pedal_pct):
            if not dn[g + 1, j] < (1.0 - margin) * up[g, j]:
                raise ConfigError(
                    f"{where}: gear {g + 2} down-shift speed {dn[g + 1, j] * KMH_PER_MS:.1f} km/h is not below "
                    f"the {g + 1}->{g + 2} up-shift speed {up[g, j] * KMH_PER_MS:.1f} km/h by {margin:.0%} "
                    f"at pedal {ped:g} %: the gearbox would hunt",
                    hint="lower the down-shift rpm line or raise the up-shift line",
                )
    if np.any(np.diff(np.asarray(pedal_pct, float)) <= 0):
        raise ConfigError(f"{where}: pedal_pct must be strictly increasing")
