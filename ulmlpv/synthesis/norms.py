"""H-infinity norm of a continuous-time state-space system, computed from scratch.

Level-set (Hamiltonian) iteration of Boyd & Balakrishnan (1990) with the midpoint rule of
Bruinsma & Steinbuch (1990): a level ``g`` is exceeded by ``sigma_max(G(jw))`` exactly on
the frequencies where the Hamiltonian ``H(g)`` has imaginary-axis eigenvalues, so the
lower bound is raised to the largest singular value at the midpoints of those intervals
until ``H((1 + 2 tol) g_lb)`` has none. The result is bracketed: ``lower <= norm <= upper``
with ``upper = (1 + 2 tol) lower``.

This module is the independent check of the LMI synthesis; it shares no code with it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg as sla

__all__ = ["hinfnorm", "NormBracket", "sigma_max", "is_stable", "SWEEP_POINTS", "SWEEP_DECADE_MARGIN"]

#: Points of the coarse log sweep behind the first lower bound (narrow peaks between the
#: pole frequencies are not missed by the first level).
SWEEP_POINTS = 40
#: The sweep runs from the slowest pole modulus / this to the fastest * this.
SWEEP_DECADE_MARGIN = 10
#: Smallest frequency (rad/s) the sweep limits may take (poles at the origin).
_W_FLOOR = 1e-12
#: An eigenvalue of the Hamiltonian is on the imaginary axis when ``|Re| <= ON_AXIS_RTOL |lambda|
#: + ON_AXIS_ATOL ||H||``: rounding in eig is ~eps ||H||, while a near-miss leaves its
#: eigenvalues ~sqrt(tol) |w| away.
ON_AXIS_RTOL = 1e-9
ON_AXIS_ATOL = 1e-12
#: Digits to which the crossing frequencies are rounded to keep one of each +/- pair.
_FREQ_DIGITS = 12
#: Guard of the geometric midpoint at a zero frequency.
_TINY = 1e-300


def sigma_max(A: Any, B: Any, C: Any, D: Any, w: Any) -> np.ndarray:
    """Largest singular value of ``G(jw) = C (jwI - A)^-1 B + D`` for each ``w``.

    Parameters
    ----------
    A, B, C, D : array_like
        State-space matrices, shapes (n, n), (n, m), (p, n), (p, m).
    w : float or array_like
        Frequencies, rad/s.
    """
    A = np.asarray(A, dtype=float)
    n = A.shape[0]
    w = np.atleast_1d(np.asarray(w, dtype=float))
    out = np.empty(w.size)
    if n == 0:
        out[:] = np.linalg.norm(D, 2) if np.size(D) else 0.0
        return out
    # Hessenberg form makes each solve cheaper and is exactly a similarity
    Hh, Q = sla.hessenberg(A, calc_q=True)
    Bq = Q.T @ B
    Cq = C @ Q
    eye = np.eye(n)
    for k, wk in enumerate(w):
        G = Cq @ np.linalg.solve(1j * wk * eye - Hh, Bq) + D
        out[k] = np.linalg.norm(G, 2) if G.size else 0.0
    return out


def is_stable(A: Any, margin: float = 0.0) -> bool:
    """True if every eigenvalue of ``A`` has real part ``< -margin``.

    Parameters
    ----------
    A : array_like, shape (n, n)
        State matrix (an empty one is stable).
    margin : float
        Required decay rate, 1/s.
    """
    A = np.asarray(A, dtype=float)
    if A.size == 0:
        return True
    return bool(np.max(np.linalg.eigvals(A).real) < -margin)


@dataclass(frozen=True)
class NormBracket:
    """How :func:`hinfnorm` found the norm.

    Parameters
    ----------
    lower, upper : float
        The bracket: ``lower <= ||G||_inf <= upper`` (``upper`` is the norm returned; ``inf``
        for an unstable ``A``).
    peak_frequency : float
        Where ``lower`` is reached, rad/s (``inf`` when the peak is at infinite frequency,
        i.e. set by ``D``; ``nan`` for an unstable ``A``).
    iterations : int
        Level-set iterations made.
    """

    lower: float
    upper: float
    peak_frequency: float
    iterations: int


def hinfnorm(A: Any, B: Any, C: Any, D: Any, tol: float = 1e-7, max_iter: int = 100
             ) -> tuple[float, NormBracket]:
    """H-infinity norm of a stable continuous-time system.

    Parameters
    ----------
    A, B, C, D : array_like
        State-space matrices, shapes (n, n), (n, m), (p, n), (p, m).
    tol : float
        Relative accuracy: the returned upper bound is ``(1 + 2 tol)`` times the lower.
    max_iter : int
        Level-set iterations at most (the bracket at the last one is returned).

    Returns
    -------
    norm : float
        The upper end of the bracket (``inf`` if ``A`` is not Hurwitz).
    info : NormBracket
        The bracket, the peak frequency and the iterations.

    Examples
    --------
    >>> from ulmlpv.synthesis import hinfnorm
    >>> norm, info = hinfnorm([[-0.2, 1.0], [-1.0, -0.2]], [[0.0], [1.0]], [[1.0, 0.0]], [[0.0]])
    >>> round(norm, 4), round(info.peak_frequency, 3)      # a resonance near 1 rad/s
    (2.5, 0.98)
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    C = np.asarray(C, dtype=float)
    D = np.asarray(D, dtype=float)
    n = A.shape[0]
    if n and not is_stable(A):
        return np.inf, NormBracket(0.0, np.inf, np.nan, 0)
    dnorm = float(np.linalg.norm(D, 2)) if D.size else 0.0
    if n == 0 or B.size == 0 or C.size == 0 or not np.any(B) or not np.any(C):
        return dnorm, NormBracket(dnorm, dnorm, np.inf, 0)

    lower, wpeak = _initial_lower_bound(A, B, C, D, dnorm)
    scale_h = max(1.0, np.linalg.norm(A, 1))
    for it in range(1, max_iter + 1):
        g = (1.0 + 2.0 * tol) * lower
        w_im = _imag_axis_frequencies(A, B, C, D, g, scale_h)
        if w_im.size == 0:
            return g, NormBracket(lower, g, wpeak, it)
        w_im = np.sort(w_im)
        if w_im.size == 1:
            mids = w_im
        else:
            # geometric midpoints away from zero, arithmetic otherwise
            a, b = w_im[:-1], w_im[1:]
            mids = np.where(a > 0, np.sqrt(np.maximum(a, _TINY) * b), 0.5 * (a + b))
        sv = sigma_max(A, B, C, D, mids)
        k = int(np.argmax(sv))
        if sv[k] <= lower * (1.0 + tol):
            # eigenvalues were flagged imaginary only within rounding: the level is
            # not exceeded by more than tol anywhere we can see
            return g, NormBracket(lower, g, wpeak, it)
        lower, wpeak = float(sv[k]), float(mids[k])
    upper = (1.0 + 2.0 * tol) * lower
    return upper, NormBracket(lower, upper, wpeak, max_iter)


