"""The figures' long-series reduction keeps what a plot shows: extremes, order and gaps."""

import numpy as np

from ulmlpv.report.figures import envelope


def test_envelope_keeps_extremes_order_and_gaps():
    t = np.arange(180_000) * 0.01
    y = np.sin(t / 7.0) + 0.01 * np.random.default_rng(1).standard_normal(len(t))
    y[50_000:60_000] = np.nan          # a side that is not active for 100 s
    y[123_457] = 5.0                   # a single-sample spike
    tt, yy = envelope(t, y, buckets=1000)
    assert len(tt) <= 2 * 1000 + 180 and np.all(np.diff(tt) >= 0)
    assert np.nanmax(yy) == 5.0 and np.nanmin(yy) == np.nanmin(y)
    gap = (tt > 501.0) & (tt < 599.0)
    assert gap.any() and np.all(np.isnan(yy[gap]))
    assert set(tt) <= set(t)           # points of the signal, not interpolated ones


def test_short_series_are_drawn_as_they_are():
    t = np.linspace(0.0, 1.0, 100)
    y = t ** 2
    tt, yy = envelope(t, y, buckets=1000)
    assert np.array_equal(tt, t) and np.array_equal(yy, y)
