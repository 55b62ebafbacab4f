"""A lower bound on the H-infinity optimum that needs no solver: the frequency-wise Parrott bound.

At every frequency the closed loop is ``Tzw = P11 + P12 Q P21`` for some Q (the Youla form), so
for every W with orthonormal columns orthogonal to the range of ``P12(jw)`` and every V with
orthonormal columns in the null space of ``P21(jw)``::

    ||Tzw(jw)|| >= max(||W^H P11(jw)||, ||P11(jw) V||)

whatever the controller. Only the *structural* complements are used (the last ``nz - nu`` left
singular vectors of P12, the last ``nw - ny`` right singular vectors of P21), which are orthogonal
to the range up to rounding on any plant, singular or not; a rank-deficient P12 only makes the
bound smaller, never wrong. The bound at infinite frequency is the Parrott bound of D11. It is
weak for many plants (a controller can do far worse than these directions) but it is a proof
on every plant, which is what :func:`ulmlpv.synthesis.hinfsyn` states beside the gamma of a
singular problem, where the Riccati certificate does not apply.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ulmlpv.synthesis.plant import Plant

__all__ = ["frequency_parrott_bound", "N_FREQUENCIES", "DECADES"]

FloatArray = NDArray[np.float64]

#: Frequencies of the log grid the bound is taken over.
N_FREQUENCIES = 400
#: The grid spans the plant's eigenvalue moduli widened by this many decades on each side.
DECADES = 3.0


def _at(P: Plant, s: complex) -> tuple[NDArray[np.complex128], NDArray[np.complex128], NDArray[np.complex128]]:
    """``P11(s)``, ``P12(s)``, ``P21(s)``."""
    n = P.A.shape[0]
    B = np.hstack([P.B1, P.B2])
    if n:
        R = np.linalg.solve(s * np.eye(n) - P.A, B)
        G1 = P.C1 @ R
        G2 = P.C2 @ R
    else:
        G1 = np.zeros((P.C1.shape[0], B.shape[1]))
        G2 = np.zeros((P.C2.shape[0], B.shape[1]))
    nw = P.B1.shape[1]
    return G1[:, :nw] + P.D11, G1[:, nw:] + P.D12, G2[:, :nw] + P.D21


def _bound(P11: NDArray[np.complex128], P12: NDArray[np.complex128], P21: NDArray[np.complex128]) -> float:
    nz, nu = P12.shape
    ny, nw = P21.shape
    out = 0.0
    if nz > nu:
        U = np.linalg.svd(P12)[0]
        out = max(out, float(np.linalg.norm(U[:, nu:].conj().T @ P11, 2)))
    if nw > ny:
        Vh = np.linalg.svd(P21)[2]
        out = max(out, float(np.linalg.norm(P11 @ Vh[ny:].conj().T, 2)))
    return out


def frequency_parrott_bound(P: Plant, n_frequencies: int = N_FREQUENCIES) -> tuple[float, float]:
    """The bound of the module docstring, largest over a log grid of frequencies and infinity.

    Parameters
    ----------
    P : Plant
        Generalised plant (D22 plays no part).
    n_frequencies : int
        Points of the log grid (from the smallest eigenvalue modulus of A over 10**DECADES to the
        largest times 10**DECADES, rad/s; 1e-3 .. 1e3 rad/s when A is 0 or empty).

    Returns
    -------
    (bound, frequency)
        The bound (gain units of w -> z) and where it is attained (rad/s; inf: at infinity).
    """
    best, where = _bound(P.D11.astype(complex), P.D12.astype(complex), P.D21.astype(complex)), float("inf")
    ev = np.abs(np.linalg.eigvals(P.A)) if P.A.size else np.zeros(0)
    ev = ev[ev > 0]
    lo = float(np.min(ev)) if ev.size else 1.0
    hi = float(np.max(ev)) if ev.size else 1.0
    for w in np.geomspace(lo * 10.0 ** -DECADES, hi * 10.0 ** DECADES, n_frequencies):
        try:
            b = _bound(*_at(P, 1j * w))
        except np.linalg.LinAlgError:  # a pole on the axis at this frequency
            continue
        if np.isfinite(b) and b > best:
            best, where = b, float(w)
    return best, where
