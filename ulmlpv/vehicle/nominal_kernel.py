"""Compiled twins of the nominal-model lookups, for controller kernels.

All functions take the flat array of :meth:`NominalModel.pack` as ``pk`` and scalars;
they agree with the NumPy methods of :class:`~ulmlpv.vehicle.nominal.NominalModel` to
rounding (tested). ``slope`` selects the gain kind (False = secant, True = slope).
"""

from __future__ import annotations

from numba import njit

from ._numerics import interp1, interp2

_U_EPS = 1.0
_D = 0.5


@njit(cache=True)
def _offsets(pk):
    nu = int(pk[7])
    nv = int(pk[8])
    nb = int(pk[9])
    o_u = 10
    o_v = o_u + nu
    o_f = o_v + nv
    o_ub = o_f + nu * nv
    o_fb = o_ub + nb
    return nu, nv, nb, o_u, o_v, o_f, o_ub, o_fb


@njit(cache=True)
def nk_F_t(pk, u, v):
    """Throttle characteristic F_t(u, v), N."""
    nu, nv, nb, o_u, o_v, o_f, o_ub, o_fb = _offsets(pk)
    uc = min(max(u, 0.0), 100.0)
    return interp2(pk[o_u:o_u + nu], nu, pk[o_v:o_v + nv], nv, pk[o_f:o_f + nu * nv], uc, v)


@njit(cache=True)
def nk_F_b(pk, u_b):
    """Brake characteristic F_b(u_b) <= 0, N."""
    nu, nv, nb, o_u, o_v, o_f, o_ub, o_fb = _offsets(pk)
    f, _ = interp1(pk[o_ub:o_ub + nb], pk[o_fb:o_fb + nb], nb, min(max(u_b, 0.0), 100.0))
    return f


@njit(cache=True)
def nk_force(pk, u, v):
    """F_char(u, v) for the signed pedal u, N."""
    if u >= 0.0:
        return nk_F_t(pk, u, v)
    return nk_F_t(pk, 0.0, v) + nk_F_b(pk, -u)


@njit(cache=True)
def nk_throttle_gain(pk, u, v, slope):
    u = min(max(u, 0.0), 100.0)
    if not slope:
        ue = max(u, _U_EPS)
        g = (nk_F_t(pk, ue, v) - nk_F_t(pk, 0.0, v)) / ue
    else:
        lo = min(max(u - _D, 0.0), 100.0)
        hi = min(max(u + _D, 0.0), 100.0)
        g = (nk_F_t(pk, hi, v) - nk_F_t(pk, lo, v)) / (hi - lo)
    return g if g > 0.0 else 0.0


@njit(cache=True)
def nk_brake_gain(pk, u_b, slope):
    u_b = min(max(u_b, 0.0), 100.0)
    if not slope:
        ue = max(u_b, _U_EPS)
        g = -nk_F_b(pk, ue) / ue
    else:
        lo = min(max(u_b - _D, 0.0), 100.0)
        hi = min(max(u_b + _D, 0.0), 100.0)
        g = -(nk_F_b(pk, hi) - nk_F_b(pk, lo)) / (hi - lo)
    return g if g > 0.0 else 0.0


@njit(cache=True)
def nk_pedal_for_force(pk, F, v):
    """Signed pedal (%) for force F at speed v (bisection-free: scan the pedal grid)."""
    nu, nv, nb, o_u, o_v, o_f, o_ub, o_fb = _offsets(pk)
    f0 = nk_F_t(pk, 0.0, v)
    if F >= f0:
        prev = f0
        for i in range(1, nu):
            fi = nk_F_t(pk, pk[o_u + i], v)
            if fi >= F and fi > prev:
                return pk[o_u + i - 1] + (F - prev) / (fi - prev) * (pk[o_u + i] - pk[o_u + i - 1])
            if fi >= F:
                return pk[o_u + i - 1]
            prev = fi
        return 100.0
    fb = F - f0
    prev = 0.0
    for i in range(1, nb):
        fi = pk[o_fb + i]
        if fi <= fb and fi < prev:
            return -(pk[o_ub + i - 1] + (fb - prev) / (fi - prev) * (pk[o_ub + i] - pk[o_ub + i - 1]))
        if fi <= fb:
            return -pk[o_ub + i - 1]
        prev = fi
    return -100.0


@njit(cache=True)
def nk_scheduling(pk, v_m, u_prev, mode_prev, band, slope):
    """(A_t, A_b, P_d, mode) from the measured speed and the previous applied pedal."""
    if u_prev > band:
        mode = 1
    elif u_prev < -band:
        mode = -1
    else:
        mode = mode_prev
    p_d = v_m if v_m > 0.0 else 0.0
    if mode > 0:
        return nk_throttle_gain(pk, u_prev if u_prev > 0.0 else 0.0, p_d, slope), 0.0, p_d, mode
    return 0.0, nk_brake_gain(pk, -u_prev if u_prev < 0.0 else 0.0, slope), p_d, mode
