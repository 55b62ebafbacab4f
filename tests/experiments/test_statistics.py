import numpy as np
import pytest

from ulmlpv.experiments.statistics import pedal_activity, pedal_switches, reduction


def test_reduction_point_value_is_ratio_of_means():
    r = reduction(np.array([1.0, 3.0]), np.array([2.0, 6.0]))
    assert r.value == pytest.approx(50.0)


def test_reduction_ci_covers_a_known_effect():
    rng = np.random.default_rng(3)
    base = rng.uniform(1.0, 2.0, 400)
    ours = base * 0.6 * rng.uniform(0.9, 1.1, 400)  # 40 % reduction, small spread
    r = reduction(ours, base, resamples=2000, seed=1)
    assert r.ci_low < 40.0 < r.ci_high
    assert r.ci_high - r.ci_low < 3.0
    assert r.ci_low < r.value < r.ci_high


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
