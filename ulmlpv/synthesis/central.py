"""The Glover-Doyle central H-infinity controller from two Riccati equations (LTI only).

An independent route to an output-feedback controller at a given level gamma, used by
:func:`ulmlpv.synthesis.hinfsyn` when the controller reconstructed from the LMI
certificate does not verify (it is checked by the same gate,
:func:`ulmlpv.synthesis.verify.check_closed_loop`). Formulas: Zhou, Doyle & Glover,
*Robust and Optimal Control* (1996), Theorem 17.1 (general D11), written here for the
plant normalised to ``D12 = [0; I]``, ``D21 = [0, I]``, ``D22 = 0``
(:func:`normalise`; D22 is restored by :func:`ulmlpv.synthesis.reconstruct.d22_transform`).

With ``B = [B1, B2]``, ``C = [C1; C2]``, ``D1. = [D11, D12]``, ``D.1 = [D11; D21]``::

    R  = D1.^T D1. - diag(gamma^2 I_nw, 0)       Rt = D.1 D.1^T - diag(gamma^2 I_nz, 0)
    A^T X + X A + C1^T C1 - (X B + C1^T D1.) R^-1 (B^T X + D1.^T C1) = 0     (X >= 0)
    A Y + Y A^T + B1 B1^T - (Y C^T + B1 D.1^T) Rt^-1 (C Y + D.1 B1^T) = 0    (Y >= 0)
    F = -R^-1 (D1.^T C1 + B^T X) = [F11; F12; F2]   (rows nw - ny, ny, nu)
    L = -(B1 D.1^T + Y C^T) Rt^-1 = [L11, L12, L2]  (columns nz - nu, nu, ny)

A controller with ``||T_zw||_inf < gamma`` exists iff both stabilising solutions exist,
``X, Y >= 0``, ``rho(X Y) < gamma^2`` and gamma exceeds the two Parrott bounds
``||[D1111, D1112]||`` and ``||[D1111; D1121]||`` (D11 split by rows ``nz - nu, nu`` and
columns ``nw - ny, ny``). The central controller (``Q = 0``), ``u = K y``, is::

    Dk = -D1121 D1111^T (gamma^2 I - D1111 D1111^T)^-1 D1112 - D1122
    Z  = (I - gamma^-2 Y X)^-1
    Bk = Z (-L2 + (B2 + L12) Dk)
    Ck = F2 - Dk (C2 + F12)
    Ak = A + B F - Bk (C2 + F12)

(the theorem's factors D^12, D^21 cancel from the central controller). Nothing here is
trusted: the caller verifies the closed loop.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from ulmlpv.errors import NumericalError
from ulmlpv.synthesis.plant import ControllerMatrices, Plant
from ulmlpv.synthesis.verify import check_closed_loop

__all__ = ["Normalisation", "normalise", "parrott_bound", "riccati_pair", "central_controller",
           "unit_level", "existence", "controller_at", "controller_candidates", "riccati_optimum", "regular",
           "schur_balanced", "d12_rotation",
           "RANK_RTOL", "PSD_RTOL", "ERROR_FACTOR", "MAX_ERROR", "CERTIFY_FACTOR", "RHO_ATOL", "AXIS_RTOL",
           "AXIS_SEPARATION", "REGULAR_RTOL", "CERTIFY_STEPS", "EXPAND", "GAMMA_MAX"]

FloatArray = NDArray[np.float64]

#: D12 / D21 whose smallest singular value is below this fraction of the largest (or
#: zero) are refused (the normalisation would divide by it: the problem is singular).
RANK_RTOL = 1e-10
#: Relative steps below the bisection's lower end at which :func:`riccati_optimum` looks for a
#: certified failure when the bisection's own failures near the optimum were "unknown".
CERTIFY_STEPS = (1e-6, 1e-5, 1e-4, 1e-3, 1e-2)
#: Where the bisection splits its bracket (fractions of its logarithmic width), in turn while
#: the level is undecided.
SPLITS = (0.5, 0.3, 0.7, 0.15, 0.85)
#: Factor by which :func:`riccati_optimum` raises a failing upper end.
EXPAND = 4.0
#: Largest level :func:`riccati_optimum` tries.
GAMMA_MAX = 1e12
#: ``X >= 0`` passes when ``min eig(X) >= -max(PSD_RTOL * max(1, ||X||), ERROR_FACTOR * err)``,
#: ``err`` the error estimate of X (same for Y; :func:`riccati_pair`).
PSD_RTOL = 1e-9
#: Error estimates a condition may miss its threshold by and still pass.
ERROR_FACTOR = 10.0
#: A Riccati solution whose error estimate exceeds this fraction of its norm decides nothing.
MAX_ERROR = 1e-3
#: A condition missed by more than this many times the passing tolerance is a certified failure.
CERTIFY_FACTOR = 100.0
#: ``rho(X Y) / gamma^2`` must exceed 1 by at least this (beyond the error) to certify a failure.
RHO_ATOL = 1e-9
#: A Hamiltonian eigenvalue within this fraction of its spectral radius of the imaginary axis certifies
#: that no stabilising Riccati solution exists at that level.
AXIS_RTOL = 1e-8
#: ... when it is also this many times closer to the axis than every eigenvalue of the
#: equation's H2 Hamiltonian (a structural slow mode is not a crossing).
AXIS_SEPARATION = 1e-3
#: ... and, of the H2 Hamiltonians (gamma = infinity), that the plant is not regular.
REGULAR_RTOL = 1e-10


@dataclass(frozen=True)
class Normalisation:
    """``z~ = Uz^T z``, ``w = Vw w~``, ``u = Tu u~``, ``y~ = Ty y``.

    Uz (nz, nz) and Vw (nw, nw) are orthogonal (the norm of w -> z is unchanged), Tu
    (nu, nu) and Ty (ny, ny) invertible. A controller ``u~ = K~ y~`` of the normalised
    plant is ``u = Tu K~ Ty y`` on the original one (:meth:`controller`).
    """

    Uz: FloatArray
    Vw: FloatArray
    Tu: FloatArray
    Ty: FloatArray

    def controller(self, K: ControllerMatrices) -> ControllerMatrices:
        """The controller of the original plant from that of the normalised one.

        Parameters
        ----------
        K : ControllerMatrices
            ``u~ = K y~`` for the normalised plant.
        """
        return ControllerMatrices(K.A, K.B @ self.Ty, self.Tu @ K.C, self.Tu @ K.D @ self.Ty)


def d12_rotation(D12: FloatArray) -> tuple[FloatArray, FloatArray]:
    """``Uz`` (orthogonal, null-space columns first) and ``Tu`` with ``Uz^T D12 Tu = [0; I]``.

    Parameters
    ----------
    D12 : ndarray, shape (nz, nu)
        Of full column rank.

    Raises
    ------
    NumericalError
        D12 rank deficient (its smallest singular value below :data:`RANK_RTOL` of the largest).
    """
    nu = D12.shape[1]
    U, s, Vt = np.linalg.svd(D12)
    if s.size and not (s[0] > 0 and s[-1] > RANK_RTOL * s[0]):
        raise NumericalError(f"D12 is rank deficient (singular values {s}): singular problem")
    return np.hstack([U[:, nu:], U[:, :nu]]), Vt.T / s[None, :]


def normalise(P: Plant) -> tuple[Plant, Normalisation]:
    """Transform ``P`` (D22 = 0) to ``D12 = [0; I]``, ``D21 = [0, I]`` by SVDs.

    ``D12 = U S V^T``: ``Uz = [U2, U1]`` (null-space columns first), ``Tu = V S^-1``;
    ``D21 = U' S' V'^T``: ``Vw = [V2', V1']``, ``Ty = S'^-1 U'^T``.

    Parameters
    ----------
    P : Plant
        Generalised plant with D22 = 0.

    Returns
    -------
    (Plant, Normalisation)

    Raises
    ------
    NumericalError
        D12 is not of full column rank or D21 not of full row rank (singular problem:
        the Riccati route does not apply).
    """
    _, nw, nu, nz, ny = P.dims
    if nu > nz or ny > nw:
        raise NumericalError("D12 cannot have full column rank (nu > nz) or D21 full row "
                             "rank (ny > nw): singular problem")
    Uz, Tu = d12_rotation(P.D12)
    U2, s2, V2t = np.linalg.svd(P.D21)
    if s2.size and not (s2[0] > 0 and s2[-1] > RANK_RTOL * s2[0]):
        raise NumericalError(f"D21 is rank deficient (singular values {s2}): singular problem")
    V2 = V2t.T
    Vw = np.hstack([V2[:, ny:], V2[:, :ny]])
    Ty = (U2 / s2[None, :]).T
    Pn = P.replace(B1=P.B1 @ Vw, B2=P.B2 @ Tu, C1=Uz.T @ P.C1, C2=Ty @ P.C2,
                   D11=Uz.T @ P.D11 @ Vw, D12=Uz.T @ P.D12 @ Tu, D21=Ty @ P.D21 @ Vw,
                   D22=np.zeros((ny, nu)))
    return Pn, Normalisation(Uz, Vw, Tu, Ty)


def _split_d11(Pn: Plant) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """``D1111, D1112, D1121, D1122`` of the normalised plant (rows ``nz - nu, nu``,
    columns ``nw - ny, ny``)."""
    _, nw, nu, nz, ny = Pn.dims
    r, c = nz - nu, nw - ny
    D = Pn.D11
    return D[:r, :c], D[:r, c:], D[r:, :c], D[r:, c:]


def parrott_bound(Pn: Plant) -> float:
    """``max(||[D1111, D1112]||, ||[D1111; D1121]||)``: no controller reaches a gamma below.

    Parameters
    ----------
    Pn : Plant
        Normalised plant (:func:`normalise`).
    """
    D1111, D1112, D1121, _ = _split_d11(Pn)
    top = np.hstack([D1111, D1112])
    left = np.vstack([D1111, D1121])
    return float(max(np.linalg.norm(top, 2) if top.size else 0.0,
                     np.linalg.norm(left, 2) if left.size else 0.0))


def _psd(M: FloatArray, err: float) -> tuple[str, float, float]:
    """The verdict on ``M >= 0`` for a symmetric ``M`` known to within ``err`` (2-norm):
    ``"pass"`` (smallest eigenvalue ``>= -tol``), ``"fail"`` (below ``-CERTIFY_FACTOR * tol``:
    the exact matrix is indefinite) or ``"unknown"``; with the smallest eigenvalue and ``tol``,
    ``tol = max(PSD_RTOL * max(1, ||M||), ERROR_FACTOR * err)``. A matrix known only to more
    than :data:`MAX_ERROR` of ``max(1, ||M||)`` passes nothing (``"unknown"`` unless it fails)."""
    ev = np.linalg.eigvalsh(0.5 * (M + M.T))
    if not ev.size:
        return "pass", 0.0, 0.0
    lo, size = float(ev[0]), float(np.max(np.abs(ev)))
    tol = max(PSD_RTOL * max(1.0, size), ERROR_FACTOR * err)
    if lo < -CERTIFY_FACTOR * tol:
        return "fail", lo, tol
    return ("pass" if lo >= -tol and err <= MAX_ERROR * max(1.0, size) else "unknown"), lo, tol


def _hamiltonian(A: FloatArray, B: FloatArray, Q: FloatArray, R: FloatArray, S: FloatArray
                 ) -> FloatArray:
    """The Hamiltonian matrix of ``A^T X + X A + Q - (X B + S) R^-1 (B^T X + S^T) = 0``."""
    Ri_St = np.linalg.solve(R, S.T)
    Ar = A - B @ Ri_St
    return np.block([[Ar, -B @ np.linalg.solve(R, B.T)], [-(Q - S @ Ri_St), -Ar.T]])


def _axis_distance(H: FloatArray) -> tuple[float, float]:
    """The smallest ``|Re|`` of the Hamiltonian's eigenvalues and their largest modulus (rad/s;
    both similarity-invariant; inf and 0 when empty)."""
    if not H.size:
        return float("inf"), 0.0
    ev = np.linalg.eigvals(H)
    return float(np.min(np.abs(ev.real))), float(np.max(np.abs(ev)))


def _on_axis(H: FloatArray, H2: FloatArray) -> bool:
    """Whether the Hamiltonian ``H`` of a level has an eigenvalue on the imaginary axis: within
    :data:`AXIS_RTOL` of its spectral radius and :data:`AXIS_SEPARATION` times closer to the axis
    than any eigenvalue of the same equation's H2 Hamiltonian ``H2`` (gamma = infinity; a slow
    mode of the plant stays near the axis at every level, a crossing does not). Both tests are
    on eigenvalues only, so a similarity transform of the plant does not change them."""
    d, rho = _axis_distance(H)
    return bool(d <= AXIS_RTOL * rho and d <= AXIS_SEPARATION * _axis_distance(H2)[0])


def _conditioning_floor(H: FloatArray, X: FloatArray) -> float:
    """What a backward-stable method cannot resolve in the solution X of the Hamiltonian ``H``:
    about ``eps ||Hb|| / sep * max(1, ||Xb||)`` in the coordinates in which H is balanced
    (``Hb = D^-1 H D``, D diagonal; sep the gap between its stable and unstable eigenvalues),
    mapped back to X. In the raw coordinates ``||H||`` says nothing: at a level of 4.7e7 the
    normalised plant's B2 is ~gamma and its C1 ~1/gamma, ``||H|| ~ 1e16`` with X ~ 1e-8."""
    n = X.shape[0]
    sep = 2.0 * _axis_distance(H)[0]
    if not n or not sep > 0:
        return float("inf") if n else 0.0
    Hb, (sc, _) = sla.matrix_balance(H, permute=False, separate=True)
    d1, d2 = sc[:n], sc[n:]
    Xb = X * d1[None, :] / d2[:, None]  # X = D2 Xb D1^-1
    err_b = np.finfo(float).eps * float(np.linalg.norm(Hb, 1)) / sep * max(1.0, float(np.linalg.norm(Xb, 2)))
    return err_b * float(np.max(d2)) / float(np.min(d1))


