"""Polytopic (box) LPV H-infinity synthesis with a common quadratic Lyapunov pair.

Vertex order
------------
For a box ``bounds = [(lo_1, hi_1), ..., (lo_p, hi_p)]`` the ``2**p`` vertices are in
binary counting order with the **first parameter slowest** (``itertools.product`` order):
vertex ``k`` has parameter ``j`` at its upper bound iff bit ``p-1-j`` of ``k`` is set. For
two parameters: ``(lo1, lo2), (lo1, hi2), (hi1, lo2), (hi1, hi2)``. This is the order of
the ``LPV_*`` benchmark files.

Run-time controller
-------------------
``K(rho) = sum_k lambda_k(rho) K_k`` with the multilinear convex coordinates
``lambda_k = prod_j (t_j if bit_j else 1 - t_j)``, ``t_j = (rho_j - lo_j)/(hi_j - lo_j)``
clipped to [0, 1]. All vertex controllers share one state basis (common M, N), so the
interpolation of their matrices is the controller for the interpolated plant, with the
same quadratic Lyapunov function. If D22 != 0 the matrices interpolated are those of the
controller designed for D22 = 0, and the loop transformation is applied afterwards
(:meth:`PolytopicResult.controller_at` does this).
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ulmlpv import defaults
from ulmlpv.errors import UsageError
from ulmlpv.synthesis.core import GridCheck, SynthesisOptions, synthesise
from ulmlpv.synthesis.formulation import PoleRegion
from ulmlpv.synthesis.plant import BLOCKS, ControllerMatrices, Plant, partition, weighted_sum
from ulmlpv.synthesis.reconstruct import d22_transform
from ulmlpv.synthesis.result import SynthesisSummary
from ulmlpv.synthesis.verify import check_frozen_loops

if TYPE_CHECKING:
    import control

__all__ = ["box_vertices", "multilinear_weights", "add_input_filter", "hinfsyn_polytopic",
           "PolytopicResult", "interpolate_plants", "WEIGHT_ATOL"]

FloatArray = NDArray[np.float64]
#: Vertex weights may be this far below 0 and their sum this far from 1 (rounding of
#: weights computed by the caller).
WEIGHT_ATOL = (1e-12, 1e-9)


def _check_bounds(bounds: Any) -> FloatArray:
    """The box as an array of shape (p, 2), or UsageError."""
    b = np.asarray(bounds, dtype=float)
    if b.ndim != 2 or b.shape[1] != 2 or np.any(b[:, 1] <= b[:, 0]):
        raise UsageError("bounds must be a list of (lo, hi) pairs with lo < hi")
    return b


def box_vertices(bounds: Any) -> FloatArray:
    """Parameter values at the box vertices, first parameter slowest.

    Parameters
    ----------
    bounds : array_like, shape (p, 2)
        ``(lo, hi)`` of each parameter, ``lo < hi``.

    Returns
    -------
    ndarray, shape (2**p, p)

    Examples
    --------
    >>> from ulmlpv.synthesis import box_vertices
    >>> box_vertices([(0.0, 1.0), (10.0, 20.0)])
    array([[ 0., 10.],
           [ 0., 20.],
           [ 1., 10.],
           [ 1., 20.]])
    """
    b = _check_bounds(bounds)
    return np.array(list(itertools.product(*[(lo, hi) for lo, hi in b])))


def multilinear_weights(rho: Any, bounds: Any) -> FloatArray:
    """Convex coordinates of ``rho`` in the box, vertex order as :func:`box_vertices`.

    Parameters
    ----------
    rho : float or array_like, shape (p,)
        Parameter value; outside the box it is clipped to it.
    bounds : array_like, shape (p, 2)
        ``(lo, hi)`` of each parameter, ``lo < hi``.

    Returns
    -------
    ndarray, shape (2**p,)
        Non-negative weights summing to 1.

    Examples
    --------
    >>> from ulmlpv.synthesis import multilinear_weights
    >>> multilinear_weights([0.25, 15.0], [(0.0, 1.0), (10.0, 20.0)])
    array([0.375, 0.375, 0.125, 0.125])
    """
    b = _check_bounds(bounds)
    rho = np.atleast_1d(np.asarray(rho, dtype=float))
    if rho.shape != (b.shape[0],):
        raise UsageError(f"rho has {rho.size} entries, the box has {b.shape[0]} parameters")
    t = np.clip((rho - b[:, 0]) / (b[:, 1] - b[:, 0]), 0.0, 1.0)
    w = np.ones(1)
    for tj in t:  # first parameter slowest: it is the outer factor of the Kronecker product
        w = np.kron(w, np.array([1.0 - tj, tj]))
    return w


def interpolate_plants(plants: list[Plant], weights: Any) -> Plant:
    """``sum_k w_k P_k`` blockwise.

    Parameters
    ----------
    plants : list of Plant
        Vertex plants (same dimensions).
    weights : array_like, shape (len(plants),)
        Convex weights (e.g. :func:`multilinear_weights`).

    Examples
    --------
    >>> import numpy as np
    >>> from ulmlpv.synthesis import interpolate_plants, multilinear_weights
    >>> from ulmlpv.synthesis.plant import partition
    >>> import control as ct
    >>> P = [partition(ct.ss([[a]], [[1.0, 1.0]], [[1.0], [1.0]], [[0.0, 1.0], [1.0, 0.0]]), 1, 1) for a in (-2.0, 2.0)]
    >>> interpolate_plants(P, multilinear_weights(0.5, [(-1.0, 1.0)])).A   # a at rho = 0.5
    array([[1.]])
    """
    w = np.asarray(weights, dtype=float)
    return Plant(*(weighted_sum(zip(w, (getattr(p, f) for p in plants))) for f in BLOCKS))


def add_input_filter(vertices: list[control.StateSpace], tau: float, ncon: int, nmeas: int,
                     u_weight: Any = None) -> list[control.StateSpace]:
    """Put ``u_f' = (u - u_f) / tau`` in front of each vertex plant.

    The filter state ``u_f`` (ncon states) is appended to the plant state, the plant is
    driven by ``u_f``, and the new control input is ``u``. The new B2 is ``[0; I/tau]``
    for every vertex, so vertices that differed only in B2 (and D12) become admissible.
    At run time the filter is part of the controller: the controller designed for the
    augmented plant outputs ``u``, which is filtered to ``u_f`` before it reaches the
    actuator. ``tau`` should be a few controller sample times or more.

    Parameters
    ----------
    vertices : list of control.StateSpace
        Vertex plants, inputs ``[w; u]``, outputs ``[z; y]``.
    tau : float
        Filter time constant, s.
    ncon, nmeas : int
        Number of control inputs (last inputs) and measurements (last outputs).
    u_weight : array_like, optional
        Extra performance outputs ``u_weight @ u`` (a weight on the new input, which keeps
        D12 full column rank; ``z`` already contains ``D12 u_f`` through the state).

    Returns
    -------
    list of control.StateSpace
        Augmented vertex plants; ``ncon`` and ``nmeas`` unchanged, ``nz`` grows by the
        rows of ``u_weight``.

    Examples
    --------
    >>> import control as ct
    >>> from ulmlpv.synthesis import add_input_filter
    >>> def vertex(a):   # x' = a x + w + u, z = [x; u], y = x + w
    ...     return ct.ss([[a]], [[1.0, 1.0]], [[1.0], [0.0], [1.0]], [[0.0, 0.0], [0.0, 1.0], [1.0, 0.0]])
    >>> aug = add_input_filter([vertex(-1.0), vertex(1.0)], 0.05, ncon=1, nmeas=1, u_weight=[[0.1]])
    >>> aug[0].nstates, aug[0].ninputs, aug[0].noutputs     # u_f appended; z gains 0.1 u
    (2, 2, 4)
    """
    import control  # heavy (1.1 s: matplotlib, scipy.signal), needed only here

    if not tau > 0:
        raise UsageError("tau must be positive (s)")
    out = []
    for V in vertices:
        p = partition(V, nmeas, ncon)
        n, nw, nu, nz, ny = p.dims
        A = np.block([[p.A, p.B2], [np.zeros((nu, n)), -np.eye(nu) / tau]])
        B1 = np.vstack([p.B1, np.zeros((nu, nw))])
        B2 = np.vstack([np.zeros((n, nu)), np.eye(nu) / tau])
        C1 = np.hstack([p.C1, p.D12])
        D12 = np.zeros((nz, nu))
        D11 = p.D11
        if u_weight is not None:
            Wu = np.atleast_2d(np.asarray(u_weight, dtype=float))
            C1 = np.vstack([C1, np.zeros((Wu.shape[0], n + nu))])
            D11 = np.vstack([D11, np.zeros((Wu.shape[0], nw))])
            D12 = np.vstack([D12, Wu])
        C2 = np.hstack([p.C2, p.D22])
        D21 = p.D21
        D22 = np.zeros((ny, nu))
        B = np.hstack([B1, B2])
        C = np.vstack([C1, C2])
        D = np.block([[D11, D12], [D21, D22]])
        out.append(control.ss(A, B, C, D))
    return out


@dataclass
class PolytopicResult:
    """Result of :func:`hinfsyn_polytopic`.

    Attributes
    ----------
    controllers : list of control.StateSpace
        One controller per vertex (vertex order of the input), ``u = K_k y``.
    gamma : float
        Certified quadratic H-inf level over the polytope.
    info : dict
        As for :func:`ulmlpv.synthesis.hinfsyn`, plus ``grid`` (interior check).
    bounds : ndarray or None
        The box, if given.

    Examples
    --------
    ``res.controller_at_rho(rho)`` is the controller at a point of the box,
    ``res.controller_at(weights)`` at convex vertex weights, ``res.summary`` the typed figures:

    >>> import control as ct
    >>> from ulmlpv.synthesis import hinfsyn_polytopic
    >>> V = [ct.ss([[a]], [[1.0, 1.0]], [[1.0], [0.0], [1.0]], [[0.0, 0.0], [0.0, 1.0], [1.0, 0.0]])
    ...      for a in (-1.0, 1.0)]
    >>> res = hinfsyn_polytopic(V, 1, 1, bounds=[(-1.0, 1.0)])
    >>> res.summary.step, res.summary.verified, round(res.gamma / res.summary.gamma_opt, 4)
    ('backoff', True, 1.003)
    """

    controllers: list
    gamma: float
    info: dict
    bounds: np.ndarray | None = None
    _k0: list = field(default_factory=list, repr=False)
    _d22: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)), repr=False)

    @property
    def summary(self) -> SynthesisSummary:
        """The result's figures, typed (:class:`~ulmlpv.synthesis.result.SynthesisSummary`)."""
        return SynthesisSummary.from_info(self.gamma, self.info)

    def controller_at(self, weights: Any) -> control.StateSpace:
        """Controller for convex vertex weights, as ``control.StateSpace``.

        Parameters
        ----------
        weights : array_like, shape (2**p,)
            Non-negative vertex weights summing to 1 (vertex order of the input).
        """
        w = np.asarray(weights, dtype=float)
        neg_tol, sum_tol = WEIGHT_ATOL
        if w.shape != (len(self._k0),) or np.any(w < -neg_tol) or abs(w.sum() - 1) > sum_tol:
            raise UsageError(f"weights must be {len(self._k0)} non-negative numbers summing "
                             "to 1")
        K = d22_transform(ControllerMatrices.combine(self._k0, w), self._d22)
        return K.to_statespace()

    def controller_at_rho(self, rho: Any) -> control.StateSpace:
        """Controller at a parameter value (needs ``bounds``).

        Parameters
        ----------
        rho : float or array_like, shape (p,)
            Parameter value, clipped to the box.
        """
        if self.bounds is None:
            raise UsageError("no bounds were given; use controller_at(weights)")
        return self.controller_at(multilinear_weights(rho, self.bounds))


