"""The vehicle LPV designs: LPV+ULM and LPV-only, from the generalised plant to run-time data.

:func:`design` builds the vertex plants of :mod:`ulmlpv.design.generalised` over the
scheduling box, hands them to :func:`ulmlpv.synthesis.hinfsyn_polytopic` (pole region
always on, the interior grid check against the true frozen plant a hard gate), and
returns the vertex controllers augmented with the input filter, which is part of the
controller at run time. With ``DesignSpec.grid`` set (``synthesis.method: grid``) the same
plant goes through :func:`ulmlpv.design.grid_design.grid_synthesis` instead, and the result
is a tensor table of controllers (``DesignResult.axes``) with the same gate on the table.
:func:`save_controller` / :func:`load_controller` store them
without pickle (npz) and :func:`controller_at` gives a ``control.StateSpace`` at any rho.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np

from ulmlpv.design.generalised import GeneralisedPlant, UlmSetup, Weights, generalised_plant
from ulmlpv.design.grid_design import GridSettings, grid_synthesis, tensor_points
from ulmlpv.design.scheduled import VertexControllers, box_axes, table_block, table_weights
from ulmlpv.errors import InfeasibleError, UlmlpvError, VerificationError
from ulmlpv.io import load_npz, save_npz
from ulmlpv.synthesis.core import SynthesisOptions
from ulmlpv.synthesis.plant import ControllerMatrices
from ulmlpv.synthesis.polytope import box_vertices, hinfsyn_polytopic
from ulmlpv.synthesis.precheck import fixed_modes, open_loop_modes_outside, pbh_margin, region_placeable
from ulmlpv.synthesis.verify import closed_loop_matrices
from ulmlpv.ulm.extended import DesignModel

#: One line per finished design (INFO; the CLI shows it, a library user configures it).
LOG = logging.getLogger("ulmlpv.design")

if TYPE_CHECKING:
    pass


@dataclass(frozen=True)
class DesignSpec:
    """Everything one synthesis depends on.

    Parameters
    ----------
    model : DesignModel
    weights : Weights
    tau_in : float
        Input-filter time constant, s.
    b_range : (float, float)
        Pedal-to-force gain box, N per % pedal.
    speed_range : (float, float)
        P_d box, m/s.
    ulm : UlmSetup or None
        None for the LPV-only design.
    alpha_range : (float, float) or None
        Schedule alpha over this range (paper units) instead of fixing ``ulm.alpha``;
        the third scheduling parameter is 1/alpha.
    h : float
        Controller sample time, s (sets the default pole-modulus bound).
    r_max, alpha_min, zeta_min : float or None
        Closed-loop pole region; ``r_max=None`` means 0.5/h rad/s.
    grid_points : int
        Points per scheduling axis of the a-posteriori check (``synthesis.grid_points``).
    measure_accel : bool
        The 2-DOF baseline: the LPV-only structure measuring a_ref - a_m as well (``ulm`` None).
    grid : GridSettings or None
        ``synthesis.method: grid``: the grid method with these settings; None: polytopic.
    """

    model: DesignModel
    weights: Weights
    tau_in: float
    b_range: tuple[float, float]
    speed_range: tuple[float, float]
    ulm: UlmSetup | None
    h: float
    grid_points: int
    alpha_range: tuple[float, float] | None = None
    r_max: float | None = None
    alpha_min: float | None = None
    zeta_min: float | None = None
    measure_accel: bool = False
    grid: GridSettings | None = None

    @property
    def nmeas(self) -> int:
        return 2 if self.measure_accel else 1

    @property
    def bounds(self) -> np.ndarray:
        rows = [self.b_range, self.speed_range]
        if self.ulm is not None and self.alpha_range is not None:
            lo, hi = self.alpha_range
            rows.append((1.0 / hi, 1.0 / lo))
        return np.array(rows, float)

    @property
    def rho_names(self) -> list[str]:
        names = ["b", "P_d"]
        if self.ulm is not None and self.alpha_range is not None:
            names.append("inv_alpha")
        return names

    def plant_at(self, rho, raw_measurement: bool = False) -> GeneralisedPlant:
        """The synthesis plant at rho.

        Parameters
        ----------
        rho : array_like, shape (npar,)
            (b in N/%, P_d in m/s [, 1/alpha]).
        raw_measurement : bool
            The 2-DOF plant without the acceleration-measurement filter (for a controller that
            contains it, as at run time).
        """
        ulm = self.ulm
        if ulm is not None and self.alpha_range is not None:
            ulm = replace(ulm, alpha=1.0 / rho[2])
        tau_af = None if raw_measurement else self.tau_in
        return generalised_plant(self.model, self.weights, self.tau_in, rho[0], rho[1], ulm, self.measure_accel,
                                 tau_af)

    def plant_for_analysis(self, rho) -> GeneralisedPlant:
        """The plant that the run-time controller (filters included, input filter excepted) closes.

        Parameters
        ----------
        rho : array_like, shape (npar,)
            (b in N/%, P_d in m/s [, 1/alpha]).
        """
        return self.plant_at(rho, raw_measurement=True)

    @property
    def pole_bound(self) -> float:
        return self.r_max if self.r_max is not None else 0.5 / self.h


@dataclass
class DesignResult:
    """Vertex controllers at run time (input filter included) and the synthesis record."""

    name: str
    AK: np.ndarray  # (nv, nx, nx)
    BK: np.ndarray  # (nv, nx, ny), ny = 1 (v_ref - v_m) or 2 (and a_ref - a_m)
    CK: np.ndarray  # (nv, 1, nx)
    DK: np.ndarray  # (nv, 1, ny)
    rho_vertices: np.ndarray  # (nv, npar)
    rho_names: list[str]
    bounds: np.ndarray
    gamma: float
    alpha: float
    h: float
    tau_in: float
    info: dict = field(default_factory=dict)
    axes: list | None = None  # a grid design's table axes (AK... in C order of the table); None: box vertices

    @property
    def vertex_controllers(self) -> VertexControllers:
        """The matrices the run-time kernel interpolates, with their box (or table)."""
        return VertexControllers(self.AK, self.BK, self.CK, self.DK, self.bounds, self.axes)

    @property
    def table_axes(self) -> list[np.ndarray]:
        """Axis values of the controller table (two points per axis for the box vertices)."""
        return box_axes(self.bounds) if self.axes is None else [np.asarray(a, float) for a in self.axes]


def with_measurement_filter(A, B, C, D, tau: float):
    """2-DOF controller: its second input is x_af, x_af' = (y_2 - x_af)/tau; the result takes the raw y_2.

    x' = A x + B[:, 0] y_1 + B[:, 1] x_af, u = C x + D[0, 0] y_1 + D[0, 1] x_af.

    Parameters
    ----------
    A, B, C, D : ndarray
        The synthesised controller, shapes (n, n), (n, 2), (1, n), (1, 2).
    tau : float
        Time constant of the acceleration-measurement filter, s.
    """
    n = A.shape[0]
    Aa = np.zeros((n + 1, n + 1))
    Aa[:n, :n] = A
    Aa[:n, n] = B[:, 1]
    Aa[n, n] = -1.0 / tau
    Ba = np.zeros((n + 1, 2))
    Ba[:n, 0] = B[:, 0]
    Ba[n, 1] = 1.0 / tau
    Ca = np.hstack([C, D[:, 1:2]])
    Da = np.array([[D[0, 0], 0.0]])
    return Aa, Ba, Ca, Da


def with_input_filter(A, B, C, D, tau_in: float):
    """Controller u_c = K y followed by u_f' = (u_c - u_f)/tau_in; output u_f (no feedthrough).

    Parameters
    ----------
    A, B, C, D : ndarray
        The controller K, shapes (n, n), (n, ny), (1, n), (1, ny).
    tau_in : float
        Input-filter time constant, s.

    Returns
    -------
    A, B, C, D : ndarray
        Shapes (n + 1, n + 1), (n + 1, ny), (1, n + 1), (1, ny); the filter state last.
    """
    n = A.shape[0]
    Aa = np.zeros((n + 1, n + 1))
    Aa[:n, :n] = A
    Aa[n, :n] = C[0] / tau_in
    Aa[n, n] = -1.0 / tau_in
    Ba = np.vstack([B, D / tau_in])
    Ca = np.zeros((1, n + 1))
    Ca[0, n] = 1.0
    return Aa, Ba, Ca, np.zeros((1, B.shape[1]))


def _vertex_text(spec: DesignSpec, rho) -> str:
    return ", ".join(f"{n} = {v:.4g}" for n, v in zip(spec.rho_names, rho))


def _with_alpha(spec: DesignSpec, alpha: float) -> DesignSpec:
    """The same design at another fixed alpha (paper units); the filter (kind, tau, T, acceleration) kept."""
    return replace(spec, ulm=replace(spec.ulm, alpha=alpha))


def _placeable(spec: DesignSpec, r_max: float | None = None) -> dict:
    """Verdict of :func:`~ulmlpv.synthesis.precheck.region_placeable` on the control (X) and measurement (Y) sides."""
    plants = [spec.plant_at(r) for r in box_vertices(spec.bounds)]
    region = (r_max or spec.pole_bound, spec.alpha_min, spec.zeta_min)
    return {"control input": region_placeable([P.A for P in plants], [P.B2 for P in plants], *region),
            "measurement": region_placeable([P.A.T for P in plants], [P.C2.T for P in plants], *region)}


def _remedies(spec: DesignSpec) -> list[str]:
    """Changes that pass the placement check (tried in order; a few small LMIs each)."""
    out = []
    # a fixed alpha only: with alpha_gain_ratio set, ulm.alpha is unused and no alpha is a remedy
    if spec.ulm is not None and spec.alpha_range is None and spec.ulm.alpha_gain_ratio is None:
        for a in (2 * spec.ulm.alpha, 4 * spec.ulm.alpha, 10 * spec.ulm.alpha):
            if "infeasible" not in _placeable(_with_alpha(spec, a)).values():
                out.append(f"ulm.alpha = {a:g} passes this check (a larger alpha mutes the ULM loop)")
                break
    r = spec.pole_bound
    for k in (1.5, 2.0, 3.0):
        if "infeasible" not in _placeable(spec, k * r).values():
            out.append(f"synthesis.pole_region.max_modulus = {k * r:g} rad/s passes it (keep it <= ~1/h = "
                       f"{1.0 / spec.h:g} rad/s, or shorten simulation.controller_dt)")
            break
    return out


@dataclass(frozen=True)
class Precheck:
    """What :func:`precheck` found for a design it passed.

    Parameters
    ----------
    placement : dict of str to str
        The placement LMIs' verdict on each side (``"control input"``, ``"measurement"``);
        ``"infeasible"`` never (that raises); empty when the check was skipped.
    region : str
        The pole region, as text (``"|s| < 50 rad/s"``).
    skipped : bool
        The caller skipped the check (:meth:`skip`).
    """

    placement: dict[str, str]
    region: str
    skipped: bool = False

    @classmethod
    def skip(cls) -> Precheck:
        """A pre-check not made (the synthesis runs without it)."""
        return cls({}, "", skipped=True)

    def record(self) -> dict[str, object]:
        """The JSON record of the design's ``info["precheck"]``."""
        return {"skipped": True} if self.skipped else {"placement": dict(self.placement), "region": self.region}


