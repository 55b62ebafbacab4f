"""Drivability events of a closed-loop log: what a car engineer checks besides the tracking error.

All functions take logged columns at the controller rate (shapes (n,)), times in s, pedal in %.

* :func:`upshift_times`         t where the gear signal increases;
* :func:`brake_near_upshifts`   brake commanded while the reference accelerates, within +-window of
                                an upshift (the ULM "cancelling" the torque interruption);
* :func:`pedal_turning_points`  turning points of the pedal with a swing of at least ``min_swing``
                                (a hysteresis peak detector: sensor dither below the swing is ignored);
* :func:`fastest_reversal_hz`   1 / (2 * shortest half-period between turning points) in a window;
                                a launch "surge" is a reversal faster than 1 Hz in the first 5 s;
* :func:`gear_changes_per_minute` after a settling time.
"""

from __future__ import annotations

import numpy as np


def upshift_times(t, gear) -> np.ndarray:
    """Times (s) of the samples at which the gear number increases.

    Parameters
    ----------
    t : array_like
        Sample times, s.
    gear : array_like
        Gear per sample.
    """
    return _gear_steps(t, gear, 1.0)


def downshift_times(t, gear) -> np.ndarray:
    """Times (s) of the samples at which the gear number decreases.

    Parameters
    ----------
    t : array_like
        Sample times, s.
    gear : array_like
        Gear per sample.
    """
    return _gear_steps(t, gear, -1.0)


def _gear_steps(t, gear, sign: float) -> np.ndarray:
    """Times of the samples at which sign * gear increases."""
    t = np.asarray(t, float)
    g = sign * np.asarray(gear, float)
    return t[np.nonzero(np.diff(g) > 0.5)[0] + 1]


def brake_near_upshifts(t, gear, brake, a_ref, window: float = 1.0, a_min: float = 0.05,
                        threshold: float = 5.0) -> dict:
    """Brake (%) commanded within +-``window`` s of each upshift while a_ref > ``a_min`` (m/s^2).

    Parameters
    ----------
    t : array_like
        Sample times, s.
    gear : array_like
        Gear per sample.
    brake : array_like
        Brake pedal per sample, %.
    a_ref : array_like
        Reference acceleration per sample, m/s^2.
    window : float
        Half-width of the window around each upshift, s.
    a_min : float
        Only samples with a_ref above this count (accelerating), m/s^2.
    threshold : float
        Brake above this is an event, %.

    Returns
    -------
    dict
        ``upshifts`` (count), ``events`` (upshifts with brake > ``threshold`` % in that set),
        ``max_brake`` (largest such brake, %; 0 when none), ``samples`` (samples above threshold).
    """
    t = np.asarray(t, float)
    brake = np.asarray(brake, float)
    acc = np.asarray(a_ref, float) > a_min
    ups = upshift_times(t, gear)
    events, worst, samples = 0, 0.0, 0
    for ts in ups:
        sel = (np.abs(t - ts) <= window) & acc & np.isfinite(brake)
        if not sel.any():
            continue
        b = brake[sel]
        worst = max(worst, float(b.max()))
        over = int(np.sum(b > threshold))
        samples += over
        events += over > 0
    return {"upshifts": int(len(ups)), "events": int(events), "max_brake": worst, "samples": samples}


def pedal_turning_points(t, u, min_swing: float = 5.0) -> tuple[np.ndarray, np.ndarray]:
    """Reversals (t, u) of the pedal: extrema followed by a move back of at least ``min_swing`` %.

    A hysteresis peak detector: the first move of ``min_swing`` sets the direction; the running
    extremum is a reversal once the pedal has come back ``min_swing`` from it. The start of the
    log is not a reversal.
    """
    t = np.asarray(t, float)
    u = np.asarray(u, float)
    ok = np.isfinite(u)
    t, u = t[ok], u[ok]
    tp_t, tp_u = [], []
    direction, hi, lo, ext = 0, 0, 0, 0
    for i in range(1, u.size):
        if direction == 0:
            hi = i if u[i] > u[hi] else hi
            lo = i if u[i] < u[lo] else lo
            if u[hi] - u[lo] >= min_swing:
                direction, ext = (1, hi) if hi > lo else (-1, lo)
        elif direction == 1:
            if u[i] > u[ext]:
                ext = i
            elif u[ext] - u[i] >= min_swing:
                tp_t.append(t[ext])
                tp_u.append(u[ext])
                direction, ext = -1, i
        else:
            if u[i] < u[ext]:
                ext = i
            elif u[i] - u[ext] >= min_swing:
                tp_t.append(t[ext])
                tp_u.append(u[ext])
                direction, ext = 1, i
    return np.array(tp_t), np.array(tp_u)


def moving_average(u, n: int) -> np.ndarray:
    """Centred moving average over n samples (edges averaged over what exists).

    Parameters
    ----------
    u : array_like
        Signal.
    n : int
        Window length in samples (<= 1: a copy).
    """
    u = np.asarray(u, float)
    if n <= 1 or u.size == 0:
        return u.copy()
    k = np.ones(n)
    return np.convolve(u, k, "same") / np.convolve(np.ones(u.size), k, "same")


def fastest_reversal_hz(t, u, t0: float = 0.0, span: float = 5.0, min_swing: float = 5.0,
                        smooth_s: float = 0.1) -> float:
    """Fastest pedal reversal in [t0, t0 + span] s: 1 / (2 min half-period), Hz (0 if < 2 reversals).

    The pedal is first averaged over ``smooth_s`` (sensor dither is not a reversal); two
    successive reversals (a peak and a trough at least ``min_swing`` % apart) are half a period
    apart. A pedal that goes 5 -> 50 -> 5 % at 1.6 Hz gives about 1.6.

    Parameters
    ----------
    t : array_like
        Sample times, s.
    u : array_like
        Signed pedal per sample, %.
    t0, span : float
        Start and length of the window looked at, s.
    min_swing : float
        Smallest move back that makes a reversal, %.
    smooth_s : float
        Averaging width, s.
    """
    t = np.asarray(t, float)
    sel = (t >= t0) & (t <= t0 + span)
    if sel.sum() < 2:
        return 0.0
    dt = float(np.median(np.diff(t[sel])))
    us = moving_average(np.asarray(u, float)[sel], max(int(round(smooth_s / dt)), 1))
    tp, _ = pedal_turning_points(t[sel], us, min_swing)
    if tp.size < 2:
        return 0.0
    return float(1.0 / (2.0 * np.min(np.diff(tp))))


def gear_changes_per_minute(t, gear, t_settle: float = 0.0) -> float:
    """Gear changes per minute after ``t_settle`` s.

    Parameters
    ----------
    t : array_like
        Sample times, s.
    gear : array_like
        Gear per sample.
    t_settle : float
        Changes before this time are not counted, s.
    """
    t = np.asarray(t, float)
    g = np.asarray(gear, float)
    sel = t >= t_settle
    if sel.sum() < 2:
        return 0.0
    n = int(np.sum(np.abs(np.diff(g[sel])) > 0.5))
    minutes = (t[sel][-1] - t[sel][0]) / 60.0
    return n / minutes if minutes > 0 else 0.0
