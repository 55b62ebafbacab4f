"""Run-time controllers: the scheduled LPV controller, with or without the ULM, as one kernel.

Every controller of the comparison (LPV+ULM, LPV-only, LPV + nominal feedforward,
Fliess-Join iP/iPI) is the same law with different data::

    u[k] = u_LPV[k] + u_ULM[k] + c_add * u_nomref[k]

* ``u_LPV``: a scheduled linear controller x' = A(rho) x + B(rho) y, u = C(rho) x + D(rho) y
  with y = v_ref - v_m (and, for the 2-DOF baseline, y = [v_ref - v_m, a_ref - a_m]);
  (A, B, C, D)(rho) = sum_i lambda_i(rho) (A_i, B_i, C_i, D_i), lambda the multilinear
  convex coordinates of the measured rho in the box (:func:`vertex_weights`), or, for a grid
  design, in the cell of a tensor table of n_1 x ... x n_p controllers that holds rho
  (:func:`table_weights`; a box is the table with two points per axis). The vertex matrices
  already contain the input filter (its state is the controller's last state, its
  output u_LPV), so u_LPV has no feedthrough of y. Discretised at run time at the
  controller sample time h by the trapezoidal rule (A-stable, exact for constant
  matrices in the bilinear sense).
* ``u_ULM``: :func:`ulmlpv.ulm.law.ulm_control` on the filtered past applied pedal.
  alpha is fixed, or follows the scheduled pedal gain (``alpha_gain_ratio`` r > 0):
  alpha_pct = r b / m, so the ULM loop gain b / (m alpha_pct) = 1/r at every gear and pedal
  side (:func:`ulmlpv.ulm.law.alpha_following_gain`).
* pedal model (``pedal_taus``): G's two pedal inputs, the applied pedal and u_nomref, first
  pass through the plant's actuator lags, throttle and brake side apart
  (:mod:`ulmlpv.ulm.pedal`), so that alpha G[P[u]] predicts what a_m shows of the pedal.
* shift awareness (``shift_hold`` >= 0): while the TCU flags a shift (``meas[M_SHIFT]``), or
  the gear signal changes, and ``shift_hold`` seconds after, Delta_hat is held at its last
  value (:func:`ulmlpv.ulm.law.held_estimate`): the torque interruption is not read as a
  disturbance to cancel. The G_u filters keep running on the applied pedal. Over the next
  ``shift_release`` seconds the estimate used is ramped linearly onto the live one, so the
  end of the hold is not a step in u_ULM.
* scheduling: b is selected by the previous applied pedal with a hysteresis band
  (throttle gain above +band, brake gain below -band, else the last mode) and
  looked up in gain tables (secant F/u or slope dF/du, as configured) at
  (max(|u_prev|, u_floor), v_m); P_d = v_m. Both clipped to the box. Only
  measured signals are used. The LPV matrices may read b with its falls through a first-order
  lag (``gain_tau``, :func:`lpv_schedule`) so that they do not jump when the pedal changes side.
* anti-windup: while the command saturates in the direction the error pushes,
  the LPV state is held (conditional integration). The ULM filter sees the
  applied (saturated) pedal, so it cannot wind up.

Kernel layout (the simulator's controller protocol, :class:`ulmlpv.boundary.Controller`):
``kernel(cstate, cparams, meas, out)``, in named steps: :func:`scheduling_point`, the frozen
controller at rho (:func:`vertex_weights`), the ULM step, the anti-windup state update.
Build a controller from a design with :func:`ulmlpv.design.runtime.runtime_controller`
(h and alpha come from the design); :func:`pack_params` is the packing underneath.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ulmlpv.boundary import M_AM, M_AREF, M_EXTRA, M_GEAR, M_SHIFT, M_UPREV, M_VM, M_VREF, PEDAL_LIMIT_PCT
from ulmlpv.jit import njit
from ulmlpv.ulm.law import FORMS, alpha_following_gain, alpha_pct, delta_hat, held_estimate
from ulmlpv.ulm.pedal import pedal_gain, split_step
from ulmlpv.vehicle.numerics import bracket, lu_solve

# header slots of cparams
H_NX, H_NV, H_NP, H_USE_ULM, H_CFF, H_CADD, H_PHI, H_AP, H_BAND, H_H, H_UFLOOR = range(11)
H_SHIFT_HOLD, H_ALPHA_RATIO, H_MASS = 11, 12, 13  # shift-aware ULM; alpha following the gain
H_ACC_MODE = 14  # ULM acceleration: 0 raw a_m, 1 a_m through G, 2 estimated G_f[v_m]
ACC_MODES = {"raw": 0, "filtered": 1, "estimated": 2}
H_NY = 15  # measurements of the LPV controller: 1, or 2 for the 2-DOF baseline (a_ref - a_m)
H_OFF = 16  # offsets of the packed arrays start here, one slot per O_*
O_BOUNDS, O_A, O_B, O_C, O_D, O_TG, O_TGRID, O_BG, O_BGRID, O_RHO_EXTRA, O_FILT, O_TABLE = range(12)
N_OFFSETS = 12
H_SHIFT_RELEASE = H_OFF + N_OFFSETS  # ramp of Delta_hat back to the live estimate after a shift hold, s
N_FILT = 10  # A_d (2x2), B_d (2), C_lp (2), C_der (2) of the ULM filter G, padded to order 2
#: Length of the header; its last slots hold the gain-table sizes and the gain filter
#: (tests/design/test_scheduled.py checks that no two named slots coincide).
HEADER = 35
#: c = 1 - exp(-h/T) of the ULM's pedal model, throttle and brake side (0: no pedal model; ulmlpv.ulm.pedal)
H_PEDAL_CT, H_PEDAL_CB = HEADER - 6, HEADER - 5
H_NTG_U, H_NTG_V, H_NBG = HEADER - 4, HEADER - 3, HEADER - 2  # throttle pedal / speed, brake pedal grid sizes
H_GAIN_SMOOTH = HEADER - 1  # 1 - exp(-h / tau_b) of the LPV matrices' gain filter (0: unfiltered)

# cstate layout: x (nx entries), then at nx + S_*:
(S_ZU0, S_ZN0, S_UNOM_PREV, S_MODE, S_DH_HELD, S_HOLD_TIMER, S_GEAR_PREV, S_ZU1, S_ZN1, S_ZA0, S_ZA1, S_ZR0, S_ZR1,
 S_SA_PREV, S_AREF_PREV, S_B_LPV) = range(16)
# the pedal model's lags (ulmlpv.ulm.pedal): applied pedal and u_nomref, throttle and brake side
S_PU_T, S_PU_B, S_PN_T, S_PN_B = range(16, 20)
N_CSTATE_EXTRA = 20
OUT_NAMES = ("u_lpv", "u_ulm", "u_ff", "rho_b", "rho_pd", "delta_hat", "ulm_hold")


@njit(cache=True)
def vertex_weights(rho, bounds, lam):
    """Write into ``lam`` the convex coordinates of ``rho`` in the box (multilinear interpolation).

    Vertex order of :func:`ulmlpv.synthesis.box_vertices`: first parameter slowest, vertex i
    has parameter j at its upper bound iff bit npar-1-j of i is set. rho is clipped to the box.

    Parameters
    ----------
    rho : ndarray, shape (npar,)
        Scheduling point (b in N/%, P_d in m/s [, 1/alpha]).
    bounds : ndarray, shape (npar, 2)
        Lower and upper bound of each parameter.
    lam : ndarray, shape (2**npar,)
        Output: vertex weights, >= 0, summing to 1.
    """
    npar = rho.shape[0]
    nv = lam.shape[0]
    for i in range(nv):
        lam[i] = 1.0
    for j in range(npar):
        lo = bounds[j, 0]
        hi = bounds[j, 1]
        s = 0.0 if hi <= lo else (min(max(rho[j], lo), hi) - lo) / (hi - lo)
        for i in range(nv):
            if (i >> (npar - 1 - j)) & 1:
                lam[i] *= s
            else:
                lam[i] *= 1.0 - s


@njit(cache=True)
def table_weights(rho, tab, lam):
    """Write into ``lam`` the multilinear weights of ``rho`` in its cell of a tensor table.

    ``tab`` is ``[n_1, ..., n_p, axis_1 values, ..., axis_p values]`` (:func:`table_block`);
    the table's entries are in C order of ``(n_1, ..., n_p)``, first parameter slowest. Only
    the 2**p corners of the cell holding rho get weight. With two points per axis this is
    :func:`vertex_weights` on the box, to the last bit (same operations in the same order).
    rho is clipped to the table.

    Parameters
    ----------
    rho : ndarray, shape (npar,)
        Scheduling point.
    tab : ndarray
        Axis sizes, then axis values (each axis sorted, strictly increasing, or two equal values).
    lam : ndarray, shape (n_1 * ... * n_p,)
        Output: table weights, >= 0, summing to 1.
    """
    npar = rho.shape[0]
    for i in range(lam.shape[0]):
        lam[i] = 0.0
    cell = np.empty(npar, np.int64)
    frac = np.empty(npar)
    stride = np.empty(npar, np.int64)
    off = npar
    for j in range(npar):
        n = int(tab[j])
        lo = tab[off]
        hi = tab[off + n - 1]
        x = min(max(rho[j], lo), hi)
        k = 0
        while k < n - 2 and tab[off + k + 1] <= x:
            k += 1
        a0 = tab[off + k]
        a1 = tab[off + k + 1]
        cell[j] = k
        frac[j] = 0.0 if a1 <= a0 else (x - a0) / (a1 - a0)
        off += n
    st = 1
    for j in range(npar - 1, -1, -1):
        stride[j] = st
        st *= int(tab[j])
    for c in range(2**npar):
        w = 1.0
        idx = 0
        for j in range(npar):
            if (c >> (npar - 1 - j)) & 1:
                w *= frac[j]
                idx += (cell[j] + 1) * stride[j]
            else:
                w *= 1.0 - frac[j]
                idx += cell[j] * stride[j]
        lam[idx] += w


def table_block(axes) -> np.ndarray:
    """The kernel's table block ``[n_1, ..., n_p, axis values]`` of a tensor table.

    Parameters
    ----------
    axes : sequence of array_like
        Axis values per scheduling parameter (each >= 2 values, increasing).

    Raises
    ------
    ValueError
        An axis with fewer than two values or values that decrease.
    """
    axes = [np.asarray(a, float).ravel() for a in axes]
    for j, a in enumerate(axes):
        if a.size < 2 or np.any(np.diff(a) < 0):
            raise ValueError(f"table axis {j} must have >= 2 non-decreasing values, got {a.tolist()}")
    return np.concatenate([np.array([a.size for a in axes], float), *axes])


def box_axes(bounds) -> list[np.ndarray]:
    """The box as a table: two points (lower, upper bound) per axis.

    Parameters
    ----------
    bounds : array_like, shape (npar, 2)
        Lower and upper bound of each parameter.
    """
    return [np.asarray(b, float) for b in np.asarray(bounds, float)]


@njit(cache=True)
def _gain1(grid, table, x):
    """Brake gain at pedal x: linear in the table, clamped at its ends (:func:`ulmlpv.vehicle.numerics.bracket`)."""
    i, t = bracket(grid, grid.shape[0], x)
    return (1.0 - t) * table[i] + t * table[i + 1]


@njit(cache=True)
def _gain2(ugrid, vgrid, table, u, v):
    """Throttle gain at (pedal u, speed v): bilinear in the table, clamped at its edges."""
    i, tu = bracket(ugrid, ugrid.shape[0], u)
    j, tv = bracket(vgrid, vgrid.shape[0], v)
    return ((1 - tu) * (1 - tv) * table[i, j] + tu * (1 - tv) * table[i + 1, j]
            + (1 - tu) * tv * table[i, j + 1] + tu * tv * table[i + 1, j + 1])


@njit(cache=True)
def _filter_step(cstate, i0, i1, F, s_in):
    """z <- A_d z + B_d s_in for z = cstate[[i0, i1]]; returns (C_lp z, C_der z) of the new state."""
    z0 = cstate[i0]
    z1 = cstate[i1]
    n0 = F[0] * z0 + F[1] * z1 + F[4] * s_in
    n1 = F[2] * z0 + F[3] * z1 + F[5] * s_in
    cstate[i0] = n0
    cstate[i1] = n1
    return F[6] * n0 + F[7] * n1, F[8] * n0 + F[9] * n1


@njit(cache=True)
def _view(p, slot, n):
    off = int(p[H_OFF + slot])
    return p[off:off + n]


@njit(cache=True)
def scheduling_point(cstate, p, u_prev, v_m):
    """rho from measured signals only: the pedal gain b selected by the previous applied pedal, P_d = v_m.

    The side (throttle / brake) switches when the previous applied pedal leaves the
    hysteresis band [-band, band] and is kept inside it (state ``cstate[nx + S_MODE]``);
    b is the throttle table at (max(u_prev, u_floor), v_m) or the brake table at
    max(-u_prev, u_floor). Every entry is clipped to the design box.

    Parameters
    ----------
    cstate : ndarray
        Controller state (f8[nx + N_CSTATE_EXTRA]); its mode slot is updated.
    p : ndarray
        Controller parameters of :func:`pack_params`.
    u_prev : float
        Pedal applied over the previous sample, %.
    v_m : float
        Measured speed, m/s.

    Returns
    -------
    rho : ndarray, shape (npar,)
        (b in N/%, P_d in m/s [, 1/alpha]).
    """
    nx = int(p[H_NX])
    npar = int(p[H_NP])
    band = p[H_BAND]
    mode = cstate[nx + S_MODE]
    if u_prev > band:
        mode = 1.0
    elif u_prev < -band:
        mode = -1.0
    cstate[nx + S_MODE] = mode
    bounds = _view(p, O_BOUNDS, 2 * npar).reshape((npar, 2))
    ufloor = p[H_UFLOOR]
    ntg_u = int(p[H_NTG_U])
    ntg_v = int(p[H_NTG_V])
    nbg = int(p[H_NBG])
    if mode >= 0.0:
        tgrid = _view(p, O_TGRID, ntg_u + ntg_v)
        tg = _view(p, O_TG, ntg_u * ntg_v).reshape((ntg_u, ntg_v))
        b = _gain2(tgrid[:ntg_u], tgrid[ntg_u:], tg, max(u_prev, ufloor), v_m)
    else:
        b = _gain1(_view(p, O_BGRID, nbg), _view(p, O_BG, nbg), max(-u_prev, ufloor))
    rho = np.empty(npar)
    rho[0] = b
    rho[1] = v_m
    if npar > 2:
        rho[2] = _view(p, O_RHO_EXTRA, 1)[0]
    for j in range(npar):
        rho[j] = min(max(rho[j], bounds[j, 0]), bounds[j, 1])
    return rho


@njit(cache=True)
def lpv_schedule(cstate, p, rho):
    """The scheduling point of the LPV matrices: rho with its gain b following rises at once, falls through a lag.

    ``b_f[k] = b[k]`` if b[k] >= b_f[k-1], else ``b_f[k-1] + c (b[k] - b_f[k-1])``, c = 1 - exp(-h / tau_b)
    (``H_GAIN_SMOOTH``; c = 0 or 1: no filter), started at the first sample's b. Without it the
    matrices jump with b when the pedal crosses between throttle and brake (the two gains differ
    by 2-3x); with the LPV output far from zero (u_LPV cancelling a feedforward on a downhill
    grade) that jump is a step of the command, which the coasting band turns into a throttle/brake
    limit cycle. A rise of b (a lower controller gain, the cautious side) is taken at once, so a
    hard brake application is scheduled on the brake gain from its first sample; only the return
    to a higher gain is gradual.

    Parameters
    ----------
    cstate : ndarray
        Controller state; its ``S_B_LPV`` slot (the filtered b, <= 0 before the first sample) is updated.
    p : ndarray
        Controller parameters of :func:`pack_params`.
    rho : ndarray
        The measured scheduling point of :func:`scheduling_point`.

    Returns
    -------
    ndarray
        A copy of rho with b filtered.
    """
    nx = int(p[H_NX])
    c = p[H_GAIN_SMOOTH]
    out = rho.copy()
    if c <= 0.0 or c >= 1.0:
        return out
    bf = cstate[nx + S_B_LPV]
    bf = rho[0] if (bf <= 0.0 or rho[0] >= bf) else bf + c * (rho[0] - bf)
    cstate[nx + S_B_LPV] = bf
    out[0] = bf
    return out


@njit(cache=True)
def _frozen_controller(p, rho):
    """(A, B, C, D) of the LPV controller at rho: the table's matrices weighted by :func:`table_weights`."""
    nx = int(p[H_NX])
    nv = int(p[H_NV])
    npar = int(p[H_NP])
    sizes = _view(p, O_TABLE, npar)
    ntab = npar
    for j in range(npar):
        ntab += int(sizes[j])
    lam = np.empty(nv)
    table_weights(rho, _view(p, O_TABLE, ntab), lam)
    ny = max(int(p[H_NY]), 1)
    Af = _view(p, O_A, nv * nx * nx)
    Bf = _view(p, O_B, nv * nx * ny)
    Cf = _view(p, O_C, nv * nx)
    Df = _view(p, O_D, nv * ny)
    A = np.zeros(nx * nx)
    B = np.zeros(nx * ny)
    C = np.zeros(nx)
    D = np.zeros(ny)
    # flat element loops, vertex by vertex: "A += li * Av[i]" allocated a temporary per vertex
    # and matrix every sample, and 3-d indexing kept the loops from vectorising (0.6 -> 0.4 us)
    for i in range(nv):
        li = lam[i]
        if li == 0.0:
            continue
        o = i * nx * nx
        for e in range(nx * nx):
            A[e] += li * Af[o + e]
        o = i * nx * ny
        for e in range(nx * ny):
            B[e] += li * Bf[o + e]
        o = i * nx
        for e in range(nx):
            C[e] += li * Cf[o + e]
        o = i * ny
        for e in range(ny):
            D[e] += li * Df[o + e]
    return A.reshape((nx, nx)), B.reshape((nx, ny)), C, D