def precheck(spec: DesignSpec, name: str) -> Precheck:
    """Refuse a design the LMIs cannot solve, before solving them (:mod:`ulmlpv.synthesis.precheck`).

    1. PBH at every vertex: a mode outside the pole region (or unstable) that is
       uncontrollable from u_c or unobservable from y stays in every closed loop.
    2. Placement: no quadratic Lyapunov matrix can put the closed loop in the region at
       all vertices (necessary blocks of the synthesis LMIs). The message names the modes
       outside the region with their PBH margins, and the changes that pass the check.

    Parameters
    ----------
    spec : DesignSpec
        The design to check.
    name : str
        Design name, first in every message.

    Returns
    -------
    Precheck
        The placement verdicts and the region.

    Raises
    ------
    InfeasibleError
        A fixed mode outside the region, or infeasible placement LMIs.
    """
    region = dict(max_modulus=spec.pole_bound, min_decay=spec.alpha_min, min_damping=spec.zeta_min)
    region_text = f"|s| < {spec.pole_bound:g} rad/s" + (f", Re s < -{spec.alpha_min:g}" if spec.alpha_min else "") + (
        f", damping >= {spec.zeta_min:g}" if spec.zeta_min else "")
    verts = box_vertices(spec.bounds)
    for i, rho in enumerate(verts):
        P = spec.plant_at(rho)
        fixed = fixed_modes(P.A, P.B2, P.C2, state_names=P.state_names, **region)
        if fixed:
            raise InfeasibleError(
                f"{name}: vertex {i} ({_vertex_text(spec, rho)}): {fixed[0].describe()}; no controller can move it, "
                "so the synthesis is infeasible",
                hint="change the weights or the model so that this mode is inside the region "
                     f"({region_text}), or relax synthesis.pole_region",
                details={"design": name, "vertex": i, "mode": str(fixed[0].eigenvalue)})
    verdict = _placeable(spec)
    bad = [side for side, v in verdict.items() if v == "infeasible"]
    if not bad:
        return Precheck(dict(verdict), region_text)
    lines = []
    for i, rho in enumerate(verts):
        P = spec.plant_at(rho)
        for lam in open_loop_modes_outside(P.A, **region):
            w = np.abs(np.linalg.eig(P.A)[1][:, np.argmin(np.abs(np.linalg.eigvals(P.A) - lam))])
            states = ", ".join(P.state_names[j] for j in np.argsort(-w)[:2])
            lines.append((i, rho, lam, states, pbh_margin(P.A, P.B2, lam, True), pbh_margin(P.A, P.C2, lam, False)))
    ulm_note = ""
    if lines:
        i, rho, lam, states, cm, om = max(lines, key=lambda t: abs(t[2]))
        modes = (f"open-loop mode s = {lam.real:.4g} rad/s (states {states}) at vertex {i} "
                 f"({_vertex_text(spec, rho)}), {len(lines)} such modes over the {len(verts)} vertices; PBH margins "
                 f"{cm:.2g} (control input), {om:.2g} (measurement): too weakly coupled to be moved into the region")
        if spec.ulm is not None and ("gamma" in states or "F" in states):
            ulm_note = (" This is the ULM loop closed through the actuator: its mode is about "
                        "-(1 + 100 b/(alpha m))/T (pedal gain b in N/%, alpha in m/s^2 per full pedal), so a high "
                        "pedal gain or a small alpha pushes it out.")
    else:
        modes = "every open-loop mode is inside the region, but no one Lyapunov function serves all vertices"
    fixes = _remedies(spec)
    raise InfeasibleError(
        f"{name}: no controller can place the closed loop in the pole region {region_text} (the placement LMIs on "
        f"the {' and '.join(bad)} side are infeasible): {modes}.{ulm_note}",
        hint="; ".join(fixes) if fixes else f"relax synthesis.pole_region ({region_text}) or change the weights",
        details={"design": name, "placement": verdict, "modes": [str(t[2]) for t in lines], "remedies": fixes})


