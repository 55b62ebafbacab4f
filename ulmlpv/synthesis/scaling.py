"""Scaling of the generalised plant before the LMIs, and undoing it on the controller.

Interior-point LMI solvers lose digits in proportion to the spread of magnitudes in the
data. What is free to change without changing the problem:

* a state similarity ``x = T x_s`` (diagonal T, powers of two so it is exact in floating
  point), chosen to balance row and column norms of ``[[A, B], [C, 0]]`` in the manner of
  SLICOT TB01ID. It does not reach the controller (whose I/O is u, y);
* scalings of u and y, ``u = Su u_s``, ``y = Sy y_s``: the scaled controller is mapped back
  with ``K = Su K_s Sy^-1``;
* one common scalar on z (``z_s = z / cz``), which divides gamma by ``cz``. Per-channel
  scalings of w or z would change the norm and are not used.

For a polytope the same scaling is applied to every vertex, so B2, C2, D12, D21 stay
vertex-independent.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ulmlpv.synthesis.plant import ControllerMatrices, Plant

__all__ = ["Scaling", "compute_scaling", "identity_scaling", "balance_diagonal", "BALANCE_SWEEPS",
           "BALANCE_GAIN"]

FloatArray = NDArray[np.float64]

#: Sweeps of :func:`balance_diagonal` at most; each visits every state once (it stops at the
#: first sweep that changes nothing, usually after 2-4).
BALANCE_SWEEPS = 30
#: A rescale of one state is kept only if it cuts its row + column norm to this fraction or
#: less: the margin keeps the sweeps from cycling between near-equal scalings.
BALANCE_GAIN = 0.95


@dataclass(frozen=True)
class Scaling:
    """``x = T x_s``, ``u = Su u_s``, ``y = Sy y_s``, ``z_s = z / cz``.

    Attributes
    ----------
    T : ndarray, shape (n,)
        Diagonal of the state scaling (powers of two).
    Su : ndarray, shape (nu,)
        Diagonal of the input scaling.
    Sy : ndarray, shape (ny,)
        Diagonal of the measurement scaling.
    cz : float
        Common factor of the performance outputs; gamma scales by ``1 / cz``.
    """

    T: FloatArray
    Su: FloatArray
    Sy: FloatArray
    cz: float = 1.0

    def apply(self, P: Plant) -> Plant:
        """The scaled plant (same H-inf problem, gamma divided by ``cz``).

        Parameters
        ----------
        P : Plant
            Plant in original coordinates.
        """
        t, ti = self.T, 1.0 / self.T
        su, sy_i, czi = self.Su, 1.0 / self.Sy, 1.0 / self.cz
        return Plant(
            A=ti[:, None] * P.A * t[None, :],
            B1=ti[:, None] * P.B1,
            B2=ti[:, None] * P.B2 * su[None, :],
            C1=czi * P.C1 * t[None, :],
            C2=sy_i[:, None] * P.C2 * t[None, :],
            D11=czi * P.D11,
            D12=czi * P.D12 * su[None, :],
            D21=sy_i[:, None] * P.D21,
            D22=sy_i[:, None] * P.D22 * su[None, :],
        )

    def unscale_controller(self, K: ControllerMatrices) -> ControllerMatrices:
        """Controller for the original plant from one designed for the scaled plant.

        Parameters
        ----------
        K : ControllerMatrices
            Controller of the scaled plant (its state is not scaled: ``K = Su K_s Sy^-1``).
        """
        syi = 1.0 / self.Sy
        return ControllerMatrices(K.A, K.B * syi[None, :], self.Su[:, None] * K.C,
                          self.Su[:, None] * K.D * syi[None, :])

    def unscale_gamma(self, gamma_s: float) -> float:
        """gamma of the original plant from that of the scaled one.

        Parameters
        ----------
        gamma_s : float
            Level in the scaled units (``z_s = z / cz``).
        """
        return gamma_s * self.cz


def identity_scaling(P: Plant) -> Scaling:
    """The scaling that changes nothing, sized for ``P``.

    Parameters
    ----------
    P : Plant
        Gives n, nu and ny.
    """
    n, nw, nu, nz, ny = P.dims
    return Scaling(np.ones(n), np.ones(nu), np.ones(ny), 1.0)


def _pow2(v: Any) -> Any:
    """The power of two nearest ``v`` on a log scale (elementwise)."""
    return 2.0 ** np.round(np.log2(v))


def balance_diagonal(A_abs: FloatArray, B_abs: FloatArray, C_abs: FloatArray,
                     max_sweeps: int = BALANCE_SWEEPS) -> FloatArray:
    """Powers of two ``t`` that balance ``T^-1 A T``, ``T^-1 B``, ``C T`` (``T = diag(t)``).

    Row ``i`` of the scaled ``[A_off, B]`` shrinks by ``t_i`` and column ``i`` of
    ``[A_off; C]`` grows by it (``A_off``: A without its diagonal, which a diagonal
    similarity does not change); each sweep moves every ``t_i`` by the power of two
    nearest ``sqrt(row / col)`` when that cuts ``row + col`` by the margin of
    :data:`BALANCE_GAIN` (Parlett-Reinsch rule, as SLICOT TB01ID).

    Parameters
    ----------
    A_abs : ndarray, shape (n, n)
        Entrywise magnitudes of the state matrix (a maximum over vertices, or one plant's).
    B_abs : ndarray, shape (n, m)
        Entrywise magnitudes of all input columns.
    C_abs : ndarray, shape (p, n)
        Entrywise magnitudes of all output rows.
    max_sweeps : int
        Sweeps over the states at most (it stops earlier when a sweep changes nothing).

    Returns
    -------
    ndarray, shape (n,)
        The diagonal of T (exact powers of two, so the similarity is exact in floating point).
    """
    n = A_abs.shape[0]
    t = np.ones(n)
    Ao = A_abs.copy()
    np.fill_diagonal(Ao, 0.0)
    for _ in range(max_sweeps):
        changed = False
        for i in range(n):
            col = np.hypot(np.linalg.norm(Ao[:, i] * t[i] / t), np.linalg.norm(C_abs[:, i]) * t[i])
            row = np.hypot(np.linalg.norm(Ao[i, :] * t / t[i]), np.linalg.norm(B_abs[i, :]) / t[i])
            if col == 0.0 or row == 0.0:
                continue
            f = _pow2(np.sqrt(row / col))
            if f != 1.0 and col * f + row / f < BALANCE_GAIN * (col + row):
                t[i] *= f
                changed = True
        if not changed:
            break
    return t


def compute_scaling(plants: list[Plant], balance_states: bool = True, scale_io: bool = True,
                    max_sweeps: int = BALANCE_SWEEPS) -> Scaling:
    """Common scaling for one plant or all vertices of a polytope.

    The elementwise maximum of |.| over the vertices is balanced, so one vertex with large
    entries is not made worse to help another.

    Parameters
    ----------
    plants : list of Plant
        One plant or the vertices (D22 is not used).
    balance_states : bool
        Balance the state coordinates (:func:`balance_diagonal`), then normalise their
        geometric mean to a power of two near 1.
    scale_io : bool
        Scale u and y so that the columns of ``[B2; D12]`` and the rows of ``[C2, D21]``
        have norm ~1 (powers of two).
    max_sweeps : int
        Sweeps of the state balancing at most.
    """
    absmax = {f: np.max([np.abs(getattr(p, f)) for p in plants], axis=0)
              for f in ("A", "B1", "B2", "C1", "C2", "D12", "D21")}
    n = absmax["A"].shape[0]
    t = np.ones(n)
    if balance_states and n > 0:
        t = balance_diagonal(absmax["A"], np.hstack([absmax["B1"], absmax["B2"]]),
                             np.vstack([absmax["C1"], absmax["C2"]]), max_sweeps)
        # keep the overall size of the state unchanged in geometric mean
        t = t / _pow2(np.exp(np.mean(np.log(t))))
    su = np.ones(absmax["B2"].shape[1])
    sy = np.ones(absmax["C2"].shape[0])
    if scale_io:
        B2s = absmax["B2"] / t[:, None]
        colnorm = np.sqrt(np.sum(B2s ** 2, axis=0) + np.sum(absmax["D12"] ** 2, axis=0))
        su = np.where(colnorm > 0, _pow2(1.0 / np.where(colnorm > 0, colnorm, 1.0)), 1.0)
        C2s = absmax["C2"] * t[None, :]
        rownorm = np.sqrt(np.sum(C2s ** 2, axis=1) + np.sum(absmax["D21"] ** 2, axis=1))
        sy = np.where(rownorm > 0, _pow2(np.where(rownorm > 0, rownorm, 1.0)), 1.0)
    return Scaling(t, su, sy, 1.0)
