"""Diagnosis of gear-change chatter: throttle/brake switches right after a shift."""

import numpy as np
import pytest

from ulmlpv.experiments.failures import describe_failure
from ulmlpv.experiments.tasks import switches_after_shift
from ulmlpv.simulation.metrics import fraction_after_events, switch_times


def test_switch_times_ignore_the_dead_band():
    t = np.arange(8) * 0.1
    u = np.array([5.0, 0.5, -0.5, -3.0, 0.0, 4.0, 4.0, -2.0])
    assert np.allclose(switch_times(t, u), [0.3, 0.5, 0.7])


def test_fraction_after_events():
    assert fraction_after_events([1.0, 2.2, 5.0], [0.9, 2.0], 0.5) == 2 / 3
    assert fraction_after_events([0.5], [1.0], 0.5) == 0.0  # before the first event
    assert np.isnan(fraction_after_events([], [1.0], 0.5))


def test_chatter_after_shifts_is_named():
    t = np.arange(0, 10, 0.01)
    gear = np.where(t < 3, 2, np.where(t < 6, 3, 4)).astype(float)
    u = np.full_like(t, 10.0)
    u[(t > 3.1) & (t < 3.2)] = -10.0  # a switch pair right after each shift
    u[(t > 6.1) & (t < 6.2)] = -10.0
    u[(t > 8.5) & (t < 8.6)] = -10.0  # and one pair far from any shift
    frac, chance = switches_after_shift({"t": t, "gear": gear, "u": u}, np.ones(t.size, bool))
    assert frac == 4 / 6 and chance == pytest.approx(0.1, abs=0.002)  # 2 x 0.5 s of 10 s
    run = {"diverged": False, "switch_rate": 1.5, "saturated_fraction": 0.0, "switches_after_shift": frac,
           "time_after_shift": chance}
    assert "after a gear change (against 10 % of the time)" in describe_failure(run)
    assert "gear" not in describe_failure({**run, "switches_after_shift": 0.2})
    # shifts so frequent that every switch follows one by chance: no claim
    assert "gear" not in describe_failure({**run, "time_after_shift": 0.9})