def _schur_care(H: FloatArray, n: int) -> FloatArray | None:
    """``X2 X1^-1`` from the ordered real Schur form of the Hamiltonian ``H`` (its stable
    invariant subspace ``[X1; X2]``), symmetrised; None when that subspace is not n-dimensional
    or X1 is singular."""
    try:
        _, Z, sdim = sla.schur(H, sort="lhp")
    except (np.linalg.LinAlgError, ValueError):  # "leading eigenvalues do not satisfy sort condition"
        return None
    if sdim != n:
        return None
    with np.errstate(all="ignore"):
        try:
            X = np.linalg.solve(Z[:n, :n].T, Z[n:, :n].T).T
        except np.linalg.LinAlgError:
            return None
    return 0.5 * (X + X.T) if np.all(np.isfinite(X)) else None


def _care(A: FloatArray, B: FloatArray, Q: FloatArray, R: FloatArray, S: FloatArray
          ) -> tuple[FloatArray, float, FloatArray | None]:
    """The stabilising solution of :func:`_hamiltonian`'s equation, an estimate of its error and
    an independently computed solution.

    Two backward-stable methods: scipy's (balanced generalised Schur), and ``X2 X1^-1`` from
    the ordered real Schur form of the unbalanced Hamiltonian (:func:`_schur_care`). The first
    that exists is refined by one Newton step; the error estimate is the larger of that step
    and the distance between the two. On ill-conditioned equations the two disagree by what
    the data cannot determine (a singular Y of a plant whose weight states are measured
    exactly: 1e-6 on a norm of 0.27, at random levels), while the Newton step can be orders
    of magnitude smaller; and scipy refuses Hamiltonians with eigenvalues near the axis
    (near-integrating weights, poles at 2.5e-5 rad/s) that the Schur method solves.

    Returns
    -------
    (X, err, X_alt)
        X refined; the error estimate (2-norm); the other method's solution (None when it
        failed), from which callers estimate the error of quantities derived from X.

    Raises
    ------
    numpy.linalg.LinAlgError, ValueError
        Neither method found a stabilising solution (scipy's message).
    """
    n = A.shape[0]
    if n == 0:
        return np.zeros((0, 0)), 0.0, np.zeros((0, 0))
    try:
        with warnings.catch_warnings(), np.errstate(all="ignore"):  # checked below, and against
            warnings.simplefilter("ignore", RuntimeWarning)           # the other method
            Xs: FloatArray | None = sla.solve_continuous_are(A, B, Q, R, s=S)
        scipy_error = ""
    except (np.linalg.LinAlgError, ValueError) as exc:
        Xs, scipy_error = None, str(exc)
    if Xs is not None and not np.all(np.isfinite(Xs)):
        Xs, scipy_error = None, "non-finite solution"
    Xh = _schur_care(_hamiltonian(A, B, Q, R, S), n)
    candidates = [M for M in (Xs, Xh) if M is not None]
    for k, X in enumerate(candidates):
        X = 0.5 * (X + X.T)
        K = np.linalg.solve(R, B.T @ X + S.T)
        Acl = A - B @ K
        if not np.max(np.linalg.eigvals(Acl).real) < 0:
            continue
        res = A.T @ X + X @ A + Q - (X @ B + S) @ K
        with warnings.catch_warnings():  # "eigenvalue pair whose sum is close to zero": a large
            warnings.simplefilter("ignore", RuntimeWarning)  # step, which is then the error estimate
            dX = sla.solve_continuous_lyapunov(Acl.T, -0.5 * (res + res.T))
        X = X + 0.5 * (dX + dX.T)
        err = float(np.linalg.norm(dX, 2))
        alt = candidates[1 - k] if len(candidates) == 2 else None
        if alt is not None:
            alt = 0.5 * (alt + alt.T)
            err = max(err, float(np.linalg.norm(alt - X, 2)))
        return X, err, alt
    raise np.linalg.LinAlgError(scipy_error or "no stabilising solution")


