"""The ULM's pedal (actuator) model: the plant's identified pedal lag inside the predicted path.

The ULM reads the acceleration the pedal did not explain, Delta_hat = G[a_m - a_ref] -
alpha (G[u] - G[u_nomref]) (:mod:`ulmlpv.ulm.law`). The truth plant answers the pedal through
its actuator (engine torque build-up, brake hydraulics), G[a_m] lags G[u] by that much, and a
fast pedal cut then reads as a surplus of acceleration. With a pedal model P the predicted
path is alpha G[P[u]] instead: both pedal inputs of G (the applied pedal and u_nomref) first
pass through P, a first-order lag per side, as the plant has one actuator per pedal::

    P[u] = P_t[max(u, 0)] + P_b[min(u, 0)]       P_t(s) = 1/(T_t s + 1),  P_b(s) = 1/(T_b s + 1)

Discrete form at the controller sample time h (ZOH: the pedal is held over the sample, as the
plant gets it), p[k] the lag's output after the input of sample k-1::

    p[k] = p[k-1] + c (u[k-1] - p[k-1]),     c = 1 - exp(-h/T)

and G reads p[k-1], so that its pedal input is aligned with its acceleration input a_m[k-1]
(F[k-1], the force of the design model, is b p[k-1] when T is the plant's lag).
The continuous model for synthesis is the lag with the discrete one's mean delay,
``h / c`` (:func:`ulmlpv.ulm.filters.equivalent_tau`).
"""

from __future__ import annotations

import math

from ulmlpv.jit import njit
from ulmlpv.ulm.filters import equivalent_tau, lag_pole

PEDAL_MODELS = ("none", "identified")


def pedal_gain(h: float, tau: float) -> float:
    """c = 1 - exp(-h/tau) of the discrete pedal lag (dimensionless, in (0, 1]).

    Parameters
    ----------
    h : float
        Controller sample time, s (> 0).
    tau : float
        Time constant of the pedal lag, s (> 0).
    """
    return 1.0 - lag_pole(h, "lag", tau)  # the discrete lag of G_u's own "lag" kind


def continuous_tau(h: float, tau: float) -> float:
    """Time constant (s) of the continuous lag with the discrete pedal lag's mean delay, h / c.

    Parameters
    ----------
    h : float
        Controller sample time, s.
    tau : float
        Time constant of the discrete pedal lag, s.
    """
    return equivalent_tau(h, "lag", tau)


@njit(cache=True)
def split_step(p_t: float, p_b: float, u_prev: float, c_t: float, c_b: float) -> tuple[float, float]:
    """One sample of P per side: the throttle part of u_prev into P_t, the brake part into P_b.

    Parameters
    ----------
    p_t, p_b : float
        Throttle and brake lag outputs of the previous sample, % pedal (p_b <= 0).
    u_prev : float
        The lags' input of the previous sample (signed pedal), %.
    c_t, c_b : float
        :func:`pedal_gain` of the throttle and the brake lag.

    Returns
    -------
    (p_t, p_b) : tuple of float
        The new outputs; P[u] = p_t + p_b.
    """
    return p_t + c_t * (max(u_prev, 0.0) - p_t), p_b + c_b * (min(u_prev, 0.0) - p_b)


def identified_lags(meta: dict, fallback: float) -> tuple[float, float]:
    """(T_throttle, T_brake) of an identified nominal model (s), or ``fallback`` for both.

    Parameters
    ----------
    meta : dict
        :attr:`ulmlpv.vehicle.nominal.NominalModel.meta` (the step tests' ``T_throttle``, ``T_brake``).
    fallback : float
        The nominal model's one T, s (a model read from a file may not carry the two lags).
    """
    lags = [x for x in (meta.get("T_throttle"), meta.get("T_brake"))
            if isinstance(x, (int, float)) and math.isfinite(x) and x > 0]
    if len(lags) == 2:
        return float(lags[0]), float(lags[1])
    return float(fallback), float(fallback)
