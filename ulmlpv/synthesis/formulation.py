"""The H-infinity LMIs for a polytope of generalised plants (one vertex = LTI).

Two formulations, both with a common Lyapunov pair (X, Y) over the vertices:

* **projected** (Gahinet & Apkarian 1994, Thm 4.3; Apkarian, Gahinet & Becker 1995): the
  controller variables are eliminated with the null spaces ``N_R = ker [B2^T D12^T]`` and
  ``N_S = ker [C2 D21]``; variables X, Y, gamma only. Needs B2, C2, D12, D21 common to the
  vertices (they are, see :func:`ulmlpv.synthesis.polytope.check_common`). Used to find
  gamma: it is 4-10x smaller than the full form and has no controller variables that run
  off to infinity as gamma approaches its optimum.
* **full** (Scherer, Gahinet & Chilali 1997, change of variables): X, Y and per vertex
  ``Ahat, Bhat, Chat, Dhat``. Needed for pole-region constraints (which couple the
  controller variables) and for the controller itself.

All LMIs are written as ``F(vars) >= 0`` with a strictness margin ``eps`` on the
diagonal: ``-Phi - eps I >= 0`` stands for ``Phi < 0``.

Pole regions (Chilali & Gahinet 1996 LMI regions, imposed with the same X, Y as the H-inf
constraint as in SGC97, which is conservative but standard), with the transformed
closed-loop quantities ``Pt = [[X, I], [I, Y]]`` and
``Phi = [[A X + B2 Chat, A + B2 Dhat C2], [Ahat, Y A + Bhat C2]]``:

* decay rate ``Re s < -alpha``:         ``Phi + Phi^T + 2 alpha Pt < 0``
* disk ``|s| < r`` (centre 0):          ``[[-r Pt, Phi], [Phi^T, -r Pt]] < 0``
* sector ``damping >= zeta``:           ``[[s (Phi + Phi^T), c (Phi - Phi^T)],
  [c (Phi^T - Phi), s (Phi + Phi^T)]] < 0`` with ``s = sin(theta)``, ``c = cos(theta)``,
  ``theta = arccos(zeta)``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from ulmlpv.synthesis.lmi import LMIProblem, bblock, scalar_eye, transpose
from ulmlpv.synthesis.plant import Plant

__all__ = ["PoleRegion", "RegionCheck", "projected_problem", "full_problem", "null_basis", "NULL_RTOL",
           "hinf_block", "projected_r_block", "projected_s_block", "region_phi",
           "region_lmis", "theta_block", "coupling_block", "DEFAULT_EPS", "REGION_RTOL",
           "DEFAULT_CTRL_WEIGHT"]

FloatArray = NDArray[np.float64]
#: Default strictness margin of every LMI (``F - eps I >= 0`` stands for ``F > 0``).
DEFAULT_EPS = 1e-8
#: Default weight of the controller-variable bound ``tK`` in the conditioning objective.
DEFAULT_CTRL_WEIGHT = 1e-3
#: Relative rank tolerance of the null-space bases of the projection lemma.
NULL_RTOL = 1e-10
#: Relative slack of :meth:`PoleRegion.contains` (poles on the boundary within rounding).
REGION_RTOL = 1e-9
#: Guard of the damping ratio at a pole at the origin (|s| = 0).
_TINY = 1e-300


@dataclass(frozen=True)
class PoleRegion:
    """Closed-loop pole region: intersection of the requested LMI regions.

    Parameters
    ----------
    alpha_min : float, optional
        Minimum decay rate, rad/s: all closed-loop poles with ``Re s < -alpha_min``.
    r_max : float, optional
        Maximum pole modulus, rad/s: ``|s| < r_max``. For a controller run at sample time
        ``h`` (s), ``r_max`` of about ``0.5/h .. 1/h`` keeps ``|s h| <~ 1`` so that the
        discretisation (Tustin or zero-order hold) stays accurate.
    zeta_min : float, optional
        Minimum damping ratio (conic sector with apex at 0, half-angle ``arccos zeta_min``).

    Examples
    --------
    >>> from ulmlpv.synthesis import PoleRegion
    >>> PoleRegion(alpha_min=0.5, r_max=50.0)      # Re s < -0.5 and |s| < 50 rad/s
    PoleRegion(alpha_min=0.5, r_max=50.0, zeta_min=None)
    """

    alpha_min: float | None = None
    r_max: float | None = None
    zeta_min: float | None = None

    @property
    def active(self) -> bool:
        """Whether any sub-region is requested."""
        return any(v is not None for v in (self.alpha_min, self.r_max, self.zeta_min))

    def contains(self, poles: np.ndarray, rtol: float = REGION_RTOL) -> RegionCheck:
        """Check poles against each active sub-region; returns the worst figures.

        Parameters
        ----------
        poles : array_like of complex, shape (k,)
            Closed-loop poles, rad/s.
        rtol : float
            Relative slack on each bound (a pole within rounding of the boundary passes).

        Returns
        -------
        RegionCheck
            ``ok`` and, per active sub-region, the worst pole's figure.

        Examples
        --------
        >>> from ulmlpv.synthesis import PoleRegion
        >>> c = PoleRegion(alpha_min=0.5, r_max=10.0).contains([-1.0 + 2.0j, -1.0 - 2.0j, -20.0])
        >>> c.ok, c.max_real, round(c.max_modulus, 3)
        (False, -1.0, 20.0)
        """
        p = np.atleast_1d(poles)
        if p.size == 0:
            return RegionCheck(True)
        ok = True
        max_real = max_modulus = min_damping = None
        if self.alpha_min is not None:
            max_real = float(np.max(p.real))
            ok &= max_real < -self.alpha_min * (1 - rtol)
        if self.r_max is not None:
            max_modulus = float(np.max(np.abs(p)))
            ok &= max_modulus < self.r_max * (1 + rtol)
        if self.zeta_min is not None:
            zeta = -p.real / np.maximum(np.abs(p), _TINY)
            min_damping = float(np.min(zeta))
            ok &= min_damping > self.zeta_min - rtol
        return RegionCheck(bool(ok), max_real, max_modulus, min_damping)


@dataclass(frozen=True)
class RegionCheck:
    """Poles against a :class:`PoleRegion` (:meth:`PoleRegion.contains`).

    Parameters
    ----------
    ok : bool
        Every pole inside every active sub-region.
    max_real, max_modulus, min_damping : float or None
        The worst pole's real part (rad/s), modulus (rad/s) and damping ratio, for the
        active sub-regions (None for the others).
    """

    ok: bool
    max_real: float | None = None
    max_modulus: float | None = None
    min_damping: float | None = None

    def record(self) -> dict[str, Any]:
        """The JSON form: ``ok`` and the figures of the active sub-regions."""
        return {"ok": self.ok, **{k: v for k, v in (("max_real", self.max_real), ("max_modulus", self.max_modulus),
                                                     ("min_damping", self.min_damping)) if v is not None}}


def null_basis(M: np.ndarray, rtol: float = NULL_RTOL) -> FloatArray:
    """Orthonormal basis of ker(M) (columns).

    Parameters
    ----------
    M : ndarray, shape (p, q)
        The matrix (an empty one has the whole space as kernel).
    rtol : float
        Singular values below ``rtol * sigma_max`` count as zero.

    Returns
    -------
    ndarray, shape (q, q - rank M)
    """
    if M.size == 0:
        return np.eye(M.shape[1])
    return sla.null_space(M, rcond=rtol)


# -- blocks shared with the grid LMIs (ulmlpv.synthesis.grid_lmi) ---------------------------
def projected_r_block(P: Plant, X: Any, g: Any, Xdot: Any = None) -> FloatArray:
    """``[[A X + X A' - Xdot, X C1', B1], [C1 X, -g I, D11], [B1', D11', -g I]]``.

    The X side of the projected bounded-real LMI before the congruence with
    ``N_R = diag(ker [B2' D12'], I)`` (``N_R' M N_R < 0`` is the condition).

    Parameters
    ----------
    P : Plant
        Scaled plant (vertex or grid point).
    X : ndarray, shape (..., n, n)
        Lyapunov matrix, optionally with a leading batch axis.
    g : float or ndarray
        gamma (a scalar, or shape ``(b, 1, 1)`` in a batch).
    Xdot : ndarray, optional
        Rate term of a parameter-dependent X (None: none).
    """
    A, B1, C1, D11 = P.A, P.B1, P.C1, P.D11
    nw, nz = B1.shape[1], C1.shape[0]
    p11 = A @ X + X @ A.T if Xdot is None else A @ X + X @ A.T - Xdot
    return bblock([[p11, X @ C1.T, B1],
                   [C1 @ X, -scalar_eye(g, nz), D11],
                   [transpose(B1), transpose(D11), -scalar_eye(g, nw)]])


def projected_s_block(P: Plant, Y: Any, g: Any, Ydot: Any = None) -> FloatArray:
    """``[[A' Y + Y A + Ydot, Y B1, C1'], [B1' Y, -g I, D11'], [C1, D11, -g I]]``.

    The Y side of the projected bounded-real LMI before the congruence with
    ``N_S = diag(ker [C2 D21], I)``.

    Parameters
    ----------
    P : Plant
        Scaled plant (vertex or grid point).
    Y : ndarray, shape (..., n, n)
        Lyapunov matrix, optionally with a leading batch axis.
    g : float or ndarray
        gamma (a scalar, or shape ``(b, 1, 1)`` in a batch).
    Ydot : ndarray, optional
        Rate term of a parameter-dependent Y (None: none).
    """
    A, B1, C1, D11 = P.A, P.B1, P.C1, P.D11
    nw, nz = B1.shape[1], C1.shape[0]
    p11 = A.T @ Y + Y @ A if Ydot is None else A.T @ Y + Y @ A + Ydot
    return bblock([[p11, Y @ B1, C1.T],
                   [transpose(Y @ B1), -scalar_eye(g, nw), transpose(D11)],
                   [C1, D11, -scalar_eye(g, nz)]])


def hinf_block(P: Plant, X: Any, Y: Any, Ah: Any, Bh: Any, Ch: Any, Dh: Any, g: Any,
               Xdot: Any = None, Ydot: Any = None) -> FloatArray:
    """The SGC97 change-of-variables H-inf matrix (``< 0`` is the condition).

    ``[[A X + X A' + B2 Ch + (B2 Ch)' - Xdot, *, *, *],
    [Ah + (A + B2 Dh C2)', A' Y + Y A + Bh C2 + (Bh C2)' + Ydot, *, *],
    [(B1 + B2 Dh D21)', (Y B1 + Bh D21)', -g I, *],
    [C1 X + D12 Ch, C1 + D12 Dh C2, D11 + D12 Dh D21, -g I]]``; the rate terms are those
    of the grid LMIs (:mod:`ulmlpv.synthesis.grid_lmi`), absent for a polytope.

    Parameters
    ----------
    P : Plant
        Scaled plant, D22 = 0.
    X, Y : ndarray, shape (..., n, n)
        Lyapunov pair, optionally with a leading batch axis.
    Ah, Bh, Ch, Dh : ndarray
        Transformed controller variables, shapes ``(n, n)``, ``(n, ny)``, ``(nu, n)``,
        ``(nu, ny)`` (with the batch axis).
    g : float or ndarray
        gamma (a scalar, or shape ``(b, 1, 1)`` in a batch).
    Xdot, Ydot : ndarray, optional
        Rate terms of parameter-dependent X and Y (None: none).
    """
    A, B1, B2, C1, C2, D11, D12, D21 = P.A, P.B1, P.B2, P.C1, P.C2, P.D11, P.D12, P.D21
    nw, nz = B1.shape[1], C1.shape[0]
    p11 = A @ X + X @ A.T + B2 @ Ch + transpose(B2 @ Ch)
    if Xdot is not None:
        p11 = p11 - Xdot
    p21 = Ah + transpose(A + B2 @ Dh @ C2)
    p22 = A.T @ Y + Y @ A + Bh @ C2 + transpose(Bh @ C2)
    if Ydot is not None:
        p22 = p22 + Ydot
    p31 = transpose(B1 + B2 @ Dh @ D21)
    p32 = transpose(Y @ B1 + Bh @ D21)
    p41 = C1 @ X + D12 @ Ch
    p42 = C1 + D12 @ Dh @ C2
    p43 = D11 + D12 @ Dh @ D21
    return bblock([[p11, transpose(p21), transpose(p31), transpose(p41)],
                   [p21, p22, transpose(p32), transpose(p42)],
                   [p31, p32, -scalar_eye(g, nw), transpose(p43)],
                   [p41, p42, p43, -scalar_eye(g, nz)]])


def region_phi(P: Plant, X: Any, Y: Any, Ah: Any, Bh: Any, Ch: Any, Dh: Any
               ) -> tuple[FloatArray, FloatArray]:
    """The transformed closed-loop ``Phi`` and ``Pt`` of the pole-region LMIs (module doc).

    Parameters
    ----------
    P : Plant
        Scaled plant.
    X, Y : ndarray, shape (..., n, n)
        Lyapunov pair.
    Ah, Bh, Ch, Dh : ndarray
        Transformed controller variables.

    Returns
    -------
    Phi : ndarray, shape (..., 2n, 2n)
        ``[[A X + B2 Ch, A + B2 Dh C2], [Ah, Y A + Bh C2]]``.
    Pt : ndarray, shape (..., 2n, 2n)
        ``[[X, I], [I, Y]]``.
    """
    n = P.A.shape[0]
    In = np.eye(n)
    F = bblock([[P.A @ X + P.B2 @ Ch, P.A + P.B2 @ Dh @ P.C2],
                [Ah, Y @ P.A + Bh @ P.C2]])
    return F, bblock([[X, In], [In, Y]])


RegionLMI = Callable[[FloatArray, FloatArray], FloatArray]


def region_lmis(region: PoleRegion, n: int, eps: float) -> list[tuple[str, RegionLMI]]:
    """The active pole-region LMIs as functions of ``(Phi, Pt)`` (each ``>= 0``).

    Parameters
    ----------
    region : PoleRegion
        The region (inactive sub-regions give no LMI).
    n : int
        Plant order (``Phi`` is ``2n x 2n``).
    eps : float
        Strictness margin.

    Returns
    -------
    list of (name, function)
        ``"decay"``, ``"disk"``, ``"sector"`` as requested, in that order.
    """
    out: list[tuple[str, RegionLMI]] = []
    if region.alpha_min is not None:
        a = float(region.alpha_min)

        def decay(F: FloatArray, Q: FloatArray) -> FloatArray:
            return -(F + transpose(F) + 2 * a * Q) - eps * np.eye(2 * n)

        out.append(("decay", decay))
    if region.r_max is not None:
        r = float(region.r_max)

        def disk(F: FloatArray, Q: FloatArray) -> FloatArray:
            return bblock([[r * Q, -F], [-transpose(F), r * Q]]) - eps * np.eye(4 * n)

        out.append(("disk", disk))
    if region.zeta_min is not None:
        th = float(np.arccos(region.zeta_min))
        s, c = np.sin(th), np.cos(th)

        def sector(F: FloatArray, Q: FloatArray) -> FloatArray:
            S = F + transpose(F)
            K = F - transpose(F)
            return -bblock([[s * S, c * K], [-c * K, s * S]]) - eps * np.eye(4 * n)

        out.append(("sector", sector))
    return out


def theta_block(Ah: Any, Bh: Any, Ch: Any, Dh: Any, t: Any) -> FloatArray:
    """``[[t I, Theta], [Theta', t I]] >= 0``, i.e. ``||Theta||_2 <= t`` for
    ``Theta = [[Ah, Bh], [Ch, Dh]]``.

    Parameters
    ----------
    Ah, Bh, Ch, Dh : ndarray
        Transformed controller variables, shapes ``(n, n)``, ``(n, ny)``, ``(nu, n)``,
        ``(nu, ny)`` (with an optional batch axis).
    t : float or ndarray
        The bound (a fixed number or the variable ``tK``).
    """
    Th = bblock([[Ah, Bh], [Ch, Dh]])
    k1, k2 = Ah.shape[-2] + Ch.shape[-2], Ah.shape[-1] + Bh.shape[-1]
    return bblock([[scalar_eye(t, k1), Th], [transpose(Th), scalar_eye(t, k2)]])


def coupling_block(X: Any, Y: Any, eps: float, c: Any = None) -> FloatArray:
    """``[[X, c I], [c I, Y]] - eps I`` (``c`` None: the plain coupling with I).

    Parameters
    ----------
    X, Y : ndarray, shape (..., n, n)
        Lyapunov pair.
    eps : float
        Strictness margin.
    c : float or ndarray, optional
        Coupling level (``eig(X Y) >= c**2``): a fixed number or the variable ``c``.
    """
    n = X.shape[-1]
    C = np.eye(n) if c is None else scalar_eye(c, n)
    return bblock([[X, C], [C, Y]]) - eps * np.eye(2 * n)


# -- projected LMIs ---------------------------------------------------------------------
def projected_problem(plants: list[Plant], eps: float = DEFAULT_EPS,
                      lyap_bound: float | None = None, gamma_fixed: float | None = None,
                      objective: str | None = None) -> LMIProblem:
    """min gamma s.t. projected H-inf LMIs at every vertex, common X, Y.

    Parameters
    ----------
    plants : list of Plant
        Scaled vertex plants with common B2, C2, D12, D21 and D22 = 0 (D22 does not enter).
    eps : float
        Strictness margin on every LMI.
    lyap_bound : float, optional
        ``X <= lyap_bound I``, ``Y <= lyap_bound I``.
    gamma_fixed : float, optional
        Solve a feasibility problem at this gamma (objective ``t`` with ``X, Y <= t I``:
        the smallest Lyapunov pair, bounded so the problem has a solution) instead.
    objective : {None, "margin"}
        ``"margin"`` (needs ``gamma_fixed`` and ``lyap_bound``): maximise the coupling
        margin ``c`` in ``[[X, c I], [c I, Y]] >= 0``, i.e. ``eig(X Y) >= c**2``, with
        ``X, Y <= lyap_bound I``. ``c`` is invariant under state, input/output and z
        scalings (``X Y`` is), so it measures how far the pair is from the coupling
        boundary ``eig(X Y) = 1`` where ``I - X Y`` (and the controller) is singular.
    """
    if objective == "margin" and (gamma_fixed is None or lyap_bound is None):
        raise ValueError("objective 'margin' needs gamma_fixed and lyap_bound")
    n, nw, nu, nz, ny = plants[0].dims
    p0 = plants[0]
    TR = sla.block_diag(null_basis(np.hstack([p0.B2.T, p0.D12.T])), np.eye(nw))
    TS = sla.block_diag(null_basis(np.hstack([p0.C2, p0.D21])), np.eye(nz))
    margin = objective == "margin"
    prob = LMIProblem()
    prob.sym("X", n)
    prob.sym("Y", n)
    prob.scalar("g" if gamma_fixed is None else ("c" if margin else "t"))
    gvar = ["g"] if gamma_fixed is None else []
    for i, P in enumerate(plants):
        def lmi_r(X: Any, g: Any = None, P: Plant = P) -> FloatArray:
            M = projected_r_block(P, X, gamma_fixed if g is None else g)
            return -(TR.T @ M @ TR) - eps * np.eye(TR.shape[1])

        def lmi_s(Y: Any, g: Any = None, P: Plant = P) -> FloatArray:
            M = projected_s_block(P, Y, gamma_fixed if g is None else g)
            return -(TS.T @ M @ TS) - eps * np.eye(TS.shape[1])

        if TR.shape[1]:
            prob.add_lmi(f"hinf_R[{i}]", lmi_r, ["X"] + gvar)
        if TS.shape[1]:
            prob.add_lmi(f"hinf_S[{i}]", lmi_s, ["Y"] + gvar)
    if margin:
        prob.add_lmi("coupling_target", lambda X, Y, c: coupling_block(X, Y, eps, c),
                     ["X", "Y", "c"])
    else:
        prob.add_lmi("coupling", lambda X, Y: coupling_block(X, Y, eps), ["X", "Y"])
    _add_lyapunov_bounds(prob, n, lyap_bound)
    if gamma_fixed is None:
        prob.minimise(prob.selector("g"))
    elif margin:
        prob.minimise(-prob.selector("c"))
    else:
        _add_lyapunov_targets(prob, n, "t", "t")
        prob.minimise(prob.selector("t"))
    return prob


def _add_lyapunov_bounds(prob: LMIProblem, n: int, lyap_bound: float | None) -> None:
    """``X, Y <= lyap_bound I`` (fixed bounds; none when ``lyap_bound`` is None)."""
    if lyap_bound is None:
        return
    In = np.eye(n)
    prob.add_lmi("X_bound", lambda X: lyap_bound * In - X, ["X"])
    prob.add_lmi("Y_bound", lambda Y: lyap_bound * In - Y, ["Y"])


def _add_lyapunov_targets(prob: LMIProblem, n: int, tx: str, ty: str) -> None:
    """``X <= tx I``, ``Y <= ty I`` with the scalar variables named ``tx``, ``ty``."""
    prob.add_lmi("X_t", lambda X, **kw: scalar_eye(kw[tx], n) - X, ["X", tx])
    prob.add_lmi("Y_t", lambda Y, **kw: scalar_eye(kw[ty], n) - Y, ["Y", ty])


# -- full (change-of-variables) LMIs -------------------------------------------------------
def full_problem(plants: list[Plant], eps: float = DEFAULT_EPS, gamma_fixed: float | None = None,
                 region: PoleRegion | None = None, objective: str = "gamma",
                 lyap_bound: float | None = None, ctrl_bound: float | None = None,
                 ctrl_weight: float = DEFAULT_CTRL_WEIGHT, margin_weight: float = 0.0,
                 coupling_min: float | None = None) -> LMIProblem:
    """SGC97 change-of-variables LMIs at every vertex with common X, Y.

    Built in four steps: the variables (:func:`_full_variables`), the LMIs of each vertex
    (H-inf, pole region, controller-variable bound: :func:`_add_vertex_lmis`), the coupling
    of the pair (:func:`_add_coupling`), bounds and the objective (:func:`_set_objective`).

    Parameters
    ----------
    plants : list of Plant
        Scaled vertex plants, common B2, C2, D12, D21, D22 = 0.
    eps : float
        Strictness margin.
    gamma_fixed : float, optional
        Fix gamma (no gamma variable).
    region : PoleRegion, optional
        Closed-loop pole region imposed at every vertex.
    objective : {"gamma", "conditioning", "margin"}
        ``"gamma"``: minimise gamma (needs ``gamma_fixed=None``).
        ``"conditioning"``: at fixed gamma, minimise ``tX + tY + ctrl_weight * tK`` with
        ``X <= tX I``, ``Y <= tY I`` and ``||[[Ahat, Bhat], [Chat, Dhat]]_i||_2 <= tK``.
        Since ``[[X, I], [I, Y]] > 0`` gives ``X >= Y^-1 >= I / tY``, this bounds the
        condition numbers of X and Y by ``tX tY`` as well as the controller variables.
        With ``margin_weight > 0`` the objective also rewards (``- margin_weight * d``) a
        margin ``[[X, I], [I, Y]] >= d I``, ``d >= 0``, which keeps ``I - XY`` away from
        singular: without it ``cond(I - XY)`` reached 1e11-1e13 and the controllers had
        poles at 1e9-1e11 rad/s on the benchmark plants; with 1000 (in the balanced
        coordinates) they stayed below ~1e4 rad/s at 0.3-1 % back-off until z was
        normalised so that gamma ~ 1; the fixed weight then stopped acting at small
        back-off (``d = 0``, poles 1e7-1e10 rad/s). The pipeline now imposes the
        scale-free ``coupling_min`` instead and keeps this as its fallback. (A trace
        objective ``tr X + tr Y`` was measured too and was worse.)
        ``"margin"`` (needs ``gamma_fixed`` and ``lyap_bound``): maximise ``c`` in
        ``[[X, c I], [c I, Y]] >= 0``.
    lyap_bound : float, optional
        Fixed bound ``X, Y <= lyap_bound I``.
    ctrl_bound : float, optional
        Fixed bound ``||Theta_i||_2 <= ctrl_bound`` on the controller variables.
    ctrl_weight : float
        Weight of ``tK`` in the conditioning objective.
    margin_weight : float
        Weight of the margin ``d`` in the conditioning objective (0: no margin).
    coupling_min : float, optional
        Require ``[[X, c I], [c I, Y]] >= 0`` with this ``c >= 1`` (``eig(X Y) >= c**2``)
        in place of the plain coupling LMI; replaces the ``d`` margin.
    """
    if objective == "margin" and (gamma_fixed is None or lyap_bound is None):
        raise ValueError("objective 'margin' needs gamma_fixed and lyap_bound")
    if objective == "gamma" and gamma_fixed is not None:
        raise ValueError("objective 'gamma' needs a gamma variable")
    if objective not in ("gamma", "conditioning", "margin"):
        raise ValueError(f"unknown objective {objective!r}")
    if coupling_min is not None:
        margin_weight = 0.0
    prob = _full_variables(plants, gamma_fixed, objective, margin_weight)
    for i, P in enumerate(plants):
        _add_vertex_lmis(prob, P, i, eps, gamma_fixed, region, objective, ctrl_bound)
    n = plants[0].dims[0]
    _add_coupling(prob, n, eps, objective, coupling_min, margin_weight)
    _add_lyapunov_bounds(prob, n, lyap_bound)
    _set_objective(prob, n, objective, ctrl_weight, margin_weight)
    return prob


def _full_variables(plants: list[Plant], gamma_fixed: float | None, objective: str,
                    margin_weight: float) -> LMIProblem:
    """Step 1 of :func:`full_problem`: X, Y, per vertex ``Ah_i, Bh_i, Ch_i, Dh_i``, then the
    scalars the objective needs (g; c; tX, tY, tK and d)."""
    n, nw, nu, nz, ny = plants[0].dims
    prob = LMIProblem()
    prob.sym("X", n)
    prob.sym("Y", n)
    for i in range(len(plants)):
        prob.full(f"Ah{i}", n, n)
        prob.full(f"Bh{i}", n, ny)
        prob.full(f"Ch{i}", nu, n)
        prob.full(f"Dh{i}", nu, ny)
    if gamma_fixed is None:
        prob.scalar("g")
    if objective == "margin":
        prob.scalar("c")
    if objective == "conditioning":
        prob.scalar("tX")
        prob.scalar("tY")
        prob.scalar("tK")
        if margin_weight > 0:
            prob.scalar("d")
    return prob


def _add_vertex_lmis(prob: LMIProblem, P: Plant, i: int, eps: float, gamma_fixed: float | None,
                     region: PoleRegion | None, objective: str, ctrl_bound: float | None
                     ) -> None:
    """Step 2 of :func:`full_problem` at vertex ``i``: the H-inf LMI (:func:`hinf_block`),
    the pole-region LMIs (:func:`region_lmis`) and the bound on ``Theta_i``
    (:func:`theta_block`: ``tK`` in the conditioning objective, else ``ctrl_bound``)."""
    n = P.A.shape[0]
    m = 2 * n + P.B1.shape[1] + P.C1.shape[0]
    theta = [f"Ah{i}", f"Bh{i}", f"Ch{i}", f"Dh{i}"]
    names = ["X", "Y"] + theta

    def hinf(X: Any, Y: Any, g: Any = None, **kw: Any) -> FloatArray:
        Ah, Bh, Ch, Dh = (kw[t] for t in theta)
        F = hinf_block(P, X, Y, Ah, Bh, Ch, Dh, gamma_fixed if g is None else g)
        return -F - eps * np.eye(m)

    prob.add_lmi(f"hinf[{i}]", hinf, names + ([] if gamma_fixed is not None else ["g"]))
    if region is not None and region.active:
        for kind, lmi in region_lmis(region, n, eps):
            def region_lmi(X: Any, Y: Any, lmi: RegionLMI = lmi, **kw: Any) -> FloatArray:
                Ah, Bh, Ch, Dh = (kw[t] for t in theta)
                return lmi(*region_phi(P, X, Y, Ah, Bh, Ch, Dh))

            prob.add_lmi(f"{kind}[{i}]", region_lmi, names)
    def theta_lmi(tK: Any = None, **kw: Any) -> FloatArray:
        Ah, Bh, Ch, Dh = (kw[t] for t in theta)
        return theta_block(Ah, Bh, Ch, Dh, ctrl_bound if tK is None else tK)

    if objective == "conditioning":
        prob.add_lmi(f"ctrl_t[{i}]", theta_lmi, theta + ["tK"])
    elif ctrl_bound is not None:
        prob.add_lmi(f"ctrl_bound[{i}]", theta_lmi, theta)


def _add_coupling(prob: LMIProblem, n: int, eps: float, objective: str,
                  coupling_min: float | None, margin_weight: float) -> None:
    """Step 3 of :func:`full_problem`: the coupling of the pair, in one of four forms.

    ``"margin"``: ``[[X, c I], [c I, Y]] >= 0`` with the variable c; ``coupling_min``: the
    same with that fixed c, a conditioning requirement stronger than the certificate's
    coupling LMI (which it implies for c >= 1), named apart so the a-posteriori check can
    tell them apart; conditioning with ``margin_weight > 0``: ``[[X, I], [I, Y]] >= d I``,
    ``d >= 0`` (keeps ``I - XY`` away from singular); otherwise the plain coupling.
    """
    if objective == "margin":
        prob.add_lmi("coupling_target", lambda X, Y, c: coupling_block(X, Y, eps, c),
                     ["X", "Y", "c"])
    elif coupling_min is not None:
        cm = float(coupling_min)
        prob.add_lmi("coupling_target", lambda X, Y: coupling_block(X, Y, eps, cm), ["X", "Y"])
    elif objective == "conditioning" and margin_weight > 0:
        In = np.eye(n)
        prob.add_lmi("coupling_margin", lambda X, Y, d: bblock([[X, In], [In, Y]])
                     - scalar_eye(d, 2 * n) - eps * np.eye(2 * n), ["X", "Y", "d"])
        prob.add_linear("d_nonneg", prob.selector("d")[None, :], np.zeros(1))
    else:
        prob.add_lmi("coupling", lambda X, Y: coupling_block(X, Y, eps), ["X", "Y"])


def _set_objective(prob: LMIProblem, n: int, objective: str, ctrl_weight: float,
                   margin_weight: float) -> None:
    """Step 4 of :func:`full_problem`: the objective (and, for conditioning, ``X <= tX I``,
    ``Y <= tY I``)."""
    if objective == "conditioning":
        _add_lyapunov_targets(prob, n, "tX", "tY")
        c = prob.selector("tX") + prob.selector("tY") + ctrl_weight * prob.selector("tK")
        if margin_weight > 0:
            c = c - margin_weight * prob.selector("d")
        prob.minimise(c)
    elif objective == "margin":
        prob.minimise(-prob.selector("c"))
    else:
        prob.minimise(prob.selector("g"))
