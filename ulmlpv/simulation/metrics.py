"""Tracking metrics: MAE, RMS, max error, and the drive-cycle tolerance band.

Band (EPA-style): at time t the speed must lie within ``dv`` of the trace's speed at
some time in [t - dt, t + dt]. For the piecewise-linear trace that set of speeds is the
interval [min, max] over the window, so the test is
``min_window - dv <= v(t) <= max_window + dv``. Default dv = 2 mph = 0.894 m/s, dt = 1 s.
"""

from __future__ import annotations

import numpy as np

from ulmlpv.jit import njit


def mae(e) -> float:
    """Mean absolute value.

    Parameters
    ----------
    e : array_like
        Signal, e.g. the tracking error in m/s.
    """
    return float(np.mean(np.abs(np.asarray(e, float))))


def rms(e) -> float:
    """Root mean square.

    Parameters
    ----------
    e : array_like
        Signal, e.g. the tracking error in m/s.
    """
    e = np.asarray(e, float)
    return float(np.sqrt(np.mean(e * e)))


def max_abs(e) -> float:
    """Largest absolute value.

    Parameters
    ----------
    e : array_like
        Signal, e.g. the tracking error in m/s.
    """
    return float(np.max(np.abs(np.asarray(e, float))))


def band_limits(t, t_ref, v_ref, dt: float = 1.0):
    """Lowest and highest trace speed over [t - dt, t + dt] for each t (shape of t).

    Parameters
    ----------
    t : array_like
        Times at which the band is wanted, s.
    t_ref, v_ref : array_like
        The drive-cycle trace: times (s) and speeds (m/s).
    dt : float
        Half-width of the time window, s.
    """
    t = np.asarray(t, float)
    t_ref = np.asarray(t_ref, float)
    v_ref = np.asarray(v_ref, float)
    lo_end = np.interp(t - dt, t_ref, v_ref)
    hi_end = np.interp(t + dt, t_ref, v_ref)
    vmin = np.minimum(lo_end, hi_end)
    vmax = np.maximum(lo_end, hi_end)
    i0 = np.searchsorted(t_ref, t - dt, side="right")   # first sample inside the window
    i1 = np.searchsorted(t_ref, t + dt, side="left")    # one past the last inside
    _window_extrema(v_ref, i0, i1, vmin, vmax)
    return vmin, vmax


@njit(cache=True, nogil=True)
def _window_extrema(v_ref, i0, i1, vmin, vmax):
    """vmin[m], vmax[m] widened by v_ref[i0[m]:i1[m]], in place.

    Windows that slide forward (i0 and i1 non-decreasing, as for increasing t) take one pass
    with monotone queues of indices, O(len(t) + len(v_ref)); any other order scans each
    window (a +-1 s window over a 100 Hz trace was 2.3 ms a 120 s run that way).
    """
    n = i0.shape[0]
    sliding = True
    for m in range(1, n):
        if i0[m] < i0[m - 1] or i1[m] < i1[m - 1]:
            sliding = False
            break
    if not sliding:
        for m in range(n):
            for idx in range(i0[m], i1[m]):
                x = v_ref[idx]
                if x < vmin[m]:
                    vmin[m] = x
                if x > vmax[m]:
                    vmax[m] = x
        return
    qlo = np.empty(v_ref.shape[0], np.int64)  # indices of increasing values: the front is the window's min
    qhi = np.empty(v_ref.shape[0], np.int64)  # indices of decreasing values: the front is its max
    lo_a = lo_b = hi_a = hi_b = 0             # queue fronts and ends
    nxt = 0                                   # next trace index to enter a window
    for m in range(n):
        while nxt < i1[m]:
            x = v_ref[nxt]
            if x != x:  # NaN never widens a window (as in the scan)
                nxt += 1
                continue
            while lo_b > lo_a and v_ref[qlo[lo_b - 1]] >= x:
                lo_b -= 1
            qlo[lo_b] = nxt
            lo_b += 1
            while hi_b > hi_a and v_ref[qhi[hi_b - 1]] <= x:
                hi_b -= 1
            qhi[hi_b] = nxt
            hi_b += 1
            nxt += 1
        while lo_b > lo_a and qlo[lo_a] < i0[m]:
            lo_a += 1
        while hi_b > hi_a and qhi[hi_a] < i0[m]:
            hi_a += 1
        if lo_b > lo_a and i1[m] > i0[m]:
            if v_ref[qlo[lo_a]] < vmin[m]:
                vmin[m] = v_ref[qlo[lo_a]]
            if v_ref[qhi[hi_a]] > vmax[m]:
                vmax[m] = v_ref[qhi[hi_a]]


def time_outside_band(t, v, t_ref, v_ref, dv: float = 0.894, dt: float = 1.0) -> float:
    """Fraction of the samples (t, v) outside the +-dv / +-dt band of the trace (t_ref, v_ref)."""
    v = np.asarray(v, float)
    vmin, vmax = band_limits(t, t_ref, v_ref, dt)
    out = (v < vmin - dv) | (v > vmax + dv) | ~np.isfinite(v)
    return float(np.mean(out))


def switch_indices(u, band: float = 1.0) -> np.ndarray:
    """Sample indices at which the pedal changes between throttle and brake outside a +-band (%) dead zone.

    A sample inside the dead zone (or NaN) keeps the side of the last one outside it.

    Parameters
    ----------
    u : array_like
        Signed pedal per sample, %.
    band : float
        Half-width of the dead zone around zero pedal, %.
    """
    u = np.asarray(u, float)
    s = np.where(u > band, 1, np.where(u < -band, -1, 0))
    idx = np.flatnonzero(s)
    if idx.size < 2:
        return np.zeros(0, np.int64)
    return idx[1:][s[idx[1:]] != s[idx[:-1]]]


def switch_times(t, u, band: float = 1.0) -> np.ndarray:
    """Times (s) of :func:`switch_indices`.

    Parameters
    ----------
    t : array_like
        Sample times, s.
    u : array_like
        Signed pedal per sample, %.
    band : float
        Half-width of the dead zone around zero pedal, %.
    """
    return np.asarray(t, float)[switch_indices(u, band)]


def fraction_after_events(times, events, window: float) -> float:
    """Fraction of ``times`` that fall within ``window`` s after one of ``events`` (nan if no times)."""
    times = np.asarray(times, float)
    events = np.sort(np.asarray(events, float))
    if times.size == 0:
        return float("nan")
    if events.size == 0:
        return 0.0
    k = np.searchsorted(events, times, side="right") - 1
    ok = k >= 0
    near = np.zeros(times.size, bool)
    near[ok] = times[ok] - events[k[ok]] <= window
    return float(np.mean(near))