def riccati_pair(Pn: Plant, gamma: float, keep_unknown: bool = False
                 ) -> tuple[dict[str, FloatArray] | None, dict[str, Any]]:
    """The existence test of the module docstring at ``gamma``, and X, Y, F, L when it passes.

    Each Riccati solution is refined by a Newton step whose size is its error estimate; a
    condition within :data:`ERROR_FACTOR` error estimates of its threshold passes, one failed by
    more than :data:`CERTIFY_FACTOR` times that is a *certified* failure (the exact solution fails
    it too), anything between is ``"unknown"``.

    Parameters
    ----------
    Pn : Plant
        Normalised plant (:func:`normalise`).
    gamma : float
        The level (> 0).
    keep_unknown : bool
        Return the pair also when the verdict is ``"unknown"`` with both solutions computed
        (for a caller that settles it by verifying the central controller).

    Returns
    -------
    pair : dict or None
        ``X``, ``Y`` (n, n), ``F`` (nw + nu, n), ``L`` (n, nz + ny), and ``X_alt``, ``Y_alt``
        (the other method's solutions, when it found one); None when the test does not pass
        (unless ``keep_unknown``).
    report : dict
        ``ok``, ``verdict`` (``"feasible"``; ``"infeasible"``: a certified failure, no
        controller reaches ``gamma``; ``"unknown"``), and ``failed`` (which condition) or
        ``rho`` (``rho(X Y) / gamma^2``), ``x_min_eig``, ``y_min_eig``, ``x_norm``, ``y_norm``,
        ``x_error``, ``y_error`` (the error estimates).
    """
    n, nw, nu, nz, ny = Pn.dims
    rep: dict[str, Any] = {"ok": False, "gamma": float(gamma), "verdict": "unknown"}
    pb = parrott_bound(Pn)
    if not gamma > pb:
        rep.update(verdict="infeasible", failed=f"gamma {gamma:.6g} <= Parrott bound {pb:.6g}")
        return None, rep
    B = np.hstack([Pn.B1, Pn.B2])
    C = np.vstack([Pn.C1, Pn.C2])
    D1 = np.hstack([Pn.D11, Pn.D12])
    Dc = np.vstack([Pn.D11, Pn.D21])
    R = D1.T @ D1 - np.diag(np.r_[np.full(nw, gamma ** 2), np.zeros(nu)])
    Rt = Dc @ Dc.T - np.diag(np.r_[np.full(nz, gamma ** 2), np.zeros(ny)])
    equations = {"X": (Pn.A, B, Pn.C1.T @ Pn.C1, R, Pn.C1.T @ D1),
                 "Y": (Pn.A.T, C.T, Pn.B1 @ Pn.B1.T, Rt, Pn.B1 @ Dc.T)}
    sol: dict[str, tuple[FloatArray, float, FloatArray | None]] = {}
    for name, W in (("R", R), ("Rt", Rt)) if n else ():
        if np.linalg.cond(W) > 1.0 / np.finfo(float).eps:  # a level on the Parrott bound
            rep["failed"] = f"{name} is singular to working precision"
            return None, rep
    h2 = _h2_hamiltonians(Pn)
    for name, eq in equations.items():
        # eigenvalues on the axis: no stabilising solution, whatever a solver returns (both
        # methods return "solutions" that pass a stabilising check there)
        H = _hamiltonian(*eq)
        if _on_axis(H, h2[name]):
            rep.update(verdict="infeasible", axis=True,
                       failed=f"{name} Riccati: its Hamiltonian has eigenvalues on the imaginary axis")
            return None, rep
        try:
            M, err, alt = _care(*eq)
        except (np.linalg.LinAlgError, ValueError) as exc:
            rep["failed"] = f"{name} Riccati: {exc}"
            return None, rep
        sol[name] = (M, max(err, _conditioning_floor(H, M)), alt)
    (X, ex, Xb), (Y, ey, Yb) = sol["X"], sol["Y"]
    if not (np.all(np.isfinite(X)) and np.all(np.isfinite(Y))):
        rep["failed"] = "non-finite Riccati solution"
        return None, rep
    vx, xmin, _ = _psd(X, ex)
    vy, ymin, _ = _psd(Y, ey)
    xn = float(np.linalg.norm(X, 2)) if n else 0.0
    yn = float(np.linalg.norm(Y, 2)) if n else 0.0
    rho = float(np.max(np.abs(np.linalg.eigvals(X @ Y)))) / gamma ** 2 if n else 0.0
    rep.update(x_min_eig=xmin, y_min_eig=ymin, rho=rho, x_norm=xn, y_norm=yn, x_error=ex, y_error=ey)
    undecided = None if not keep_unknown else {"X": X, "Y": Y, **_gains(Pn, X, Y, R, Rt)}
    for name, v, lo in (("X", vx, xmin), ("Y", vy, ymin)):
        if v != "pass":
            rep.update(verdict="infeasible" if v == "fail" else "unknown",
                       failed=f"{name} not >= 0 (min eig {lo:.3g})")
            return (undecided if v == "unknown" else None), rep
    if not rho < 1.0:
        # two estimates of its error, each sometimes far too coarse: the first-order bound from
        # the error estimates of X and Y (coarse when an inaccurate second method inflated them),
        # and how far the other method's solutions move it (coarse when that method is the
        # inaccurate one); a failure beyond the smaller is certified
        err = min(_rho_error(X, Y, ex, ey), _rho_spread(X, Y, Xb, Yb)) / gamma ** 2
        certain = rho - 1.0 > CERTIFY_FACTOR * err + RHO_ATOL
        rep.update(verdict="infeasible" if certain else "unknown",
                   failed=f"rho(X Y) = {rho:.6g} gamma^2 >= gamma^2")
        return (None if certain else undecided), rep
    rep.update(ok=True, verdict="feasible")
    pair = {"X": X, "Y": Y, **_gains(Pn, X, Y, R, Rt)}
    if Xb is not None:
        pair["X_alt"] = Xb
    if Yb is not None:
        pair["Y_alt"] = Yb
    return pair, rep


