"""Grid-based LPV H-infinity synthesis with parameter-dependent Lyapunov matrices.

:func:`hinfsyn_grid` is the counterpart of LPVTools' ``lpvsyn`` on a gridded plant (Wu,
Yang, Packard and Becker 1996; Apkarian and Adams 1998): the LMIs of
:mod:`ulmlpv.synthesis.grid_lmi` at every grid point and every vertex of the rate box,
with ``X(rho) = sum_k f_k(rho) X_k`` and ``Y(rho)`` likewise, and the same stages, options
and ``info`` keys as :func:`ulmlpv.synthesis.hinfsyn_polytopic`: plant scaling, minimum
gamma on the projected LMIs, a conditioning solve at ``gamma_backoff * gamma_opt`` with
the scale-free coupling target, the fallback chain (all from
:mod:`ulmlpv.synthesis.chain`), and an a-posteriori check that is a hard gate
(``info["verified"]``). The refinement differs: it balances the pair of the last gamma
solve (see :func:`_refine`).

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
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ulmlpv.errors import NumericalError, UsageError
from ulmlpv.synthesis.chain import (
    REFINE_MIN_DECREASE,
    STATIC_REGULARISATION,
    Retries,
    add_time,
    certificate_ok,
    conclude_chain,
    coupling_target,
    fallback_steps,
    lyapunov_balance,
    no_solution,
    run_chain,
    scale_plants,
    scale_z,
    similarity,
    solve_gamma,
    solve_recorded,
    solve_step,
    without_d22,
)
from ulmlpv.synthesis.core import SynthesisOptions
from ulmlpv.synthesis.dgkf import frozen_lower_bound
from ulmlpv.synthesis.formulation import PoleRegion
from ulmlpv.synthesis.grid_lmi import (
    GridLyapunov,
    combine,
    full_grid_problem,
    projected_grid_problem,
    rate_vertices,
    theta_names,
)
from ulmlpv.synthesis.lmi import LMIProblem, bblock
from ulmlpv.synthesis.plant import ControllerMatrices, Plant, partition, weighted_sum
from ulmlpv.synthesis.polytope import multilinear_weights
from ulmlpv.synthesis.reconstruct import d22_transform, reconstruct, split_mn
from ulmlpv.synthesis.result import SynthesisSummary
from ulmlpv.synthesis.scaling import Scaling
from ulmlpv.synthesis.solve import SolveResult
from ulmlpv.synthesis.verify import check_frozen_loops, closed_loop_matrices

if TYPE_CHECKING:
    import control

__all__ = ["hinfsyn_grid", "GridResult", "GridOptions", "tensor_axes", "FALLBACK_COUPLING",
           "GRID_RETRIES"]

FloatArray = NDArray[np.float64]

#: Coupling level ``c`` (``eig(X Y) >= c**2``) imposed when the margin solve fails (on
#: Wu96 the margin solve at 2 % back-off stopped with NumericalError, and the plain coupling
#: then left the pair on the boundary: controller poles at 3e5 rad/s, a frozen loop
#: unstable).
FALLBACK_COUPLING = 1.05
#: Guard of the finite-difference step at a zero rate.
_TINY = 1e-300
#: Regularisation retries of every grid solve: stronger static regularisation, then also
#: without chordal decomposition (on Wu96 the decomposed problem stopped at the first
#: iteration with a zero step).
GRID_RETRIES: Retries = (STATIC_REGULARISATION,
                         {**STATIC_REGULARISATION, "chordal_decomposition_enable": False})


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
    def split(cls, kw: dict[str, Any]) -> tuple[GridOptions, dict[str, Any]]:
        """Take the grid options out of ``kw`` (in place) and check them.

        Parameters
        ----------
        kw : dict
            All keyword options of :func:`hinfsyn_grid`; the grid ones are removed.

        Returns
        -------
        (GridOptions, dict)
            The grid options and what is left for :class:`SynthesisOptions`.
        """
        mine = {k: kw.pop(k) for k in list(kw) if k in cls.__dataclass_fields__}
        o = cls(**mine)
        if o.constant not in (None, "X", "Y", "XY"):
            raise UsageError(f"constant must be None, 'X', 'Y' or 'XY', got {o.constant!r}")
        if int(o.dense_factor) < 2:
            raise UsageError("dense_factor must be >= 2 (the check grid must be denser)")
        return o, kw


def tensor_axes(grid: Any) -> tuple[list[FloatArray], NDArray[np.int_]]:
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
    out: dict[int, float] = {}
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


def _rho_arg(row: Any, p: int) -> float | FloatArray:
    """rho as the user's callables take it: a float for one parameter, else an array."""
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
        The design points, one row each.
    rate_bounds : ndarray, shape (p, 2)
        ``(lo, hi)`` of each parameter rate, 1/s in the parameter's units.

    Examples
    --------
    ``res.controller_at(rho, rho_dot)`` is the controller at a point (and rate) of the box,
    ``res.summary`` the typed figures. Two frozen points, a constant Lyapunov pair:

    >>> import numpy as np
    >>> import control as ct
    >>> from ulmlpv.synthesis import hinfsyn_grid
    >>> V = [ct.ss([[a]], [[1.0, 1.0]], [[1.0], [0.0], [1.0]], [[0.0, 0.0], [0.0, 1.0], [1.0, 0.0]])
    ...      for a in (-1.0, 1.0)]
    >>> res = hinfsyn_grid(lambda rho: V[int(rho > 0)], np.array([-1.0, 1.0]), [lambda r: 1.0], [lambda r: 0.0],
    ...                    [(0.0, 0.0)], nmeas=1, ncon=1)
    >>> res.summary.step, res.summary.verified, res.grid.shape
    ('backoff', True, (2, 1))
    """

    gamma: float
    info: dict[str, Any]
    grid: FloatArray
    rate_bounds: FloatArray
    _state: _ControllerState | None = field(default=None, repr=False)

    def controller(self, rho: Any, rho_dot: Any = None) -> ControllerMatrices:
        """Controller matrices at ``(rho, rho_dot)`` (original I/O, D22 restored).

        Parameters
        ----------
        rho : float or array_like, shape (p,)
            Parameter value; outside the grid it is clipped for the controller variables
            (the plant is evaluated at rho).
        rho_dot : float or array_like, shape (p,), optional
            Parameter rate; defaults to the frozen rate (0 clipped to the rate box).

        Raises
        ------
        UsageError
            The result has no controller (``gamma_only=True``), or rho / rho_dot have the
            wrong number of entries.
        """
        if self._state is None:
            raise UsageError("this result has no controller (gamma_only=True)")
        return _controller_at(self._state, rho, rho_dot)[0]

    @property
    def summary(self) -> SynthesisSummary:
        """The result's figures, typed (:class:`~ulmlpv.synthesis.result.SynthesisSummary`)."""
        return SynthesisSummary.from_info(self.gamma, self.info)

    def controller_at(self, rho: Any, rho_dot: Any = None) -> control.StateSpace:
        """:meth:`controller` as a ``control.StateSpace``.

        Parameters
        ----------
        rho : float or array_like, shape (p,)
            Parameter value (see :meth:`controller`).
        rho_dot : float or array_like, shape (p,), optional
            Parameter rate (default: the frozen rate).
        """
        return self.controller(rho, rho_dot).to_statespace()