def design(spec: DesignSpec, name: str, options: SynthesisOptions | None = None,
           checks: Precheck | None = None) -> DesignResult:
    """Synthesise and verify one vehicle controller.

    Parameters
    ----------
    spec : DesignSpec
        Everything the synthesis depends on but the solver's settings.
    name : str
        Design name ("lpv_ulm", "lpv_only", ...), first in every message.
    options : SynthesisOptions, optional
        The solver's settings (back-off, tolerances, preset; a scenario's are
        :func:`ulmlpv.design.vehicle.synthesis_options`); the pole region is the spec's.
        Default: :class:`~ulmlpv.synthesis.SynthesisOptions`'s defaults.
    checks : Precheck, optional
        A :func:`precheck` already passed (it is then not repeated), or ``Precheck.skip()``.

    Raises
    ------
    InfeasibleError, VerificationError
        From :func:`precheck` (before any solve) or the synthesis; the grid check inside
        the box is a hard gate. Every message starts with the design name.
    """
    t0 = time.perf_counter()
    checks = precheck(spec, name) if checks is None else checks
    t_check = time.perf_counter() - t0
    bounds = spec.bounds
    try:
        if spec.grid is not None:
            res = grid_synthesis(spec.plant_at, bounds, spec.rho_names, spec.nmeas, spec.grid, name,
                                 _options(spec, options))
            verts = tensor_points(res.table_axes)
        else:
            verts = box_vertices(bounds)
            plants = [spec.plant_at(r).to_statespace() for r in verts]
            res = _synthesise(spec, plants, options)
    except UlmlpvError as exc:
        if not exc.message.startswith(f"{name}:"):
            exc.message = f"{name}: {exc.message}"
            exc.args = (exc.message, *exc.args[1:])
        raise
    grid = res.info.get("grid") or {}
    if not grid.get("ok", False):
        raise VerificationError(
            f"{name}: the interior grid check failed: {grid.get('diagnosis', 'no grid result')}",
            hint="narrow the scheduling box (design.speed_range, the gain range) or relax the weights",
        )
    out = _result(spec, name, res, verts, t0, {"precheck": checks.record(), "precheck_seconds": t_check})
    if spec.grid is not None:
        out.axes = [np.asarray(a, float) for a in res.table_axes]
    return out


