"""The plant's small numerical helpers: lags that settle to exactly zero, never to a subnormal."""

import numpy as np

from ulmlpv.vehicle import Vehicle
from ulmlpv.vehicle import kernel as K
from ulmlpv.vehicle.numerics import SUBNORMAL_FLOOR, lag_factor, lag_step


def test_lag_step_is_the_plain_lag_until_it_would_go_subnormal():
    c = lag_factor(1e-3, 0.143)
    for y, target in ((3.0, 1.0), (-2.0, 0.5), (1e-200, 0.0)):
        assert lag_step(y, target, c) == y + (target - y) * c  # bit for bit
    y = 1.0
    for _ in range(200_000):  # 200 s of a 0.14 s lag towards 0: the plain lag ends at 2.5e-322
        y = lag_step(y, 0.0, c)
    assert y == 0.0


def test_no_plant_state_is_left_subnormal_by_throttle_only_driving():
    """A brake pressure left at 2.5e-322 by its lag made every plant step about 2x slower."""
    veh = Vehicle.from_preset("sedan")
    x, p = veh.kernel_data()
    x[K.X_V] = 15.0
    for k in range(150_000):  # one brake application, then 150 s at 20 % throttle
        K.plant_step(x, p, -20.0 if k < 500 else 20.0, 1e-3, 0.0, 0.0)
    assert x[K.X_PB] == 0.0
    a = np.abs(x)
    assert not np.any((a > 0) & (a < SUBNORMAL_FLOOR)), np.flatnonzero((a > 0) & (a < SUBNORMAL_FLOOR))
