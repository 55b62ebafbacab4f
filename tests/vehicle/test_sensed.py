"""The sensor chain around a user plant."""

import numpy as np
import pytest
from plants.shiftcar import ShiftCar

from ulmlpv.vehicle.sensed import SensedPlant


def _run(p, n=300, u=30.0):
    p.reset(15.0)
    return [p.step(u, 1e-3) for _ in range(n)]


def test_zero_chain_is_the_plant_itself():
    raw = _run(ShiftCar())
    sensed = _run(SensedPlant(ShiftCar()))
    assert [m.v for m in raw] == [m.v for m in sensed] and [m.a for m in raw] == [m.a for m in sensed]


def test_delay_is_whole_plant_steps_and_truth_is_kept():
    raw = _run(ShiftCar())
    sensed = _run(SensedPlant(ShiftCar(), delay_s=0.01))
    v_raw = np.array([m.v for m in raw])
    v_m = np.array([m.v for m in sensed])
    assert np.array_equal(v_m[10:], v_raw[:-10])  # 10 ms = 10 steps of 1 ms
    assert v_m[0] == pytest.approx(15.0)  # the delay line starts at the reset speed
    assert np.array_equal([m.v_true for m in sensed], v_raw)


def test_noise_and_quantisation_are_seeded_and_shaped():
    a = _run(SensedPlant(ShiftCar(), speed_noise_std=0.05, speed_quantum=0.01, seed=4), n=3000, u=0.0)
    b = _run(SensedPlant(ShiftCar(), speed_noise_std=0.05, speed_quantum=0.01, seed=4), n=3000, u=0.0)
    c = _run(SensedPlant(ShiftCar(), speed_noise_std=0.05, speed_quantum=0.01, seed=5), n=3000, u=0.0)
    va, vc = np.array([m.v for m in a]), np.array([m.v for m in c])
    assert np.array_equal(va, [m.v for m in b]) and not np.array_equal(va, vc)
    assert np.allclose(va / 0.01, np.round(va / 0.01), atol=1e-9)
    err = va - np.array([m.v_true for m in a])
    assert 0.045 <= np.std(err) <= 0.055 and abs(np.mean(err)) < 0.005


def test_grade_reaches_the_plant():
    car = ShiftCar()
    s = SensedPlant(car)
    s.grade = 0.04
    assert car.grade == 0.04 and s.mass == car.mass and s.v_max == car.v_max
    assert not hasattr(s, "kernel_data")
