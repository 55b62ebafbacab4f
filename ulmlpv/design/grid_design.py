"""The vehicle design through the grid method: frozen plants on a grid, a run-time table.

``synthesis.method: grid`` (:class:`GridSettings`) replaces the polytopic quadratic design of
:func:`ulmlpv.synthesis.hinfsyn_polytopic` by :func:`ulmlpv.synthesis.hinfsyn_grid`: the same
generalised plant (:mod:`ulmlpv.design.generalised`, input filter included) is frozen at every
point of a tensor grid over the scheduling box, and the Lyapunov matrix that varies is affine in
the parameters of ``basis``, each divided by its upper bound:

    X(rho) = X_0 + sum_{j in basis} (rho_j / rho_j,max) X_j,    Y constant (or the reverse).

Rates: a parameter in the basis has ``|rho_dot_j| <= rate_bounds[j]`` (the speed P_d: a few
m/s^2); a parameter left out of it, like the pedal gain b that jumps at a throttle/brake
switch, may vary arbitrarily fast: no basis function depends on it, so its rate never enters
the LMIs (its rate box is set to {0}, which changes nothing). With ``constant`` X or Y the
controller does not need rho_dot (:mod:`ulmlpv.synthesis.grid`): ``"Y"`` (N = N0 fixed, the
Ydot term vanishes) is the default.

Run time: the kernel cannot evaluate the grid controller (a reconstruction per sample), so
the controller is tabulated at the points of a tensor table (each design interval split
``table_factor`` times, the design points included) and interpolated multilinearly there
(:func:`ulmlpv.design.scheduled.table_weights`). At the table points the table is
the grid controller to numerical precision; between them only the a-posteriori check of
:func:`check_table` covers it: frozen closed loops of the interpolated controller with the true
frozen plant at the table points and every midpoint between them (a hard gate: stability,
H-inf norm <= gamma (1 + verify_rtol), pole region).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ulmlpv.design.scheduled import table_block, table_weights
from ulmlpv.errors import ConfigError, VerificationError
from ulmlpv.synthesis import GridResult, SynthesisOptions, hinfsyn_grid
from ulmlpv.synthesis.formulation import PoleRegion
from ulmlpv.synthesis.plant import ControllerMatrices, Plant
from ulmlpv.synthesis.verify import FrozenLoops, check_frozen_loops

#: What :func:`check_table` covers, in the design's record (``info["table_check"]``).
TABLE_CHECK = {"source": "plant_at", "what": "table points and midpoints (factor 2)"}


@dataclass(frozen=True)
class GridSettings:
    """How a grid design grids, bases and rate-bounds the scheduling box.

    Parameters
    ----------
    points : tuple of (str, int)
        Design-grid points per scheduling parameter (a parameter not named gets 2).
    basis : tuple of str
        Parameters the varying Lyapunov matrix is affine in.
    rate_bounds : tuple of (str, float)
        ``|rho_dot|`` bound of each basis parameter (its units per second).
    constant : str
        ``"X"`` or ``"Y"``: the Lyapunov matrix held constant.
    table_factor : int
        Run-time table: each design interval split into this many (1: the design grid).
    dense_factor : int
        The library's frozen-loop check: each design interval split into this many.
    """

    points: tuple[tuple[str, int], ...] = (("b", 2), ("P_d", 3), ("inv_alpha", 3))
    basis: tuple[str, ...] = ("P_d",)
    rate_bounds: tuple[tuple[str, float], ...] = (("P_d", 4.0),)
    constant: str = "Y"
    table_factor: int = 2
    dense_factor: int = 3

    @classmethod
    def from_config(cls, cfg: Any) -> GridSettings:
        """The settings of a validated ``synthesis.grid`` section.

        Parameters
        ----------
        cfg : GridSynthesisConfig
            The section (:class:`ulmlpv.config.schema.GridSynthesisConfig`).
        """
        return cls(points=tuple(sorted(cfg.points.items())), basis=tuple(cfg.basis),
                   rate_bounds=tuple(sorted(cfg.rate_bounds.items())), constant=cfg.constant,
                   table_factor=int(cfg.table_factor), dense_factor=int(cfg.dense_factor))

    def for_design(self, names: list[str]) -> GridSettings:
        """These settings without ``inv_alpha`` in the basis (and rates) for a design not scheduled on it.

        In a scenario with ``ulm.schedule_alpha`` only the LPV+ULM design has 1/alpha among its
        parameters; the baselines beside it are designed on (b, P_d), so a basis naming 1/alpha
        describes the LPV+ULM design's Lyapunov matrix and theirs without it.

        Parameters
        ----------
        names : list of str
            The design's scheduling parameters (``DesignSpec.rho_names``).
        """
        if "inv_alpha" in names or "inv_alpha" not in self.basis:
            return self
        return replace(self, basis=tuple(n for n in self.basis if n != "inv_alpha"),
                       rate_bounds=tuple((n, r) for n, r in self.rate_bounds if n != "inv_alpha"))

    def check(self, names: list[str], name: str) -> None:
        """Refuse a basis parameter the design is not scheduled on.

        Parameters
        ----------
        names : list of str
            The design's scheduling parameters (``DesignSpec.rho_names``).
        name : str
            Design name, first in the message.

        Raises
        ------
        ConfigError
            A basis parameter is not one of ``names``.
        """
        for n in self.basis:
            if n not in names:
                raise ConfigError(f"{name}: synthesis.grid.basis names {n!r}, but this design is scheduled on "
                                  f"{', '.join(names)} only", hint="drop it from synthesis.grid.basis (and "
                                  "rate_bounds), or schedule alpha (ulm.schedule_alpha) for inv_alpha")


def design_axes(bounds: np.ndarray, names: list[str], settings: GridSettings) -> list[np.ndarray]:
    """The design grid's axis values: ``points`` equispaced values over each parameter's range.

    Parameters
    ----------
    bounds : ndarray, shape (p, 2)
        The scheduling box.
    names : list of str
        Its parameter names.
    settings : GridSettings
        The grid settings.
    """
    pts = dict(settings.points)
    return [np.linspace(lo, hi, int(pts.get(n, 2))) for n, (lo, hi) in zip(names, bounds)]


def refine_axes(axes: list[np.ndarray], factor: int) -> list[np.ndarray]:
    """Each interval of every axis split into ``factor`` equal parts (the axis points kept).

    Parameters
    ----------
    axes : list of ndarray
        Sorted axis values.
    factor : int
        Parts per interval (>= 1).
    """
    out = []
    for a in axes:
        pts = [a[0]]
        for lo, hi in zip(a[:-1], a[1:]):
            pts.extend(lo + (hi - lo) * np.arange(1, factor + 1) / factor)
        out.append(np.asarray(pts, float))
    return out


def tensor_points(axes: list[np.ndarray]) -> np.ndarray:
    """Every combination of the axis values, one row each, first parameter slowest.

    The row order is that of :func:`ulmlpv.synthesis.box_vertices` for two-point axes, and the
    C order of an ``(n_1, ..., n_p)`` table (what :func:`ulmlpv.design.scheduled.table_weights`
    reads).

    Parameters
    ----------
    axes : list of ndarray
        Axis values.
    """
    mesh = np.meshgrid(*axes, indexing="ij")
    return np.stack([m.ravel() for m in mesh], axis=1)


def lyapunov_basis(names: list[str], bounds: np.ndarray, settings: GridSettings
                   ) -> tuple[list[Callable[[Any], float]], list[Callable[[Any], np.ndarray]], np.ndarray]:
    """Basis {1, rho_j / rho_j,max for j in basis}, its gradients, and the rate box.

    Parameters
    ----------
    names : list of str
        The design's scheduling parameters.
    bounds : ndarray, shape (p, 2)
        The scheduling box (the upper bounds normalise the basis).
    settings : GridSettings
        Basis and rate bounds.

    Returns
    -------
    basis, gradients : list of callable
        For :func:`ulmlpv.synthesis.hinfsyn_grid`.
    rate_bounds : ndarray, shape (p, 2)
        ``[-r, r]`` for a basis parameter, ``[0, 0]`` for the others (their rate is unbounded:
        it does not enter the LMIs).
    """
    p = len(names)
    rates = dict(settings.rate_bounds)
    basis: list[Callable[[Any], float]] = [lambda rho: 1.0]
    grads: list[Callable[[Any], np.ndarray]] = [lambda rho: np.zeros(p)]
    rb = np.zeros((p, 2))
    for n in settings.basis:
        j = names.index(n)
        scale = 1.0 / float(bounds[j, 1])
        e = np.zeros(p)
        e[j] = scale
        basis.append(lambda rho, j=j, scale=scale: float(np.asarray(rho)[j]) * scale)
        grads.append(lambda rho, e=e: e)
        rb[j] = (-rates[n], rates[n])
    return basis, grads, rb


@dataclass
class GridDesign:
    """A grid synthesis with its controller tabulated for run time.

    Attributes
    ----------
    gamma : float
        The certified level (:class:`ulmlpv.synthesis.GridResult`).
    info : dict
        The synthesis record, with ``grid_method`` (axes, basis, rates, table) and
        ``table_check`` (the check of the interpolated table).
    controllers : list of ControllerMatrices
        The controller at every table point, in :func:`tensor_points` order.
    table_axes : list of ndarray
        Axis values of the table.
    synthesis : GridResult
        The library's result (its controller at any rho: :meth:`ulmlpv.synthesis.GridResult.controller`).
    """

    gamma: float
    info: dict[str, Any]
    controllers: list[ControllerMatrices]
    table_axes: list[np.ndarray]
    synthesis: GridResult


def interpolate_table(controllers: list[ControllerMatrices], axes: list[np.ndarray], rho: Any) -> ControllerMatrices:
    """The tabulated controller at rho: multilinear in the table cell (rho clipped to the table).

    The kernel's weights (:func:`ulmlpv.design.scheduled.table_weights`).

    Parameters
    ----------
    controllers : list of ControllerMatrices
        The table, :func:`tensor_points` order.
    axes : list of ndarray
        Its axis values.
    rho : array_like, shape (p,)
        The scheduling point.
    """
    lam = np.zeros(len(controllers))
    table_weights(np.asarray(rho, float), table_block(axes), lam)
    fields = ("A", "B", "C", "D")
    acc = [np.zeros_like(np.asarray(getattr(controllers[0], f), float)) for f in fields]
    for w, K in zip(lam, controllers):
        if w != 0.0:
            for i, f in enumerate(fields):
                acc[i] += w * getattr(K, f)
    return ControllerMatrices(*acc)


def check_table(controllers: list[ControllerMatrices], axes: list[np.ndarray], plant_at: Callable[[Any], Plant],
                gamma: float, rtol: float, region: PoleRegion) -> FrozenLoops:
    """Frozen closed loops of the interpolated table at its points and every midpoint between them.

    Parameters
    ----------
    controllers : list of ControllerMatrices
        The table.
    axes : list of ndarray
        Its axis values.
    plant_at : callable
        ``plant_at(rho) -> Plant``, the true frozen synthesis plant.
    gamma : float
        The certified level every loop must meet.
    rtol : float
        Relative slack of the norm check.
    region : PoleRegion
        The closed-loop pole region.

    Returns
    -------
    FrozenLoops
        The check (:data:`TABLE_CHECK` says what it covered, in the design's record).
    """
    pts = tensor_points(refine_axes(axes, 2))
    return check_frozen_loops(pts, lambda rho: (plant_at(rho), interpolate_table(controllers, axes, rho)), gamma,
                              rtol, region, "run-time table at rho={rho}: frozen closed loop {what}")


def grid_synthesis(plant_at: Callable[[Any], Plant], bounds: np.ndarray, names: list[str], nmeas: int,
                   settings: GridSettings, name: str, options: SynthesisOptions) -> GridDesign:
    """:func:`ulmlpv.synthesis.hinfsyn_grid` on the vehicle plant, tabulated and checked.

    Parameters
    ----------
    plant_at : callable
        ``plant_at(rho) -> Plant``: the frozen generalised plant (inputs [w; u_c], outputs [z; y]).
    bounds : ndarray, shape (p, 2)
        The scheduling box.
    names : list of str
        Its parameter names (``DesignSpec.rho_names``).
    nmeas : int
        Measurements of the controller.
    settings : GridSettings
        Grid, basis, rates, table.
    name : str
        Design name, first in every message.
    options : SynthesisOptions
        Passed on to :func:`ulmlpv.synthesis.hinfsyn_grid` (pole region, back-off, tolerances).

    Raises
    ------
    ConfigError
        A basis parameter the design is not scheduled on.
    VerificationError
        The interpolated table fails its frozen-loop check (:func:`check_table`).
    """
    settings = settings.for_design(names)
    settings.check(names, name)
    axes = design_axes(bounds, names, settings)
    basis, grads, rb = lyapunov_basis(names, bounds, settings)
    res = hinfsyn_grid(plant_at, tensor_points(axes), basis, grads, rb, nmeas, 1, constant=settings.constant,
                       dense_factor=settings.dense_factor, options=options)
    taxes = refine_axes(axes, settings.table_factor)
    controllers = [res.controller(rho) for rho in tensor_points(taxes)]
    checked = check_table(controllers, taxes, plant_at, res.gamma, options.verify_rtol, options.region)
    table = {**checked.record(), **TABLE_CHECK}
    info = dict(res.info)
    info["grid_method"] = {
        "axes": [a.tolist() for a in axes], "names": list(names), "basis": ["1", *settings.basis],
        "rate_bounds": rb.tolist(), "unbounded_rate": [n for n in names if n not in settings.basis],
        "constant": settings.constant, "table_axes": [a.tolist() for a in taxes],
        "controller_needs_rate": bool(res.info.get("controller_needs_rate")),
    }
    info["library_grid"] = info.get("grid")
    info["table_check"] = table
    # the gate the vehicle pipeline reads (``info["grid"]``) is the check of what runs: the table
    info["grid"] = table
    if not checked.ok:
        raise VerificationError(f"{name}: the run-time table of the grid design fails its check: "
                                f"{checked.diagnosis}", hint="raise synthesis.grid.table_factor (a denser table)",
                                details={"table_check": table})
    return GridDesign(float(res.gamma), info, controllers, taxes, res)