def _grid_checker(plants: list[Plant], bounds: FloatArray | None,
                  plant_at: Callable[[Any], Any] | None, grid_points: int, opts: SynthesisOptions,
                  region: PoleRegion) -> GridCheck:
    """Closure checking frozen-parameter closed loops on a grid inside the box."""
    p = int(round(np.log2(len(plants))))
    b = np.asarray(bounds, dtype=float) if bounds is not None else np.tile([0.0, 1.0], (p, 1))
    axes = [np.linspace(lo, hi, grid_points) for lo, hi in b]

    def check(K0s: list[ControllerMatrices], transform: Callable[[ControllerMatrices], ControllerMatrices],
              gamma: float) -> dict[str, Any]:
        def loop_at(rho: FloatArray) -> tuple[Plant, ControllerMatrices]:
            w = multilinear_weights(rho, b)
            if plant_at is not None:
                Pr = plant_at(rho) if bounds is not None else plant_at(w)
                Pr = partition(Pr, plants[0].C2.shape[0], plants[0].B2.shape[1]) \
                    if not isinstance(Pr, Plant) else Pr
            else:
                Pr = interpolate_plants(plants, w)
            return Pr, transform(ControllerMatrices.combine(K0s, w))

        points = (np.asarray(point) for point in itertools.product(*axes))
        rep = check_frozen_loops(points, loop_at, gamma, opts.verify_rtol, region,
                                 "grid point rho={rho}: closed loop {what}")
        return {**rep.record(), "source": "plant_at" if plant_at is not None else "multilinear interpolation"}

    return check