def _gains(Pn: Plant, X: FloatArray, Y: FloatArray, R: FloatArray, Rt: FloatArray) -> dict[str, FloatArray]:
    """``F`` and ``L`` of the module docstring from X and Y."""
    B = np.hstack([Pn.B1, Pn.B2])
    C = np.vstack([Pn.C1, Pn.C2])
    D1 = np.hstack([Pn.D11, Pn.D12])
    Dc = np.vstack([Pn.D11, Pn.D21])
    return {"F": -np.linalg.solve(R, D1.T @ Pn.C1 + B.T @ X),
            "L": -np.linalg.solve(Rt, (Pn.B1 @ Dc.T + Y @ C.T).T).T}


def _rho_error(X: FloatArray, Y: FloatArray, ex: float, ey: float) -> float:
    """First-order bound on how far ``rho(X Y)`` moves when X, Y move by at most ``ex``, ``ey``
    (2-norm): with u, v the left and right eigenvectors of the largest eigenvalue,
    ``(ex ||Y v|| ||u|| + ey ||X^T u|| ||v||) / |u^H v|`` (directional: the coarse bound
    ``ex ||Y|| + ||X|| ey`` is useless when Y's error lies where X is small)."""
    M = X @ Y
    w, vl, vr = sla.eig(M, left=True, right=True)
    k = int(np.argmax(np.abs(w)))
    u, v = vl[:, k], vr[:, k]
    den = abs(np.vdot(u, v))
    if not den > 0:
        return float("inf")
    return float((ex * np.linalg.norm(Y @ v) * np.linalg.norm(u) + ey * np.linalg.norm(X.T @ u) * np.linalg.norm(v)
                  + ex * ey * np.linalg.norm(u) * np.linalg.norm(v)) / den)