@njit(cache=True)
def trapezoid_step(A, B, x, y, h):
    """x <- (I - h/2 A)^-1 ((I + h/2 A) x + h B y), the trapezoidal step of x' = A x + B y, in place.

    Parameters
    ----------
    A : ndarray, shape (nx, nx)
        Frozen state matrix, 1/s; overwritten (it holds I - h/2 A on return).
    B : ndarray, shape (nx, ny)
        Frozen input matrix.
    x : ndarray, shape (nx,)
        State, updated in place.
    y : ndarray, shape (ny,)
        Input held over the step.
    h : float
        Step, s.
    """
    nx = x.shape[0]
    hh = 0.5 * h
    rhs = np.empty(nx)
    for r in range(nx):
        ax = 0.0
        for c in range(nx):
            ax += A[r, c] * x[c]
        by = 0.0
        for c in range(y.shape[0]):
            by += B[r, c] * y[c]
        rhs[r] = x[r] + hh * ax + h * by
    for r in range(nx):
        for c in range(nx):
            A[r, c] = (1.0 if r == c else 0.0) - hh * A[r, c]
    lu_solve(A, rhs)
    for r in range(nx):
        x[r] = rhs[r]


@njit(cache=True)
def _pedal_model_step(cstate, p, u_prev):
    """G's two pedal inputs this sample: (u[k-1], u_nomref[k-1]) without a pedal model, else their
    pedal-model outputs p[k-1] (:mod:`ulmlpv.ulm.pedal`), whose lags then take in u[k-1], u_nomref[k-1]."""
    nx = int(p[H_NX])
    n_prev = cstate[nx + S_UNOM_PREV]
    c_t = p[H_PEDAL_CT]
    if c_t <= 0.0:
        return u_prev, n_prev
    c_b = p[H_PEDAL_CB]
    u_in = cstate[nx + S_PU_T] + cstate[nx + S_PU_B]
    n_in = cstate[nx + S_PN_T] + cstate[nx + S_PN_B]
    cstate[nx + S_PU_T], cstate[nx + S_PU_B] = split_step(cstate[nx + S_PU_T], cstate[nx + S_PU_B], u_prev, c_t, c_b)
    cstate[nx + S_PN_T], cstate[nx + S_PN_B] = split_step(cstate[nx + S_PN_T], cstate[nx + S_PN_B], n_prev, c_t, c_b)
    return u_in, n_in


