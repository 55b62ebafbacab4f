"""Torque converter with lock-up clutch.

Fluid path (capacity-factor model, speeds in rad/s, torques in N·m)::

    SR  = w_t / w_e                    speed ratio
    T_p = c(SR) w_e^2                  pump (impeller) torque, c(1) = 0
    T_t = TR(SR) T_p                   turbine torque, TR(0) = stall torque ratio

For SR > 1 (overrun, wheels drive the engine) the flow reverses; that branch is mirrored,
T_p = -c_over * c(2 - SR) w_e^2 with TR = 1, a common simplification that keeps the
torque continuous through SR = 1.

Lock-up clutch: T_lu = C_lu tanh((w_e - w_t) / w_slip), capacity C_lu ramped by the
controller. The tanh gives a realistic micro-slip (tens of rpm) and a finite slope for
the linearly implicit integrator.
"""

from __future__ import annotations

from ulmlpv.jit import njit
from ulmlpv.vehicle.numerics import interp1, smooth_coulomb

_W_MIN = 1.0  # rad/s: below this the pump carries no torque (engine stopped)


@njit(cache=True)
def fluid_torques(w_e, w_t, sr_tab, tr_tab, cap_tab, n, c_over):
    """Pump and turbine torques of the fluid path and their partial derivatives.

    Parameters
    ----------
    w_e : float
        Engine (pump) speed, rad/s.
    w_t : float
        Turbine speed, rad/s.
    sr_tab, tr_tab, cap_tab : ndarray
        Speed-ratio breakpoints w_t / w_e, torque ratios T_t / T_p and capacity factors
        (N·m per (rad/s)^2); the first ``n`` entries are read.
    n : int
        Number of breakpoints.
    c_over : float
        Capacity factor on overrun (w_t > w_e) relative to the coupling point.

    Returns
    -------
    T_p, T_t, dTp_dwe, dTp_dwt, dTt_dwe, dTt_dwt : float
    """
    if w_e < _W_MIN:
        return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    sr = w_t / w_e
    if sr < 0.0:
        sr_l = 0.0
        neg = True
    else:
        sr_l = sr
        neg = False
    we2 = w_e * w_e
    if sr_l <= 1.0:
        c, dc = interp1(sr_tab, cap_tab, n, sr_l)
        tr, dtr = interp1(sr_tab, tr_tab, n, sr_l)
    else:
        srm = 2.0 - sr_l
        if srm < 0.0:
            srm = 0.0
        c0, dc0 = interp1(sr_tab, cap_tab, n, srm)
        c = -c_over * c0
        dc = c_over * dc0 if srm > 0.0 else 0.0
        tr, dtr = 1.0, 0.0
    if neg:
        dc = 0.0
        dtr = 0.0
    tp = c * we2
    dtp_dwt = dc * w_e
    dtp_dwe = 2.0 * c * w_e - dc * sr_l * w_e
    tt = tr * tp
    dtt_dwt = dtr / w_e * tp + tr * dtp_dwt
    dtt_dwe = -dtr * sr_l / w_e * tp + tr * dtp_dwe
    return tp, tt, dtp_dwe, dtp_dwt, dtt_dwe, dtt_dwt


@njit(cache=True)
def lockup_torque(slip, capacity, w_slip):
    """Lock-up clutch torque (engine -> turbine) for slip w_e - w_t, and d/dslip.

    Parameters
    ----------
    slip : float
        w_e - w_t, rad/s.
    capacity : float
        Clutch torque capacity at the present engagement, N·m.
    w_slip : float
        Slip over which the torque rises smoothly to the capacity, rad/s.
    """
    return smooth_coulomb(capacity, slip, w_slip)
