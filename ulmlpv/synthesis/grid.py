"""Grid-based LPV H-infinity synthesis with parameter-dependent Lyapunov matrices.

:func:`hinfsyn_grid` is the counterpart of LPVTools' ``lpvsyn`` on a gridded plant (Wu,
Yang, Packard and Becker 1996; Apkarian and Adams 1998): the LMIs of
:mod:`ulmlpv.synthesis.grid_lmi` at every grid point and every vertex of the rate box,
with ``X(rho) = sum_k f_k(rho) X_k`` and ``Y(rho)`` likewise, and the same stages, options
and ``info`` keys as :func:`ulmlpv.synthesis.hinfsyn_polytopic`: plant scaling, minimum
gamma on the projected LMIs, a conditioning solve at ``gamma_backoff * gamma_opt`` with
the scale-free coupling target, the fallback chain, and an a-posteriori check that is a
hard gate (``info["verified"]``).

Controller at (rho, rho_dot)
----------------------------
The controller variables ``(Ah, Bh, Ch, Dh)`` live on the grid (and, when both X and Y
depend on rho, on the rate vertices). At a parameter value they are interpolated
multilinearly over the tensor grid (and over the rate box); X(rho), Y(rho) and their
rates are evaluated exactly from the basis. The controller state basis is fixed by
``M N' = I - X Y`` with one factor constant: ``N = N0`` (``M(rho) = (I - X Y) N0^-T``)
unless X is constant, then ``M = M0``; ``N0``/``M0`` is the balanced split at the grid
point nearest the centre. The rate term of ``Pi_1' Pdot Pi_1`` that the LMIs absorbed into
Ah is given back:

    Ah_std = Ah - Ydot X      (N constant),        Ah_std = Ah + Y Xdot      (M constant),

and the controller follows from Ah_std by :func:`ulmlpv.synthesis.reconstruct.reconstruct`.
With X or Y constant (``constant="X"`` / ``"Y"``, the standard simplification) the
controller variables are shared by the rate vertices and the term vanishes (Ydot = 0 with
N constant; Xdot = 0 with M constant): the controller does not need rho_dot. With both
parameter-dependent (the default, what the LPVTools benchmark uses) it does.

Verification (hard gate)
------------------------
* the certificate's LMIs at the returned point, from their own functions (every grid
  point and rate vertex);
* the closed-loop parameter-dependent dissipation inequality, rebuilt independently of
  the change of variables: ``P_cl(rho) = Pi_2 Pi_1^-1``, ``Pdot_cl`` by a central finite
  difference along rho_dot, ``[[A' P + P A + Pdot, P B, C'], [B' P, -g I, D'], [C, D,
  -g I]] < 0`` with the reconstructed controller at every grid point and rate vertex;
* frozen-point closed loops on a grid ``dense_factor`` times denser than the design grid
  (intervals split, the design points included), with the true plant ``plant_at(rho)``
  and the controller at the frozen rate: stability, H-inf norm ``<= gamma (1 +
  verify_rtol)``, pole region. The closed-loop inequality on the dense grid is reported
  (``info["dense_lmi"]``, worst relative margin) and gates only with ``dense_lmi_gate``.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ulmlpv.errors import InfeasibleError, NumericalError, UsageError, VerificationError
from ulmlpv.synthesis.core import GammaExcessWarning, SynthesisOptions, _similarity, _xy_balance
from ulmlpv.synthesis.grid_lmi import (
    GridLyapunov,
    combine,
    full_grid_problem,
    projected_grid_problem,
    rate_vertices,
    theta_names,
)
from ulmlpv.synthesis.lmi import bblock
from ulmlpv.synthesis.plant import Controller, Plant, partition
from ulmlpv.synthesis.polytope import multilinear_weights
from ulmlpv.synthesis.reconstruct import d22_transform, reconstruct, split_mn
from ulmlpv.synthesis.scaling import Scaling, compute_scaling, identity_scaling
from ulmlpv.synthesis.solve import solve
from ulmlpv.synthesis.verify import check_closed_loop, closed_loop

__all__ = ["hinfsyn_grid", "GridResult", "GridOptions", "tensor_axes"]


@dataclass
class GridOptions:
    """Options of :func:`hinfsyn_grid` beyond :class:`~ulmlpv.synthesis.SynthesisOptions`.

    Parameters
    ----------
    constant : {None, "X", "Y", "XY"}
        Hold X, Y or both constant (one matrix instead of the basis). ``"XY"`` is the
        quadratic (rate-independent) design on the grid, the limit of unbounded rates.
    dense_factor : int
        Each interval of the design grid is split into this many for the frozen-point
        check (>= 2).
    dense_lmi_gate : bool
        Also require the closed-loop dissipation inequality on the dense grid.
    fd_step : float
        Relative step of the central difference for ``Pdot_cl`` in the check.
    gamma_only : bool
        Stop after the gamma stages: ``GridResult.gamma`` is then the LMI optimum
        ``gamma_opt`` (no controller, ``info["verified"]`` False). For bracketing studies.
    """

    constant: str | None = None
    dense_factor: int = 3
    dense_lmi_gate: bool = False
    fd_step: float = 1e-6
    gamma_only: bool = False

    @classmethod
    def split(cls, kw: dict) -> tuple[GridOptions, dict]:
        mine = {k: kw.pop(k) for k in list(kw) if k in cls.__dataclass_fields__}
        o = cls(**mine)
        if o.constant not in (None, "X", "Y", "XY"):
            raise UsageError(f"constant must be None, 'X', 'Y' or 'XY', got {o.constant!r}")
        if int(o.dense_factor) < 2:
            raise UsageError("dense_factor must be >= 2 (the check grid must be denser)")
        return o, kw


def tensor_axes(grid) -> tuple[list[np.ndarray], np.ndarray]:
    """Axes of a tensor-product grid and the row of each multi-index.

    Returns ``(axes, index)``: ``axes[i]`` sorted unique values of parameter i, ``index``
    an integer array of shape ``(len(axes[0]), ..., len(axes[p-1]))`` giving the grid row.
    Raises UsageError if the rows are not a full tensor product (each combination once).
    """
    G = np.asarray(grid, dtype=float)
    if G.ndim == 1:
        G = G[:, None]
    if G.ndim != 2 or G.shape[0] < 2 or not np.all(np.isfinite(G)):
        raise UsageError("grid must be a finite array of parameter points, one row each "
                         "(at least 2 points)")
    axes = [np.unique(G[:, i]) for i in range(G.shape[1])]
    shape = tuple(a.size for a in axes)
    if int(np.prod(shape)) != G.shape[0]:
        raise UsageError(f"grid has {G.shape[0]} rows, not the full tensor product of its "
                         f"axes ({' x '.join(map(str, shape))})",
                         hint="give every combination of the axis values exactly once")
    index = -np.ones(shape, dtype=int)
    for r, row in enumerate(G):
        mi = tuple(int(np.searchsorted(a, x)) for a, x in zip(axes, row))
        if index[mi] >= 0:
            raise UsageError(f"grid row {r} repeats row {index[mi]}")
        index[mi] = r
    return axes, index


def _grid_weights(rho, axes, index) -> list[tuple[int, float]]:
    """Multilinear interpolation weights of rho on the tensor grid (clipped to it)."""
    rho = np.atleast_1d(np.asarray(rho, dtype=float))
    per_axis = []
    for a, x in zip(axes, rho):
        x = float(np.clip(x, a[0], a[-1]))
        j = int(np.clip(np.searchsorted(a, x, side="right") - 1, 0, a.size - 2))
        t = (x - a[j]) / (a[j + 1] - a[j])
        per_axis.append([(j, 1.0 - t), (j + 1, t)])
    out = {}
    for combo in np.ndindex(*(2,) * len(axes)):
        w = 1.0
        mi = []
        for ax, c in enumerate(combo):
            j, wj = per_axis[ax][c]
            mi.append(j)
            w *= wj
        if w != 0.0:
            r = int(index[tuple(mi)])
            out[r] = out.get(r, 0.0) + w
    return list(out.items())


def _dense_points(axes, factor) -> np.ndarray:
    dense_axes = []
    for a in axes:
        pts = [a[0]]
        for lo, hi in zip(a[:-1], a[1:]):
            pts.extend(lo + (hi - lo) * np.arange(1, factor + 1) / factor)
        dense_axes.append(np.asarray(pts))
    mesh = np.meshgrid(*dense_axes, indexing="ij")
    return np.stack([m.ravel() for m in mesh], axis=1)


class _Basis:
    """Basis functions of one Lyapunov matrix and their gradients."""

    def __init__(self, funcs, grads, p):
        self.funcs, self.grads, self.p = list(funcs), list(grads), p

    def values(self, rho) -> np.ndarray:
        return np.array([float(f(rho)) for f in self.funcs])

    def rates(self, rho, rho_dot) -> np.ndarray:
        """``d f_k / dt = grad f_k(rho) . rho_dot``, shape (k,)."""
        rd = np.atleast_1d(np.asarray(rho_dot, dtype=float))
        out = []
        for gfun in self.grads:
            gr = np.atleast_1d(np.asarray(gfun(rho), dtype=float)).ravel()
            if gr.size != self.p:
                raise UsageError(f"a basis derivative returned {gr.size} entries, the grid "
                                 f"has {self.p} parameters (give the gradient)")
            out.append(float(gr @ rd))
        return np.array(out)


def _constant_basis(p) -> _Basis:
    return _Basis([lambda rho: 1.0], [lambda rho: np.zeros(p)], p)


def _rho_arg(row, p):
    return float(row[0]) if p == 1 else np.asarray(row, dtype=float)


@dataclass
class GridResult:
    """Result of :func:`hinfsyn_grid`.

    Attributes
    ----------
    gamma : float
        Certified bound on the induced L2 gain over the grid and the rate box.
    info : dict
        As :func:`ulmlpv.synthesis.hinfsyn_polytopic`, plus ``grid`` (dense frozen-point
        check), ``dense_lmi``, ``rate_vertices``, ``lyapunov`` (which matrices vary),
        ``controller_needs_rate``.
    grid : ndarray, shape (N, p)
    rate_bounds : ndarray, shape (p, 2)
    """

    gamma: float
    info: dict
    grid: np.ndarray
    rate_bounds: np.ndarray
    _state: dict = field(default_factory=dict, repr=False)

    def controller(self, rho, rho_dot=None) -> Controller:
        """Controller matrices at ``(rho, rho_dot)`` (original I/O, D22 restored).

        ``rho_dot`` defaults to the frozen rate (0 clipped to the rate box); rho outside
        the grid is clipped for the controller variables (the plant is evaluated at rho).
        """
        if not self._state:
            raise UsageError("this result has no controller (gamma_only=True)")
        return _controller_at(self._state, rho, rho_dot)[0]

    def controller_at(self, rho, rho_dot=None):
        """:meth:`controller` as a ``control.StateSpace``."""
        return self.controller(rho, rho_dot).to_statespace()


def _controller_at(st, rho, rho_dot=None, scaled=False):
    """(controller, scaled controller, scaled plant, X, Y, M, N) at (rho, rho_dot)."""
    p = st["p"]
    rho = np.atleast_1d(np.asarray(rho, dtype=float))
    if rho.shape != (p,):
        raise UsageError(f"rho has {rho.size} entries, the grid has {p} parameters")
    rb = st["rate_bounds"]
    if rho_dot is None:
        rho_dot = np.clip(0.0, rb[:, 0], rb[:, 1])
    rho_dot = np.atleast_1d(np.asarray(rho_dot, dtype=float))
    if rho_dot.shape != (p,):
        raise UsageError(f"rho_dot has {rho_dot.size} entries, the grid has {p} parameters")
    Ps = _similarity(st["scaling"].apply(st["plant0_at"](rho)), st["T"])
    ra = _rho_arg(rho, p)
    Xk, Yk = st["Xk"], st["Yk"]
    X = combine(st["bx"].values(ra), Xk)
    Y = combine(st["by"].values(ra), Yk)
    Xd = combine(st["bx"].rates(ra, rho_dot), Xk)
    Yd = combine(st["by"].rates(ra, rho_dot), Yk)
    gw = _grid_weights(rho, st["axes"], st["index"])
    if st["n_theta"] > 1:
        free = rb[:, 1] > rb[:, 0]
        rw = multilinear_weights(rho_dot[free], rb[free]) if np.any(free) else np.ones(1)
    else:
        rw = np.ones(1)
    th = st["theta"]  # (N, n_theta, 4) arrays
    Ah, Bh, Ch, Dh = (sum(wg * wr * th[g][j][q] for g, wg in gw for j, wr in enumerate(rw))
                      for q in range(4))
    n = X.shape[0]
    if st["mode"] == "N":
        N = st["N0"]
        M = np.linalg.solve(N, (np.eye(n) - X @ Y).T).T  # M = (I - XY) N0^-T
        corr = Yd @ X
    else:
        M = st["M0"]
        N = np.linalg.solve(M, np.eye(n) - X @ Y).T      # N' = M0^-1 (I - XY)
        corr = -(Y @ Xd)
    Ks = reconstruct(Ps, X, Y, Ah - corr, Bh, Ch, Dh, M, N)
    K = d22_transform(st["scaling"].unscale_controller(Ks), st["D22_at"](rho))
    return K, Ks, Ps, X, Y, M, N


def _p_closed(X, Y, M, N):
    """Closed-loop Lyapunov matrix ``P_cl = Pi_2 Pi_1^-1`` (state [x; xk])."""
    n = X.shape[0]
    Pi1 = np.block([[X, np.eye(n)], [M.T, np.zeros((n, n))]])
    Pi2 = np.block([[np.eye(n), Y], [np.zeros((n, n)), N.T]])
    P = np.linalg.solve(Pi1.T, Pi2.T).T
    return 0.5 * (P + P.T)


def _dissipation_margin(st, rho, rho_dot, gamma_s) -> float:
    """Worst relative eigenvalue of ``-[[A'P + PA + Pdot, PB, C'], [B'P, -gI, D'],
    [C, D, -gI]]`` for the scaled closed loop at (rho, rho_dot); >= 0 passes."""
    _, Ks, Ps, X, Y, M, N = _controller_at(st, rho, rho_dot)
    A, B, C, D = closed_loop(Ps, Ks)
    P = _p_closed(X, Y, M, N)
    rd = np.atleast_1d(np.asarray(rho_dot, dtype=float))
    if np.any(rd != 0):
        h = st["fd_step"] * max(1.0, float(np.max(np.abs(rho))))
        h /= max(1e-300, float(np.max(np.abs(rd))))
        Pp = _p_closed(*_controller_at(st, rho + h * rd, rho_dot)[3:])
        Pm = _p_closed(*_controller_at(st, rho - h * rd, rho_dot)[3:])
        Pdot = (Pp - Pm) / (2 * h)
    else:
        Pdot = np.zeros_like(P)
    nw, nz = B.shape[1], C.shape[0]
    F = bblock([[A.T @ P + P @ A + Pdot, P @ B, C.T],
                [B.T @ P, -gamma_s * np.eye(nw), D.T],
                [C, D, -gamma_s * np.eye(nz)]])
    ev = np.linalg.eigvalsh(-0.5 * (F + F.T))
    return float(ev[0] / max(1.0, float(np.max(np.abs(ev)))))


#: Clarabel settings tried in turn when a solve stops with NumericalError or
#: InsufficientProgress: stronger static regularisation of the KKT system (as the polytopic
#: pipeline does), then also without chordal decomposition (on Wu96 the decomposed
#: problem stopped at the first iteration with a zero step).
_RETRIES = ({"static_regularization_constant": 1e-7},
            {"static_regularization_constant": 1e-7, "chordal_decomposition_enable": False})


def _solve_timed(prob, opts, timings, key):
    r = solve(prob, backend=opts.backend, tolerances=opts.tolerances)
    for retry in _RETRIES if opts.backend == "clarabel" else ():
        if r.x is not None or r.status not in ("NumericalError", "InsufficientProgress"):
            break
        tol = {**retry, **opts.tolerances}
        r2 = solve(prob, backend=opts.backend, tolerances=tol)
        r2.solve_time += r.solve_time
        r2.setup_time += r.setup_time
        r2.extra["retried_after"] = r.status
        r = r2
    timings[key + "_solver"] = timings.get(key + "_solver", 0.0) + r.solve_time
    timings[key + "_setup"] = timings.get(key + "_setup", 0.0) + r.setup_time
    return r


def _certificate_ok(prob, x, tol) -> tuple[bool, dict]:
    """The certificate's LMIs (H-inf, coupling, pole region) at x from their functions."""
    eigs = prob.lmi_eigs(x)
    cert = {k: e for k, e in eigs.items()
            if k.startswith(("hinf", "coupling[", "decay[", "disk[", "sector["))}
    worst_name = min(cert, key=lambda k: cert[k]["rel_margin"])
    worst = cert[worst_name]["rel_margin"]
    return worst >= -tol, {"worst_rel_margin": worst, "worst_lmi": worst_name}


