"""The shift hold of the ULM estimate and its ramped release (ulmlpv.ulm.law.held_estimate)."""

import numpy as np
import pytest

from ulmlpv.ulm.law import held_estimate

H = 0.01


def _run(live, flags, hold_after, release, start=0.0):
    """The estimate used at each sample for the live estimates ``live`` and shift flags ``flags``."""
    used, timer, dh_used, weights = [], 0.0, start, []
    for dh, f in zip(live, flags):
        u, timer, dh_used, w = held_estimate(dh, dh_used, timer, bool(f), hold_after, release, H)
        used.append(u)
        weights.append(w)
    return np.array(used), np.array(weights)


def test_without_a_release_the_live_estimate_returns_as_a_step():
    live = np.r_[np.zeros(10), np.full(60, 2.0)]
    flags = np.r_[np.zeros(10), np.ones(20), np.zeros(40)]
    used, w = _run(live, flags, 0.1, 0.0)
    assert np.all(used[:40] == 0.0) and np.all(w[10:40] == 1.0)  # the flag (20 samples) and 0.1 s after
    assert np.all(used[40:] == 2.0) and np.all(w[40:] == 0.0)


def test_the_release_ramps_linearly_onto_the_live_estimate():
    live = np.r_[np.zeros(10), np.full(90, 2.0)]
    flags = np.r_[np.zeros(10), np.ones(20), np.zeros(70)]
    used, w = _run(live, flags, 0.1, 0.2)
    assert np.all(used[:40] == 0.0)  # the hold is unchanged by the release
    # 0.2 s = 20 samples of equal steps of 2.0 / 20, the live value reached exactly at the end
    np.testing.assert_allclose(used[40:60], 0.1 * np.arange(1, 21), atol=1e-12)
    np.testing.assert_allclose(w[40:60], 1.0 - 0.05 * np.arange(1, 21), atol=1e-12)
    assert np.all(used[60:] == 2.0) and np.all(w[60:] == 0.0)


def test_the_release_follows_a_live_estimate_that_moves():
    """Each sample closes h / (remaining time) of the gap, so a moving live value is met at the end."""
    live = np.r_[np.zeros(5), np.linspace(0.0, -3.0, 60)]
    flags = np.r_[np.zeros(5), np.ones(5), np.zeros(55)]
    used, _ = _run(live, flags, 0.0, 0.3)
    k_end = 10 + 30  # flag ends at 10, release of 30 samples
    assert used[k_end - 1] == pytest.approx(live[k_end - 1], abs=1e-12)
    assert np.all(np.diff(used[10:k_end]) < 0.0)  # monotone towards the live value, no overshoot
    assert np.all(used[10:k_end] >= live[10:k_end] - 1e-12)


def test_a_new_shift_during_the_release_holds_the_value_in_use():
    live = np.full(80, 1.0)
    flags = np.zeros(80)
    flags[0:5] = 1.0
    flags[15:20] = 1.0  # second shift 10 samples into a 0.2 s release
    used, w = _run(live, flags, 0.0, 0.2, start=-1.0)
    frozen = used[14]
    assert -1.0 < frozen < 1.0
    assert np.all(used[15:20] == frozen) and np.all(w[15:20] == 1.0)
    assert used[20 + 19] == pytest.approx(1.0)