@dataclass(frozen=True)
class _ControllerState:
    """What the controller at ``(rho, rho_dot)`` is computed from (module doc)."""

    p: int                              # scheduling parameters
    rate_bounds: FloatArray             # (p, 2)
    axes: list[FloatArray]              # tensor-grid axes
    index: NDArray[np.int_]             # grid row of each multi-index
    scaling: Scaling                    # plant scaling, z factor included
    T: FloatArray                       # balanced state coordinates of the LMIs
    bx: _Basis                          # basis of X(rho)
    by: _Basis                          # basis of Y(rho)
    Xk: list[FloatArray]                # basis matrices of X
    Yk: list[FloatArray]                # basis matrices of Y
    n_theta: int                        # controller-variable sets per grid point
    theta: list[list[list[FloatArray]]]  # [grid point][set] -> [Ah, Bh, Ch, Dh]
    mode: str                           # "N": N = N0 constant; "M": M = M0 constant
    M0: FloatArray
    N0: FloatArray
    plant_raw: Callable[[Any], Plant]   # rho -> plant (original coordinates, D22 kept)
    fd_step: float                      # relative step of the Pdot_cl difference

    def plant0_at(self, rho: Any) -> Plant:
        """The plant at rho with D22 removed (what the LMIs saw, before scaling)."""
        return without_d22(self.plant_raw(rho))

    def D22_at(self, rho: Any) -> FloatArray:
        """The plant's D22 at rho (restored on the controller)."""
        return self.plant_raw(rho).D22