def _rho_spread(X: FloatArray, Y: FloatArray, Xb: FloatArray | None, Yb: FloatArray | None) -> float:
    """How far ``rho(X Y)`` moves when X and/or Y are replaced by the other method's solutions
    (infinite when there is none)."""
    alts = [(A, B) for A, B in ((Xb, Y), (X, Yb), (Xb, Yb)) if A is not None and B is not None]
    if not alts:
        return float("inf")
    rho = float(np.max(np.abs(np.linalg.eigvals(X @ Y))))
    return max(abs(float(np.max(np.abs(np.linalg.eigvals(A @ B)))) - rho) for A, B in alts)


def _h2_hamiltonians(Pn: Plant) -> dict[str, FloatArray]:
    """The Hamiltonians of the two H2 Riccati equations (gamma = infinity) of the normalised plant,
    under the names of their H-infinity counterparts (``"X"``, ``"Y"``)."""
    _, nw, nu, nz, ny = Pn.dims
    return {"X": _hamiltonian(Pn.A, Pn.B2, Pn.C1.T @ Pn.C1, np.eye(nu), Pn.C1.T @ Pn.D12),
            "Y": _hamiltonian(Pn.A.T, Pn.C2.T, Pn.B1 @ Pn.B1.T, np.eye(ny), Pn.B1 @ Pn.D21.T)}