def _options(spec: DesignSpec, options: SynthesisOptions | None) -> SynthesisOptions:
    """The solver's options with the spec's pole region."""
    return replace(options or SynthesisOptions(), r_max=spec.pole_bound, alpha_min=spec.alpha_min,
                   zeta_min=spec.zeta_min)


def _synthesise(spec: DesignSpec, plants, options: SynthesisOptions | None):
    return hinfsyn_polytopic(
        plants,
        nmeas=spec.nmeas,
        ncon=1,
        bounds=spec.bounds,
        plant_at=lambda rho: spec.plant_at(rho).to_statespace(),
        grid_points=spec.grid_points,
        options=_options(spec, options),
    )


def _result(spec: DesignSpec, name: str, res, verts, t0: float, extra: dict) -> DesignResult:
    raw = [(K.A, K.B, K.C, K.D) for K in res.controllers]
    if spec.measure_accel:  # the acceleration-measurement filter of the synthesis plant runs in the controller
        raw = [with_measurement_filter(*k, spec.tau_in) for k in raw]
    mats = [with_input_filter(*k, spec.tau_in) for k in raw]
    AK, BK, CK, DK = (np.stack([m[i] for m in mats]) for i in range(4))
    # the run-time discretisation must keep every vertex controller implementable at h
    kpoles = max(float(np.max(np.abs(np.linalg.eigvals(a)))) for a in AK)
    info = dict(res.info)
    info.update(extra)
    info["controller_pole_max_modulus"] = kpoles
    info["controller_pole_max_times_h"] = kpoles * spec.h
    info["seconds"] = time.perf_counter() - t0
    LOG.info("synth %s: gamma %.4g, %d controllers, max |controller pole| %.3g rad/s, %.1f s", name, res.gamma,
             len(verts), kpoles, info["seconds"])
    return DesignResult(
        name=name,
        AK=AK, BK=BK, CK=CK, DK=DK,
        rho_vertices=np.asarray(verts, float),
        rho_names=spec.rho_names,
        bounds=spec.bounds,
        gamma=float(res.gamma),
        # a scheduled-alpha design holds for every alpha in its range: alpha is then a run-time input
        alpha=(float(spec.ulm.alpha) if spec.ulm is not None and spec.alpha_range is None
               and spec.ulm.alpha_gain_ratio is None else float("nan")),
        h=spec.h,
        tau_in=spec.tau_in,
        info=info,
    )


