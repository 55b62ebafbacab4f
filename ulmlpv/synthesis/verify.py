"""A-posteriori checks that do not trust the solver.

For each closed loop (a vertex, or a frozen parameter value on a grid inside the box):
stability from the eigenvalues of the closed-loop A, the H-infinity norm from
:func:`ulmlpv.synthesis.norms.hinfnorm`, compared with the gamma the LMIs claimed, and the
pole region if one was requested. The eigenvalues of every LMI at the returned point are
reported separately (``LMIProblem.lmi_eigs``).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ulmlpv.synthesis.formulation import PoleRegion
from ulmlpv.synthesis.norms import hinfnorm
from ulmlpv.synthesis.plant import ControllerMatrices, Plant

__all__ = ["closed_loop_matrices", "check_closed_loop", "check_frozen_loops"]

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


def check_closed_loop(P: Plant, K: ControllerMatrices, gamma: float, rtol: float = 1e-3,
                      region: PoleRegion | None = None, stability_margin: float = 0.0
                      ) -> dict[str, Any]:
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
    """
    A, B, C, D = closed_loop_matrices(P, K)
    ev = np.linalg.eigvals(A) if A.size else np.zeros(0)
    max_re = float(np.max(ev.real)) if ev.size else -np.inf
    stable = bool(max_re < -stability_margin)
    out: dict[str, Any] = {"stable": stable, "max_real_pole": max_re,
           "max_pole_modulus": float(np.max(np.abs(ev))) if ev.size else 0.0}
    if stable:
        nrm, ninfo = hinfnorm(A, B, C, D)
        out["norm"] = float(nrm)
        out["peak_frequency"] = ninfo["peak_frequency"]
    else:
        out["norm"] = float("inf")
    out["gamma"] = float(gamma)
    out["norm_ok"] = bool(out["norm"] <= gamma * (1.0 + rtol))
    out["ok"] = stable and out["norm_ok"]
    if region is not None and region.active:
        reg = region.contains(ev)
        out["region"] = reg
        out["ok"] = out["ok"] and reg["ok"]
    return out


def check_frozen_loops(points: Iterable[FloatArray],
                       loop_at: Callable[[FloatArray], tuple[Plant, ControllerMatrices]], gamma: float,
                       rtol: float, region: PoleRegion | None, describe: str) -> dict[str, Any]:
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
    dict
        ``ok``, ``points`` (how many), ``worst`` (largest ``norm / gamma``, with its
        ``rho``, ``norm``, ``max_real_pole``) and ``diagnosis`` (empty when all pass).
    """
    worst: dict[str, Any] = {"norm_ratio": 0.0}
    ok, diagnosis, count = True, "", 0
    for rho in points:
        P, K = loop_at(rho)
        c = check_closed_loop(P, K, gamma, rtol=rtol, region=region)
        count += 1
        ratio = c["norm"] / gamma if np.isfinite(c["norm"]) else np.inf
        if ratio > worst["norm_ratio"]:
            worst = {"norm_ratio": ratio, "rho": rho.tolist(), "norm": c["norm"],
                     "max_real_pole": c["max_real_pole"]}
        if not c["ok"] and ok:
            ok = False
            what = (f"unstable (max Re pole {c['max_real_pole']:.3g})" if not c["stable"]
                    else f"norm {c['norm']:.6g} > gamma {gamma:.6g}" if not c["norm_ok"]
                    else f"pole region violated {c.get('region')}")
            diagnosis = describe.format(rho=rho.tolist(), what=what)
    return {"ok": ok, "points": count, "worst": worst, "diagnosis": diagnosis}
