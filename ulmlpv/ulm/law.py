"""The error-based ultra-local model law (paper eqs. 7-9; docs/method.md §3), as one equation.

Conventions (kept everywhere in ulmlpv):

* output y = v (m/s), derivative order nu = 1;
* tracking error ``e = v_ref - v`` (the paper's eq. 9 sign); the ULM's own
  error derivative is written ``a_m - a_ref``;
* pedal u in percent, signed, in [-100, 100]; ``alpha`` is given in the
  paper's units, m/s^2 per *full* pedal (the paper normalises the pedal to 1,
  Fig. 7), so inside the law ``alpha_pct = alpha / 100`` (m/s^2 per %);
* ``a_m`` is the measured longitudinal acceleration: an accelerometer's specific force
  dv/dt + g sin(grade) = (F_propulsion - F_resistance)/m. It does *not* see the grade as a
  disturbance (docs/method.md §3, corrected): Delta_hat cannot absorb it, the LPV integral must.

The law at controller sample k (``G`` the one causal filter G_u of
:mod:`ulmlpv.ulm.filters`, applied to the past *applied* pedal and to u_nomref)::

    Delta_hat[k] = (a_m[k] - a_ref[k]) - alpha_pct * (G[u_applied][k] - G[u_nomref][k])
    u_ULM[k]     = c_ff * u_nomref[k] - Delta_hat[k] / alpha_pct
    u[k]         = sat(u_ULM[k] + u_LPV[k])

Two run-time refinements (a car's controller needs them; neither changes the frozen law):

* alpha following the pedal gain: ``alpha_pct = r b / m`` (:func:`alpha_following_gain`),
  b the scheduled pedal-to-force gain (N/%) and m the nominal mass, so that the ULM loop
  gain b / (m alpha_pct) is the constant 1/r in every gear, throttling or braking;
* shift hold (:func:`held_estimate`): during a gear shift Delta_hat is frozen, so the
  torque interruption is not "cancelled" with the brake, and afterwards it is ramped back
  onto the live estimate (no step in u_ULM when the hold ends).

``c_ff = 1`` is the default "feedforward" form; ``c_ff = 0`` is the paper's
eq. 20 placement ("disturbance" form), in which the ULM loop integrates
-u_nomref and the LPV controller must reject it. If u_nomref were not passed
through the same G the nominal feedforward would cancel and the law would
silently become the original Fliess-Join iP law; :func:`ulm_law_rows` makes that
impossible by construction (one filter row C_lp on both) and the tests check it.
"""

from __future__ import annotations

import numpy as np

from ulmlpv.jit import njit  # the scalar law is compiled into the closed-loop kernel

FORMS = {"feedforward": 1.0, "disturbance": 0.0}


#: Percent per full pedal: the paper normalises the pedal to 1 (Fig. 7), ulmlpv runs it in %.
PCT_PER_FULL_PEDAL = 100.0


def alpha_pct(alpha: float) -> float:
    """alpha in m/s^2 per % pedal from the paper's m/s^2 per full pedal.

    Parameters
    ----------
    alpha : float
        m/s^2 per full pedal.
    """
    return alpha / PCT_PER_FULL_PEDAL


@njit(cache=True)
def delta_hat(a_m: float, a_ref: float, g_u: float, g_nom: float, alpha_pct: float) -> float:
    """Estimate of Delta = F - F_nom (m/s^2) from the error dynamics edot = Delta + alpha u_tilde.

    Parameters
    ----------
    a_m : float
        Measured longitudinal acceleration, m/s^2.
    a_ref : float
        Reference acceleration, m/s^2.
    g_u : float
        G_u of the past applied pedal, %.
    g_nom : float
        G_u of u_nomref, %.
    alpha_pct : float
        ULM gain, m/s^2 per % pedal.
    """
    return (a_m - a_ref) - alpha_pct * (g_u - g_nom)


@njit(cache=True)
def ulm_control(a_m: float, a_ref: float, u_nomref: float, g_u: float, g_nom: float, alpha_pct: float,
                c_ff: float) -> float:
    """u_ULM (% pedal) of the law above.

    Parameters
    ----------
    a_m : float
        Measured longitudinal acceleration, m/s^2.
    a_ref : float
        Reference acceleration, m/s^2.
    u_nomref : float
        Nominal reference pedal (feedforward), %.
    g_u : float
        G_u of the past applied pedal, %.
    g_nom : float
        G_u of u_nomref, %.
    alpha_pct : float
        ULM gain, m/s^2 per % pedal.
    c_ff : float
        Feedforward coefficient of u_nomref (:data:`FORMS`: 1 feedforward, 0 disturbance).
    """
    return c_ff * u_nomref - delta_hat(a_m, a_ref, g_u, g_nom, alpha_pct) / alpha_pct


