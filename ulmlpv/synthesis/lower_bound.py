"""Lower bounds on the H-infinity optimum for the problems the two-Riccati test cannot certify.

:func:`frequency_parrott_bound` needs no solver and holds on every plant;
:func:`full_information_bound` (the full-information and full-control optima, one Riccati
equation each) needs one side regular and is usually far tighter.

The frequency-wise Parrott bound:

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
singular problem, where the Riccati certificate does not apply, unless the full-information
or full-control optimum proves more.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ulmlpv.errors import NumericalError
from ulmlpv.synthesis.central import (
    AXIS_RTOL,
    SPLITS,
    _axis_distance,
    _care,
    _conditioning_floor,
    _hamiltonian,
    _psd,
    d12_rotation,
    unit_level,
)
from ulmlpv.synthesis.plant import Plant

__all__ = ["frequency_parrott_bound", "full_information_bound", "N_FREQUENCIES", "DECADES"]

FloatArray = NDArray[np.float64]

#: Frequencies of the log grid the bound is taken over.
N_FREQUENCIES = 400
#: The grid spans the plant's eigenvalue moduli widened by this many decades on each side.
DECADES = 3.0
#: Fractions of the reached level at which :func:`full_information_bound` looks for its first
#: certified failure, in turn.
PROBES = (0.999, 0.99, 0.97, 0.9, 0.8, 0.6, 0.4, 0.2, 0.1, 0.01)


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


def _fi_verdict(P0: Plant, gamma: float) -> str:
    """Whether a full-information controller (one that measures x and w) reaches ``gamma`` on
    ``P0`` (D22 = 0, D12 of full column rank): ``"feasible"``, ``"infeasible"`` (certified:
    the FI Parrott condition, or X not >= 0 by more than its error allows) or ``"unknown"``.

    At level 1 of ``P0`` scaled by 1/gamma and with D12 normalised to ``[0; I]``, a FI
    controller exists iff ``||D11 rows not reached by u|| < 1`` and the X Riccati equation of
    :func:`ulmlpv.synthesis.central.riccati_pair` has a stabilising solution X >= 0. Eigenvalues
    of its Hamiltonian on the axis are left "unknown" (computed eigenvalues near the axis depend
    on the realisation)."""
    Pg = unit_level(P0, gamma)
    n, nw, nu, nz, _ = Pg.dims
    try:
        Uz, Tu = d12_rotation(Pg.D12)
    except NumericalError:
        return "unknown"
    C1, D11, B2 = Uz.T @ Pg.C1, Uz.T @ Pg.D11, Pg.B2 @ Tu
    D12 = Uz.T @ Pg.D12 @ Tu
    top = D11[: nz - nu]
    if top.size and not np.linalg.norm(top, 2) < 1.0:
        return "infeasible"
    if not n:
        return "feasible"
    B = np.hstack([Pg.B1, B2])
    D1 = np.hstack([D11, D12])
    R = D1.T @ D1 - np.diag(np.r_[np.ones(nw), np.zeros(nu)])
    if np.linalg.cond(R) > 1.0 / np.finfo(float).eps:
        return "unknown"
    eq = (Pg.A, B, C1.T @ C1, R, C1.T @ D1)
    H = _hamiltonian(*eq)
    d, radius = _axis_distance(H)
    if d <= AXIS_RTOL * radius:
        return "unknown"
    try:
        X, err, _ = _care(*eq)
    except (np.linalg.LinAlgError, ValueError):
        return "unknown"
    if not np.all(np.isfinite(X)):
        return "unknown"
    verdict = _psd(X, max(err, _conditioning_floor(H, X)))[0]
    return {"pass": "feasible", "fail": "infeasible"}.get(verdict, "unknown")


def _dual(P: Plant) -> Plant:
    """The transposed plant: its full-information problem is ``P``'s full-control problem."""
    return Plant(P.A.T, P.C1.T, P.C2.T, P.B1.T, P.B2.T, P.D11.T, P.D21.T, P.D12.T, P.D22.T)


def full_information_bound(P: Plant, upper: float, rtol: float = 1e-4, max_tests: int = 60) -> float:
    """A certified lower bound on the output-feedback optimum from the full-information and the
    full-control problems.

    A controller that measures only y is also one that could measure x and w, so the
    full-information optimum is at most the output-feedback one, and so is the full-control
    optimum (its dual, on the transposed plant). Each needs only one side regular: D12 of full
    column rank (full information) or D21 of full row rank (full control), so it bounds
    singular problems the two-Riccati test cannot take. The level is found by bisection on
    certified verdicts only (an undecided level is passed over), started by the first
    certified failure of :data:`PROBES` below ``upper``.

    Parameters
    ----------
    P : Plant
        Generalised plant (D22 plays no part).
    upper : float
        A level known to be reached (the returned gamma), > 0.
    rtol : float
        Relative width at which the bisection stops.
    max_tests : int
        Cap on the Riccati tests of each side.

    Returns
    -------
    float
        The highest level certified unreachable (0.0 when neither side proves anything).

    Examples
    --------
    ``x' = x + w + u``, ``z = [x; u]``, ``y = x + w``: an axis zero on the measurement side makes
    the two-Riccati route refuse it, the full-information side still proves that no controller
    reaches a level below 1:

    >>> import numpy as np
    >>> from ulmlpv.synthesis.lower_bound import full_information_bound
    >>> from ulmlpv.synthesis.plant import Plant
    >>> one, zero = np.ones((1, 1)), np.zeros((1, 1))
    >>> P = Plant(one, one, one, np.array([[1.0], [0.0]]), one, np.zeros((2, 1)), np.array([[0.0], [1.0]]),
    ...           one, zero)
    >>> round(full_information_bound(P, 1.003), 3)
    1.0
    """
    best = 0.0
    for Q in (P, _dual(P)):
        _, nw, nu, nz, _ = Q.dims
        if nu > nz or not nu:
            continue
        try:
            d12_rotation(Q.D12)
        except NumericalError:
            continue
        hi, lo, tests = float(upper), 0.0, 0
        for r in PROBES:  # down from the reached level to the first certified failure
            g = float(upper) * r
            verdict = _fi_verdict(Q, g)
            tests += 1
            if verdict == "feasible":
                hi = g
            elif verdict == "infeasible":
                lo = g
                break
        if not lo:
            continue
        while hi > lo * (1.0 + rtol) and tests < max_tests:
            for frac in SPLITS:  # an undecided level: other splits of the bracket
                mid = float(lo * (hi / lo) ** frac)
                verdict = _fi_verdict(Q, mid)
                tests += 1
                if verdict != "unknown":
                    break
            if verdict == "infeasible":
                lo = mid
            elif verdict == "feasible":
                hi = mid
            else:
                break
        best = max(best, lo)
    return best