@njit(cache=True)
def _ulm_step(cstate, p, meas, rho0, u_nomref):
    """The ULM's filters and estimate for this sample; returns (u_ULM %, Delta_hat m/s^2, hold flag)."""
    nx = int(p[H_NX])
    h = p[H_H]
    a_ref = meas[M_AREF]
    v_m = meas[M_VM]
    a_m = meas[M_AM]
    u_prev = meas[M_UPREV]
    hold = 0.0
    ap = p[H_AP]
    if p[H_ALPHA_RATIO] > 0.0:
        ap = alpha_following_gain(rho0, p[H_MASS], p[H_ALPHA_RATIO])
    F = _view(p, O_FILT, N_FILT)
    u_in, n_in = _pedal_model_step(cstate, p, u_prev)
    g, _ = _filter_step(cstate, nx + S_ZU0, nx + S_ZU1, F, u_in)
    gn, _ = _filter_step(cstate, nx + S_ZN0, nx + S_ZN1, F, n_in)
    acc = int(p[H_ACC_MODE])
    if acc == 0:
        dh = delta_hat(a_m, a_ref, g, gn, ap)
    else:
        ya_lp, ya_der = _filter_step(cstate, nx + S_ZA0, nx + S_ZA1, F, cstate[nx + S_SA_PREV])
        yr, _ = _filter_step(cstate, nx + S_ZR0, nx + S_ZR1, F, cstate[nx + S_AREF_PREV])
        dh = delta_hat(ya_lp if acc == 1 else ya_der, yr, g, gn, ap)
        cstate[nx + S_SA_PREV] = a_m if acc == 1 else v_m
        cstate[nx + S_AREF_PREV] = a_ref
    if p[H_SHIFT_HOLD] >= 0.0:
        shifting = meas[M_SHIFT] > 0.5 or (cstate[nx + S_GEAR_PREV] > 0.0 and meas[M_GEAR] != cstate[nx + S_GEAR_PREV])
        dh, cstate[nx + S_HOLD_TIMER], cstate[nx + S_DH_HELD], hold = held_estimate(
            dh, cstate[nx + S_DH_HELD], cstate[nx + S_HOLD_TIMER], shifting, p[H_SHIFT_HOLD], p[H_SHIFT_RELEASE], h)
    cstate[nx + S_GEAR_PREV] = meas[M_GEAR]
    return p[H_CFF] * u_nomref - dh / ap, dh, hold


