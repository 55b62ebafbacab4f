"""Weights as state-space blocks: SISO transfer functions num(s)/den(s) -> (A, B, C, D).

Small pure functions on arrays (scipy.signal style); no python-control objects
are needed to build the generalised plant, which keeps it fast and exact.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class SSBlock:
    """A continuous-time LTI block x' = A x + B u, y = C x + D u (SISO unless shapes say otherwise)."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray

    @property
    def n(self) -> int:
        return self.A.shape[0]


def tf_block(num, den) -> SSBlock:
    """Controllable canonical realisation of num(s)/den(s) (coefficients in descending powers).

    Parameters
    ----------
    num, den : array_like
        Numerator and denominator coefficients, highest power first.

    Raises
    ------
    ValueError
        For an improper transfer function or a zero denominator.
    """
    num = np.trim_zeros(np.atleast_1d(np.asarray(num, float)), "f")
    den = np.trim_zeros(np.atleast_1d(np.asarray(den, float)), "f")
    if den.size == 0:
        raise ValueError("denominator is zero")
    if num.size == 0:
        num = np.zeros(1)
    if num.size > den.size:
        raise ValueError("weight is improper (deg num > deg den)")
    num, den = num / den[0], den / den[0]
    n = den.size - 1
    num = np.concatenate([np.zeros(den.size - num.size), num])
    d = num[0]
    if n == 0:
        return SSBlock(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.array([[d]]))
    # strictly proper remainder b(s) = num - d*den, of degree < n
    b = (num - d * den)[1:]
    A = np.zeros((n, n))
    A[0, :] = -den[1:]
    A[1:, :-1] = np.eye(n - 1)
    B = np.zeros((n, 1))
    B[0, 0] = 1.0
    C = b.reshape(1, n)
    return SSBlock(A, B, C, np.array([[d]]))


def tf_eval(num, den, w: np.ndarray) -> np.ndarray:
    """Frequency response num(jw)/den(jw).

    Parameters
    ----------
    num, den : array_like
        Coefficients, highest power first.
    w : ndarray
        Frequencies, rad/s.
    """
    s = 1j * np.asarray(w, float)
    return np.polyval(num, s) / np.polyval(den, s)