def hinfsyn_grid(plant_at: Callable, grid, basis, basis_derivatives, rate_bounds,
                 nmeas: int, ncon: int, **options) -> GridResult:
    """Grid-based LPV H-inf synthesis with parameter-dependent Lyapunov matrices.

    Parameters
    ----------
    plant_at : callable
        ``plant_at(rho) -> control.StateSpace`` (inputs ``[w; u]``, outputs ``[z; y]``),
        the frozen generalised plant; ``rho`` is a float for one parameter, else an array
        of shape ``(p,)``. B2, C2, D12, D21, D22 may depend on rho.
    grid : array_like, shape (N, p) or (N,)
        Design points, one row each, forming a full tensor product of axis values.
    basis : list of callable
        ``f_k(rho) -> float``: ``X(rho) = sum_k f_k(rho) X_k``, ``Y(rho)`` likewise.
    basis_derivatives : list of callable
        ``df_k(rho) -> array (p,)``: the gradient of ``f_k`` (a float when p = 1).
    rate_bounds : array_like, shape (p, 2)
        ``rho_dot_i in [lo_i, hi_i]`` (finite, ``lo <= hi``; ``lo == hi == 0`` is the
        frozen-parameter design). For unbounded rates use ``constant="XY"``.
    nmeas, ncon : int
    **options
        :class:`~ulmlpv.synthesis.SynthesisOptions` (``gamma_backoff``,
        ``larger_backoff``, ``lyap_bound``, ``alpha_min``, ``r_max``, ``zeta_min``,
        ``eps``, ``scale``, ``ctrl_weight``, ``margin_fraction``, ``margin_bound``,
        ``tolerances``, ``backend``, ``verify_rtol``, ``lmi_tol``, ``raise_on_failure``,
        ``max_gamma_ratio``) and :class:`GridOptions` (``constant``, ``dense_factor``,
        ``dense_lmi_gate``, ``fd_step``).

    Returns
    -------
    GridResult

    Raises
    ------
    UsageError
        Bad grid, basis, rate bounds or options.
    InfeasibleError
        The LMIs have no solution.
    VerificationError
        No step of the controller chain passed the a-posteriori checks.
    """
    t_start = time.perf_counter()
    gopts, rest = GridOptions.split(dict(options))
    opts = SynthesisOptions.from_kwargs(rest)
    axes, index = tensor_axes(grid)
    G = np.asarray(grid, dtype=float).reshape(index.size, -1)
    p = G.shape[1]
    rb = np.asarray(rate_bounds, dtype=float)
    if rb.shape == (2,) and p == 1:
        rb = rb[None, :]
    if rb.shape != (p, 2) or not np.all(np.isfinite(rb)) or np.any(rb[:, 1] < rb[:, 0]):
        raise UsageError(f"rate_bounds must be {p} finite (lo, hi) pairs with lo <= hi",
                         hint="for unbounded rates hold the Lyapunov pair constant "
                              "(constant='XY')")
    if len(basis) == 0 or len(basis) != len(basis_derivatives):
        raise UsageError("basis and basis_derivatives must be non-empty lists of the same "
                         "length")
    b_full = _Basis(basis, basis_derivatives, p)
    bx = _constant_basis(p) if gopts.constant in ("X", "XY") else b_full
    by = _constant_basis(p) if gopts.constant in ("Y", "XY") else b_full
    R = rate_vertices(rb)
    rows = [_rho_arg(r, p) for r in G]
    try:
        fx = np.array([bx.values(r) for r in rows])
        fy = np.array([by.values(r) for r in rows])
        dfx = np.array([[bx.rates(r, v) for v in R] for r in rows])
        dfy = np.array([[by.rates(r, v) for v in R] for r in rows])
    except UsageError:
        raise
    except Exception as exc:  # a user callable failed
        raise UsageError(f"a basis function or derivative failed at a grid point: {exc}") from exc
    if not (np.all(np.isfinite(fx)) and np.all(np.isfinite(dfx))):
        raise UsageError("a basis function or derivative is not finite on the grid")
    lyap = GridLyapunov(fx, dfx, fy, dfy)

    def plant_raw(rho):
        P = plant_at(_rho_arg(rho, p))
        P = P if isinstance(P, Plant) else partition(P, nmeas, ncon)
        if P.dims[2] != ncon or P.dims[4] != nmeas:
            raise UsageError(f"plant_at returned {P.dims[2]} inputs u / {P.dims[4]} "
                             f"measurements, expected {ncon} / {nmeas}")
        return P

    plants = [plant_raw(r) for r in G]
    dims = plants[0].dims
    for i, P in enumerate(plants):
        if P.dims != dims:
            raise UsageError(f"grid point {i} has dimensions {P.dims}, point 0 has {dims}")
    P0 = [P.replace(D22=np.zeros_like(P.D22)) for P in plants]
    timings: dict = {}
    t0 = time.perf_counter()
    sc = compute_scaling(P0) if opts.scale else identity_scaling(P0[0])
    Ps = [sc.apply(P) for P in P0]
    timings["scaling"] = time.perf_counter() - t0
    both = gopts.constant is None
    n_theta = lyap.n_rates if both else 1
    info: dict = {"n_points": len(plants), "n_rate_vertices": int(R.shape[0]),
                  "rate_vertices": R.tolist(),
                  "dims": dict(zip(("n", "nw", "nu", "nz", "ny"), dims)),
                  "lyapunov": {"X": "constant" if gopts.constant in ("X", "XY") else "basis",
                               "Y": "constant" if gopts.constant in ("Y", "XY") else "basis",
                               "basis_size": len(basis)},
                  "scaling": {"state": sc.T.tolist(), "u": sc.Su.tolist(), "y": sc.Sy.tolist()},
                  "solves": []}
    region = opts.region
    rate0 = np.clip(0.0, rb[:, 0], rb[:, 1])
    free = rb[:, 1] > rb[:, 0]
    frozen_w = (multilinear_weights(rate0[free], rb[free]) if (n_theta > 1 and np.any(free))
                else np.ones(n_theta))

    # -- gamma ----------------------------------------------------------------------------
    r1, prob1 = None, None
    for bound in (None, 1e4, 1e6):
        t0 = time.perf_counter()
        if region.active:
            prob1 = full_grid_problem(Ps, lyap, n_theta, frozen_w, eps=opts.eps, region=region,
                                      lyap_bound=bound)
        else:
            prob1 = projected_grid_problem(Ps, lyap, eps=opts.eps, lyap_bound=bound)
        timings["build"] = timings.get("build", 0.0) + time.perf_counter() - t0
        r1 = _solve_timed(prob1, opts, timings, "gamma")
        info["solves"].append({"stage": "gamma", "lyap_bound": bound, "status": r1.status,
                               "iterations": r1.iterations})
        if r1.x is not None:
            break
    if r1.x is None:
        raise InfeasibleError(f"the grid H-infinity LMIs have no solution (solver status "
                              f"{r1.status})", hint="check stabilisability/detectability at "
                              "every grid point; widen the basis or narrow the rate bounds",
                              details={"status": r1.status, "info": info})
    g_opt = float(prob1.values(r1.x)["g"])
    info["gamma_first"] = sc.unscale_gamma(g_opt)
    if opts.scale and g_opt > 0:
        cz = float(2.0 ** np.round(np.log2(info["gamma_first"])))
        sc = Scaling(sc.T, sc.Su, sc.Sy, cz)
        Ps = [sc.apply(P) for P in P0]
        g_opt = info["gamma_first"] / cz
        info["scaling"]["z"] = cz
    # -- refine in Lyapunov-balanced coordinates -------------------------------------------
    # The pair of the last gamma solve, at the grid point nearest the centre, is balanced
    # (T^-1 X T^-T = T' Y T = Sigma) and gamma re-solved in those coordinates. The
    # polytopic pipeline balances a bounded pair solved at 1.02 gamma instead; on Wu96
    # that bounded solve fails (NumericalError) while the gamma pair's balancing took
    # gamma_opt from 0.957 to 0.9077 and 0.9066 in two passes.
    centre = int(index[tuple(s // 2 for s in index.shape)])
    Tcoord = np.eye(dims[0])
    p_last, x_last = prob1, r1.x
    for _ in range(opts.refine if dims[0] > 0 else 0):
        v = p_last.values(x_last)
        T, sig = _xy_balance(combine(lyap.fx[centre], [v[k] for k in lyap.x_names()]),
                             combine(lyap.fy[centre], [v[k] for k in lyap.y_names()]))
        if T is None:
            break
        Pb = [_similarity(P, T) for P in Ps]
        t0 = time.perf_counter()
        p2 = (full_grid_problem(Pb, lyap, n_theta, frozen_w, eps=opts.eps, region=region)
              if region.active else projected_grid_problem(Pb, lyap, eps=opts.eps))
        timings["build"] += time.perf_counter() - t0
        r2 = _solve_timed(p2, opts, timings, "refine")
        info["solves"].append({"stage": "refine_gamma", "status": r2.status,
                               "iterations": r2.iterations})
        Ps, Tcoord = Pb, Tcoord @ T
        info["balanced_sigma"] = [float(x) for x in sig]
        if r2.x is None:
            break
        g2 = float(p2.values(r2.x)["g"])
        ok2, _ = _certificate_ok(p2, r2.x, opts.lmi_tol)
        if not (ok2 and g2 < g_opt * (1 - 1e-6)):
            break
        g_opt, p_last, x_last = g2, p2, r2.x
    info["gamma_opt"] = sc.unscale_gamma(g_opt)
    info["coordinates_cond"] = float(np.linalg.cond(Tcoord))
    if gopts.gamma_only:
        timings["total"] = time.perf_counter() - t_start
        info.update(timings=timings, step="gamma_only", verified=False,
                    gamma=info["gamma_opt"])
        return GridResult(gamma=float(info["gamma_opt"]), info=info, grid=G, rate_bounds=rb)

    # -- controller chain -----------------------------------------------------------------
    dense = _dense_points(axes, int(gopts.dense_factor))
    steps = [("backoff", dict(gamma_fixed=g_opt * opts.gamma_backoff, objective="conditioning")),
             ("larger_backoff", dict(gamma_fixed=g_opt * opts.larger_backoff,
                                     objective="conditioning")),
             ("bounded_lyapunov", dict(objective="gamma", lyap_bound=opts.lyap_bound,
                                       ctrl_bound=opts.lyap_bound ** 1.5)),
             ("optimal", dict(objective="gamma"))]
    attempts, result = [], None
    for name, kw in steps:
        att = {"step": name}
        attempts.append(att)
        tries = [{}]
        if kw["objective"] == "conditioning" and opts.margin_fraction > 0:
            c_req, att["margin"] = _coupling_target(Ps, lyap, kw["gamma_fixed"], opts,
                                                    timings, info)
            if c_req is not None:
                tries = [{"coupling_min": c_req}, {}]
        r = prob = None
        for extra in tries:
            t0 = time.perf_counter()
            prob = full_grid_problem(Ps, lyap, n_theta, frozen_w, eps=opts.eps, region=region,
                                     ctrl_weight=opts.ctrl_weight, **kw, **extra)
            timings["build"] = timings.get("build", 0.0) + time.perf_counter() - t0
            r = _solve_timed(prob, opts, timings, "controller")
            att.update(status=r.status, iterations=r.iterations,
                       coupling_target_used=bool(extra))
            info["solves"].append({"stage": f"controller:{name}", "status": r.status,
                                   "iterations": r.iterations,
                                   "coupling_min": extra.get("coupling_min")})
            if r.x is not None:
                break
        if r.x is None:
            att["failed"] = f"solver status {r.status}"
            continue
        t0 = time.perf_counter()
        vals = prob.values(r.x)
        g_s = float(kw.get("gamma_fixed", vals.get("g")))
        gamma = sc.unscale_gamma(g_s)
        lmi_ok, att["lmi"] = _certificate_ok(prob, r.x, opts.lmi_tol)
        Xk = [vals[k] for k in lyap.x_names()]
        Yk = [vals[k] for k in lyap.y_names()]
        Xc, Yc = combine(lyap.fx[centre], Xk), combine(lyap.fy[centre], Yk)
        try:
            M0, N0, att["conditioning"] = split_mn(Xc, Yc)
        except NumericalError as exc:
            att["failed"] = f"reconstruction: {exc}"
            continue
        st = {"p": p, "rate_bounds": rb, "axes": axes, "index": index, "scaling": sc,
              "bx": bx, "by": by, "Xk": Xk, "Yk": Yk, "n_theta": n_theta,
              "theta": [[[vals[t] for t in theta_names(g, j)] for j in range(n_theta)]
                        for g in range(len(plants))],
              "mode": "M" if gopts.constant in ("X", "XY") else "N", "M0": M0, "N0": N0,
              "plant0_at": lambda rho: sc_free(plant_raw(rho)),
              "D22_at": lambda rho: plant_raw(rho).D22, "fd_step": gopts.fd_step,
              "corr_varies": gopts.constant is None, "T": Tcoord}
        try:
            ok, checks = _verify(st, G, R, dense, plant_raw, gamma, g_s, opts, gopts, region)
        except (NumericalError, np.linalg.LinAlgError) as exc:
            att["failed"] = f"reconstruction: {exc}"
            timings["verify"] = timings.get("verify", 0.0) + time.perf_counter() - t0
            continue
        att.update(checks)
        ok = ok and lmi_ok
        timings["verify"] = timings.get("verify", 0.0) + time.perf_counter() - t0
        g_ref = info["gamma_opt"]
        att["gamma_ratio"] = gamma / g_ref if g_ref > 0 else np.inf
        if ok and not att["gamma_ratio"] <= opts.max_gamma_ratio:
            ok = False
            att["rejected"] = (f"certified gamma {gamma:.6g} is {att['gamma_ratio']:.3g} x "
                               f"gamma_opt {g_ref:.6g} (> max_gamma_ratio "
                               f"{opts.max_gamma_ratio:g})")
        att["verified"] = bool(ok)
        att["gamma"] = gamma
        result = {"gamma": gamma, "state": st, "step": name, "verified": bool(ok),
                  "attempt": att}
        if ok:
            break
        att["failed"] = att.get("rejected") or _diagnose(att, lmi_ok)

    timings["total"] = time.perf_counter() - t_start
    solver_total = sum(v for k, v in timings.items() if k.endswith("_solver"))
    timings["solver_total"] = solver_total
    timings["overhead_ratio"] = timings["total"] / solver_total if solver_total > 0 else np.nan
    info.update(timings=timings, attempts=attempts)
    if result is None or not result["verified"]:
        diag = "; ".join(f"{a['step']}: {a.get('failed', 'not verified')}" for a in attempts)
        if result is None or opts.raise_on_failure:
            raise VerificationError(f"no step of the grid controller chain passed "
                                    f"verification ({diag})", details={"info": info})
    ratio = result["attempt"].get("gamma_ratio", np.nan)
    info["gamma_ratio"] = ratio
    if result["verified"] and ratio > opts.larger_backoff * 1.01:
        info["gamma_excess"] = (f"step {result['step']!r} certifies gamma "
                                f"{result['gamma']:.6g} = {ratio:.3g} x gamma_opt "
                                f"{info['gamma_opt']:.6g}")
        warnings.warn(info["gamma_excess"], GammaExcessWarning, stacklevel=2)
    att = result["attempt"]
    info.update(step=result["step"], verified=result["verified"], gamma=result["gamma"],
                verification=att, grid=att.get("grid"), dense_lmi=att.get("dense_lmi"),
                controller_needs_rate=bool(n_theta > 1 or gopts.constant is None))
    return GridResult(gamma=float(result["gamma"]), info=info, grid=G, rate_bounds=rb,
                      _state=result["state"])


def sc_free(P: Plant) -> Plant:
    """The plant with D22 removed (the synthesis works on D22 = 0, see reconstruct)."""
    return P.replace(D22=np.zeros_like(P.D22))


def _verify(st, G, R, dense, plant_raw, gamma, g_s, opts, gopts, region):
    """The a-posteriori checks of the module doc; returns (ok, report)."""
    rb = st["rate_bounds"]
    rate0 = np.clip(0.0, rb[:, 0], rb[:, 1])
    # closed-loop dissipation inequality at the design points and rate vertices
    diss = [(g, v, _dissipation_margin(st, G[g], R[v], g_s))
            for g in range(G.shape[0]) for v in range(R.shape[0])]
    gw, vw, worst = min(diss, key=lambda t: t[2])
    design = {"worst_rel_margin": worst, "rho": G[gw].tolist(), "rho_dot": R[vw].tolist(),
              "ok": bool(worst >= -opts.lmi_tol)}
    # frozen closed loops on the dense grid
    worst_f = {"norm_ratio": 0.0}
    ok_f, diagnosis = True, ""
    dense_margin = []
    for rho in dense:
        K = _controller_at(st, rho, rate0)[0]
        c = check_closed_loop(plant_raw(rho), K, gamma, rtol=opts.verify_rtol, region=region)
        ratio = c["norm"] / gamma if np.isfinite(c["norm"]) else np.inf
        if ratio > worst_f["norm_ratio"]:
            worst_f = {"norm_ratio": ratio, "rho": rho.tolist(), "norm": c["norm"],
                       "max_real_pole": c["max_real_pole"]}
        if not c["ok"] and ok_f:
            ok_f = False
            what = (f"unstable (max Re pole {c['max_real_pole']:.3g})" if not c["stable"]
                    else f"norm {c['norm']:.6g} > gamma {gamma:.6g}" if not c["norm_ok"]
                    else f"pole region violated {c.get('region')}")
            diagnosis = f"dense grid point rho={rho.tolist()}: frozen closed loop {what}"
        for v in range(R.shape[0]):
            dense_margin.append((rho, R[v], _dissipation_margin(st, rho, R[v], g_s)))
    rho_w, rd_w, m_w = min(dense_margin, key=lambda t: t[2])
    dense_lmi = {"worst_rel_margin": m_w, "rho": np.asarray(rho_w).tolist(),
                 "rho_dot": np.asarray(rd_w).tolist(), "ok": bool(m_w >= -opts.lmi_tol),
                 "points": int(dense.shape[0]), "gate": bool(gopts.dense_lmi_gate)}
    grid_rep = {"ok": ok_f, "points": int(dense.shape[0]), "worst": worst_f,
                "diagnosis": diagnosis, "source": "plant_at", "factor": int(gopts.dense_factor)}
    ok = design["ok"] and ok_f and (dense_lmi["ok"] or not gopts.dense_lmi_gate)
    return ok, {"dissipation": design, "grid": grid_rep, "dense_lmi": dense_lmi}


#: Coupling level ``c`` (``eig(X Y) >= c**2``) imposed when the margin solve fails.
_FALLBACK_COUPLING = 1.05


def _coupling_target(Ps, lyap, g, opts, timings, info):
    """Scale-free coupling level ``c`` (``eig(X Y) >= c**2`` at every grid point) for the
    conditioning solve at gamma ``g``: as ``ulmlpv.synthesis.core`` does for a polytope,
    a fraction ``margin_fraction`` of the largest level allowed with ``X, Y <=
    margin_bound * t_ref``."""
    rep: dict = {}
    pt = projected_grid_problem(Ps, lyap, eps=opts.eps, gamma_fixed=g)
    rt = _solve_timed(pt, opts, timings, "margin")
    rep["ref_status"] = rt.status
    info["solves"].append({"stage": "margin_ref", "status": rt.status,
                           "iterations": rt.iterations})
    if rt.x is None:
        return None, rep
    v = pt.values(rt.x)
    t_ref = float(v["t"])
    pm = projected_grid_problem(Ps, lyap, eps=opts.eps, gamma_fixed=g, objective="margin",
                                lyap_bound=opts.margin_bound * t_ref)
    rm = _solve_timed(pm, opts, timings, "margin")
    info["solves"].append({"stage": "margin", "status": rm.status, "iterations": rm.iterations})
    rep.update(status=rm.status, t_ref=t_ref)
    if rm.x is None:
        # a fixed, modest level instead (on Wu96 the margin solve at 2 % back-off stopped
        # with NumericalError, and the plain coupling then left the pair on the boundary:
        # controller poles at 3e5 rad/s, a frozen loop unstable)
        rep["c_req"] = _FALLBACK_COUPLING
        return _FALLBACK_COUPLING, rep
    c_max = float(pm.values(rm.x)["c"])
    rep["c_max"] = c_max
    if not c_max > 1.0:
        return None, rep
    c_req = 1.0 + opts.margin_fraction * (c_max - 1.0)
    rep["c_req"] = c_req
    return c_req, rep


def _diagnose(att, lmi_ok) -> str:
    if not lmi_ok:
        lm = att["lmi"]
        return f"LMI {lm['worst_lmi']} min eigenvalue {lm['worst_rel_margin']:.3g} (relative)"
    d = att.get("dissipation", {})
    if d and not d["ok"]:
        return (f"closed-loop dissipation inequality fails at rho={d['rho']}, "
                f"rho_dot={d['rho_dot']} (relative margin {d['worst_rel_margin']:.3g})")
    g = att.get("grid")
    if g is not None and not g["ok"]:
        return g["diagnosis"]
    dl = att.get("dense_lmi")
    if dl is not None and dl["gate"] and not dl["ok"]:
        return (f"dense-grid dissipation inequality fails at rho={dl['rho']} (relative "
                f"margin {dl['worst_rel_margin']:.3g})")
    return "unknown"
