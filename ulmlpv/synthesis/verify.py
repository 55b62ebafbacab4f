"""A-posteriori checks that do not trust the solver.

For each closed loop (a vertex, or a frozen parameter value on a grid inside the box):
stability from the eigenvalues of the closed-loop A, the H-infinity norm from
:func:`ulmlpv.synthesis.norms.hinfnorm`, compared with the gamma the LMIs claimed, and the
pole region if one was requested. The eigenvalues of every LMI at the returned point are
reported separately (``LMIProblem.lmi_eigs``).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ulmlpv.synthesis.formulation import PoleRegion, RegionCheck
from ulmlpv.synthesis.norms import hinfnorm
from ulmlpv.synthesis.plant import ControllerMatrices, Plant

__all__ = ["closed_loop_matrices", "check_closed_loop", "check_frozen_loops", "LoopCheck", "FrozenLoops"]

FloatArray = NDArray[np.float64]


def closed_loop_matrices(P: Plant, K: ControllerMatrices
                ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Closed loop of ``P`` with ``u = K y`` (positive feedback, D22 included).

    Parameters
    ----------
    P : Plant
        The plant.
    K : ControllerMatrices
        The controller (``I - D22 Dk`` must be invertible).

    Returns
    -------
    (A, B, C, D)
        State ``[x; xk]``, input w, output z.
    """
    ny = P.D22.shape[0]
    E = np.eye(ny) - P.D22 @ K.D  # y = E^-1 (C2 x + D22 Ck xk + D21 w)
    Ei = np.linalg.inv(E)
    Cy_x = Ei @ P.C2
    Cy_k = Ei @ P.D22 @ K.C
    Dy_w = Ei @ P.D21
    # u = Ck xk + Dk y
    Cu_x = K.D @ Cy_x
    Cu_k = K.C + K.D @ Cy_k
    Du_w = K.D @ Dy_w
    A = np.block([[P.A + P.B2 @ Cu_x, P.B2 @ Cu_k],
                  [K.B @ Cy_x, K.A + K.B @ Cy_k]])
    B = np.vstack([P.B1 + P.B2 @ Du_w, K.B @ Dy_w])
    C = np.hstack([P.C1 + P.D12 @ Cu_x, P.D12 @ Cu_k])
    D = P.D11 + P.D12 @ Du_w
    return A, B, C, D


@dataclass(frozen=True)
class LoopCheck:
    """One closed loop checked (:func:`check_closed_loop`).

    Parameters
    ----------
    ok : bool
        Stable, ``norm <= gamma (1 + rtol)`` and, if a region was asked for, inside it.
    stable : bool
        Every pole left of ``-stability_margin``.
    max_real_pole, max_pole_modulus : float
        The closed-loop poles' largest real part and modulus, rad/s.
    norm : float
        The H-infinity norm from w to z (``inf`` when unstable).
    gamma : float
        The level checked.
    norm_ok : bool
        ``norm <= gamma (1 + rtol)``.
    peak_frequency : float or None
        Where the norm peaks, rad/s (None when unstable).
    region : RegionCheck or None
        The pole region's figures, when one was asked for.
    """

    ok: bool
    stable: bool
    max_real_pole: float
    max_pole_modulus: float
    norm: float
    gamma: float
    norm_ok: bool
    peak_frequency: float | None = None
    region: RegionCheck | None = None

    def failure(self) -> str:
        """What failed, in words (empty when ``ok``)."""
        if self.ok:
            return ""
        if not self.stable:
            return f"unstable (max Re pole {self.max_real_pole:.3g})"
        if not self.norm_ok:
            return f"norm {self.norm:.6g} > gamma {self.gamma:.6g}"
        return f"pole region violated {self.region.record() if self.region is not None else ''}"

    def record(self) -> dict[str, Any]:
        """The JSON form of a synthesis record (``info["verification"]``)."""
        out: dict[str, Any] = {"stable": self.stable, "max_real_pole": self.max_real_pole,
                               "max_pole_modulus": self.max_pole_modulus, "norm": self.norm}
        if self.peak_frequency is not None:
            out["peak_frequency"] = self.peak_frequency
        out.update(gamma=self.gamma, norm_ok=self.norm_ok, ok=self.ok)
        if self.region is not None:
            out["region"] = self.region.record()
        return out


