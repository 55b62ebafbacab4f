"""H-infinity LMIs on a parameter grid with parameter-dependent Lyapunov matrices.

Wu, Yang, Packard and Becker (1996, IJRNC 6:983-998) and Apkarian and Adams (1998, IEEE
TCST 6:21-32): with

    X(rho) = sum_k f_k(rho) X_k,    Y(rho) = sum_k g_k(rho) Y_k,
    Xdot(rho, rho_dot) = sum_k (sum_i df_k/drho_i (rho) rho_dot_i) X_k    (likewise Ydot),

the closed loop has induced L2 gain < gamma for every parameter trajectory with
``rho(t)`` in the gridded set and ``rho_dot(t)`` in the rate box if, at every grid point and
every vertex of the rate box (the LMIs are affine in rho_dot, so the vertices suffice),
the SGC97 change-of-variables LMI holds with the rate terms on the diagonal blocks:

    [[A X + X A' + B2 Ch + (B2 Ch)' - Xdot,  *,                                  *,      *   ],
     [Ah + (A + B2 Dh C2)',  A' Y + Y A + Bh C2 + (Bh C2)' + Ydot,               *,      *   ],
     [(B1 + B2 Dh D21)',     (Y B1 + Bh D21)',                                   -g I,   *   ],
     [C1 X + D12 Ch,         C1 + D12 Dh C2,                  D11 + D12 Dh D21,  -g I   ]] < 0

and ``[[X, I], [I, Y]] > 0`` at every grid point. The signs follow from the congruence
of ``d/dt P_cl`` with ``Pi_1 = [[X, I], [M', 0]]``: ``Pi_1' Pdot Pi_1 = [[-Xdot, *],
[-(Y Xdot + N Mdot'), Ydot]]``; the off-diagonal term is absorbed into ``Ah`` and given
back to the controller in :mod:`ulmlpv.synthesis.grid` (this is where the controller's
dependence on rho_dot comes from).

Eliminating the controller variables (projection lemma, per grid point and rate vertex)
gives Wu96's conditions in X, Y only:

    N_R' [[A X + X A' - Xdot, X C1', B1], [C1 X, -g I, D11], [B1', D11', -g I]] N_R < 0,
    N_S' [[A' Y + Y A + Ydot, Y B1, C1'], [B1' Y, -g I, D11'], [C1, D11, -g I]] N_S < 0,

``N_R = diag(ker [B2' D12'], I)``, ``N_S = diag(ker [C2 D21], I)`` at that grid point (B2,
C2, D12, D21 may depend on rho: the controller variables are free per point).

Controller variables: one set ``(Ah, Bh, Ch, Dh)`` per grid point and rate vertex when
both X and Y depend on rho (the projected conditions allow a different one at each
vertex; interpolating them multilinearly over the rate box keeps every LMI, which is
affine in rho_dot, a convex combination of vertex LMIs, so the full form then has the
same optimum as the projected one). When X or Y is constant one set per grid point is
used and the controller does not need rho_dot.

Every matrix function here also takes a leading batch axis (see :mod:`ulmlpv.synthesis.lmi`).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from ulmlpv.synthesis.formulation import (
    DEFAULT_CTRL_WEIGHT,
    DEFAULT_EPS,
    PoleRegion,
    RegionLMI,
    coupling_block,
    hinf_block,
    null_basis,
    projected_r_block,
    projected_s_block,
    region_lmis,
    region_phi,
    theta_block,
)
from ulmlpv.synthesis.lmi import LMIProblem, scalar_eye
from ulmlpv.synthesis.plant import Plant

__all__ = ["GridLyapunov", "rate_vertices", "combine", "projected_grid_problem",
           "full_grid_problem", "theta_names", "drop_duplicate_lmis"]

FloatArray = NDArray[np.float64]


def rate_vertices(rate_bounds: Any) -> FloatArray:
    """Vertices of the rate box, first parameter slowest.

    Parameters
    ----------
    rate_bounds : array_like, shape (p, 2)
        ``(lo, hi)`` of each parameter rate; an axis with ``lo == hi`` contributes one
        value (no duplicate vertices).

    Returns
    -------
    ndarray, shape (V, p)
    """
    rb = np.asarray(rate_bounds, dtype=float).reshape(-1, 2)
    axes = [(lo,) if lo == hi else (lo, hi) for lo, hi in rb]
    return np.array(list(itertools.product(*axes)), dtype=float).reshape(-1, rb.shape[0])


@dataclass(frozen=True)
class GridLyapunov:
    """Basis data of ``X(rho)`` and ``Y(rho)`` at the grid points and rate vertices.

    Attributes
    ----------
    fx : ndarray, shape (N, kx)
        ``f_k(rho_g)``, the basis functions of X at the N grid points.
    dfx : ndarray, shape (N, V, kx)
        ``sum_i df_k/drho_i (rho_g) rho_dot_{v,i}`` at the V rate vertices.
    fy, dfy : ndarray
        The same for Y (shapes ``(N, ky)``, ``(N, V, ky)``).
    """

    fx: np.ndarray
    dfx: np.ndarray
    fy: np.ndarray
    dfy: np.ndarray

    @property
    def kx(self) -> int:
        return self.fx.shape[1]

    @property
    def ky(self) -> int:
        return self.fy.shape[1]

    @property
    def n_rates(self) -> int:
        return self.dfx.shape[1]

    def x_names(self) -> list[str]:
        """Variable names of the basis matrices of X: ``X0, X1, ...``."""
        return [f"X{k}" for k in range(self.kx)]

    def y_names(self) -> list[str]:
        """Variable names of the basis matrices of Y: ``Y0, Y1, ...``."""
        return [f"Y{k}" for k in range(self.ky)]

    def x_varies(self, g: int) -> bool:
        """Whether Xdot is non-zero at grid point g for some rate vertex.

        Parameters
        ----------
        g : int
            Grid point (row of the grid).
        """
        return bool(np.any(self.dfx[g] != 0.0))

    def y_varies(self, g: int) -> bool:
        """Whether Ydot is non-zero at grid point g for some rate vertex.

        Parameters
        ----------
        g : int
            Grid point (row of the grid).
        """
        return bool(np.any(self.dfy[g] != 0.0))


def combine(coeffs: Any, mats: list[Any]) -> Any:
    """``sum_k coeffs[k] mats[k]`` (each of shape ``(..., n, n)``, broadcast).

    Parameters
    ----------
    coeffs : array_like, shape (k,)
        Basis-function values (zero ones are skipped, so no batch axis is added by them).
    mats : list of ndarray
        The k matrices (or batches of matrices).
    """
    out = 0.0
    for c, M in zip(coeffs, mats):
        if c != 0.0:
            out = out + c * M
    if isinstance(out, float):
        return np.zeros(np.broadcast_shapes(*[np.shape(M) for M in mats]))
    return out


def theta_names(g: int, j: int) -> list[str]:
    """Names of the controller variables of grid point g, rate set j."""
    return [f"Ah{g}_{j}", f"Bh{g}_{j}", f"Ch{g}_{j}", f"Dh{g}_{j}"]


def _xy(kw: dict[str, Any], lyap: GridLyapunov, g: int, v: int | None) -> tuple[Any, ...]:
    """X, Y (and Xdot, Ydot at rate vertex v) at grid point g from keyword variables."""
    Xs = [kw[nm] for nm in lyap.x_names()]
    Ys = [kw[nm] for nm in lyap.y_names()]
    X = combine(lyap.fx[g], Xs)
    Y = combine(lyap.fy[g], Ys)
    if v is None:
        return X, Y
    return X, Y, combine(lyap.dfx[g, v], Xs), combine(lyap.dfy[g, v], Ys)


def _add_grid_bounds(prob: LMIProblem, lyap: GridLyapunov, N: int, n: int, eps: float,
                     lyap_bound: float | None, coupling_min: float | None,
                     t_names: tuple[str, str] | None = None) -> None:
    """At every grid point: the coupling LMI, the coupling target ``coupling_min``, the
    bounds ``X, Y <= lyap_bound I`` and the targets ``X <= tx I``, ``Y <= ty I``."""
    In = np.eye(n)
    xy = lyap.x_names() + lyap.y_names()
    for g in range(N):
        def coupling(g: int = g, **kw: Any) -> FloatArray:
            X, Y = _xy(kw, lyap, g, None)
            return coupling_block(X, Y, eps)

        prob.add_lmi(f"coupling[{g}]", coupling, xy)
        if coupling_min is not None:
            cm = float(coupling_min)

            def target(g: int = g, cm: float = cm, **kw: Any) -> FloatArray:
                X, Y = _xy(kw, lyap, g, None)
                return coupling_block(X, Y, eps, cm)

            prob.add_lmi(f"coupling_target[{g}]", target, xy)
        if lyap_bound is not None:
            prob.add_lmi(f"X_bound[{g}]", lambda g=g, **kw: lyap_bound * In
                         - combine(lyap.fx[g], [kw[k] for k in lyap.x_names()]), lyap.x_names())
            prob.add_lmi(f"Y_bound[{g}]", lambda g=g, **kw: lyap_bound * In
                         - combine(lyap.fy[g], [kw[k] for k in lyap.y_names()]), lyap.y_names())
        if t_names is not None:
            tx, ty = t_names
            prob.add_lmi(f"X_t[{g}]", lambda g=g, tx=tx, **kw: scalar_eye(kw[tx], n)
                         - combine(lyap.fx[g], [kw[k] for k in lyap.x_names()]),
                         lyap.x_names() + [tx])
            prob.add_lmi(f"Y_t[{g}]", lambda g=g, ty=ty, **kw: scalar_eye(kw[ty], n)
                         - combine(lyap.fy[g], [kw[k] for k in lyap.y_names()]),
                         lyap.y_names() + [ty])


def drop_duplicate_lmis(prob: LMIProblem) -> LMIProblem:
    """Remove LMIs whose data equal an earlier one's (in place; returns ``prob``).

    Repeated grid points (``-pi`` and ``pi`` of a periodic parameter) and the coupling
    LMI of a constant pair give identical cones; Clarabel's KKT system is then singular
    and it stops with ``NumericalError`` at the first iteration.
    """
    seen: dict = {}
    keep = []
    for lmi in prob.lmis:
        c = lmi.coeff.tocsr()
        c.sort_indices()
        key = (lmi.size, lmi.const.tobytes(), c.indptr.tobytes(), c.indices.tobytes(),
               c.data.tobytes())
        if key in seen:
            continue
        seen[key] = lmi.name
        keep.append(lmi)
    prob.lmis[:] = keep
    return prob


def _declare_lyapunov(prob: LMIProblem, lyap: GridLyapunov, n: int) -> None:
    """The symmetric variables ``X_k``, ``Y_k`` of the bases."""
    for nm in lyap.x_names() + lyap.y_names():
        prob.sym(nm, n)


# ---------------------------------------------------------------------------------------
def projected_grid_problem(plants: list[Plant], lyap: GridLyapunov, eps: float = DEFAULT_EPS,
                           lyap_bound: float | None = None, gamma_fixed: float | None = None,
                           objective: str | None = None) -> LMIProblem:
    """Wu96's projected LMIs at every grid point and rate vertex.

    Parameters
    ----------
    plants : list of Plant
        Scaled plants at the N grid points, D22 = 0.
    lyap : GridLyapunov
        Basis data of X(rho), Y(rho) at the grid points and rate vertices.
    eps : float
        Strictness margin on every LMI.
    lyap_bound : float, optional
        ``X(rho_g), Y(rho_g) <= lyap_bound I``.
    gamma_fixed : float, optional
        Feasibility at this gamma with objective ``min t``, ``X(rho_g), Y(rho_g) <= t I``.
    objective : {None, "margin"}
        ``"margin"`` (needs ``gamma_fixed`` and ``lyap_bound``): maximise ``c`` with
        ``[[X, c I], [c I, Y]] >= 0`` at every grid point (scale-free coupling margin).
    """
    if objective == "margin" and (gamma_fixed is None or lyap_bound is None):
        raise ValueError("objective 'margin' needs gamma_fixed and lyap_bound")
    n, nw, nu, nz, ny = plants[0].dims
    N = len(plants)
    prob = LMIProblem()
    _declare_lyapunov(prob, lyap, n)
    margin = objective == "margin"
    extra = "g" if gamma_fixed is None else ("c" if margin else "t")
    prob.scalar(extra)
    gvar = ["g"] if gamma_fixed is None else []
    for gi, P in enumerate(plants):
        _add_projected_point(prob, P, gi, lyap, eps, gamma_fixed, gvar)
    xy = lyap.x_names() + lyap.y_names()
    if margin:
        for gi in range(N):
            def target(c: Any, gi: int = gi, **kw: Any) -> FloatArray:
                X, Y = _xy(kw, lyap, gi, None)
                return coupling_block(X, Y, eps, c)

            prob.add_lmi(f"coupling_target[{gi}]", target, xy + ["c"])
        _add_grid_bounds(prob, lyap, N, n, eps, lyap_bound, None)
        prob.minimise(-prob.selector("c"))
        return drop_duplicate_lmis(prob)
    _add_grid_bounds(prob, lyap, N, n, eps, lyap_bound, None,
                     t_names=None if gamma_fixed is None else ("t", "t"))
    prob.minimise(prob.selector(extra))
    return drop_duplicate_lmis(prob)


def _add_projected_point(prob: LMIProblem, P: Plant, gi: int, lyap: GridLyapunov, eps: float,
                         gamma_fixed: float | None, gvar: list[str]) -> None:
    """The projected LMIs of grid point ``gi`` (one per rate vertex on the side whose
    matrix varies there, else one)."""
    nw, nz = P.B1.shape[1], P.C1.shape[0]
    TR = sla.block_diag(null_basis(np.hstack([P.B2.T, P.D12.T])), np.eye(nw))
    TS = sla.block_diag(null_basis(np.hstack([P.C2, P.D21])), np.eye(nz))
    x_rates = range(lyap.n_rates) if lyap.x_varies(gi) else [0]
    y_rates = range(lyap.n_rates) if lyap.y_varies(gi) else [0]
    for v in x_rates:
        def lmi_r(g: Any = None, v: int = v, **kw: Any) -> FloatArray:
            Xs = [kw[k] for k in lyap.x_names()]
            X, Xd = combine(lyap.fx[gi], Xs), combine(lyap.dfx[gi, v], Xs)
            M = projected_r_block(P, X, gamma_fixed if g is None else g, Xd)
            return -(TR.T @ M @ TR) - eps * np.eye(TR.shape[1])

        if TR.shape[1]:
            prob.add_lmi(f"hinf_R[{gi},{v}]", lmi_r, lyap.x_names() + gvar)
    for v in y_rates:
        def lmi_s(g: Any = None, v: int = v, **kw: Any) -> FloatArray:
            Ys = [kw[k] for k in lyap.y_names()]
            Y, Yd = combine(lyap.fy[gi], Ys), combine(lyap.dfy[gi, v], Ys)
            M = projected_s_block(P, Y, gamma_fixed if g is None else g, Yd)
            return -(TS.T @ M @ TS) - eps * np.eye(TS.shape[1])

        if TS.shape[1]:
            prob.add_lmi(f"hinf_S[{gi},{v}]", lmi_s, lyap.y_names() + gvar)


# ---------------------------------------------------------------------------------------
def full_grid_problem(plants: list[Plant], lyap: GridLyapunov, n_theta: int,
                      frozen_weights: np.ndarray, eps: float = DEFAULT_EPS,
                      gamma_fixed: float | None = None, region: PoleRegion | None = None,
                      objective: str = "gamma", lyap_bound: float | None = None,
                      ctrl_bound: float | None = None, ctrl_weight: float = DEFAULT_CTRL_WEIGHT,
                      coupling_min: float | None = None) -> LMIProblem:
    """The change-of-variables LMIs (module doc) at every grid point and rate vertex.

    Parameters
    ----------
    plants : list of Plant
        Scaled plants at the N grid points, D22 = 0.
    lyap : GridLyapunov
        Basis data of X(rho), Y(rho) at the grid points and rate vertices.
    n_theta : int
        Controller-variable sets per grid point: ``lyap.n_rates`` (one per rate vertex,
        set ``v`` used at vertex ``v``) or 1 (shared; the controller needs no rho_dot).
    frozen_weights : ndarray, shape (n_theta,)
        Weights of the sets at the frozen rate (rho_dot = 0 clipped to the box): the
        controller whose poles the pole region constrains, with ``P(rho)`` frozen.
    eps : float
        Strictness margin on every LMI.
    gamma_fixed, region, objective, lyap_bound, ctrl_bound, ctrl_weight, coupling_min
        As :func:`ulmlpv.synthesis.formulation.full_problem` (without the weighted
        margin); bounds and targets hold at every grid point, ``tK`` bounds every
        controller-variable set.
    """
    if objective == "gamma" and gamma_fixed is not None:
        raise ValueError("objective 'gamma' needs a gamma variable")
    if objective not in ("gamma", "conditioning"):
        raise ValueError(f"unknown objective {objective!r}")
    n, nw, nu, nz, ny = plants[0].dims
    N = len(plants)
    prob = LMIProblem()
    _declare_lyapunov(prob, lyap, n)
    for gi in range(N):
        for j in range(n_theta):
            a, b, c, d = theta_names(gi, j)
            prob.full(a, n, n)
            prob.full(b, n, ny)
            prob.full(c, nu, n)
            prob.full(d, nu, ny)
    if gamma_fixed is None:
        prob.scalar("g")
    if objective == "conditioning":
        for nm in ("tX", "tY", "tK"):
            prob.scalar(nm)
    for gi, P in enumerate(plants):
        _add_full_point(prob, P, gi, lyap, n_theta, frozen_weights, eps, gamma_fixed, region,
                        objective, ctrl_bound)
    _add_grid_bounds(prob, lyap, N, n, eps, lyap_bound, coupling_min,
                     t_names=("tX", "tY") if objective == "conditioning" else None)
    if objective == "conditioning":
        prob.minimise(prob.selector("tX") + prob.selector("tY")
                      + ctrl_weight * prob.selector("tK"))
    else:
        prob.minimise(prob.selector("g"))
    return drop_duplicate_lmis(prob)


def _add_full_point(prob: LMIProblem, P: Plant, gi: int, lyap: GridLyapunov, n_theta: int,
                    frozen_weights: np.ndarray, eps: float, gamma_fixed: float | None,
                    region: PoleRegion | None, objective: str, ctrl_bound: float | None
                    ) -> None:
    """The LMIs of grid point ``gi``: H-inf at each rate vertex (:func:`hinf_block` with the
    rate terms), the pole region on the frozen controller, the controller-variable bounds."""
    n = P.A.shape[0]
    m = 2 * n + P.B1.shape[1] + P.C1.shape[0]
    xy = lyap.x_names() + lyap.y_names()
    gvar = ["g"] if gamma_fixed is None else []
    for v in range(lyap.n_rates):
        tn = theta_names(gi, v if n_theta > 1 else 0)
        if n_theta == 1 and v > 0 and not (lyap.x_varies(gi) or lyap.y_varies(gi)):
            break  # same LMI at every rate vertex

        def hinf(g: Any = None, v: int = v, tn: list[str] = tn, **kw: Any) -> FloatArray:
            X, Y, Xd, Yd = _xy(kw, lyap, gi, v)
            Ah, Bh, Ch, Dh = (kw[t] for t in tn)
            F = hinf_block(P, X, Y, Ah, Bh, Ch, Dh, gamma_fixed if g is None else g, Xd, Yd)
            return -F - eps * np.eye(m)

        prob.add_lmi(f"hinf[{gi},{v}]", hinf, xy + tn + gvar)

    if region is not None and region.active:
        fw = np.asarray(frozen_weights, dtype=float)
        tsets = [theta_names(gi, j) for j in range(n_theta)]
        allt = [t for ts in tsets for t in ts]

        def phi(kw: dict[str, Any]) -> tuple[FloatArray, FloatArray]:
            X, Y = _xy(kw, lyap, gi, None)
            Ah, Bh, Ch, Dh = (combine(fw, [kw[ts[q]] for ts in tsets]) for q in range(4))
            return region_phi(P, X, Y, Ah, Bh, Ch, Dh)

        for kind, lmi in region_lmis(region, n, eps):
            def region_lmi(lmi: RegionLMI = lmi, **kw: Any) -> FloatArray:
                return lmi(*phi(kw))

            prob.add_lmi(f"{kind}[{gi}]", region_lmi, xy + allt)

    if ctrl_bound is not None or objective == "conditioning":
        for j in range(n_theta):
            tn = theta_names(gi, j)

            def theta_lmi(tK: Any = None, tn: list[str] = tn, **kw: Any) -> FloatArray:
                Ah, Bh, Ch, Dh = (kw[t] for t in tn)
                return theta_block(Ah, Bh, Ch, Dh, ctrl_bound if tK is None else tK)

            if objective == "conditioning":
                prob.add_lmi(f"ctrl_t[{gi},{j}]", theta_lmi, tn + ["tK"])
            else:
                prob.add_lmi(f"ctrl_bound[{gi},{j}]", theta_lmi, tn)