@njit(cache=True)
def controller_kernel(cstate, p, meas, out):
    """One controller sample: u = u_LPV + u_ULM + c_add u_nomref (module docstring).

    Parameters
    ----------
    cstate : ndarray
        Controller state, f8[nx + N_CSTATE_EXTRA] (:meth:`KernelController.initial_state`), updated in place.
    p : ndarray
        Controller parameters of :func:`pack_params`.
    meas : ndarray
        Measurement vector, laid out as :mod:`ulmlpv.boundary` defines (``meas[M_EXTRA]`` = u_nomref, %).
    out : ndarray
        Output, f8[1 + len(OUT_NAMES)]: the pedal command (%) and the signals of ``OUT_NAMES``.
    """
    nx = int(p[H_NX])
    h = p[H_H]
    v_ref = meas[M_VREF]
    a_ref = meas[M_AREF]
    v_m = meas[M_VM]
    a_m = meas[M_AM]
    u_prev = meas[M_UPREV]
    u_nomref = meas[M_EXTRA] if meas.shape[0] > M_EXTRA else 0.0

    rho = scheduling_point(cstate, p, u_prev, v_m)
    rho_lpv = lpv_schedule(cstate, p, rho)
    # interpolated controller; y = [v_ref - v_m (, a_ref - a_m)]
    A, B, C, D = _frozen_controller(p, rho_lpv)
    ny = B.shape[1]
    x = cstate[:nx]
    yv = np.empty(ny)
    yv[0] = v_ref - v_m
    if ny > 1:
        yv[1] = a_ref - a_m
    y = yv[0]
    u_lpv = 0.0
    for j in range(ny):
        u_lpv += D[j] * yv[j]
    for i in range(nx):
        u_lpv += C[i] * x[i]

    u_ulm = 0.0
    dh = 0.0
    hold = 0.0
    if p[H_USE_ULM] > 0.0:
        u_ulm, dh, hold = _ulm_step(cstate, p, meas, rho[0], u_nomref)
    cstate[nx + S_UNOM_PREV] = u_nomref
    u_ff = p[H_CADD] * u_nomref
    u = u_lpv + u_ulm + u_ff

    # LPV state update (trapezoidal), held while saturating in the error's direction
    if not ((u > PEDAL_LIMIT_PCT and y > 0.0) or (u < -PEDAL_LIMIT_PCT and y < 0.0)):
        trapezoid_step(A, B, x, yv, h)
    out[0] = u
    out[1] = u_lpv
    out[2] = u_ulm
    out[3] = u_ff
    out[4] = rho_lpv[0]
    out[5] = rho[1]
    out[6] = dh
    out[7] = hold


