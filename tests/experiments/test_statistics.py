import numpy as np
import pytest

from ulmlpv.experiments.statistics import pedal_activity, pedal_switches, reduction


def test_reduction_point_value_is_ratio_of_means():
    r = reduction(np.array([1.0, 3.0]), np.array([2.0, 6.0]))
    assert r.value == pytest.approx(50.0)


def test_reduction_ci_has_its_nominal_coverage():
    """Over 200 synthetic experiments with a true 40 % reduction, the 90 % CI covers it ~90 % of the time."""
    rng = np.random.default_rng(3)
    hits = 0
    trials = 200
    for t in range(trials):
        base = rng.uniform(1.0, 2.0, 30)
        ours = base * 0.6 * rng.uniform(0.7, 1.3, 30)  # E[ratio of means] = 0.6
        r = reduction(ours, base, resamples=1000, confidence=0.9, seed=t)
        assert r.ci_low <= r.value <= r.ci_high
        hits += r.ci_low < 40.0 < r.ci_high
    assert 0.82 <= hits / trials <= 0.97, hits


def test_reduction_ci_is_reproducible_and_widens_with_noise():
    rng = np.random.default_rng(0)
    base = rng.uniform(1, 2, 20)
    quiet = base * 0.7
    noisy = base * rng.uniform(0.2, 1.2, 20)
    a = reduction(quiet, base, seed=5)
    assert a == reduction(quiet, base, seed=5)
    b = reduction(noisy, base, seed=5)
    assert (b.ci_high - b.ci_low) > (a.ci_high - a.ci_low)


def test_reduction_rejects_unpaired():
    with pytest.raises(ValueError):
        reduction(np.ones(3), np.ones(4))


def test_pedal_metrics():
    u = np.array([0, 10, 10, -10, -10, 0.5, 10])
    assert pedal_switches(u) == 2
    assert pedal_activity(np.array([0.0, 1.0, 3.0]), 0.5) == pytest.approx(3.0)


def test_pedal_switches_counts_side_changes_across_the_dead_zone():
    """The vectorised count equals the sample-by-sample definition (dead zone, NaN, ends)."""
    def by_sample(u, band):
        state, n = 0, 0
        for x in u:
            side = 1 if x > band else (-1 if x < -band else 0)
            n += bool(side and state and side != state)
            state = side or state
        return n

    rng = np.random.default_rng(3)
    for _ in range(50):
        u = np.round(rng.normal(0.0, 3.0, size=rng.integers(0, 60)), 1)
        u[rng.random(u.size) < 0.1] = np.nan
        for band in (0.0, 1.0, 2.5):
            assert pedal_switches(u, band) == by_sample(u, band)


def test_rare_event_metric_has_no_interval_instead_of_a_warning():
    import warnings

    base = np.zeros(20)
    base[3] = 0.01  # one run outside the band
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        r = reduction(np.zeros(20), base, seed=1)
    assert r.value == 100.0 and np.isnan(r.ci_low) and np.isnan(r.ci_high)


def test_interval_needs_five_runs():
    """Below five runs the interval is undefined and printed as n/a with the run count."""
    from ulmlpv.report.fields import MIN_CI_RUNS
    from ulmlpv.report.format import ci_text

    assert MIN_CI_RUNS == 5
    base = np.array([1.0, 1.2, 0.9, 1.1, 1.3])
    four = reduction(0.5 * base[:4], base[:4])
    assert four.value == pytest.approx(50.0) and np.isnan(four.ci_low) and np.isnan(four.ci_high)
    five = reduction(0.5 * base * np.array([1, 1.1, 0.9, 1, 1.05]), base)
    assert np.isfinite(five.ci_low) and five.ci_low <= five.value <= five.ci_high
    assert ci_text(None, None, 2) == "n/a (2 runs)" and ci_text(None, None, 1) == "n/a (1 run)"
    assert ci_text(1.0, 2.0, 5) == "[+1.0, +2.0]"
    assert four.as_json("mae")["mae_n"] == 4