def regular(Pn: Plant) -> tuple[bool, str]:
    """Whether the Riccati route applies to the normalised plant: no zero of
    ``(A, B2, C1, D12)`` or ``(A, B1, C2, D21)`` on the imaginary axis, tested on the
    Hamiltonians of the two H2 Riccati equations (gamma = infinity), which have eigenvalues
    within :data:`REGULAR_RTOL` of their spectral radius from the axis exactly then (or when a
    mode on the axis is uncontrollable or unobservable).

    Parameters
    ----------
    Pn : Plant
        Normalised plant (:func:`normalise`).

    Returns
    -------
    (bool, str)
        And, when not, which pair has the zero.
    """
    if Pn.dims[0] == 0:
        return True, ""
    names = {"X": "(A, B2, C1, D12)", "Y": "(A, B1, C2, D21)"}
    for key, H in _h2_hamiltonians(Pn).items():
        d, rho = _axis_distance(H)
        if d <= REGULAR_RTOL * rho:
            return False, f"{names[key]} has a zero on the imaginary axis (or an uncontrollable mode there)"
    return True, ""


def central_controller(Pn: Plant, gamma: float, pair: dict[str, FloatArray]
                       ) -> ControllerMatrices:
    """The central controller of the module docstring from :func:`riccati_pair`'s output.

    Parameters
    ----------
    Pn : Plant
        Normalised plant.
    gamma : float
        The level the pair was computed at.
    pair : dict
        ``X``, ``Y``, ``F``, ``L``.

    Returns
    -------
    ControllerMatrices
        Order n, ``u~ = K y~`` in the normalised plant's signals.
    """
    n, nw, nu, nz, ny = Pn.dims
    D1111, D1112, D1121, D1122 = _split_d11(Pn)
    if D1111.size:
        G = gamma ** 2 * np.eye(D1111.shape[0]) - D1111 @ D1111.T
        Dk = -D1121 @ D1111.T @ np.linalg.solve(G, D1112) - D1122
    else:
        Dk = -D1122
    F, L = pair["F"], pair["L"]
    F12, F2 = F[nw - ny:nw], F[nw:]
    L12, L2 = L[:, nz - nu:nz], L[:, nz:]
    Z = np.linalg.inv(np.eye(n) - pair["Y"] @ pair["X"] / gamma ** 2)
    B = np.hstack([Pn.B1, Pn.B2])
    Bk = Z @ (-L2 + (Pn.B2 + L12) @ Dk)
    Ck = F2 - Dk @ (Pn.C2 + F12)
    Ak = Pn.A + B @ F - Bk @ (Pn.C2 + F12)
    return ControllerMatrices(Ak, Bk, Ck, Dk)


def unit_level(P0: Plant, gamma: float) -> Plant:
    """``P0`` with z divided by ``gamma``: its level-1 problem is the level-gamma problem.

    At level gamma the Riccati weights ``R``, ``Rt`` hold ``gamma**2`` beside terms of
    order 1 (condition number ~``gamma**2``: scipy refuses ``R`` from gamma ~1e8); scaled
    to level 1 their entries are of order 1 whatever gamma is.

    Parameters
    ----------
    P0 : Plant
        Plant with D22 = 0.
    gamma : float
        The level (> 0).
    """
    return P0.replace(C1=P0.C1 / gamma, D11=P0.D11 / gamma, D12=P0.D12 / gamma)


def schur_balanced(P: Plant) -> Plant:
    """``P`` in the real Schur basis of A, scaled by the powers of two that balance the
    triangular A (:func:`scipy.linalg.matrix_balance`): the same system in coordinates that
    undo an ill-conditioned realisation.

    A similarity ``x = T x'`` with a large cond(T) mixes states of very different scales, and
    the Riccati solutions' error estimates then grow with it (measured: 1e7-1e12 on
    python-control's robust_siso design 2 under cond(T) = 4.8e3, every existence test
    undecided). The Schur basis is orthogonal (rounding of the order of the original's) and
    the scaling by powers of two is exact, so nothing is lost; the existence test and the
    central controller are tried in these coordinates when the given ones leave the verdict
    undecided. A controller is the same for both, since only the plant's state basis changes.

    Parameters
    ----------
    P : Plant
        Any coordinates.

    Returns
    -------
    Plant
        ``(D^-1 U' A U D, D^-1 U' B, C U D, D)`` blocks, U orthogonal, D diagonal.
    """
    n = P.A.shape[0]
    if n == 0:
        return P
    As, U = sla.schur(P.A, output="real")
    _, (s, _) = sla.matrix_balance(As, permute=False, separate=True)
    inv = 1.0 / s
    return P.replace(A=(As * s[None, :]) * inv[:, None], B1=inv[:, None] * (U.T @ P.B1),
                     B2=inv[:, None] * (U.T @ P.B2), C1=(P.C1 @ U) * s[None, :], C2=(P.C2 @ U) * s[None, :])


