"""Driveline: gear and final-drive ratio, efficiency, spin loss, inertia and axle split.

The gearbox output feeds a centre differential with a fixed torque split ``s`` (front
share): s = 1 front-wheel drive, s = 0 rear-wheel drive, 0 < s < 1 permanent all-wheel
drive. Its kinematics is w_in = s w_f + (1 - s) w_r, so with the input-side inertia
J_in (turbine, gearbox, propshaft, reflected to the axles) the wheel equations share
the mass matrix::

    M = diag(J_wf, J_wr) + J_in [[s^2, s(1-s)], [s(1-s), (1-s)^2]]

Efficiency eta applies to forward power flow; on overrun the wheels must supply the
engine-side torque divided by eta (losses always cost torque at the wheels).
"""

from __future__ import annotations

import math

from ulmlpv.jit import njit


@njit(cache=True)
def input_inertia(j_turbine, j_gearbox, j_propshaft, i_gear, i_final):
    """Turbine + gearbox + propshaft inertia reflected to the axles (kg·m^2).

    Parameters
    ----------
    j_turbine, j_gearbox, j_propshaft : float
        Inertias of the turbine, the gearbox input and the propshaft, kg·m^2.
    i_gear, i_final : float
        Ratio of the engaged gear and of the final drive (-).
    """
    i = i_gear * i_final
    return (j_turbine + j_gearbox) * i * i + j_propshaft * i_final * i_final


@njit(cache=True)
def mass_matrix(j_wf, j_wr, j_in, s):
    """Entries (M_ff, M_fr, M_rr) of the symmetric 2x2 wheel mass matrix (kg·m^2).

    Parameters
    ----------
    j_wf, j_wr : float
        Front and rear axle wheel inertias, kg·m^2.
    j_in : float
        Driveline inertia reflected to the axles (:func:`input_inertia`), kg·m^2.
    s : float
        Front drive share (0 rear drive, 1 front drive).
    """
    return j_wf + j_in * s * s, j_in * s * (1.0 - s), j_wr + j_in * (1.0 - s) * (1.0 - s)


@njit(cache=True)
def efficiency_factor(t_in, eta):
    """eta for forward power flow (t_in >= 0), 1/eta on overrun.

    Parameters
    ----------
    t_in : float
        Gearbox input torque, N·m.
    eta : float
        Driveline efficiency (0..1].
    """
    return eta if t_in >= 0.0 else 1.0 / eta


@njit(cache=True)
def spin_loss(w_t, c0, c1):
    """Gearbox drag (oil pump, churning) at the input shaft, N·m, and its slope in w_t.

    Parameters
    ----------
    w_t : float
        Turbine (gearbox input) speed, rad/s.
    c0, c1 : float
        Constant (N·m) and speed-proportional (N·m per rad/s) drag coefficients.
    """
    th = math.tanh(w_t)  # smooth sign: no drag at standstill
    t = (c0 + c1 * abs(w_t)) * th
    dt = c1 * abs(th) + (c0 + c1 * abs(w_t)) * (1.0 - th * th)
    return t, dt