def _controller_at(st: _ControllerState, rho: Any, rho_dot: Any = None
                   ) -> tuple[ControllerMatrices, ControllerMatrices, Plant, FloatArray, FloatArray, FloatArray,
                              FloatArray]:
    """(controller, scaled controller, scaled plant, X, Y, M, N) at (rho, rho_dot)."""
    p = st.p
    rho = np.atleast_1d(np.asarray(rho, dtype=float))
    if rho.shape != (p,):
        raise UsageError(f"rho has {rho.size} entries, the grid has {p} parameters")
    rb = st.rate_bounds
    if rho_dot is None:
        rho_dot = np.clip(0.0, rb[:, 0], rb[:, 1])
    rho_dot = np.atleast_1d(np.asarray(rho_dot, dtype=float))
    if rho_dot.shape != (p,):
        raise UsageError(f"rho_dot has {rho_dot.size} entries, the grid has {p} parameters")
    Ps = similarity(st.scaling.apply(st.plant0_at(rho)), st.T)
    ra = _rho_arg(rho, p)
    Xk, Yk = st.Xk, st.Yk
    X = combine(st.bx.values(ra), Xk)
    Y = combine(st.by.values(ra), Yk)
    Xd = combine(st.bx.rates(ra, rho_dot), Xk)
    Yd = combine(st.by.rates(ra, rho_dot), Yk)
    gw = _grid_weights(rho, st.axes, st.index)
    if st.n_theta > 1:
        free = rb[:, 1] > rb[:, 0]
        rw = multilinear_weights(rho_dot[free], rb[free]) if np.any(free) else np.ones(1)
    else:
        rw = np.ones(1)
    th = st.theta  # (N, n_theta, 4) arrays
    Ah, Bh, Ch, Dh = (weighted_sum((wg * wr, th[g][j][q]) for g, wg in gw for j, wr in enumerate(rw))
                      for q in range(4))
    n = X.shape[0]
    if st.mode == "N":
        N = st.N0
        M = np.linalg.solve(N, (np.eye(n) - X @ Y).T).T  # M = (I - XY) N0^-T
        corr = Yd @ X
    else:
        M = st.M0
        N = np.linalg.solve(M, np.eye(n) - X @ Y).T      # N' = M0^-1 (I - XY)
        corr = -(Y @ Xd)
    Ks = reconstruct(Ps, X, Y, Ah - corr, Bh, Ch, Dh, M, N)
    K = d22_transform(st.scaling.unscale_controller(Ks), st.D22_at(rho))
    return K, Ks, Ps, X, Y, M, N


def _p_closed(X: FloatArray, Y: FloatArray, M: FloatArray, N: FloatArray) -> FloatArray:
    """Closed-loop Lyapunov matrix ``P_cl = Pi_2 Pi_1^-1`` (state [x; xk])."""
    n = X.shape[0]
    Pi1 = np.block([[X, np.eye(n)], [M.T, np.zeros((n, n))]])
    Pi2 = np.block([[np.eye(n), Y], [np.zeros((n, n)), N.T]])
    P = np.linalg.solve(Pi1.T, Pi2.T).T
    return 0.5 * (P + P.T)


def _dissipation_margin(st: _ControllerState, rho: Any, rho_dot: Any, gamma_s: float) -> float:
    """Worst relative eigenvalue of ``-[[A'P + PA + Pdot, PB, C'], [B'P, -gI, D'],
    [C, D, -gI]]`` for the scaled closed loop at (rho, rho_dot); >= 0 passes."""
    _, Ks, Ps, X, Y, M, N = _controller_at(st, rho, rho_dot)
    A, B, C, D = closed_loop_matrices(Ps, Ks)
    P = _p_closed(X, Y, M, N)
    rd = np.atleast_1d(np.asarray(rho_dot, dtype=float))
    if np.any(rd != 0):
        h = st.fd_step * max(1.0, float(np.max(np.abs(rho))))
        h /= max(_TINY, float(np.max(np.abs(rd))))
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


