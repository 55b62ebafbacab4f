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

from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from ulmlpv.errors import NumericalError
from ulmlpv.synthesis.plant import ControllerMatrices, Plant

__all__ = ["Normalisation", "normalise", "parrott_bound", "riccati_pair", "central_controller",
           "unit_level", "existence", "controller_at", "riccati_optimum", "RANK_RTOL", "PSD_RTOL", "EXPAND",
           "GAMMA_MAX"]

FloatArray = NDArray[np.float64]

#: D12 / D21 whose smallest singular value is below this fraction of the largest (or
#: zero) are refused (the normalisation would divide by it: the problem is singular).
RANK_RTOL = 1e-10
#: Factor by which :func:`riccati_optimum` raises a failing upper end.
EXPAND = 4.0
#: Largest level :func:`riccati_optimum` tries.
GAMMA_MAX = 1e12
#: ``X >= 0`` passes when ``min eig(X) >= -PSD_RTOL * max(1, ||X||)`` (same for Y).
PSD_RTOL = 1e-9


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
    U, s, Vt = np.linalg.svd(P.D12)
    U2, s2, V2t = np.linalg.svd(P.D21)
    for name, sv in (("D12", s), ("D21", s2)):
        if sv.size and not (sv[0] > 0 and sv[-1] > RANK_RTOL * sv[0]):
            raise NumericalError(f"{name} is rank deficient (singular values {sv}): "
                                 f"singular problem")
    Uz = np.hstack([U[:, nu:], U[:, :nu]])
    Tu = Vt.T / s[None, :]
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


def _psd(M: FloatArray) -> tuple[bool, float]:
    """Whether the symmetric ``M`` is positive semidefinite within :data:`PSD_RTOL`, and
    its smallest eigenvalue."""
    ev = np.linalg.eigvalsh(0.5 * (M + M.T))
    lo = float(ev[0]) if ev.size else 0.0
    return lo >= -PSD_RTOL * max(1.0, float(np.max(np.abs(ev))) if ev.size else 1.0), lo


def riccati_pair(Pn: Plant, gamma: float) -> tuple[dict[str, FloatArray] | None, dict[str, Any]]:
    """The existence test of the module docstring at ``gamma``, and X, Y, F, L when it passes.

    Parameters
    ----------
    Pn : Plant
        Normalised plant (:func:`normalise`).
    gamma : float
        The level (> 0).

    Returns
    -------
    pair : dict or None
        ``X``, ``Y`` (n, n), ``F`` (nw + nu, n), ``L`` (n, nz + ny); None when the test
        fails.
    report : dict
        ``ok``, and ``failed`` (which condition) or ``rho`` (``rho(X Y) / gamma^2``),
        ``x_min_eig``, ``y_min_eig``, ``x_norm``, ``y_norm``.
    """
    n, nw, nu, nz, ny = Pn.dims
    rep: dict[str, Any] = {"ok": False, "gamma": float(gamma)}
    if not gamma > parrott_bound(Pn):
        rep["failed"] = f"gamma {gamma:.6g} <= Parrott bound {parrott_bound(Pn):.6g}"
        return None, rep
    B = np.hstack([Pn.B1, Pn.B2])
    C = np.vstack([Pn.C1, Pn.C2])
    D1 = np.hstack([Pn.D11, Pn.D12])
    Dc = np.vstack([Pn.D11, Pn.D21])
    R = D1.T @ D1 - np.diag(np.r_[np.full(nw, gamma ** 2), np.zeros(nu)])
    Rt = Dc @ Dc.T - np.diag(np.r_[np.full(nz, gamma ** 2), np.zeros(ny)])
    try:
        X = sla.solve_continuous_are(Pn.A, B, Pn.C1.T @ Pn.C1, R, s=Pn.C1.T @ D1)
    except (np.linalg.LinAlgError, ValueError) as exc:
        rep["failed"] = f"X Riccati: {exc}"
        return None, rep
    try:
        Y = sla.solve_continuous_are(Pn.A.T, C.T, Pn.B1 @ Pn.B1.T, Rt, s=Pn.B1 @ Dc.T)
    except (np.linalg.LinAlgError, ValueError) as exc:
        rep["failed"] = f"Y Riccati: {exc}"
        return None, rep
    X, Y = 0.5 * (X + X.T), 0.5 * (Y + Y.T)
    okx, xmin = _psd(X)
    oky, ymin = _psd(Y)
    rho = float(np.max(np.abs(np.linalg.eigvals(X @ Y)))) / gamma ** 2 if n else 0.0
    rep.update(x_min_eig=xmin, y_min_eig=ymin, rho=rho,
               x_norm=float(np.linalg.norm(X, 2)) if n else 0.0,
               y_norm=float(np.linalg.norm(Y, 2)) if n else 0.0)
    if not (np.all(np.isfinite(X)) and np.all(np.isfinite(Y))):
        rep["failed"] = "non-finite Riccati solution"
        return None, rep
    if not okx:
        rep["failed"] = f"X not >= 0 (min eig {xmin:.3g})"
        return None, rep
    if not oky:
        rep["failed"] = f"Y not >= 0 (min eig {ymin:.3g})"
        return None, rep
    if not rho < 1.0:
        rep["failed"] = f"rho(X Y) = {rho:.6g} gamma^2 >= gamma^2"
        return None, rep
    F = -np.linalg.solve(R, D1.T @ Pn.C1 + B.T @ X)
    L = -np.linalg.solve(Rt, (Pn.B1 @ Dc.T + Y @ C.T).T).T
    rep["ok"] = True
    return {"X": X, "Y": Y, "F": F, "L": L}, rep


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