@dataclass(frozen=True)
class FrozenLoops:
    """The frozen closed loops of a grid checked (:func:`check_frozen_loops`).

    Parameters
    ----------
    ok : bool
        Every loop passed.
    points : int
        How many were checked.
    worst_ratio : float
        The largest ``norm / gamma`` (``inf`` if a loop is unstable; 0 when none was checked).
    worst_rho : list of float or None
        Where it is.
    worst : LoopCheck or None
        That loop's figures.
    diagnosis : str
        The first failure, in words (empty when all pass).
    """

    ok: bool
    points: int
    worst_ratio: float = 0.0
    worst_rho: list[float] | None = None
    worst: LoopCheck | None = None
    diagnosis: str = ""

    def record(self) -> dict[str, Any]:
        """The JSON form of a synthesis record (``info["grid"]``)."""
        worst: dict[str, Any] = {"norm_ratio": self.worst_ratio}
        if self.worst is not None:
            worst.update(rho=self.worst_rho, norm=self.worst.norm, max_real_pole=self.worst.max_real_pole)
        return {"ok": self.ok, "points": self.points, "worst": worst, "diagnosis": self.diagnosis}


def check_closed_loop(P: Plant, K: ControllerMatrices, gamma: float, rtol: float = 1e-3,
                      region: PoleRegion | None = None, stability_margin: float = 0.0) -> LoopCheck:
    """Stability, norm and pole-region figures of one closed loop.

    Parameters
    ----------
    P : Plant
        The plant (original coordinates, D22 included).
    K : ControllerMatrices
        The controller, ``u = K y``.
    gamma : float
        The level the synthesis claims; passes if ``norm <= gamma (1 + rtol)``.
    rtol : float
        Relative slack of the norm check.
    region : PoleRegion, optional
        Pole region the closed-loop poles must lie in.
    stability_margin : float
        Require ``max Re(eig) < -stability_margin`` (rad/s).

    Returns
    -------
    LoopCheck

    Examples
    --------
    >>> import numpy as np
    >>> from ulmlpv.synthesis.plant import ControllerMatrices, Plant
    >>> from ulmlpv.synthesis.verify import check_closed_loop
    >>> P = Plant(A=np.array([[1.0]]), B1=np.array([[1.0]]), B2=np.array([[1.0]]), C1=np.array([[1.0]]),
    ...           C2=np.array([[1.0]]), D11=np.zeros((1, 1)), D12=np.zeros((1, 1)), D21=np.zeros((1, 1)),
    ...           D22=np.zeros((1, 1)))
    >>> K = ControllerMatrices(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.array([[-3.0]]))
    >>> c = check_closed_loop(P, K, gamma=1.0)       # x' = -2 x + w, z = x: norm 0.5
    >>> c.ok, c.stable, round(c.norm, 6)
    (True, True, 0.5)
    """
    A, B, C, D = closed_loop_matrices(P, K)
    ev = np.linalg.eigvals(A) if A.size else np.zeros(0)
    max_re = float(np.max(ev.real)) if ev.size else -np.inf
    stable = bool(max_re < -stability_margin)
    modulus = float(np.max(np.abs(ev))) if ev.size else 0.0
    norm, peak = float("inf"), None
    if stable:
        nrm, bracket = hinfnorm(A, B, C, D)
        norm, peak = float(nrm), bracket.peak_frequency
    norm_ok = bool(norm <= gamma * (1.0 + rtol))
    reg = region.contains(ev) if region is not None and region.active else None
    ok = stable and norm_ok and (reg is None or reg.ok)
    return LoopCheck(ok, stable, max_re, modulus, norm, float(gamma), norm_ok, peak, reg)


def check_frozen_loops(points: Iterable[FloatArray],
                       loop_at: Callable[[FloatArray], tuple[Plant, ControllerMatrices]], gamma: float,
                       rtol: float, region: PoleRegion | None, describe: str) -> FrozenLoops:
    """:func:`check_closed_loop` at every frozen parameter value of a grid.

    Parameters
    ----------
    points : iterable of ndarray, each shape (p,)
        The parameter values.
    loop_at : callable
        ``loop_at(rho) -> (plant, controller)`` at that value.
    gamma : float
        The certified level every loop must meet.
    rtol : float
        Relative slack of the norm check.
    region : PoleRegion, optional
        Pole region every loop must meet.
    describe : str
        Diagnosis of the first failure, with the fields ``{rho}`` and ``{what}``.

    Returns
    -------
    FrozenLoops
        ``ok``, how many points, the worst ``norm / gamma`` with its loop, the first failure.
    """
    worst_ratio, worst_rho, worst = 0.0, None, None
    ok, diagnosis, count = True, "", 0
    for rho in points:
        P, K = loop_at(rho)
        c = check_closed_loop(P, K, gamma, rtol=rtol, region=region)
        count += 1
        ratio = c.norm / gamma if np.isfinite(c.norm) else np.inf
        if ratio > worst_ratio:
            worst_ratio, worst_rho, worst = ratio, rho.tolist(), c
        if not c.ok and ok:
            ok = False
            diagnosis = describe.format(rho=rho.tolist(), what=c.failure())
    return FrozenLoops(ok, count, worst_ratio, worst_rho, worst, diagnosis)