def _initial_lower_bound(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray,
                         dnorm: float) -> tuple[float, float]:
    """First lower bound and its frequency: D, the DC gain, the frequencies of the poles
    (Bruinsma-Steinbuch) and a coarse sweep, so that narrow peaks are not missed by the
    first level."""
    lam = np.linalg.eigvals(A)
    cands = [0.0]
    absl = np.abs(lam)
    resonant = lam[np.abs(lam.imag) > 0]
    if resonant.size:
        r = resonant[np.argmax(np.abs(resonant.imag / resonant.real))]
        cands.append(abs(r))
    cands.extend(np.abs(lam.imag[lam.imag > 0]))
    lo_w = max(np.min(absl[absl > 0]) if np.any(absl > 0) else 1.0, _W_FLOOR) / SWEEP_DECADE_MARGIN
    hi_w = max(np.max(absl), _W_FLOOR) * SWEEP_DECADE_MARGIN
    cands.extend(np.geomspace(lo_w, hi_w, SWEEP_POINTS))
    cand = np.asarray(cands)
    sv = sigma_max(A, B, C, D, cand)
    k = int(np.argmax(sv))
    lower = float(sv[k])
    wpeak = float(cand[k])
    if dnorm >= lower:
        lower, wpeak = dnorm, np.inf
    return lower, wpeak


def _imag_axis_frequencies(A, B, C, D, g, scale_h) -> np.ndarray:
    """Non-negative frequencies w at which ``g`` is a singular value of ``G(jw)``.

    Eigenvalues ``jw`` of the Hamiltonian

        H = [[A + B R^-1 D^T C,          g B R^-1 B^T          ],
             [-g C^T S^-1 C,            -(A + B R^-1 D^T C)^T  ]],
        R = g^2 I - D^T D,  S = g^2 I - D D^T   (g > sigma_max(D)).
    """
    m = D.shape[1]
    p = D.shape[0]
    R = g * g * np.eye(m) - D.T @ D
    S = g * g * np.eye(p) - D @ D.T
    Ri_DtC = np.linalg.solve(R, D.T @ C)
    Ri_Bt = np.linalg.solve(R, B.T)
    Si_C = np.linalg.solve(S, C)
    Ah = A + B @ Ri_DtC
    H = np.block([[Ah, g * B @ Ri_Bt], [-g * C.T @ Si_C, -Ah.T]])
    ev = np.linalg.eigvals(H)
    hs = max(scale_h, np.linalg.norm(H, 1))
    # rounding in eig is ~eps*||H||; a true crossing at level (1+2tol)*g_lb leaves its
    # eigenvalues exactly on the axis, a near-miss leaves them ~sqrt(tol)*|w| away
    on_axis = np.abs(ev.real) <= ON_AXIS_RTOL * np.abs(ev) + ON_AXIS_ATOL * hs
    w = np.abs(ev.imag[on_axis])
    if w.size:
        # keep one of each +/- pair
        w = np.unique(np.round(w, _FREQ_DIGITS))
    return w