def save_controller(path, r: DesignResult) -> None:
    """``controller.npz``: AK, BK, CK, DK stacked over vertices, rho_vertices, rho_names, alpha, gamma, Ts.

    A grid design adds ``table`` (:func:`ulmlpv.design.scheduled.table_block`: axis sizes, then
    axis values); its ``rho_vertices`` are the table points.

    Parameters
    ----------
    path : path-like
        Target file.
    r : DesignResult
        The design to store.
    """
    save_npz(
        path,
        AK=r.AK, BK=r.BK, CK=r.CK, DK=r.DK,
        rho_vertices=r.rho_vertices,
        rho_names=np.array(r.rho_names),
        bounds=r.bounds,
        alpha=np.array(r.alpha),
        gamma=np.array(r.gamma),
        Ts=np.array(r.h),
        tau_in=np.array(r.tau_in),
        name=np.array(r.name),
        **({} if r.axes is None else {"table": table_block(r.axes)}),
    )


def load_controller(path) -> DesignResult:
    """The :class:`DesignResult` that :func:`save_controller` stored (without the synthesis record ``info``).

    Parameters
    ----------
    path : path-like
        A ``controller.npz``.
    """
    z = load_npz(path)
    axes = None
    if "table" in z:
        tab = np.asarray(z["table"], float)
        npar = len(z["rho_names"])
        sizes = tab[:npar].astype(int)
        cuts = np.cumsum(np.concatenate([[npar], sizes]))
        axes = [tab[a:b] for a, b in zip(cuts[:-1], cuts[1:])]
    return DesignResult(
        name=str(z["name"]),
        AK=z["AK"], BK=z["BK"], CK=z["CK"], DK=z["DK"],
        rho_vertices=z["rho_vertices"],
        rho_names=[str(s) for s in z["rho_names"]],
        bounds=z["bounds"],
        gamma=float(z["gamma"]),
        alpha=float(z["alpha"]),
        h=float(z["Ts"]),
        tau_in=float(z["tau_in"]),
        axes=axes,
    )


