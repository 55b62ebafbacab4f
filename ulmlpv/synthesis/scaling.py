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

import numpy as np

from ulmlpv.synthesis.plant import Controller, Plant

__all__ = ["Scaling", "compute_scaling", "identity_scaling"]


@dataclass(frozen=True)
class Scaling:
    """``x = T x_s``, ``u = Su u_s``, ``y = Sy y_s``, ``z_s = z / cz`` (T, Su, Sy diagonal,
    stored as vectors)."""

    T: np.ndarray
    Su: np.ndarray
    Sy: np.ndarray
    cz: float = 1.0

    def apply(self, P: Plant) -> Plant:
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

    def unscale_controller(self, K: Controller) -> Controller:
        """Controller for the original plant from one designed for the scaled plant."""
        syi = 1.0 / self.Sy
        return Controller(K.A, K.B * syi[None, :], self.Su[:, None] * K.C,
                          self.Su[:, None] * K.D * syi[None, :])

    def unscale_gamma(self, gamma_s: float) -> float:
        return gamma_s * self.cz


def identity_scaling(P: Plant) -> Scaling:
    n, nw, nu, nz, ny = P.dims
    return Scaling(np.ones(n), np.ones(nu), np.ones(ny), 1.0)


def _pow2(v):
    return 2.0 ** np.round(np.log2(v))


def compute_scaling(plants: list[Plant], balance_states: bool = True, scale_io: bool = True,
                    max_sweeps: int = 30) -> Scaling:
    """Common scaling for one plant or all vertices of a polytope.

    The elementwise maximum of |.| over the vertices is balanced, so one vertex with large
    entries is not made worse to help another.
    """
    absmax = {f: np.max([np.abs(getattr(p, f)) for p in plants], axis=0)
              for f in ("A", "B1", "B2", "C1", "C2", "D12", "D21")}
    n = absmax["A"].shape[0]
    t = np.ones(n)
    if balance_states and n > 0:
        A = absmax["A"].copy()
        np.fill_diagonal(A, 0.0)
        B = np.hstack([absmax["B1"], absmax["B2"]])
        C = np.vstack([absmax["C1"], absmax["C2"]])
        for _ in range(max_sweeps):
            changed = False
            for i in range(n):
                # scaled A_s = T^-1 A T: column i grows by t_i, row i shrinks by t_i
                col = np.hypot(np.linalg.norm(A[:, i] * t[i] / t), np.linalg.norm(C[:, i]) * t[i])
                row = np.hypot(np.linalg.norm(A[i, :] * t / t[i]), np.linalg.norm(B[i, :]) / t[i])
                if col == 0.0 or row == 0.0:
                    continue
                f = _pow2(np.sqrt(row / col))
                if f != 1.0 and (f > 1.0 + 1e-12 or f < 1.0 - 1e-12):
                    # accept only if it lowers the sum (Parlett-Reinsch rule)
                    if (col * f + row / f) < 0.95 * (col + row):
                        t[i] *= f
                        changed = True
            if not changed:
                break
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
