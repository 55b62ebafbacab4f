"""Drivability event metrics on synthetic logs with known answers."""

import numpy as np

from ulmlpv.simulation.events import (
    brake_near_upshifts,
    downshift_times,
    fastest_reversal_hz,
    gear_changes_per_minute,
    pedal_turning_points,
    upshift_times,
)

T = np.arange(0.0, 20.0, 0.01)


def test_upshifts_and_brake_within_a_second_of_them_while_accelerating():
    gear = np.where(T < 5, 1, np.where(T < 12, 2, 1)).astype(float)  # upshift at 5 s, downshift at 12 s
    a_ref = np.where(T < 10, 1.0, -1.0)
    brake = np.zeros_like(T)
    brake[(T > 5.3) & (T < 5.5)] = 40.0      # brake spike just after the upshift, reference accelerating
    brake[(T > 11.8) & (T < 12.2)] = 60.0    # braking near the downshift: not counted
    np.testing.assert_allclose(upshift_times(T, gear), [5.0])
    np.testing.assert_allclose(downshift_times(T, gear), [12.0])
    ev = brake_near_upshifts(T, gear, brake, a_ref)
    assert ev["upshifts"] == 1 and ev["events"] == 1 and ev["max_brake"] == 40.0
    brake[(T > 5.3) & (T < 5.5)] = 4.0       # below the 5 % threshold
    assert brake_near_upshifts(T, gear, brake, a_ref)["events"] == 0
    a_ref[:] = -1.0                          # decelerating reference: braking is legitimate
    brake[(T > 5.3) & (T < 5.5)] = 40.0
    assert brake_near_upshifts(T, gear, brake, a_ref)["events"] == 0


def test_reversal_frequency_of_a_launch_surge_and_of_a_smooth_launch():
    rng = np.random.default_rng(0)
    t = np.arange(0, 5, 0.01)
    surge = 27.5 + 22.5 * np.sin(2 * np.pi * 1.6 * t) + rng.normal(0, 1.0, t.size)
    smooth = 30 * (1 - np.exp(-t)) + rng.normal(0, 1.0, t.size)
    f = fastest_reversal_hz(t, surge, 0.0, 5.0)
    assert 1.4 < f < 2.0
    assert fastest_reversal_hz(t, smooth, 0.0, 5.0) == 0.0
    tp, up = pedal_turning_points(t, np.sin(2 * np.pi * t), min_swing=0.5)
    np.testing.assert_allclose(tp, [0.25, 0.75, 1.25, 1.75, 2.25, 2.75, 3.25, 3.75, 4.25, 4.75], atol=0.011)


def test_gear_changes_per_minute_after_settling():
    gear = np.full_like(T, 4.0)
    gear[(T > 2) & (T < 3)] = 3.0            # two changes before settling
    gear[T > 15] = 5.0                       # one change after
    assert gear_changes_per_minute(T, gear, t_settle=5.0) == 1 / ((T[-1] - 5.0) / 60.0)