def hinfsyn_polytopic(vertices: list[control.StateSpace], nmeas: int, ncon: int,
                      bounds: Any = None, plant_at: Callable[[Any], Any] | None = None,
                      grid_points: int = defaults.GRID_CHECK_POINTS, options: SynthesisOptions | None = None,
                      **kwargs: Any) -> PolytopicResult:
    """Polytopic LPV H-inf synthesis: common (X, Y), one controller per vertex.

    Parameters
    ----------
    vertices : list of control.StateSpace
        Generalised plants at the ``2**p`` box vertices, in the order of
        :func:`box_vertices` (first parameter slowest). B2, C2, D12, D21 and D22 must be
        the same at every vertex (else :class:`UsageError`; see :func:`add_input_filter`).
    nmeas, ncon : int
        Number of measurements (last outputs) and control inputs (last inputs).
    bounds : list of (lo, hi), optional
        The parameter box; used for the interior grid check and ``controller_at_rho``.
        Without it the grid is laid out in normalised coordinates ``[0, 1]^p``.
    plant_at : callable, optional
        ``plant_at(rho) -> control.StateSpace`` (or ``plant_at(weights)`` if ``bounds`` is
        None): the true frozen plant for the grid check. Default: multilinear
        interpolation of the vertices. A plant outside the convex hull of the vertices is
        not covered by the LMI certificate; the grid check then says so honestly.
    grid_points : int
        Points per parameter of the grid check (including the vertices); 0 or 1 disables.
    options : SynthesisOptions, optional
        The options to start from (default: :class:`SynthesisOptions`'s defaults).
    **kwargs
        Options over them, by name (the fields of :class:`SynthesisOptions`).

    Returns
    -------
    PolytopicResult

    Examples
    --------
    A first-order plant whose pole moves across the axis, ``x' = a x + w + u`` for
    ``a in [-1, 1]``, ``z = [x; u]``, ``y = x + w``:

    >>> import control as ct
    >>> from ulmlpv.synthesis import hinfsyn_polytopic
    >>> def vertex(a):
    ...     return ct.ss([[a]], [[1.0, 1.0]], [[1.0], [0.0], [1.0]], [[0.0, 0.0], [0.0, 1.0], [1.0, 0.0]])
    >>> res = hinfsyn_polytopic([vertex(-1.0), vertex(1.0)], 1, 1, bounds=[(-1.0, 1.0)],
    ...                         plant_at=lambda rho: vertex(float(rho[0])))
    >>> round(res.gamma, 4), res.info["verified"], len(res.controllers)
    (1.003, True, 2)
    >>> K = res.controller_at_rho([0.5])        # control.StateSpace, u = K y, at a = 0.5
    >>> K.nstates
    1
    """
    if len(vertices) == 0:
        raise UsageError("no vertices given")
    nvert = len(vertices)
    p = int(round(np.log2(nvert)))
    if 2 ** p != nvert:
        raise UsageError(f"{nvert} vertices is not 2**p for a box of p parameters")
    if bounds is not None:
        bounds = _check_bounds(bounds)
        if bounds.shape[0] != p:
            raise UsageError(f"bounds give {bounds.shape[0]} parameters, {nvert} vertices "
                             f"need {p}")
    opts = SynthesisOptions.from_kwargs(kwargs, base=options)
    plants = [partition(V, nmeas, ncon) for V in vertices]
    grid = None
    if grid_points and grid_points > 1 and p > 0:
        grid = _grid_checker(plants, bounds, plant_at, grid_points, opts, opts.region)
    res = synthesise(plants, opts, grid=grid)
    info = res["info"]
    info["grid"] = info["verification"].get("grid")
    return PolytopicResult(controllers=[k.to_statespace() for k in res["controllers"]],
                           gamma=float(res["gamma"]), info=info, bounds=bounds,
                           _k0=res["controllers0"], _d22=plants[0].D22.copy())
