import pytest

from ulmlpv.experiments.effort import frontier, mae_at_effort, matched_at_baseline, matched_reduction


def test_frontier_drops_dominated_points():
    x, y = frontier([84, 59, 95, 76, 90], [0.085, 0.37, 0.079, 0.16, 0.2])
    assert list(x) == [59, 76, 84, 95] and list(y) == [0.37, 0.16, 0.085, 0.079]


def test_interpolation_and_no_extrapolation():
    pa, mae = [60, 80, 100], [0.3, 0.1, 0.05]
    assert mae_at_effort(pa, mae, 70) == pytest.approx(0.2)
    assert mae_at_effort(pa, mae, 100) == pytest.approx(0.05)
    assert mae_at_effort(pa, mae, 117) is None and mae_at_effort(pa, mae, 50) is None
    r = matched_reduction(pa, mae, 90, 0.03)
    assert r["mae_baseline_at_effort"] == pytest.approx(0.075) and r["reduction"] == pytest.approx(60.0)
    out = matched_reduction(pa, mae, 117, 0.03)
    assert out["reduction"] is None and out["pedal_range"] == [60, 100]


def test_reading_lpv_ulm_curve_at_the_baseline_activity():
    """LPV+ULM over alpha (measured on the tuning runs) against LPV+FF at k = 0.5."""
    upa, umae = [52.43, 74.57, 115.90], [0.03477, 0.03299, 0.03229]
    r = matched_at_baseline(upa, umae, 57.53, 0.05533)
    assert r["mae_ulm_at_effort"] == pytest.approx(0.03477 + (57.53 - 52.43) * (0.03299 - 0.03477) / (74.57 - 52.43))
    assert r["reduction"] == pytest.approx(100 * (1 - r["mae_ulm_at_effort"] / 0.05533))
    assert matched_at_baseline(upa, umae, 40.0, 0.05)["reduction"] is None
