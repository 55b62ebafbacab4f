"""Partitioned generalised plant: inputs [w; u], outputs [z; y].

    x' = A x + B1 w + B2 u
    z  = C1 x + D11 w + D12 u
    y  = C2 x + D21 w + D22 u

The controller convention is python-control's: positive feedback ``u = K y``.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from ulmlpv.errors import UsageError

if TYPE_CHECKING:
    import control

__all__ = ["Plant", "ControllerMatrices", "partition", "from_matrices", "weighted_sum", "BLOCKS"]

#: The nine blocks of a generalised plant, in the order of :class:`Plant`'s fields.
BLOCKS = ("A", "B1", "B2", "C1", "C2", "D11", "D12", "D21", "D22")


@dataclass(frozen=True)
class Plant:
    """Generalised plant matrices (float arrays; shapes from n, nw, nu, nz, ny).

    Attributes
    ----------
    A : ndarray, shape (n, n)
    B1, B2 : ndarray, shapes (n, nw), (n, nu)
    C1, C2 : ndarray, shapes (nz, n), (ny, n)
    D11, D12, D21, D22 : ndarray, shapes (nz, nw), (nz, nu), (ny, nw), (ny, nu)
    """

    A: np.ndarray
    B1: np.ndarray
    B2: np.ndarray
    C1: np.ndarray
    C2: np.ndarray
    D11: np.ndarray
    D12: np.ndarray
    D21: np.ndarray
    D22: np.ndarray

    @property
    def dims(self) -> tuple[int, int, int, int, int]:
        """``(n, nw, nu, nz, ny)``."""
        return (self.A.shape[0], self.B1.shape[1], self.B2.shape[1], self.C1.shape[0],
                self.C2.shape[0])

    def replace(self, **kw: np.ndarray) -> Plant:
        """A copy with some blocks replaced.

        Parameters
        ----------
        **kw : ndarray
            New blocks by name (``A``, ``B1``, ..., ``D22``), same shapes as the old.
        """
        return replace(self, **kw)

    def to_statespace(self) -> control.StateSpace:
        """The plant as ``control.StateSpace``, inputs ``[w; u]``, outputs ``[z; y]``."""
        B = np.hstack([self.B1, self.B2])
        C = np.vstack([self.C1, self.C2])
        D = np.block([[self.D11, self.D12], [self.D21, self.D22]])
        import control  # heavy (1.1 s: matplotlib, scipy.signal), needed only here
        return control.ss(self.A, B, C, D)


@dataclass(frozen=True)
class ControllerMatrices:
    """Controller matrices ``xk' = Ak xk + Bk y``, ``u = Ck xk + Dk y``."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray

    def to_statespace(self) -> control.StateSpace:
        """The controller as ``control.StateSpace`` (input y, output u)."""
        import control  # heavy (1.1 s: matplotlib, scipy.signal), needed only here
        return control.ss(self.A, self.B, self.C, self.D)

    def max_pole_modulus(self) -> float:
        """Largest modulus of the controller's poles, rad/s (0 for a static controller)."""
        return float(np.max(np.abs(np.linalg.eigvals(self.A)))) if self.A.size else 0.0

    @staticmethod
    def combine(controllers: list[ControllerMatrices], weights: Any) -> ControllerMatrices:
        """Convex combination of controller matrices (same realisation basis).

        Parameters
        ----------
        controllers : list of ControllerMatrices
            Vertex controllers sharing one state basis (common M, N of the synthesis).
        weights : array_like, shape (len(controllers),)
            Convex weights (non-negative, summing to 1; not checked here).
        """
        w = np.asarray(weights, dtype=float)
        return ControllerMatrices(*(weighted_sum(zip(w, (getattr(k, f) for k in controllers)))
                                    for f in "ABCD"))


def weighted_sum(terms: Iterable[tuple[Any, Any]]) -> np.ndarray:
    """``sum(w * M for w, M in terms)`` as a float array, accumulated left to right.

    Parameters
    ----------
    terms : iterable of (float, array_like)
        Weights and the matrices they multiply (all of one shape; at least one term).

    Returns
    -------
    ndarray
        The weighted sum, in the order the terms come (the rounding of a plain ``sum``).
    """
    total: np.ndarray | None = None
    for w, m in terms:
        term = w * np.asarray(m, dtype=float)
        total = 0.0 + term if total is None else total + term  # 0 + term: sum's signed zeros
    if total is None:
        raise UsageError("weighted_sum needs at least one term")
    return total


def from_matrices(A: Any, B1: Any, B2: Any, C1: Any, C2: Any, D11: Any, D12: Any, D21: Any,
                  D22: Any) -> Plant:
    """Plant from its nine blocks, with shape checks.

    Parameters
    ----------
    A : array_like, shape (n, n)
        State matrix.
    B1, B2 : array_like, shapes (n, nw), (n, nu)
        Disturbance and control input matrices.
    C1, C2 : array_like, shapes (nz, n), (ny, n)
        Performance and measurement output matrices.
    D11, D12, D21, D22 : array_like, shapes (nz, nw), (nz, nu), (ny, nw), (ny, nu)
        Feedthroughs w -> z, u -> z, w -> y, u -> y.

    Raises
    ------
    UsageError
        A block whose shape does not fit the others.
    """
    mats = [np.atleast_2d(np.asarray(M, dtype=float)) for M in (A, B1, B2, C1, C2, D11, D12,
                                                               D21, D22)]
    A, B1, B2, C1, C2, D11, D12, D21, D22 = mats
    n = A.shape[0]
    nw, nu, nz, ny = B1.shape[1], B2.shape[1], C1.shape[0], C2.shape[0]
    expect = {"A": (n, n), "B1": (n, nw), "B2": (n, nu), "C1": (nz, n), "C2": (ny, n),
              "D11": (nz, nw), "D12": (nz, nu), "D21": (ny, nw), "D22": (ny, nu)}
    for name, M in zip(BLOCKS, mats):
        if M.shape != expect[name]:
            raise UsageError(f"plant block {name} has shape {M.shape}, expected {expect[name]}")
    return Plant(*mats)


def partition(P: Any, nmeas: int, ncon: int) -> Plant:
    """Split a ``control.StateSpace`` with inputs [w; u] and outputs [z; y].

    Parameters
    ----------
    P : control.StateSpace
        Continuous-time generalised plant.
    nmeas : int
        Number of measurements y (the last outputs).
    ncon : int
        Number of control inputs u (the last inputs).
    """
    dt = getattr(P, "dt", 0)
    if dt not in (0, None):
        raise UsageError(f"plant must be continuous-time (dt=0), got dt={dt}")
    A = np.asarray(P.A, dtype=float)
    B = np.asarray(P.B, dtype=float)
    C = np.asarray(P.C, dtype=float)
    D = np.asarray(P.D, dtype=float)
    m, p = B.shape[1], C.shape[0]
    if not (0 < ncon < m + 1 and 0 < nmeas < p + 1):
        raise UsageError(f"nmeas={nmeas}, ncon={ncon} do not fit a plant with {p} outputs "
                         f"and {m} inputs")
    nw, nz = m - ncon, p - nmeas
    return Plant(A, B[:, :nw], B[:, nw:], C[:nz], C[nz:], D[:nz, :nw], D[:nz, nw:],
                 D[nz:, :nw], D[nz:, nw:])
