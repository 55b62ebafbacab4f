"""Pre-checks of a generalised plant before the LMIs: modes no controller can move.

Every closed loop with an LTI (or LPV) output-feedback controller keeps, among its
poles, each eigenvalue lambda of A that is

* uncontrollable from the control input:  rank [A - lambda I, B2] < n, or
* unobservable from the measurement:      rank [A - lambda I; C2] < n

(PBH tests). If such a lambda lies outside the pole region the synthesis imposes
(Re s < -min_decay, |s| < max_modulus, damping >= min_damping) or outside the stability
region (Re s < 0, which H-infinity needs), the LMIs are infeasible whatever the weights
or the solver: say so before solving. Numerically, a mode counts as uncontrollable when

    sigma_min([A - lambda I, B2]) <= tol * max(1, ||[A, B2]||_2)

(likewise for observability), with the PBH margin reported so a user can judge how
close a mode is. Pure functions of the plant matrices; the placement check
(:func:`region_placeable`) solves a few small LMIs (:mod:`ulmlpv.synthesis.lmi` data, handed
to :func:`ulmlpv.synthesis.solve.solve`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ulmlpv.synthesis.lmi import LMIProblem, bblock, scalar_eye, transpose
from ulmlpv.synthesis.solve import SolverStatus, solve

#: relative PBH margin below which a mode counts as uncontrollable / unobservable
PBH_TOL = 1e-7
#: |Im s| below this fraction of max(1, |s|) prints a mode as real
REAL_MODE_RTOL = 1e-9
#: a fixed mode is attributed to at most this many states ...
MODE_STATES_MAX = 3
#: ... each carrying at least this fraction of the largest eigenvector entry
MODE_STATE_SHARE = 0.2
#: strictness margin of the placement LMIs of :func:`region_placeable`
PLACEMENT_EPS = 1e-6
#: Clarabel settings of the placement LMIs: its own defaults (1e-8 gaps), the tolerances
#: the verdicts were measured with when these small problems went through cvxpy
PLACEMENT_TOLERANCES = {"tol_gap_abs": 1e-8, "tol_gap_rel": 1e-8, "tol_feas": 1e-8}


@dataclass(frozen=True)
class FixedMode:
    """One open-loop mode that stays in every closed loop, and where it violates the region.

    Attributes
    ----------
    eigenvalue : complex
        rad/s.
    uncontrollable, unobservable : bool
    controllability_margin, observability_margin : float
        Relative PBH margins (sigma_min over the matrix norm); 0 = exactly fixed.
    violation : str
        Which region bound it breaks, e.g. ``"|s| = 268 >= 50"``.
    states : tuple of str
        The state names carrying most of its eigenvector (largest first).
    """

    eigenvalue: complex
    uncontrollable: bool
    unobservable: bool
    controllability_margin: float
    observability_margin: float
    violation: str
    states: tuple[str, ...] = ()

    def describe(self) -> str:
        """One sentence: the mode, its states, why it is fixed and which bound it breaks."""
        why = " and ".join(w for w, f in (("uncontrollable from the control input", self.uncontrollable),
                                          ("unobservable from the measurement", self.unobservable)) if f)
        lam = self.eigenvalue
        real = abs(lam.imag) < REAL_MODE_RTOL * max(1.0, abs(lam))
        s = f"{lam.real:.4g}" if real else f"{lam.real:.4g}{lam.imag:+.4g}j"
        where = f" (states {', '.join(self.states)})" if self.states else ""
        return f"mode s = {s} rad/s{where} is {why} and lies outside the region: {self.violation}"


def region_violation(lam: complex, max_modulus: float | None = None, min_decay: float | None = None,
                     min_damping: float | None = None) -> str | None:
    """Which bound of the closed-loop region (or of stability) the eigenvalue ``lam`` breaks, or None.

    The region is Re s < -min_decay (and Re s < 0 always), |s| < max_modulus and
    -Re s >= min_damping |s|; rad/s.
    """
    re, mod = float(np.real(lam)), float(abs(lam))
    if re >= 0.0:
        return f"Re s = {re:.4g} >= 0 (not stable)"
    if min_decay and re >= -min_decay:
        return f"Re s = {re:.4g} >= -{min_decay:g} (min_decay)"
    if max_modulus and mod >= max_modulus:
        return f"|s| = {mod:.4g} >= {max_modulus:g} (max_modulus)"
    if min_damping and -re < min_damping * mod:
        return f"damping {-re / mod:.3g} < {min_damping:g} (min_damping)"
    return None


def pbh_margin(A: np.ndarray, M: np.ndarray, lam: complex, controllability: bool) -> float:
    """Relative PBH margin of the mode ``lam``: 0 when it is exactly fixed.

    Parameters
    ----------
    A : ndarray, shape (n, n)
        State matrix.
    M : ndarray
        ``B2`` (shape (n, nu)) for controllability, ``C2`` (shape (ny, n)) for observability.
    lam : complex
        The eigenvalue of A, rad/s.
    controllability : bool
        True: ``sigma_min([A - lam I, M]) / max(1, ||[A, M]||)``; False: the same of
        ``[A - lam I; M]`` over ``max(1, ||[A; M]||)``.
    """
    n = A.shape[0]
    shifted = A - lam * np.eye(n)
    K = np.hstack([shifted, M]) if controllability else np.vstack([shifted, M])
    scale = max(1.0, float(np.linalg.norm(np.hstack([A, M]) if controllability else np.vstack([A, M]), 2)))
    s = np.linalg.svd(K, compute_uv=False)
    return float(s[-1]) / scale


def fixed_modes(A: Any, B2: Any, C2: Any, max_modulus: float | None = None, min_decay: float | None = None,
                min_damping: float | None = None, state_names: Sequence[str] = (),
                tol: float = PBH_TOL) -> list[FixedMode]:
    """The modes of A outside the region that are uncontrollable from B2 or unobservable from C2.

    Parameters
    ----------
    A : ndarray (n, n)
        State matrix (rad/s).
    B2 : ndarray (n, nu)
        Control-input matrix.
    C2 : ndarray (ny, n)
        Measurement matrix.
    max_modulus, min_decay, min_damping : float or None
        Closed-loop pole region (rad/s, 1/s, -); stability is always required.
    state_names : sequence of str
        Names of the n states (to say which states a mode lives in).
    tol : float
        Relative PBH margin counted as zero.
    """
    A = np.asarray(A, float)
    B2 = np.asarray(B2, float)
    C2 = np.asarray(C2, float)
    lams, vecs = np.linalg.eig(A)
    out = []
    for i, lam in enumerate(lams):
        bad = region_violation(lam, max_modulus, min_decay, min_damping)
        if bad is None or (np.imag(lam) < 0 and np.any(np.isclose(lams, np.conj(lam)))):
            continue  # inside the region, or the conjugate of a pair already reported
        cm = pbh_margin(A, B2, lam, True)
        om = pbh_margin(A, C2, lam, False)
        if cm > tol and om > tol:
            continue
        w = np.abs(vecs[:, i])
        names = (tuple(state_names[j] for j in np.argsort(-w)[:MODE_STATES_MAX]
                       if w[j] >= MODE_STATE_SHARE * w.max()) if len(state_names) else ())
        out.append(FixedMode(complex(lam), cm <= tol, om <= tol, cm, om, bad, names))
    return out


def open_loop_modes_outside(A: Any, max_modulus: float | None = None, min_decay: float | None = None,
                            min_damping: float | None = None) -> list[complex]:
    """Eigenvalues of A outside the region (controllable or not): the ones a controller must move.

    Parameters
    ----------
    A : array_like, shape (n, n)
        State matrix.
    max_modulus : float, optional
        Largest closed-loop pole modulus, rad/s.
    min_decay : float, optional
        Smallest decay rate (``Re s < -min_decay``), 1/s.
    min_damping : float, optional
        Smallest damping ratio.

    Returns
    -------
    list of complex
        One of each conjugate pair (the one with ``Im >= 0``).
    """
    return [complex(lam) for lam in np.linalg.eigvals(np.asarray(A, float))
            if region_violation(lam, max_modulus, min_decay, min_damping) is not None and np.imag(lam) >= 0
            and math.isfinite(abs(lam))]


def region_placeable(As: Sequence[Any], Bs: Sequence[Any], max_modulus: float | None = None,
                     min_decay: float | None = None, min_damping: float | None = None,
                     eps: float = PLACEMENT_EPS) -> str:
    """Can one quadratic Lyapunov matrix put ``A_i + B W_i R^{-1}`` in the region at every vertex?

    Solves, for R = R^T >= I and free W_i (one per vertex), with M_i = A_i R + B_i W_i,

        stability / decay:  M_i + M_i^T + 2 a R < -eps I          (a = min_decay, or 0)
        disk |s| < r:       [[-r R, M_i], [M_i^T, -r R]] < -eps I
        sector (damping):   [[s (M_i + M_i^T), c (M_i - M_i^T)], [c (M_i^T - M_i), s (M_i + M_i^T)]] < -eps I

    These are principal blocks of the Chilali-Gahinet region LMIs and of the bounded-real
    LMI after the change of variables of the output-feedback synthesis (R the X block,
    W_i = C-hat_i); with ``(A_i^T, C2_i^T)`` they are the blocks of the Y side. So
    ``"infeasible"`` on either side proves the quadratic polytopic synthesis with that
    region infeasible, for any weights and any gamma. An infeasibility status is confirmed
    by the best margin t (every LMI <= -t I, R >= t I, trace R = 1): a strictly feasible
    point would give t > 0, so only an optimal t <= 0 counts (measured: -2.4e-10 for the
    ShiftCar ULM design at alpha = 5, against +5.5e-7 at alpha = 10, which synthesises).

    Parameters
    ----------
    As : sequence of array_like, each (n, n)
        Vertex state matrices (or their transposes for the Y side).
    Bs : sequence of array_like, each (n, m)
        Vertex input matrices B2 (or C2 transposed for the Y side).
    max_modulus : float, optional
        Largest pole modulus r, rad/s.
    min_decay : float, optional
        Smallest decay rate a, 1/s.
    min_damping : float, optional
        Smallest damping ratio (sector half-angle ``arccos min_damping``).
    eps : float
        Strictness margin of the feasibility LMIs.

    Returns
    -------
    str
        ``"feasible"``, ``"infeasible"`` or ``"unknown"`` (numerically undecided: do not
        refuse).
    """
    verdict = _placement_feasibility(As, Bs, max_modulus, min_decay, min_damping, eps)
    if verdict != "infeasible":
        return verdict
    # confirm with the best margin t over trace(R) = 1: infeasible only if it is clearly negative
    t = _placement_margin(As, Bs, max_modulus, min_decay, min_damping)
    return "infeasible" if t is not None and t <= 0.0 else "unknown"


def _placement_problem(As, Bs, max_modulus, min_decay, min_damping, eps: float | None) -> LMIProblem:
    """The LMIs of :func:`region_placeable`, each ``<= -eps I`` (``eps`` None: ``<= -t I`` with a
    variable margin t, ``R >= t I`` and ``trace R = 1``; else ``R >= I``), one W per vertex."""
    n = np.asarray(As[0]).shape[0]
    a = float(min_decay or 0.0)
    prob = LMIProblem()
    prob.sym("R", n)
    margin = eps is None
    if margin:
        prob.scalar("t")
        prob.add_lmi("R", lambda R, t: R - scalar_eye(t, n), ["R", "t"])
        prob.add_equality("trace", prob.trace_row("R")[None, :], np.array([-1.0]))
        prob.add_linear("t <= 1", -prob.selector("t")[None, :], np.array([1.0]))
    else:
        prob.add_lmi("R", lambda R: R - np.eye(n), ["R"])
    e = 0.0 if eps is None else float(eps)

    def strict(F, v, k):
        return -F - (scalar_eye(v["t"], k) if margin else e * np.eye(k))

    r = float(max_modulus or 0.0)
    th = math.acos(float(min_damping or 0.0))
    sn, c = math.sin(th), math.cos(th)
    for i, (A, B) in enumerate(zip(As, Bs)):
        A = np.asarray(A, float)
        B = np.asarray(B, float)
        w = f"W{i}"
        prob.full(w, B.shape[1], n)
        names = ["R", w] + (["t"] if margin else [])

        def parts(v, A=A, B=B, w=w):
            M = A @ v["R"] + B @ v[w]
            return v["R"], M, transpose(M)

        def decay(parts=parts, **v):
            R, M, Mt = parts(v)
            return strict(M + Mt + 2 * a * R, v, n)
        prob.add_lmi(f"decay[{i}]", decay, names)
        if max_modulus:
            def disk(parts=parts, **v):
                R, M, Mt = parts(v)
                return strict(bblock([[-r * R, M], [Mt, -r * R]]), v, 2 * n)
            prob.add_lmi(f"disk[{i}]", disk, names)
        if min_damping:
            def sector(parts=parts, **v):
                R, M, Mt = parts(v)
                return strict(bblock([[sn * (M + Mt), c * (M - Mt)], [c * (Mt - M), sn * (M + Mt)]]), v, 2 * n)
            prob.add_lmi(f"sector[{i}]", sector, names)
    if margin:
        prob.minimise(-prob.selector("t"))
    return prob


def _placement_feasibility(As, Bs, max_modulus, min_decay, min_damping, eps) -> str:
    res = solve(_placement_problem(As, Bs, max_modulus, min_decay, min_damping, eps),
                tolerances=PLACEMENT_TOLERANCES)
    if res.status == SolverStatus.SOLVED:
        return "feasible"
    if res.status == SolverStatus.INFEASIBLE:
        return "infeasible"
    return "unknown"


def _placement_margin(As, Bs, max_modulus, min_decay, min_damping) -> float | None:
    """max t such that every region LMI is <= -t I with R >= t I and trace(R) = 1 (None: not solved)."""
    prob = _placement_problem(As, Bs, max_modulus, min_decay, min_damping, None)
    res = solve(prob, tolerances=PLACEMENT_TOLERANCES)
    return float(prob.values(res.x)["t"]) if res.status == SolverStatus.SOLVED and res.x is not None else None