def existence(P0: Plant, gamma: float, keep_unknown: bool = False
              ) -> tuple[Plant | None, Normalisation | None, dict[str, FloatArray] | None,
                         dict[str, Any]]:
    """The existence test at ``gamma``: :func:`riccati_pair` at level 1 of
    :func:`unit_level` ``(P0, gamma)``, normalised (``keep_unknown`` as there).

    Returns
    -------
    (Pn, normalisation, pair, report)
        ``pair`` None when the test fails (``report["failed"]``); ``Pn`` and the
        normalisation None when the plant is singular.
    """
    try:
        Pn, nm = normalise(unit_level(P0, gamma))
    except NumericalError as exc:
        return None, None, None, {"ok": False, "failed": str(exc)}
    pair, rep = riccati_pair(Pn, 1.0, keep_unknown)
    rep["gamma"] = float(gamma)
    return Pn, nm, pair, rep


def controller_at(P0: Plant, gamma: float) -> tuple[ControllerMatrices | None, dict[str, Any]]:
    """Test existence at ``gamma`` (:func:`existence`) and build the central controller.

    Parameters
    ----------
    P0 : Plant
        Plant with D22 = 0 (any coordinates; the controller is for these).
    gamma : float
        The level.

    Returns
    -------
    (ControllerMatrices or None, report)
        The controller for ``P0`` (None when the existence test fails or the plant is
        singular; ``report["failed"]`` says why), and :func:`riccati_pair`'s report
        (figures of the level-1 problem: ``X``, ``Y`` there are ``X / gamma**2``,
        ``Y`` of the original) with ``conditioning``: ``cond_M`` (of
        ``I - gamma^-2 Y X``, the inverse of Z), ``cond_X``, ``cond_Y``.
    """
    Ks, rep = controller_candidates(P0, gamma)
    return (Ks[0] if Ks else None), rep


def controller_candidates(P0: Plant, gamma: float, balanced: bool = False
                          ) -> tuple[list[ControllerMatrices], dict[str, Any]]:
    """:func:`controller_at`'s controller first, then those built from the other Riccati
    method's X and/or Y (:func:`_care`): on an ill-conditioned plant (cond X ~1e12, squared
    near-integrating weights) the closed loop of one can miss the level by 2 % where another's
    meets it; the caller's gate decides.

    Parameters
    ----------
    P0 : Plant
        Plant with D22 = 0.
    gamma : float
        The level.
    balanced : bool
        Build them in :func:`schur_balanced` coordinates (the controllers are for ``P0`` all
        the same).

    Returns
    -------
    (list of ControllerMatrices, report)
        Empty when the existence test fails; the report as :func:`controller_at`'s.
    """
    Pn, nm, pair, rep = existence(schur_balanced(P0) if balanced else P0, gamma)
    if pair is None or Pn is None or nm is None:
        return [], rep
    n, nw, nu, nz, ny = Pn.dims
    rep["conditioning"] = {
        "cond_M": float(np.linalg.cond(np.eye(n) - pair["Y"] @ pair["X"])) if n else 1.0,
        "cond_X": float(np.linalg.cond(pair["X"])) if n else 1.0,
        "cond_Y": float(np.linalg.cond(pair["Y"])) if n else 1.0}
    D1 = np.hstack([Pn.D11, Pn.D12])
    Dc = np.vstack([Pn.D11, Pn.D21])
    R = D1.T @ D1 - np.diag(np.r_[np.ones(nw), np.zeros(nu)])
    Rt = Dc @ Dc.T - np.diag(np.r_[np.ones(nz), np.zeros(ny)])
    pairs = [pair]
    for X, Y in ((pair.get("X_alt"), pair["Y"]), (pair["X"], pair.get("Y_alt")),
                 (pair.get("X_alt"), pair.get("Y_alt"))):
        if X is not None and Y is not None:
            pairs.append({"X": X, "Y": Y, **_gains(Pn, X, Y, R, Rt)})
    out: list[ControllerMatrices] = []
    for k, pr in enumerate(pairs):
        try:
            K = nm.controller(central_controller(Pn, 1.0, pr))
        except np.linalg.LinAlgError as exc:
            if k == 0:
                rep.update(ok=False, failed=f"central controller: {exc}")
            continue
        if all(np.all(np.isfinite(M)) for M in (K.A, K.B, K.C, K.D)):
            out.append(K)
        elif k == 0:
            rep.update(ok=False, failed="central controller: non-finite entries")
    if out and not rep.get("ok"):
        rep.update(ok=True, failed=None)
    return out, rep


def _settles(P0: Plant, Pn: Plant, nm: Normalisation, pair: dict[str, FloatArray], gamma: float) -> bool:
    """Whether the central controller built from an undecided pair at ``gamma`` gives a stable
    closed loop of norm at most ``gamma`` on ``P0`` (then a controller exists there, whatever the
    test said)."""
    try:
        K = nm.controller(central_controller(Pn, 1.0, pair))
    except np.linalg.LinAlgError:
        return False
    if not all(np.all(np.isfinite(M)) for M in (K.A, K.B, K.C, K.D)):
        return False
    return check_closed_loop(P0, K, gamma, rtol=0.0).ok