@dataclass
class GainTables:
    """Pedal-to-force gains for run-time scheduling (N per % pedal).

    throttle[i, j] at pedal ``pedal[i]`` (%) and speed ``speed[j]`` (m/s); brake[i] at ``brake_pedal[i]``.
    """

    pedal: np.ndarray
    speed: np.ndarray
    throttle: np.ndarray
    brake_pedal: np.ndarray
    brake: np.ndarray


@dataclass(frozen=True)
class UlmRuntime:
    """How the ULM runs in the kernel (what the synthesis does not record).

    Parameters
    ----------
    form : str
        Law form, "feedforward" (c_ff = 1) or "disturbance" (c_ff = 0).
    phi : float
        Pole of the first-order filter recursion, used when ``filter`` is None.
    filter : tuple of ndarray or None
        The filter G at h as (A_d, B_d, C_lp, C_der) of :meth:`ulmlpv.ulm.filters.UlmFilter.discrete`.
    acceleration : str
        The ULM's acceleration signal: "raw" a_m, "filtered" a_m through G, "estimated" G_f[v_m].
    shift_hold : float or None
        Hold Delta_hat during shifts and this long after, s (None: no shift handling).
    shift_release : float
        After the hold, ramp Delta_hat linearly back onto the live estimate over this long, s (0: a step).
    alpha_gain_ratio : float or None
        r > 0: alpha_pct = r b / m follows the pedal gain (needs ``mass``); None: alpha fixed or scheduled.
    mass : float
        Vehicle mass of the nominal model, kg (only with ``alpha_gain_ratio``).
    pedal_taus : (float, float) or None
        The ULM's pedal model: throttle and brake lags (s) in front of G's pedal inputs
        (:mod:`ulmlpv.ulm.pedal`); None: none.
    """

    form: str = "feedforward"
    phi: float = 0.0
    filter: tuple | None = None
    acceleration: str = "raw"
    shift_hold: float | None = None
    shift_release: float = 0.0
    alpha_gain_ratio: float | None = None
    mass: float = 0.0
    pedal_taus: tuple[float, float] | None = None


