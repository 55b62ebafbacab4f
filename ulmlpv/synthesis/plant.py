"""Partitioned generalised plant: inputs [w; u], outputs [z; y].

    x' = A x + B1 w + B2 u
    z  = C1 x + D11 w + D12 u
    y  = C2 x + D21 w + D22 u

The controller convention is python-control's: positive feedback ``u = K y``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import control
import numpy as np

from ulmlpv.errors import UsageError

__all__ = ["Plant", "Controller", "partition", "from_matrices"]

_NAMES = ("A", "B1", "B2", "C1", "C2", "D11", "D12", "D21", "D22")


@dataclass(frozen=True)
class Plant:
    """Generalised plant matrices (float arrays; shapes from n, nw, nu, nz, ny)."""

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

    def replace(self, **kw) -> Plant:
        return replace(self, **kw)

    def to_statespace(self):
        B = np.hstack([self.B1, self.B2])
        C = np.vstack([self.C1, self.C2])
        D = np.block([[self.D11, self.D12], [self.D21, self.D22]])
        return control.ss(self.A, B, C, D)


@dataclass(frozen=True)
class Controller:
    """Controller matrices ``xk' = Ak xk + Bk y``, ``u = Ck xk + Dk y``."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray

    def to_statespace(self):
        return control.ss(self.A, self.B, self.C, self.D)

    @staticmethod
    def combine(controllers, weights) -> Controller:
        """Convex combination of controller matrices (same realisation basis)."""
        w = np.asarray(weights, dtype=float)
        return Controller(*(sum(wi * getattr(k, f) for wi, k in zip(w, controllers))
                            for f in "ABCD"))


def from_matrices(A, B1, B2, C1, C2, D11, D12, D21, D22) -> Plant:
    """Plant from its nine blocks (array_like), with shape checks."""
    mats = [np.atleast_2d(np.asarray(M, dtype=float)) for M in (A, B1, B2, C1, C2, D11, D12,
                                                               D21, D22)]
    A, B1, B2, C1, C2, D11, D12, D21, D22 = mats
    n = A.shape[0]
    nw, nu, nz, ny = B1.shape[1], B2.shape[1], C1.shape[0], C2.shape[0]
    expect = {"A": (n, n), "B1": (n, nw), "B2": (n, nu), "C1": (nz, n), "C2": (ny, n),
              "D11": (nz, nw), "D12": (nz, nu), "D21": (ny, nw), "D22": (ny, nu)}
    for name, M in zip(_NAMES, mats):
        if M.shape != expect[name]:
            raise UsageError(f"plant block {name} has shape {M.shape}, expected {expect[name]}")
    return Plant(*mats)


def partition(P, nmeas: int, ncon: int) -> Plant:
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
