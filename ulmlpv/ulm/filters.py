"""Filters of the error-based ultra-local model.

G_u  the one causal filter applied both to the past applied pedal and to
     u_nomref (DESIGN §3). ``kind="delay"``: a one-sample delay; ``kind="lag"``:
     a first-order lag of time constant tau, discretised exactly (ZOH) and
     *always* including the one-sample delay of paper Fig. 4. Discrete recursion
     at the controller sample time h::

         g[k] = phi * g[k-1] + (1 - phi) * u[k-1],   phi = exp(-h/tau)  (0 for delay)

G_f  the derivative filter of paper eqs. 18-19, for when acceleration is not
     measured: G_f(s) = s / (T^2 s^2 + 2 T s + 1).
"""

from __future__ import annotations

import math

import numpy as np


def lag_pole(h: float, kind: str, tau: float) -> float:
    """phi of the discrete G_u recursion (dimensionless, in [0, 1))."""
    if kind == "delay":
        return 0.0
    if kind == "lag":
        if tau <= 0 or h <= 0:
            raise ValueError("tau and h must be positive")
        return math.exp(-h / tau)
    raise ValueError(f"unknown G_u kind {kind!r}")


def equivalent_tau(h: float, kind: str, tau: float) -> float:
    """Time constant of the continuous lag that has the discrete loop's integral gain.

    In the ULM loop u = G_u[u] + s the discrete filter accumulates
    (1 - phi) * s per sample, a rate (1 - phi)/h; a continuous lag tau_eq gives
    s/tau_eq. Matching: tau_eq = h / (1 - exp(-h/tau)). For tau = h this is
    1.58 h, not h: a continuous model with tau would overstate the gain by 1.58x.
    """
    return h / (1.0 - lag_pole(h, kind, tau))


def derivative_filter(T: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """State-space (A, B, C) of G_f(s) = s / (T^2 s^2 + 2 T s + 1) (paper eq. 19).

    Returns the realisation of eq. 19: the first state is the derivative
    estimate (C = [1, 0]); the second state times -T^2 is a low-passed copy
    of the input.
    """
    if T <= 0:
        raise ValueError("T must be positive")
    A = np.array([[-2.0 / T, 1.0], [-1.0 / T**2, 0.0]])
    B = np.array([[1.0 / T**2], [0.0]])
    C = np.array([[1.0, 0.0]])
    return A, B, C
