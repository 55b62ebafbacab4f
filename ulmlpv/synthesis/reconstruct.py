"""Controller matrices from the SGC97 change of variables, and the D22 loop transformation.

Given X, Y and per vertex (Ahat, Bhat, Chat, Dhat), pick M, N with ``M N^T = I - X Y``
and invert

    Ahat = N Ak M^T + N Bk C2 X + Y B2 Ck M^T + Y (A + B2 Dk C2) X
    Bhat = N Bk + Y B2 Dk,   Chat = Ck M^T + Dk C2 X,   Dhat = Dk.

The split is the balanced one from the SVD ``I - X Y = U S V^T``: ``M = U S^1/2``,
``N = V S^1/2`` so ``cond(M) = cond(N) = sqrt(cond(I - X Y))`` (the smallest possible for
both at once); a lopsided split such as ``N = I`` puts all of ``cond(I - XY)`` into one
inverse. M, N are common to the vertices, so all vertex controllers share one state basis
and can be interpolated.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ulmlpv.errors import NumericalError
from ulmlpv.synthesis.plant import ControllerMatrices, Plant
from ulmlpv.synthesis.scaling import balance_diagonal

__all__ = ["split_mn", "reconstruct", "d22_transform", "balance_controllers", "SINGULAR_SIGMA",
           "D22_MAX_COND"]

FloatArray = NDArray[np.float64]
#: ``I - X Y`` with a smallest singular value at or below this is singular (the
#: verification judges every larger one).
SINGULAR_SIGMA = 1e-300
#: ``I + Dk D22`` worse conditioned than this makes the D22 loop transformation ill-posed.
D22_MAX_COND = 1e12


def split_mn(X: FloatArray, Y: FloatArray) -> tuple[FloatArray, FloatArray, dict[str, float]]:
    """Balanced factors ``M, N`` of ``I - X Y`` and their conditioning.

    Parameters
    ----------
    X, Y : ndarray, shape (n, n)
        The Lyapunov pair.

    Returns
    -------
    M, N : ndarray, shape (n, n)
        ``M = U S^1/2``, ``N = V S^1/2`` from ``I - X Y = U S V^T``.
    info : dict
        ``cond_I_minus_XY``, ``cond_M`` (= cond N), ``cond_X``, ``cond_Y``.

    Raises
    ------
    NumericalError
        ``I - X Y`` is singular (the pair is on the coupling boundary).
    """
    n = X.shape[0]
    if n == 0:  # static controller: nothing to split
        return np.zeros((0, 0)), np.zeros((0, 0)), {"cond_I_minus_XY": 1.0, "cond_M": 1.0,
                                                    "cond_X": 1.0, "cond_Y": 1.0}
    IXY = np.eye(n) - X @ Y
    U, s, Vt = np.linalg.svd(IXY)
    if not s[-1] > SINGULAR_SIGMA or not np.isfinite(s[0]):  # verification judges the rest
        raise NumericalError("I - XY is singular: the Lyapunov pair sits on the coupling "
                             "boundary (gamma too close to its optimum)",
                             hint="increase gamma_backoff",
                             details={"sigma_min": float(s[-1]), "sigma_max": float(s[0])})
    r = np.sqrt(s)
    M = U * r[None, :]
    N = Vt.T * r[None, :]
    info = {"cond_I_minus_XY": float(s[0] / s[-1]), "cond_M": float(r[0] / r[-1]),
            "cond_X": float(np.linalg.cond(X)), "cond_Y": float(np.linalg.cond(Y))}
    return M, N, info


def reconstruct(P: Plant, X: FloatArray, Y: FloatArray, Ah: FloatArray, Bh: FloatArray,
                Ch: FloatArray, Dh: FloatArray, M: FloatArray, N: FloatArray) -> ControllerMatrices:
    """Controller at one vertex (plant with D22 = 0): the inversion of the module doc.

    Parameters
    ----------
    P : Plant
        Scaled vertex plant, D22 = 0.
    X, Y : ndarray, shape (n, n)
        The Lyapunov pair.
    Ah, Bh, Ch, Dh : ndarray, shapes (n, n), (n, ny), (nu, n), (nu, ny)
        The transformed controller variables of this vertex.
    M, N : ndarray, shape (n, n)
        Factors with ``M N^T = I - X Y`` (:func:`split_mn`).
    """
    A, B2, C2 = P.A, P.B2, P.C2
    Dk = Dh
    # Ck M^T = Ch - Dk C2 X  ->  Ck = (Ch - Dk C2 X) M^-T
    Ck = np.linalg.solve(M, (Ch - Dk @ C2 @ X).T).T
    Bk = np.linalg.solve(N, Bh - Y @ B2 @ Dk)
    R = Ah - N @ Bk @ C2 @ X - Y @ B2 @ Ck @ M.T - Y @ (A + B2 @ Dk @ C2) @ X
    Ak = np.linalg.solve(N, np.linalg.solve(M, R.T).T)
    return ControllerMatrices(Ak, Bk, Ck, Dk)


def d22_transform(K0: ControllerMatrices, D22: np.ndarray) -> ControllerMatrices:
    """``K = K0 (I + D22 K0)^-1``: the controller for the plant with feedthrough D22.

    K0 was designed for ``y0 = y - D22 u``; closing ``u = K0 (y - D22 u)`` gives the
    realisation below, valid when ``I + Dk D22`` is invertible.

    Parameters
    ----------
    K0 : ControllerMatrices
        Controller designed for the plant with D22 = 0.
    D22 : ndarray, shape (ny, nu)
        The plant's feedthrough u -> y (all zero: K0 is returned).

    Raises
    ------
    NumericalError
        ``I + Dk D22`` is worse conditioned than :data:`D22_MAX_COND`.
    """
    if not np.any(D22):
        return K0
    nu = K0.D.shape[0]
    E = np.eye(nu) + K0.D @ D22
    c = np.linalg.cond(E)
    if not np.isfinite(c) or c > D22_MAX_COND:
        raise NumericalError("I + Dk D22 is singular: the loop transformation for D22 != 0 "
                             "is ill-posed", details={"cond": float(c)})
    Ei = np.linalg.inv(E)
    Ck = Ei @ K0.C
    Dk = Ei @ K0.D
    Ak = K0.A - K0.B @ D22 @ Ck
    Bk = K0.B @ (np.eye(D22.shape[0]) - D22 @ Dk)
    return ControllerMatrices(Ak, Bk, Ck, Dk)


def balance_controllers(Ks: list[ControllerMatrices]) -> list[ControllerMatrices]:
    """One diagonal (power-of-two) state similarity for all vertex controllers.

    Same transfer functions; entries of comparable size, which matters once the
    controller is discretised and run in floating point.

    Parameters
    ----------
    Ks : list of ControllerMatrices
        Vertex controllers sharing one state basis (it stays shared).
    """
    n = Ks[0].A.shape[0]
    if n == 0:
        return Ks
    t = balance_diagonal(np.max([np.abs(k.A) for k in Ks], axis=0),
                         np.max([np.abs(k.B) for k in Ks], axis=0),
                         np.max([np.abs(k.C) for k in Ks], axis=0))
    ti = 1.0 / t
    return [ControllerMatrices(ti[:, None] * k.A * t[None, :], ti[:, None] * k.B, k.C * t[None, :], k.D)
            for k in Ks]