@dataclass(frozen=True)
class VertexControllers:
    """The controllers the kernel interpolates: one per box vertex, or per point of a table.

    Parameters
    ----------
    A, B, C, D : array_like
        Shapes (nv, nx, nx), (nv, nx, ny), (nv, 1, nx), (nv, 1, ny), input filter included;
        ny = 1, or 2 for the 2-DOF baseline; nv = 2**npar, or the size of the table ``axes``.
    bounds : array_like, shape (npar, 2)
        Scheduling box, vertex order of :func:`ulmlpv.synthesis.box_vertices`; rho is clipped to it.
    axes : sequence of array_like or None
        A tensor table of controllers (a grid design): axis values per parameter, the matrices
        in C order of the table (:func:`table_weights`); None: the box vertices.
    """

    A: object
    B: object
    C: object
    D: object
    bounds: object
    axes: object = None


def pack_params(controllers: VertexControllers, tables: GainTables, *, h: float, ulm: UlmRuntime | None = None,
                alpha: float = 1.0, rho_extra: float | None = None, add_ff: bool = False, band: float = 0.5,
                u_floor: float = 5.0, gain_tau: float = 0.0) -> np.ndarray:
    """Flatten a controller into the kernel's parameter vector (header ``H_*``, blocks ``O_*``).

    Parameters
    ----------
    controllers : VertexControllers
        The matrices to interpolate and their box (or table).
    tables : GainTables
        Pedal-to-force gains for the run-time scheduling, N/%.
    h : float
        Controller sample time, s.
    ulm : UlmRuntime or None
        Run the ULM (u_ULM) beside the LPV part with these settings; None: the LPV part alone.
    alpha : float
        ULM alpha, paper units (m/s^2 per full pedal).
    rho_extra : float or None
        Frozen third scheduling value (1/alpha of a design scheduled over alpha); None: none.
    add_ff : bool
        Add u_nomref to the command.
    band : float
        Hysteresis half-width of the throttle / brake side, %.
    u_floor : float
        Pedal floor of the gain lookups, %.
    gain_tau : float
        Time constant of the lag on falls of the gain b that schedules the LPV matrices, s (rises
        are taken at once; 0: unfiltered; :func:`lpv_schedule`). The ULM's alpha follows the unfiltered b.

    Raises
    ------
    ValueError
        A vertex count that is not 2**npar (or the table's size), a filter of order > 2, a
        non-positive ratio or mass, or a negative ``shift_release`` or ``gain_tau``.

    Examples
    --------
    >>> import numpy as np
    >>> from ulmlpv.design.scheduled import H_NV, H_USE_ULM, GainTables, UlmRuntime, VertexControllers, pack_params
    >>> tables = GainTables(np.array([0.0, 100.0]), np.array([0.0, 40.0]), np.full((2, 2), 60.0),
    ...                     np.array([0.0, 100.0]), np.full(2, 120.0))
    >>> K = VertexControllers(np.zeros((4, 1, 1)), np.zeros((4, 1, 1)), np.zeros((4, 1, 1)), np.ones((4, 1, 1)),
    ...                       [[10.0, 200.0], [1.0, 40.0]])
    >>> p = pack_params(K, tables, h=0.01, ulm=UlmRuntime(phi=0.9), alpha=5.0)
    >>> int(p[H_NV]), bool(p[H_USE_ULM])
    (4, True)
    """
    u = ulm if ulm is not None else UlmRuntime()
    phi, ulm_filter = u.phi, u.filter
    Av = np.ascontiguousarray(controllers.A, float)
    nv, nx, _ = Av.shape
    ny = np.asarray(controllers.B).size // (nv * nx)  # measurements: 1, or 2 for the 2-DOF baseline
    Bv = np.asarray(controllers.B, float).reshape(nv, nx, ny)
    Cv = np.asarray(controllers.C, float).reshape(nv, nx)
    Dv = np.asarray(controllers.D, float).reshape(nv, ny)
    bounds = np.asarray(controllers.bounds, float)
    npar = bounds.shape[0]
    axes = controllers.axes
    if axes is None:
        if nv != 2**npar:
            raise ValueError(f"{nv} vertices for {npar} scheduling parameters (expected {2**npar})")
        axes = box_axes(bounds)
    tab = table_block(axes)
    if len(axes) != npar or nv != int(np.prod(tab[:npar])):
        raise ValueError(f"{nv} controllers for a table of {len(axes)} axes "
                         f"({' x '.join(str(int(n)) for n in tab[:len(axes)])}), {npar} scheduling parameters")
    blocks = [
        bounds.ravel(), Av.ravel(), Bv.ravel(), Cv.ravel(), Dv.ravel(),
        np.asarray(tables.throttle, float).ravel(),
        np.concatenate([tables.pedal, tables.speed]).astype(float),
        np.asarray(tables.brake, float), np.asarray(tables.brake_pedal, float),
        np.array([rho_extra if rho_extra is not None else 0.0]),
        _filter_block(phi, ulm_filter),
        tab,
    ]
    p = np.zeros(HEADER)
    p[H_NX], p[H_NV], p[H_NP], p[H_NY] = nx, nv, npar, ny
    p[H_USE_ULM] = 1.0 if ulm is not None else 0.0
    p[H_CFF] = FORMS[u.form]
    p[H_CADD] = 1.0 if add_ff else 0.0
    p[H_PHI] = phi
    p[H_AP] = alpha_pct(alpha)
    p[H_BAND] = band
    p[H_H] = h
    p[H_UFLOOR] = u_floor
    p[H_SHIFT_HOLD] = -1.0 if u.shift_hold is None else float(u.shift_hold)
    if not u.shift_release >= 0.0:
        raise ValueError(f"shift_release must be >= 0 s, got {u.shift_release}")
    p[H_SHIFT_RELEASE] = float(u.shift_release)
    if not gain_tau >= 0.0:
        raise ValueError(f"gain_tau must be >= 0 s, got {gain_tau}")
    p[H_GAIN_SMOOTH] = 1.0 - math.exp(-h / gain_tau) if gain_tau > 0.0 else 0.0
    p[H_ACC_MODE] = ACC_MODES[u.acceleration]
    if u.alpha_gain_ratio is not None:
        if not (u.alpha_gain_ratio > 0 and u.mass > 0):
            raise ValueError("alpha_gain_ratio and mass must be positive")
        p[H_ALPHA_RATIO] = u.alpha_gain_ratio
        p[H_MASS] = u.mass
    if u.pedal_taus is not None:
        p[H_PEDAL_CT], p[H_PEDAL_CB] = (pedal_gain(h, float(t)) for t in u.pedal_taus)
    p[H_NTG_U] = len(tables.pedal)
    p[H_NTG_V] = len(tables.speed)
    p[H_NBG] = len(tables.brake_pedal)
    off = HEADER
    for slot, blk in enumerate(blocks):
        p[H_OFF + slot] = off
        off += blk.size
    return np.concatenate([p, *blocks])