def riccati_optimum(P0: Plant, guess: float, rtol: float = 1e-4, max_iter: int = 80,
                    atol: float = 0.0) -> tuple[float | None, dict[str, Any]]:
    """The smallest gamma at which :func:`existence` passes, to ``rtol``, with a certified
    lower bound: an upper end found from ``guess`` by factors of :data:`EXPAND` (up to
    :data:`GAMMA_MAX`), then a geometric bisection down to the floor ``max(Parrott bound,
    atol)`` (or ``guess * 1e-12``).

    A level that does not pass moves the bisection's lower end; only a *certified* failure
    (:func:`riccati_pair`'s ``"infeasible"``) moves the certified lower bound, so an
    ``"unknown"`` verdict can widen the bracket but never makes it claim too much.

    Parameters
    ----------
    P0 : Plant
        Plant with D22 = 0.
    guess : float
        First upper end tried (> 0), e.g. the LMI optimum.
    rtol : float
        Relative width at which the bisection stops.
    max_iter : int
        Cap on the existence tests.
    atol : float
        Absolute floor: when the test passes there the floor is returned (an optimum of ~0).

    Returns
    -------
    (gamma_hi or None, report)
        The upper end of the final bracket (a level that passed), None when no level up
        to :data:`GAMMA_MAX` passes; the report has ``lower`` (the highest level that
        did not pass, or the floor), ``certified_lower`` (the highest level at which no
        controller exists, proved by a certified failure; the Parrott bound, or 0, when
        none was), ``unknown`` (tests without a verdict in either realisation), ``settled``
        (tests without a verdict whose central controller verified at that level, counted as
        passing), ``balanced`` (passes decided in :func:`schur_balanced` coordinates, tried when
        the given ones leave a test undecided), ``uncertified`` (failures found only there:
        they steer the bisection, they certify nothing), ``contradicted`` (passes below a certified
        failure, counted as undecided: the existence test is monotone in gamma, its verdicts
        near the rounding limit need not be), ``tests`` and, on failure, ``failed``.
    """
    try:
        Pn = normalise(P0)[0]
    except NumericalError as exc:
        return None, {"failed": str(exc), "tests": 0}
    ok, why = regular(Pn)
    if not ok:
        return None, {"failed": f"not a regular problem: {why}", "tests": 0}
    pb = parrott_bound(Pn)
    floor = max(pb, atol) if atol > 0 else max(pb, guess * 1e-12)
    rep: dict[str, Any] = {"tests": 0, "unknown": 0, "settled": 0, "balanced": 0, "uncertified": 0,
                           "contradicted": 0, "certified_lower": pb}

    realisations = [P0]

    def test(g: float) -> bool | None:
        """True: a controller exists at g; False: none does (certified when the given coordinates
        say so); None: undecided."""
        rep["tests"] += 1
        axis = False
        for k in range(2):  # the given coordinates, then (when undecided) the Schur-balanced ones
            if k == len(realisations):
                realisations.append(schur_balanced(P0))
            Pl, nm, pair, r = existence(realisations[k], g, keep_unknown=True)
            rep["last_failed"] = r.get("failed")
            below = g < rep["certified_lower"]  # a pass there contradicts a certified failure above it
            if r.get("ok") and not below:
                rep["balanced"] += k
                return True
            if r.get("ok"):
                rep["contradicted"] += 1
                continue
            if r.get("verdict") == "infeasible":
                # a certificate from the given coordinates; the axis test (computed eigenvalues:
                # realisation-dependent near the axis) only when both realisations find it; the
                # balanced coordinates alone steer the search and prove nothing (their scaling
                # by 1e-8 .. 1e11 can make an error estimate optimistic)
                if (k == 0 and not r.get("axis")) or (k == 1 and axis and r.get("axis")):
                    rep["certified_lower"] = max(rep["certified_lower"], g)
                    return False
                axis = bool(r.get("axis"))
                if k == 1:
                    rep["uncertified"] += 1
                    return False
                continue
            if not below and pair is not None and Pl is not None and nm is not None and \
                    _settles(P0, Pl, nm, pair, g):
                rep["settled"] += 1  # "unknown", but its central controller verifies at g: a proof
                return True
        rep["unknown"] += 1
        return None

    if atol > 0 and floor > pb and test(floor):
        return float(floor), {**rep, "lower": float(pb)}
    hi, lo = max(guess, floor * (1.0 + rtol)), floor
    while not test(hi):  # an undecided level is passed over like a failure, without raising lo
        if rep["certified_lower"] >= hi:
            lo = hi
        if hi >= GAMMA_MAX or rep["tests"] >= max_iter:
            return None, {**rep, "failed": f"the existence test fails up to {hi:.6g} "
                          f"({rep.get('last_failed')})"}
        hi = min(hi * EXPAND, GAMMA_MAX)
    lo = max(lo, min(rep["certified_lower"], hi))
    while hi > lo * (1.0 + rtol) and rep["tests"] < max_iter:
        # split at the middle; when that level is undecided, at other points of the bracket,
        # and only when none decides is the bracket cut at the undecided level (not a proof:
        # the certified bound stays where it was)
        for frac in SPLITS:
            mid = float(lo * (hi / lo) ** frac)
            verdict = test(mid)
            if verdict is not None or rep["tests"] >= max_iter:
                break
        if verdict:
            hi = mid
        elif verdict is False:
            lo = mid
        else:
            lo = float(lo * (hi / lo) ** SPLITS[0])
    # "unknown" verdicts near the optimum leave the certificate behind: look for a certified
    # failure just below the bracket
    for d in CERTIFY_STEPS:
        g = lo * (1.0 - d)
        if rep["certified_lower"] >= g * (1.0 - rtol) or rep["tests"] >= max_iter:
            break
        if test(g):  # an earlier "unknown" hid a passing level
            hi = lo = g
        elif rep["certified_lower"] >= g:
            break
    rep.pop("last_failed", None)
    return float(hi), {**rep, "lower": float(lo)}
