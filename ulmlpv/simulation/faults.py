"""Sensor faults injected between the truth plant and a controller (robustness cases).

An accelerometer offset b (m/s^2) changes what every controller that reads a_m sees::

    a_m' = a_m + b

It is applied to the measurement vector just before the controller kernel runs, so the
truth plant, its noise stream and the controller's own data are untouched. The offset is
carried as the last entry of the controller's parameter vector (the kernel reads its data
by offsets from the header, so a trailing entry is invisible to it).
"""

from __future__ import annotations

import copy

import numpy as np

from ulmlpv.boundary import M_AM
from ulmlpv.design.scheduled import controller_kernel
from ulmlpv.jit import njit


@njit(cache=True)
def biased_accel_kernel(cstate, p, meas, out):
    """The controller kernel with a_m offset by p[-1] (m/s^2).

    Parameters
    ----------
    cstate : ndarray
        Controller state, updated in place.
    p : ndarray
        Controller parameters with the bias appended.
    meas : ndarray
        Measurement vector (:mod:`ulmlpv.boundary` layout); ``meas[M_AM]`` is offset in place.
    out : ndarray
        Controller output.
    """
    meas[M_AM] += p[p.shape[0] - 1]
    controller_kernel(cstate, p, meas, out)


def with_accel_bias(controller, bias: float):
    """A copy of a kernel controller whose accelerometer reads ``bias`` m/s^2 high.

    Parameters
    ----------
    controller : ulmlpv.design.scheduled.KernelController
    bias : float
        Constant offset of the measured acceleration, m/s^2.
    """
    if controller.kernel is not controller_kernel:
        raise TypeError("with_accel_bias needs a controller of the ulmlpv run-time kernel")
    c = copy.copy(controller)
    c.params = np.concatenate([np.asarray(controller.params, float), [float(bias)]])
    c.kernel = biased_accel_kernel
    return c
