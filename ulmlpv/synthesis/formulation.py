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

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from ulmlpv.synthesis.lmi import LMIProblem, bblock
from ulmlpv.synthesis.plant import Plant

__all__ = ["PoleRegion", "projected_problem", "full_problem", "null_basis"]


def _T(M):
    return np.swapaxes(M, -1, -2)


def _eye_like(g, k):
    """``g * I_k`` for a scalar or batched-scalar ``g`` of shape (), (b,1,1)."""
    return np.asarray(g)[..., None, None] * np.eye(k) if np.ndim(g) == 0 else g * np.eye(k)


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
    """

    alpha_min: float | None = None
    r_max: float | None = None
    zeta_min: float | None = None

    @property
    def active(self) -> bool:
        return any(v is not None for v in (self.alpha_min, self.r_max, self.zeta_min))

    def contains(self, poles: np.ndarray, rtol: float = 1e-9) -> dict:
        """Check poles against each active sub-region; returns the worst figures."""
        p = np.atleast_1d(poles)
        out = {"ok": True}
        if p.size == 0:
            return out
        if self.alpha_min is not None:
            worst = float(np.max(p.real))
            out["max_real"] = worst
            out["ok"] &= worst < -self.alpha_min * (1 - rtol)
        if self.r_max is not None:
            worst = float(np.max(np.abs(p)))
            out["max_modulus"] = worst
            out["ok"] &= worst < self.r_max * (1 + rtol)
        if self.zeta_min is not None:
            zeta = -p.real / np.maximum(np.abs(p), 1e-300)
            worst = float(np.min(zeta))
            out["min_damping"] = worst
            out["ok"] &= worst > self.zeta_min - rtol
        out["ok"] = bool(out["ok"])
        return out


def null_basis(M: np.ndarray, rtol: float = 1e-10) -> np.ndarray:
    """Orthonormal basis of ker(M) (columns)."""
    if M.size == 0:
        return np.eye(M.shape[1])
    return sla.null_space(M, rcond=rtol)


# ---------------------------------------------------------------------------------------
def projected_problem(plants: list[Plant], eps: float = 1e-8, lyap_bound: float | None = None,
                      gamma_fixed: float | None = None, objective: str | None = None
                      ) -> LMIProblem:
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
    NR = null_basis(np.hstack([p0.B2.T, p0.D12.T]))  # (n + nz, kr)
    NS = null_basis(np.hstack([p0.C2, p0.D21]))      # (n + nw, ks)
    TR = sla.block_diag(NR, np.eye(nw))
    TS = sla.block_diag(NS, np.eye(nz))
    prob = LMIProblem()
    prob.sym("X", n)
    prob.sym("Y", n)
    margin = objective == "margin"
    if gamma_fixed is None:
        prob.scalar("g")
    elif margin:
        prob.scalar("c")
    else:
        prob.scalar("t")
    In = np.eye(n)

    for i, P in enumerate(plants):
        A, B1, C1, D11 = P.A, P.B1, P.C1, P.D11

        def lmi_r(X, g=None, t=None, A=A, B1=B1, C1=C1, D11=D11):
            gg = gamma_fixed if g is None else g
            M = bblock([[A @ X + X @ A.T, X @ C1.T, B1],
                        [C1 @ X, -_eye_like(gg, nz), D11],
                        [_T(B1), _T(D11),
                         -_eye_like(gg, nw)]])
            return -(TR.T @ M @ TR) - eps * np.eye(TR.shape[1])

        def lmi_s(Y, g=None, t=None, A=A, B1=B1, C1=C1, D11=D11):
            gg = gamma_fixed if g is None else g
            M = bblock([[A.T @ Y + Y @ A, Y @ B1, C1.T],
                        [_T(Y @ B1), -_eye_like(gg, nw), _T(D11)],
                        [C1, D11,
                         -_eye_like(gg, nz)]])
            return -(TS.T @ M @ TS) - eps * np.eye(TS.shape[1])

        if gamma_fixed is None:
            xr, ys = ["X", "g"], ["Y", "g"]
        else:
            xr, ys = ["X"], ["Y"]
        if TR.shape[1]:
            prob.add_lmi(f"hinf_R[{i}]", lambda X, g=None, f=lmi_r: f(X, g), xr)
        if TS.shape[1]:
            prob.add_lmi(f"hinf_S[{i}]", lambda Y, g=None, f=lmi_s: f(Y, g), ys)

    if margin:
        prob.add_lmi("coupling_target", lambda X, Y, c: bblock([[X, _eye_like(c, n)],
                                                         [_eye_like(c, n), Y]])
                     - eps * np.eye(2 * n), ["X", "Y", "c"])
    else:
        prob.add_lmi("coupling", lambda X, Y: bblock([[X, In], [In, Y]])
                     - eps * np.eye(2 * n), ["X", "Y"])
    if lyap_bound is not None:
        prob.add_lmi("X_bound", lambda X: lyap_bound * In - X, ["X"])
        prob.add_lmi("Y_bound", lambda Y: lyap_bound * In - Y, ["Y"])
    if gamma_fixed is None:
        prob.minimise(prob.selector("g"))
    elif margin:
        prob.minimise(-prob.selector("c"))
    else:
        prob.add_lmi("X_t", lambda X, t: _eye_like(t, n) - X, ["X", "t"])
        prob.add_lmi("Y_t", lambda Y, t: _eye_like(t, n) - Y, ["Y", "t"])
        prob.minimise(prob.selector("t"))
    return prob


# ---------------------------------------------------------------------------------------
def full_problem(plants: list[Plant], eps: float = 1e-8, gamma_fixed: float | None = None,
                 region: PoleRegion | None = None, objective: str = "gamma",
                 lyap_bound: float | None = None, ctrl_bound: float | None = None,
                 ctrl_weight: float = 1e-3, margin_weight: float = 0.0,
                 coupling_min: float | None = None) -> LMIProblem:
    """SGC97 change-of-variables LMIs at every vertex with common X, Y.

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
    objective : {"gamma", "conditioning"}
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
    lyap_bound, ctrl_bound : float, optional
        Fixed bounds ``X, Y <= lyap_bound I`` and ``||Theta_i||_2 <= ctrl_bound``.
    coupling_min : float, optional
        Require ``[[X, c I], [c I, Y]] >= 0`` with this ``c >= 1`` (``eig(X Y) >= c**2``)
        in place of the plain coupling LMI; replaces the ``d`` margin.
    """
    if coupling_min is not None:
        margin_weight = 0.0
    n, nw, nu, nz, ny = plants[0].dims
    nv_ = len(plants)
    prob = LMIProblem()
    prob.sym("X", n)
    prob.sym("Y", n)
    for i in range(nv_):
        prob.full(f"Ah{i}", n, n)
        prob.full(f"Bh{i}", n, ny)
        prob.full(f"Ch{i}", nu, n)
        prob.full(f"Dh{i}", nu, ny)
    if gamma_fixed is None:
        prob.scalar("g")
    if objective == "margin":
        if gamma_fixed is None or lyap_bound is None:
            raise ValueError("objective 'margin' needs gamma_fixed and lyap_bound")
        prob.scalar("c")
    if objective == "conditioning":
        prob.scalar("tX")
        prob.scalar("tY")
        prob.scalar("tK")
        if margin_weight > 0:
            prob.scalar("d")
    In = np.eye(n)
    m = 2 * n + nw + nz

    for i, P in enumerate(plants):
        A, B1, B2, C1, C2, D11, D12, D21 = P.A, P.B1, P.B2, P.C1, P.C2, P.D11, P.D12, P.D21
        names = ["X", "Y", f"Ah{i}", f"Bh{i}", f"Ch{i}", f"Dh{i}"]

        def hinf(X, Y, g=None, A=A, B1=B1, B2=B2, C1=C1, C2=C2, D11=D11, D12=D12, D21=D21,
                 i=i, **kw):
            Ah, Bh, Ch, Dh = kw[f"Ah{i}"], kw[f"Bh{i}"], kw[f"Ch{i}"], kw[f"Dh{i}"]
            gg = gamma_fixed if g is None else g
            p11 = A @ X + X @ A.T + B2 @ Ch + _T(B2 @ Ch)
            p21 = Ah + _T(A + B2 @ Dh @ C2)
            p22 = A.T @ Y + Y @ A + Bh @ C2 + _T(Bh @ C2)
            p31 = _T(B1 + B2 @ Dh @ D21)
            p32 = _T(Y @ B1 + Bh @ D21)
            p41 = C1 @ X + D12 @ Ch
            p42 = C1 + D12 @ Dh @ C2
            p43 = D11 + D12 @ Dh @ D21
            p33 = -_eye_like(gg, nw)
            p44 = -_eye_like(gg, nz)
            Phi = bblock([[p11, _T(p21), _T(p31), _T(p41)],
                          [p21, p22, _T(p32), _T(p42)],
                          [p31, p32, p33, _T(p43)],
                          [p41, p42, p43, p44]])
            return -Phi - eps * np.eye(m)

        prob.add_lmi(f"hinf[{i}]", hinf, names + ([] if gamma_fixed is not None else ["g"]))

        if region is not None and region.active:
            def phi(X, Y, Ah, Bh, Ch, Dh, A=A, B2=B2, C2=C2):
                return bblock([[A @ X + B2 @ Ch, A + B2 @ Dh @ C2],
                               [Ah, Y @ A + Bh @ C2]])

            def pt(X, Y):
                return bblock([[X, In], [In, Y]])

            def unpack(kw, i=i):
                return kw[f"Ah{i}"], kw[f"Bh{i}"], kw[f"Ch{i}"], kw[f"Dh{i}"]

            if region.alpha_min is not None:
                a = float(region.alpha_min)

                def decay(X, Y, a=a, phi=phi, unpack=unpack, **kw):
                    F = phi(X, Y, *unpack(kw))
                    return -(F + _T(F) + 2 * a * pt(X, Y)) - eps * np.eye(2 * n)

                prob.add_lmi(f"decay[{i}]", decay, names)
            if region.r_max is not None:
                r = float(region.r_max)

                def disk(X, Y, r=r, phi=phi, unpack=unpack, **kw):
                    F = phi(X, Y, *unpack(kw))
                    Q = pt(X, Y)
                    return bblock([[r * Q, -F], [-_T(F), r * Q]]) - eps * np.eye(4 * n)

                prob.add_lmi(f"disk[{i}]", disk, names)
            if region.zeta_min is not None:
                th = float(np.arccos(region.zeta_min))
                s, c = np.sin(th), np.cos(th)

                def sector(X, Y, s=s, c=c, phi=phi, unpack=unpack, **kw):
                    F = phi(X, Y, *unpack(kw))
                    S = F + _T(F)
                    K = F - _T(F)
                    return -bblock([[s * S, c * K], [-c * K, s * S]]) - eps * np.eye(4 * n)

                prob.add_lmi(f"sector[{i}]", sector, names)

        theta_names = [f"Ah{i}", f"Bh{i}", f"Ch{i}", f"Dh{i}"]
        if ctrl_bound is not None or objective == "conditioning":
            def theta_lmi(tK=None, i=i, **kw):
                Th = bblock([[kw[f"Ah{i}"], kw[f"Bh{i}"]], [kw[f"Ch{i}"], kw[f"Dh{i}"]]])
                t = ctrl_bound if tK is None else tK
                k1, k2 = n + nu, n + ny
                return bblock([[_eye_like(t, k1), Th], [_T(Th), _eye_like(t, k2)]])

            if objective == "conditioning":
                prob.add_lmi(f"ctrl_t[{i}]", theta_lmi, theta_names + ["tK"])
            else:
                prob.add_lmi(f"ctrl_bound[{i}]", theta_lmi, theta_names)

    if objective == "margin":
        prob.add_lmi("coupling_target", lambda X, Y, c: bblock([[X, _eye_like(c, n)],
                                                                [_eye_like(c, n), Y]])
                     - eps * np.eye(2 * n), ["X", "Y", "c"])
    elif coupling_min is not None:
        # a conditioning requirement, stronger than the certificate's coupling LMI (which
        # it implies for c >= 1); named apart so the a-posteriori check can tell them apart
        cm = float(coupling_min)
        prob.add_lmi("coupling_target", lambda X, Y: bblock([[X, cm * In], [cm * In, Y]])
                     - eps * np.eye(2 * n), ["X", "Y"])
    elif objective == "conditioning" and margin_weight > 0:
        # [[X, I], [I, Y]] >= d I: keeps I - XY away from singular (cond of M, N)
        prob.add_lmi("coupling_margin", lambda X, Y, d: bblock([[X, In], [In, Y]])
                     - _eye_like(d, 2 * n) - eps * np.eye(2 * n), ["X", "Y", "d"])
        prob.add_linear("d_nonneg", prob.selector("d")[None, :], np.zeros(1))
    else:
        prob.add_lmi("coupling", lambda X, Y: bblock([[X, In], [In, Y]])
                     - eps * np.eye(2 * n), ["X", "Y"])
    if lyap_bound is not None:
        prob.add_lmi("X_bound", lambda X: lyap_bound * In - X, ["X"])
        prob.add_lmi("Y_bound", lambda Y: lyap_bound * In - Y, ["Y"])
    if objective == "conditioning":
        prob.add_lmi("X_t", lambda X, tX: _eye_like(tX, n) - X, ["X", "tX"])
        prob.add_lmi("Y_t", lambda Y, tY: _eye_like(tY, n) - Y, ["Y", "tY"])
        c = prob.selector("tX") + prob.selector("tY") + ctrl_weight * prob.selector("tK")
        if margin_weight > 0:
            c = c - margin_weight * prob.selector("d")
        prob.minimise(c)
    elif objective == "margin":
        prob.minimise(-prob.selector("c"))
    elif objective == "gamma":
        if gamma_fixed is not None:
            raise ValueError("objective 'gamma' needs a gamma variable")
        prob.minimise(prob.selector("g"))
    else:
        raise ValueError(f"unknown objective {objective!r}")
    return prob