def weights_at(r: DesignResult, rho) -> np.ndarray:
    """Weights of ``rho`` over the design's controllers, as the kernel computes them
    (:func:`ulmlpv.design.scheduled.table_weights`: the box vertices, or a grid design's table).

    Parameters
    ----------
    r : DesignResult
        The design (its ``bounds`` or table ``axes``).
    rho : array_like, shape (npar,)
        Scheduling point; clipped to the box.
    """
    lam = np.zeros(r.AK.shape[0])
    table_weights(np.asarray(rho, float), table_block(r.table_axes), lam)
    return lam


def controller_at(r: DesignResult, rho, discrete: bool = False):
    """The frozen run-time controller at ``rho`` as ``control.StateSpace`` (input filter included).

    Parameters
    ----------
    r : DesignResult
        The design.
    rho : array_like, shape (npar,)
        Scheduling point (b in N/%, P_d in m/s [, 1/alpha]).
    discrete : bool
        False: continuous time; True: as the kernel runs it at h (trapezoidal in the state,
        input held over the sample).
    """
    import control  # heavy (1.1 s: matplotlib, scipy.signal), needed only here

    lam = weights_at(r, rho)
    A, B, C, D = (np.tensordot(lam, M, axes=1) for M in (r.AK, r.BK, r.CK, r.DK))
    if not discrete:
        return control.ss(A, B, C, D)
    # exactly the kernel's update: trapezoidal in the state, input held over the sample
    Minv = np.linalg.inv(np.eye(A.shape[0]) - 0.5 * r.h * A)
    return control.ss(Minv @ (np.eye(A.shape[0]) + 0.5 * r.h * A), r.h * Minv @ B, C, D, r.h)


def synthesised_matrices(r: DesignResult) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The vertex controllers as synthesised: the run-time matrices without the input filter.

    Parameters
    ----------
    r : DesignResult
        The design (input filter of time constant ``tau_in`` last in the run-time state).

    Returns
    -------
    AK, BK, CK, DK : ndarray
        Shapes (nv, n, n), (nv, n, ny), (nv, 1, n), (nv, 1, ny), n = nx - 1.
    """
    n = r.AK.shape[1] - 1
    tau = r.tau_in
    return r.AK[:, :n, :n], r.BK[:, :n], r.AK[:, n:, :n] * tau, r.BK[:, n:] * tau


@dataclass(frozen=True)
class FrozenLoop:
    """The closed loop of the synthesis plant and the synthesised controller at one frozen rho.

    State [x; x_K], input w, output z (as :func:`ulmlpv.synthesis.verify.closed_loop_matrices`);
    ``e_row`` and ``u_row`` read the tracking error e = v_ref - v (m/s) and the controller
    output u_c (%) from that state.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    e_row: np.ndarray
    u_row: np.ndarray


def closed_loop_at(r: DesignResult, plant: GeneralisedPlant, rho) -> FrozenLoop:
    """The frozen closed loop at ``rho``: ``plant`` closed by the interpolated synthesised controller.

    Parameters
    ----------
    r : DesignResult
        The design; its vertex controllers (:func:`synthesised_matrices`) are weighted by :func:`weights_at`.
    plant : GeneralisedPlant
        The synthesis plant at the same rho (``DesignSpec.plant_at(rho)``), D22 = 0.
    rho : array_like, shape (npar,)
        The frozen scheduling point.
    """
    lam = weights_at(r, rho)
    K = ControllerMatrices(*(np.tensordot(lam, M, axes=1) for M in synthesised_matrices(r)))
    A, B, C, D = closed_loop_matrices(plant, K)
    e = np.concatenate([plant.e_row, np.zeros(K.A.shape[0])])
    u = np.hstack([K.D @ plant.C2, K.C])[0]
    return FrozenLoop(A, B, C, D, e, u)


def export_mat(path, r: DesignResult) -> None:
    """MATLAB .mat for Simulink users (same arrays as the npz, vertices along the first axis).

    Parameters
    ----------
    path : path-like
        Target ``.mat`` file.
    r : DesignResult
        The design to export.
    """
    from scipy.io import savemat  # lazy: see tests/architecture/import_graph.py
    savemat(
        path,
        {
            "AK": r.AK, "BK": r.BK, "CK": r.CK, "DK": r.DK,
            "rho_vertices": r.rho_vertices, "rho_names": np.array(r.rho_names, dtype=object),
            "bounds": r.bounds, "alpha": r.alpha, "gamma": r.gamma, "Ts": r.h, "tau_in": r.tau_in,
            "vertex_order": "first parameter slowest (itertools.product order)",
            **({} if r.axes is None else {"table_axes": np.array([np.asarray(a, float) for a in r.axes],
                                                                 dtype=object)}),
        },
        do_compression=True,
    )