def hinfsyn_grid(plant_at: Callable[[Any], Any], grid: Any, basis: list[Callable[[Any], float]],
                 basis_derivatives: list[Callable[[Any], Any]], rate_bounds: Any, nmeas: int,
                 ncon: int, options: SynthesisOptions | None = None, **kwargs: Any) -> GridResult:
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
        Measurements (last outputs) and control inputs (last inputs).
    options : SynthesisOptions, optional
        The options to start from (default: :class:`~ulmlpv.synthesis.SynthesisOptions`'s defaults).
    **kwargs
        Options over them by name: :class:`~ulmlpv.synthesis.SynthesisOptions` (``gamma_backoff``,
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
        No controller exists (a mode no controller can move, checked independently).
    UndecidedError
        The solver found no solution, and nothing proves there is none.
    VerificationError
        No step of the controller chain passed the a-posteriori checks.

    Examples
    --------
    The plant of :func:`~ulmlpv.synthesis.hinfsyn_polytopic`'s example on a grid of five points,
    ``X(rho) = X0 + rho X1`` and ``|rho_dot| <= 0.5``:

    >>> import numpy as np
    >>> import control as ct
    >>> from ulmlpv.synthesis import hinfsyn_grid
    >>> def plant_at(rho):
    ...     return ct.ss([[float(rho)]], [[1.0, 1.0]], [[1.0], [0.0], [1.0]], [[0.0, 0.0], [0.0, 1.0], [1.0, 0.0]])
    >>> res = hinfsyn_grid(plant_at, np.linspace(-1.0, 1.0, 5), [lambda r: 1.0, lambda r: float(r)],
    ...                    [lambda r: 0.0, lambda r: 1.0], [(-0.5, 0.5)], nmeas=1, ncon=1)
    >>> round(res.gamma, 4), res.info["verified"], res.grid.shape
    (1.003, True, (5, 1))
    >>> res.controller_at(0.3).nstates          # control.StateSpace at rho = 0.3, frozen rate
    1
    """
    t_start = time.perf_counter()
    gopts, rest = GridOptions.split(dict(kwargs))
    opts = SynthesisOptions.from_kwargs(rest, base=options)
    gp = _grid_problem(plant_at, grid, basis, basis_derivatives, rate_bounds, nmeas, ncon, gopts)
    timings: dict[str, float] = {}
    P0, sc, Ps = scale_plants(gp.plants, opts, timings)
    R, rb = gp.rate_vertices, gp.rate_bounds
    info: dict[str, Any] = {
        "n_points": len(gp.plants), "n_rate_vertices": int(R.shape[0]),
        "rate_vertices": R.tolist(),
        "dims": dict(zip(("n", "nw", "nu", "nz", "ny"), gp.plants[0].dims)),
        "lyapunov": {"X": "constant" if gopts.constant in ("X", "XY") else "basis",
                     "Y": "constant" if gopts.constant in ("Y", "XY") else "basis",
                     "basis_size": len(basis)},
        "scaling": {"state": sc.T.tolist(), "u": sc.Su.tolist(), "y": sc.Sy.tolist()},
        "solves": []}
    run = _GridRun(gp, gopts, opts, timings, info)

    prob1, x1 = _gamma_stage(run, Ps)
    sc, Ps, g_opt = scale_z(sc, P0, Ps, float(prob1.values(x1)["g"]), opts, info)
    Ps, Tcoord, g_opt = _refine(run, Ps, g_opt, prob1, x1)
    info["gamma_opt"] = sc.unscale_gamma(g_opt)
    info["coordinates_cond"] = float(np.linalg.cond(Tcoord))
    if gopts.gamma_only:
        timings["total"] = time.perf_counter() - t_start
        info.update(timings=timings, step="gamma_only", verified=False,
                    gamma=info["gamma_opt"])
        return GridResult(gamma=float(info["gamma_opt"]), info=info, grid=gp.points,
                          rate_bounds=rb)

    result, attempts = _controller_stage(run, Ps, sc, Tcoord, g_opt)
    result = conclude_chain(result, attempts, info, timings, t_start, opts,
                            "grid controller chain", stacklevel=2,
                            lower_bound=lambda g: frozen_lower_bound(gp.plants, opts.gamma_atol, g))
    att = result["attempt"]
    info.update(grid=att.get("grid"), dense_lmi=att.get("dense_lmi"),
                controller_needs_rate=bool(run.n_theta > 1 or gopts.constant is None))
    return GridResult(gamma=float(result["gamma"]), info=info, grid=gp.points, rate_bounds=rb,
                      _state=result["state"])


@dataclass
class _GridInputs:
    """The checked inputs of :func:`hinfsyn_grid`."""

    points: FloatArray               # (N, p) design points
    axes: list[FloatArray]           # sorted axis values of the tensor grid
    index: NDArray[np.int_]          # grid row of each multi-index
    rate_bounds: FloatArray          # (p, 2)
    rate_vertices: FloatArray        # (V, p)
    bx: _Basis                       # basis of X
    by: _Basis                       # basis of Y
    lyap: GridLyapunov               # both bases evaluated on the grid and rate vertices
    plant_raw: Callable[[Any], Plant]  # rho -> checked partitioned plant (D22 kept)
    plants: list[Plant]              # plant_raw at every design point

    @property
    def p(self) -> int:
        """Number of scheduling parameters."""
        return self.points.shape[1]

    @property
    def centre(self) -> int:
        """Row of the grid point nearest the centre of the tensor grid."""
        return int(self.index[tuple(s // 2 for s in self.index.shape)])


@dataclass
class _GridRun:
    """What every stage of one grid synthesis reads and writes."""

    gp: _GridInputs
    gopts: GridOptions
    opts: SynthesisOptions
    timings: dict[str, float]
    info: dict[str, Any]

    @property
    def region(self) -> PoleRegion:
        """The closed-loop pole region of the options."""
        return self.opts.region

    @property
    def n_theta(self) -> int:
        """Controller-variable sets per grid point (one per rate vertex when X and Y vary)."""
        return self.gp.lyap.n_rates if self.gopts.constant is None else 1

    @property
    def frozen_weights(self) -> FloatArray:
        """Weights of the controller-variable sets at the frozen rate (0 clipped to the box)."""
        rb = self.gp.rate_bounds
        rate0 = np.clip(0.0, rb[:, 0], rb[:, 1])
        free = rb[:, 1] > rb[:, 0]
        if self.n_theta > 1 and np.any(free):
            return multilinear_weights(rate0[free], rb[free])
        return np.ones(self.n_theta)

    def problem(self, Ps: list[Plant], **kw: Any) -> LMIProblem:
        """The LMIs gamma is minimised on: full with a pole region, else projected."""
        if self.region.active:
            return full_grid_problem(Ps, self.gp.lyap, self.n_theta, self.frozen_weights,
                                     eps=self.opts.eps, region=self.region, **kw)
        return projected_grid_problem(Ps, self.gp.lyap, eps=self.opts.eps, **kw)

    @property
    def form(self) -> str:
        """``"full"`` with a pole region, else ``"projected"``."""
        return "full" if self.region.active else "projected"


def _grid_problem(plant_at: Callable[[Any], Any], grid: Any, basis: list[Callable[[Any], float]],
                  basis_derivatives: list[Callable[[Any], Any]], rate_bounds: Any, nmeas: int,
                  ncon: int, gopts: GridOptions) -> _GridInputs:
    """Check and evaluate the inputs of :func:`hinfsyn_grid` (UsageError on bad ones)."""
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

    def plant_raw(rho: Any) -> Plant:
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
    return _GridInputs(G, axes, index, rb, R, bx, by, GridLyapunov(fx, dfx, fy, dfy), plant_raw,
                       plants)


def _gamma_stage(run: _GridRun, Ps: list[Plant]) -> tuple[LMIProblem, FloatArray]:
    """Minimum gamma on the grid LMIs (projected, or full with a pole region), with the
    escalating Lyapunov bounds of :func:`ulmlpv.synthesis.chain.solve_gamma`."""
    prob1, r1 = solve_gamma(lambda bound: run.problem(Ps, lyap_bound=bound), run.opts,
                            run.timings, run.info, "gamma", run.form, GRID_RETRIES)
    if r1.x is None:
        raise no_solution(Ps, run.region, r1.status, "the grid H-infinity LMIs",
                          "widen the basis or narrow the rate bounds", {"info": run.info})
    return prob1, r1.x


def _refine(run: _GridRun, Ps: list[Plant], g_opt: float, prob1: LMIProblem, x1: FloatArray
            ) -> tuple[list[Plant], FloatArray, float]:
    """Refine gamma in Lyapunov-balanced coordinates (``opts.refine`` passes).

    The pair of the last gamma solve, at the grid point nearest the centre, is balanced
    (``T^-1 X T^-T = T' Y T = Sigma``) and gamma re-solved in those coordinates. The
    polytopic pipeline balances a bounded pair solved at 1.02 gamma instead; on Wu96 that
    bounded solve fails (NumericalError) while the gamma pair's balancing took gamma_opt
    from 0.957 to 0.9077 and 0.9066 in two passes. Returns ``(Ps, Tcoord, g_opt)``.
    """
    opts, lyap, info, centre = run.opts, run.gp.lyap, run.info, run.gp.centre
    n = Ps[0].A.shape[0]
    Tcoord = np.eye(n)
    p_last, x_last = prob1, x1
    for _ in range(opts.refine if n > 0 else 0):
        v = p_last.values(x_last)
        T, sig = lyapunov_balance(combine(lyap.fx[centre], [v[k] for k in lyap.x_names()]),
                                  combine(lyap.fy[centre], [v[k] for k in lyap.y_names()]))
        if T is None or sig is None:
            break
        Pb = [similarity(P, T) for P in Ps]
        p2, r2 = solve_recorded(partial(run.problem, Pb), opts, run.timings, info,
                                "refine", "refine_gamma", run.form, GRID_RETRIES)
        Ps, Tcoord = Pb, Tcoord @ T
        info["balanced_sigma"] = [float(x) for x in sig]
        if r2.x is None:
            break
        g2 = float(p2.values(r2.x)["g"])
        ok2, _ = certificate_ok(p2, r2.x, opts.lmi_tol)
        if not (ok2 and g2 < g_opt * (1 - REFINE_MIN_DECREASE)):
            break
        g_opt, p_last, x_last = g2, p2, r2.x
    return Ps, Tcoord, g_opt


def _controller_stage(run: _GridRun, Ps: list[Plant], sc: Scaling, Tcoord: FloatArray,
                      g_opt: float) -> tuple[dict[str, Any] | None, list[dict[str, Any]]]:
    """The controller chain of :mod:`ulmlpv.synthesis.chain` on the grid LMIs, each step
    checked by :func:`_evaluate_step`."""
    opts, gp = run.opts, run.gp
    dense = _dense_points(gp.axes, int(run.gopts.dense_factor))

    def build(kw: dict[str, Any]) -> LMIProblem:
        return full_grid_problem(Ps, gp.lyap, run.n_theta, run.frozen_weights, eps=opts.eps,
                                 region=run.region, ctrl_weight=opts.ctrl_weight, **kw)

    def coupling(g: float) -> tuple[float | None, dict[str, Any]]:
        return coupling_target(
            lambda **kw: projected_grid_problem(Ps, gp.lyap, eps=opts.eps, **kw), g, opts,
            run.timings, run.info, fallback=FALLBACK_COUPLING)

    def solve_one(name: str, kw: dict[str, Any], att: dict[str, Any]
                  ) -> tuple[LMIProblem, SolveResult]:
        return solve_step(name, kw, att, build, coupling, opts, run.timings, run.info,
                          GRID_RETRIES)

    def evaluate(name: str, kw: dict[str, Any], prob: LMIProblem, x: FloatArray,
                 att: dict[str, Any]) -> tuple[bool, float, dict[str, Any]] | None:
        return _evaluate_step(run, sc, Tcoord, dense, kw, prob, x, att)

    def diagnose(att: dict[str, Any]) -> str:
        return _diagnose(att, att["lmi"]["worst_rel_margin"] >= -opts.lmi_tol)

    steps = fallback_steps(g_opt, opts, opts.gamma_atol / sc.cz)
    return run_chain(steps, solve_one, evaluate, diagnose, run.info["gamma_opt"], opts)


def _evaluate_step(run: _GridRun, sc: Scaling, Tcoord: FloatArray, dense: FloatArray,
                   kw: dict[str, Any], prob: LMIProblem, x: FloatArray, att: dict[str, Any]
                   ) -> tuple[bool, float, dict[str, Any]] | None:
    """One solved step: the certificate's LMIs, the controller state (basis ``M0``/``N0``
    at the centre point) and the checks of :func:`_verify`. None when the reconstruction
    failed (``att["failed"]`` says why)."""
    opts, gopts, gp = run.opts, run.gopts, run.gp
    lyap = gp.lyap
    t0 = time.perf_counter()
    vals = prob.values(x)
    g_s = float(kw["gamma_fixed"] if "gamma_fixed" in kw else vals["g"])
    gamma = sc.unscale_gamma(g_s)
    lmi_ok, lmi_info = certificate_ok(prob, x, opts.lmi_tol)
    att["lmi"] = {k: lmi_info[k] for k in ("worst_rel_margin", "worst_lmi")}
    Xk = [vals[k] for k in lyap.x_names()]
    Yk = [vals[k] for k in lyap.y_names()]
    Xc, Yc = combine(lyap.fx[gp.centre], Xk), combine(lyap.fy[gp.centre], Yk)
    try:
        M0, N0, att["conditioning"] = split_mn(Xc, Yc)
    except NumericalError as exc:
        att["failed"] = f"reconstruction: {exc}"
        return None
    plant_raw = gp.plant_raw
    st = _ControllerState(
        p=gp.p, rate_bounds=gp.rate_bounds, axes=gp.axes, index=gp.index, scaling=sc, T=Tcoord,
        bx=gp.bx, by=gp.by, Xk=Xk, Yk=Yk, n_theta=run.n_theta,
        theta=[[[vals[t] for t in theta_names(g, j)] for j in range(run.n_theta)]
               for g in range(len(gp.plants))],
        mode="M" if gopts.constant in ("X", "XY") else "N", M0=M0, N0=N0, plant_raw=plant_raw,
        fd_step=gopts.fd_step)
    try:
        ok, checks = _verify(st, gp.points, gp.rate_vertices, dense, plant_raw, gamma, g_s,
                             opts, gopts, run.region)
    except (NumericalError, np.linalg.LinAlgError) as exc:
        att["failed"] = f"reconstruction: {exc}"
        add_time(run.timings, "verify", t0)
        return None
    att.update(checks)
    add_time(run.timings, "verify", t0)
    return ok and lmi_ok, gamma, {"state": st}


def _verify(st: _ControllerState, G: FloatArray, R: FloatArray, dense: FloatArray,
            plant_raw: Callable[[Any], Plant], gamma: float, g_s: float, opts: SynthesisOptions,
            gopts: GridOptions, region: PoleRegion) -> tuple[bool, dict[str, Any]]:
    """The a-posteriori checks of the module doc; returns (ok, report)."""
    rb = st.rate_bounds
    rate0 = np.clip(0.0, rb[:, 0], rb[:, 1])
    # closed-loop dissipation inequality at the design points and rate vertices
    diss = [(g, v, _dissipation_margin(st, G[g], R[v], g_s))
            for g in range(G.shape[0]) for v in range(R.shape[0])]
    gw, vw, worst = min(diss, key=lambda t: t[2])
    design = {"worst_rel_margin": worst, "rho": G[gw].tolist(), "rho_dot": R[vw].tolist(),
              "ok": bool(worst >= -opts.lmi_tol)}
    # frozen closed loops on the dense grid, and the dissipation inequality there
    frozen = check_frozen_loops(dense, lambda rho: (plant_raw(rho), _controller_at(st, rho, rate0)[0]),
                                gamma, opts.verify_rtol, region,
                                "dense grid point rho={rho}: frozen closed loop {what}")
    dense_margin = [(rho, R[v], _dissipation_margin(st, rho, R[v], g_s))
                    for rho in dense for v in range(R.shape[0])]
    rho_w, rd_w, m_w = min(dense_margin, key=lambda t: t[2])
    dense_lmi = {"worst_rel_margin": m_w, "rho": np.asarray(rho_w).tolist(),
                 "rho_dot": np.asarray(rd_w).tolist(), "ok": bool(m_w >= -opts.lmi_tol),
                 "points": int(dense.shape[0]), "gate": bool(gopts.dense_lmi_gate)}
    grid_rep = {**frozen.record(), "source": "plant_at", "factor": int(gopts.dense_factor)}
    ok = design["ok"] and frozen.ok and (dense_lmi["ok"] or not gopts.dense_lmi_gate)
    return ok, {"dissipation": design, "grid": grid_rep, "dense_lmi": dense_lmi}


def _diagnose(att: dict[str, Any], lmi_ok: bool) -> str:
    """Short text naming the first check of a grid step that failed, with its figures."""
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
