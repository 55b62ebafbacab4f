"""A simple reference driver: PI on the speed error with feed-forward and anti-windup.

    u = kp e + I + u_ff,          e = v_ref - v_m
    I <- I + h (ki e + kaw (u_applied_prev - u_prev_unsat))     (back-calculation)

Feed-forward ``u_ff``: either the first reference-extra channel (``nominal=`` a
:class:`~ulmlpv.vehicle.nominal.NominalModel`, which supplies u_nomref), or a static
map ``kff_acc * a_ref`` (throttle side, a_ref >= 0) / ``kff_dec * a_ref`` (brake side)
plus ``kff_v2 * v_ref^2`` for the drag. Logged channels: ``u_ff``, ``u_int``.
"""

from __future__ import annotations

import numpy as np

from ulmlpv.boundary import M_AREF, M_EXTRA, M_UPREV, M_VM, M_VREF
from ulmlpv.jit import njit

# cparams layout
_KP, _KI, _KAW, _KFF_ACC, _KFF_DEC, _KFF_V2, _USE_EXTRA, _H = range(8)


@njit(cache=True)
def pi_kernel(cs, cp, meas, out):
    """The PI driver's controller kernel (:class:`ulmlpv.boundary.Controller` protocol).

    Parameters
    ----------
    cs : ndarray
        State [integrator, last unsaturated command], f8[2], updated in place.
    cp : ndarray
        Parameters (module-level ``_KP .. _H`` slots).
    meas : ndarray
        Measurement vector, :mod:`ulmlpv.boundary` layout (``meas[M_EXTRA]``: u_nomref when used).
    out : ndarray
        Output f8[3]: command (%), u_ff, u_int.
    """
    e = meas[M_VREF] - meas[M_VM]
    if cp[_USE_EXTRA] > 0.5:
        uff = meas[M_EXTRA]
    else:
        aref = meas[M_AREF]
        uff = (cp[_KFF_ACC] if aref >= 0.0 else cp[_KFF_DEC]) * aref + cp[_KFF_V2] * meas[M_VREF] * meas[M_VREF]
    cs[0] += cp[_H] * (cp[_KI] * e + cp[_KAW] * (meas[M_UPREV] - cs[1]))
    u = cp[_KP] * e + cs[0] + uff
    cs[1] = u
    out[0] = u
    out[1] = uff
    out[2] = cs[0]


class PIDriver:
    """PI speed controller implementing the simulator's Controller protocol.

    Parameters
    ----------
    kp : float
        %/(m/s).
    ki : float
        %/(m/s·s).
    h : float
        Sample time, s.
    kaw : float
        Back-calculation gain, 1/s.
    kff_acc, kff_dec : float
        Static feed-forward, % per m/s^2 of a_ref when accelerating / decelerating.
    kff_v2 : float
        Drag feed-forward, % per (m/s)^2.
    nominal : NominalModel, optional
        Use u_nomref(v_ref, a_ref, jerk_ref) as the feed-forward instead.
    """

    out_names = ("u_ff", "u_int")

    def __init__(self, kp: float = 25.0, ki: float = 8.0, h: float = 0.01, kaw: float = 2.0,
                 kff_acc: float = 12.0, kff_dec: float = 20.0, kff_v2: float = 0.012, nominal=None,
                 name: str = "pi"):
        self.name = name
        self.h = float(h)
        self.nominal = nominal
        self.kernel = pi_kernel
        self.params = np.array([kp, ki, kaw, kff_acc, kff_dec, kff_v2, 1.0 if nominal is not None else 0.0, h],
                               dtype=float)

    def initial_state(self, v0: float) -> np.ndarray:
        """Zero integrator and command at the start of a run.

        Parameters
        ----------
        v0 : float
            Start speed, m/s (unused: the PI starts from rest).
        """
        return np.zeros(2)

    def reference_extras(self, profile) -> np.ndarray:
        """u_nomref of the nominal model as the one extra channel, or no channel without one.

        Parameters
        ----------
        profile : Profile
            The reference at the controller's h.
        """
        if self.nominal is None:
            return np.zeros((len(profile.t), 0))
        return self.nominal.u_nomref(profile.v, profile.a, profile.jerk)[:, None]