def existence(P0: Plant, gamma: float
              ) -> tuple[Plant | None, Normalisation | None, dict[str, FloatArray] | None,
                         dict[str, Any]]:
    """The existence test at ``gamma``: :func:`riccati_pair` at level 1 of
    :func:`unit_level` ``(P0, gamma)``, normalised.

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
    pair, rep = riccati_pair(Pn, 1.0)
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
    Pn, nm, pair, rep = existence(P0, gamma)
    if pair is None or Pn is None or nm is None:
        return None, rep
    n = Pn.dims[0]
    rep["conditioning"] = {
        "cond_M": float(np.linalg.cond(np.eye(n) - pair["Y"] @ pair["X"])) if n else 1.0,
        "cond_X": float(np.linalg.cond(pair["X"])) if n else 1.0,
        "cond_Y": float(np.linalg.cond(pair["Y"])) if n else 1.0}
    try:
        K = nm.controller(central_controller(Pn, 1.0, pair))
    except np.linalg.LinAlgError as exc:
        rep.update(ok=False, failed=f"central controller: {exc}")
        return None, rep
    if not all(np.all(np.isfinite(M)) for M in (K.A, K.B, K.C, K.D)):
        rep.update(ok=False, failed="central controller: non-finite entries")
        return None, rep
    return K, rep


def riccati_optimum(P0: Plant, guess: float, rtol: float = 1e-4, max_iter: int = 80
                    ) -> tuple[float | None, dict[str, Any]]:
    """The smallest gamma at which :func:`existence` passes, to ``rtol``: an upper end
    found from ``guess`` by factors of :data:`EXPAND` (up to :data:`GAMMA_MAX`), then a
    geometric bisection down to the Parrott bound (or ``guess * 1e-12``).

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

    Returns
    -------
    (gamma_hi or None, report)
        The upper end of the final bracket (a level that passed), None when no level up
        to :data:`GAMMA_MAX` passes; the report has ``lower`` (the highest level that
        failed, or the floor), ``tests`` and, on failure, ``failed``.
    """
    try:
        floor = max(parrott_bound(normalise(P0)[0]), guess * 1e-12)
    except NumericalError as exc:
        return None, {"failed": str(exc), "tests": 0}
    hi, tests, lo = max(guess, floor * (1.0 + rtol)), 0, floor
    while True:
        tests += 1
        pair, rep = existence(P0, hi)[2:]
        if pair is not None:
            break
        lo = hi
        if hi >= GAMMA_MAX or tests >= max_iter:
            return None, {"failed": f"the existence test fails up to {hi:.6g} "
                          f"({rep.get('failed')})", "tests": tests}
        hi = min(hi * EXPAND, GAMMA_MAX)
    while hi > lo * (1.0 + rtol) and tests < max_iter:
        mid = float(np.sqrt(lo * hi))
        tests += 1
        if existence(P0, mid)[2] is None:
            lo = mid
        else:
            hi = mid
    return float(hi), {"lower": float(lo), "tests": tests}