def _filter_block(phi: float, ulm_filter) -> np.ndarray:
    """[A_d (2x2 row-major), B_d (2), C_lp (2), C_der (2)], an order-1 filter padded with zeros."""
    if ulm_filter is None:
        Ad, Bd, Clp, Cder = np.array([[phi]]), np.array([1.0 - phi]), np.array([1.0]), np.array([0.0])
    else:
        Ad, Bd, Clp, Cder = (np.asarray(a, float) for a in ulm_filter)
    q = Ad.shape[0]
    if q not in (1, 2):
        raise ValueError(f"the ULM filter must be of order 1 or 2, got {q}")
    A2 = np.zeros((2, 2))
    A2[:q, :q] = Ad
    out = np.zeros(N_FILT)
    out[:4] = A2.ravel()
    out[4:4 + q] = np.ravel(Bd)
    out[6:6 + q] = np.ravel(Clp)
    out[8:8 + q] = np.ravel(Cder)
    return out


class KernelController:
    """A controller of the simulator's protocol built from packed parameters.

    Parameters
    ----------
    name : str
        Label in logs, tables and figures.
    h : float
        Controller sample time, s.
    params : ndarray
        From :func:`pack_params`.
    u_nomref : callable or None
        ``u_nomref(profile) -> (n,)`` array at the controller rate (the nominal inverse of the
        reference); None when the controller uses no feedforward.
    """

    out_names = OUT_NAMES

    def __init__(self, name: str, h: float, params: np.ndarray, u_nomref=None):
        self.name = name
        self.h = h
        self.params = params
        self.kernel = controller_kernel
        self._u_nomref = u_nomref

    @property
    def nx(self) -> int:
        return int(self.params[H_NX])

    @property
    def uses_feedforward(self) -> bool:
        """Whether the controller reads u_nomref, the nominal inverse of the reference (``meas[M_EXTRA]``)."""
        return self._u_nomref is not None

    def initial_state(self, v0: float) -> np.ndarray:
        """The kernel state at the start of a run: LPV and filter states at rest, throttle side.

        Parameters
        ----------
        v0 : float
            Start speed, m/s (with the "estimated" acceleration, G_f's speed filter starts at rest at v0).
        """
        nx = self.nx
        s = np.zeros(nx + N_CSTATE_EXTRA)
        s[nx + S_MODE] = 1.0  # start in throttle mode
        if int(self.params[H_ACC_MODE]) == ACC_MODES["estimated"]:
            # G_f's speed filter starts at rest at v0 (no fake acceleration at t = 0)
            # (I - A_d) z = B_d v0 by Cramer's rule, as the exported C kernel solves it (ulmlpv.export)
            off = int(self.params[H_OFF + O_FILT])
            F = self.params[off:off + N_FILT]
            a, b, c, d = 1.0 - F[0], -F[1], -F[2], 1.0 - F[3]
            r0, r1 = F[4] * v0, F[5] * v0
            det = a * d - b * c
            s[nx + S_ZA0], s[nx + S_ZA1], s[nx + S_SA_PREV] = (d * r0 - b * r1) / det, (a * r1 - c * r0) / det, v0
        return s

    def reference_extras(self, profile) -> np.ndarray:
        """u_nomref (%) as the one extra channel, shape (n, 1); zeros without a nominal inverse.

        Parameters
        ----------
        profile : Profile
            The reference at the controller's h.
        """
        n = len(profile.t)
        if self._u_nomref is None:
            return np.zeros((n, 1))
        return np.asarray(self._u_nomref(profile), float).reshape(n, 1)