@njit(cache=True)
def alpha_following_gain(b: float, mass: float, ratio: float) -> float:
    """alpha_pct = ratio * b / mass (m/s^2 per %): the ULM loop gain b/(m alpha_pct) is 1/ratio.

    b in N per % pedal, mass in kg, ratio dimensionless (> 0).
    """
    return ratio * b / mass


@njit(cache=True)
def held_estimate(dh: float, dh_used: float, timer: float, shifting: bool, hold_after: float, release: float,
                  h: float) -> tuple[float, float, float, float]:
    """Delta_hat frozen during a shift and ``hold_after`` seconds after it, then ramped back in.

    While the TCU flags a shift and ``hold_after`` s after, the estimate used stays at its last
    value. Over the following ``release`` s it is moved linearly onto the live estimate: each
    sample closes the fraction h / (remaining release time) of the gap, so the live value is
    reached exactly at the end and a live estimate that moves during the release is followed.
    With ``release`` = 0 the live estimate returns as a step (what the filters accumulated
    during the hold, the shift's torque dip and its overshoot, enters u_ULM at once).

    Parameters
    ----------
    dh : float
        This sample's (live) estimate, m/s^2.
    dh_used : float
        The estimate used at the previous sample, m/s^2 (state).
    timer : float
        Remaining hold + release time, s (state).
    shifting : bool
        The TCU's shift-in-progress flag (or a gear change) this sample.
    hold_after : float
        Hold after the shift ends, s.
    release : float
        Length of the linear return onto the live estimate after the hold, s (0 = a step).
    h : float
        The controller sample time, s.

    Returns
    -------
    (estimate used, new timer, new dh_used, hold weight)
        The hold weight is 1.0 while holding, the remaining fraction of the gap (0..1) during
        the release, 0.0 otherwise.
    """
    if shifting:
        timer = hold_after + release + h
    if timer > release + 0.5 * h:
        return dh_used, max(timer - h, 0.0), dh_used, 1.0
    if timer > 0.5 * h:
        used = dh_used + (h / timer) * (dh - dh_used)
        return used, max(timer - h, 0.0), used, (timer - h) / max(release, h)
    return dh, 0.0, dh, 0.0


ACCELERATION_MODES = ("raw", "filtered", "estimated")


def ulm_law_rows(Ca: np.ndarray, Da: np.ndarray, alpha_pct_value: float, form: str, Clp: np.ndarray,
                 Cder: np.ndarray, mode: str) -> tuple[np.ndarray, np.ndarray]:
    """The law with the filter family G (:class:`ulmlpv.ulm.filters.UlmFilter`) as u = G_x X + G_w w + u_LPV.

    ``X = [x_p (n_p); z_u (q); z_n (q); z_a (q); z_r (q)]`` (z_a, z_r only when ``mode`` is not
    "raw"), ``w = [a_ref; u_nomref; d]``::

        u = c_ff u_nomref + C_lp z_u - C_lp z_n - edot_hat / alpha_pct + u_LPV
        edot_hat = a_m - a_ref                      mode "raw"       (a_m = Ca x_p + Da d)
                 = C_lp z_a - C_lp z_r              mode "filtered"  (z_a filters a_m, z_r a_ref)
                 = C_der z_a - C_lp z_r             mode "estimated" (z_a filters the speed v: G_f[v])

    Parameters
    ----------
    Ca : (1, n_p) array; Da : (1, 1) array
        a_m = Ca x_p + Da d.
    alpha_pct_value : float
        alpha in m/s^2 per % pedal.
    form : {"feedforward", "disturbance"}
    Clp, Cder : (q,) arrays
        Low-pass and derivative output rows of the filter state.
    mode : {"raw", "filtered", "estimated"}
    """
    if mode not in ACCELERATION_MODES:
        raise ValueError(f"unknown acceleration mode {mode!r}")
    a = alpha_pct_value
    Ca = np.atleast_2d(Ca)
    q = len(Clp)
    n_p = Ca.shape[1]
    nf = 4 if mode != "raw" else 2
    Gx = np.zeros((1, n_p + nf * q))
    Gw = np.zeros((1, 3))
    Gx[0, n_p:n_p + q] = Clp
    Gx[0, n_p + q:n_p + 2 * q] = -np.asarray(Clp)
    Gw[0, 1] = FORMS[form]
    if mode == "raw":
        Gx[0, :n_p] = -Ca[0] / a
        Gw[0, 0] = 1.0 / a
        Gw[0, 2] = -float(np.asarray(Da).ravel()[0]) / a
    else:
        Gx[0, n_p + 2 * q:n_p + 3 * q] = -np.asarray(Clp if mode == "filtered" else Cder) / a
        Gx[0, n_p + 3 * q:] = np.asarray(Clp) / a
    return Gx, Gw

