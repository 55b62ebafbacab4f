"""The stages the polytopic (:mod:`ulmlpv.synthesis.core`) and the grid
(:mod:`ulmlpv.synthesis.grid`) pipelines share.

* **solves**: every solve is timed into ``timings[key + "_solver"]`` / ``"_setup"`` and
  recorded in ``info["solves"]`` (status in :class:`~ulmlpv.synthesis.solve.SolverStatus`); a
  solve that stops with ``numerical_error`` or ``insufficient_progress`` is retried with
  stronger KKT regularisation (each pipeline's ladder, :data:`REGULARISATION_RETRIES` for the polytopic one);
* **plant scaling**: D22 dropped (restored by :func:`ulmlpv.synthesis.reconstruct.d22_transform`),
  the common state/input/output scaling (:mod:`ulmlpv.synthesis.scaling`), then one power of
  two on z so that the optimum is ~1 (:func:`scale_z`);
* **gamma** with escalating Lyapunov bounds (:data:`GAMMA_LYAP_BOUNDS`);
* **balanced coordinates** of a Lyapunov pair, ``T^-1 X T^-T = T^T Y T = diag(sigma)``
  (:func:`lyapunov_balance`, :func:`similarity`);
* **coupling target** ``eig(X Y) >= c**2``, a fraction of the largest level the gamma allows
  (:func:`coupling_target`);
* **controller fallback chain** (:func:`fallback_steps`, :func:`run_chain`): back-off steps at
  fixed gamma with the conditioning objective, then bounded and unbounded gamma
  minimisation; the first step whose controller verifies and whose gamma is within
  ``max_gamma_ratio`` of the optimum wins (:func:`conclude_chain` raises when none does).

What differs between the pipelines (the problem builders, the reconstruction and the
verification of a step) is passed in as callables.
"""

from __future__ import annotations

import logging
import time
import warnings
from collections.abc import Callable
from functools import partial
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ulmlpv.errors import InfeasibleError, NumericalError, UndecidedError, VerificationError
from ulmlpv.synthesis.lmi import LMIProblem
from ulmlpv.synthesis.plant import Plant
from ulmlpv.synthesis.precheck import fixed_modes
from ulmlpv.synthesis.scaling import Scaling, compute_scaling, identity_scaling
from ulmlpv.synthesis.solve import SolveResult, SolverStatus, solve

__all__ = ["GAMMA_LYAP_BOUNDS", "Retries", "STATIC_REGULARISATION", "REGULARISATION_RETRIES",
           "CTRL_BOUND_EXPONENT", "EXCESS_BACKOFFS",
           "STAGE_KEYS", "EARLY_STOP_GAP", "EARLY_STOP_TOLERANCES", "NO_REFINEMENT_TOLERANCES",
           "STAGE_TOLERANCE_PRESETS",
           "solver_settings",
           "REFINE_MIN_DECREASE", "INTERMEDIATE_BACKOFFS", "RETURNED_GAP_LIMIT", "excess_limit", "no_solution",
           "BALANCE_MAX_COND", "Step",
           "timed_solve", "solve_recorded", "add_time", "scale_plants", "scale_z",
           "solve_gamma", "is_certificate", "certificate_ok", "lyapunov_balance",
           "similarity", "coupling_target", "backoff_ladder", "fallback_steps", "solve_step",
           "run_chain",
           "conclude_chain", "GammaExcessWarning"]

FloatArray = NDArray[np.float64]
#: A step of the controller chain: its name and the keyword arguments of the problem
#: builder (``gamma_fixed``, ``objective``, ``lyap_bound``, ``ctrl_bound``).
Step = tuple[str, dict[str, Any]]

#: Lyapunov bounds ``X, Y <= b I`` tried in turn by the gamma solves: a bound makes the
#: problem compact when the unbounded one stalls (singular plants).
GAMMA_LYAP_BOUNDS: tuple[float | None, ...] = (None, 1e4, 1e6)
#: Clarabel settings tried in turn when a solve stops with one of :data:`RETRY_STATUSES`
#: (each pipeline names its own ladder; see ``GRID_RETRIES`` in :mod:`ulmlpv.synthesis.grid`
#: and ``FI_RETRIES`` in :mod:`ulmlpv.synthesis.full_information`).
Retries = tuple[dict[str, Any], ...]
#: Stronger static regularisation of the KKT system than Clarabel's 1e-8.
STATIC_REGULARISATION: dict[str, Any] = {"static_regularization_constant": 1e-7}
#: The polytopic pipeline's ladder.
REGULARISATION_RETRIES: Retries = (STATIC_REGULARISATION,)
#: The timing keys of the solves of the polytopic and grid pipelines, which
#: ``stage_tolerances`` may name: the first gamma solve, the refinement passes, the
#: full-LMI gamma solve with the pole region, the coupling-margin solves, the controller.
STAGE_KEYS = ("gamma", "refine", "gamma_region", "margin", "controller")
#: Relative and absolute duality gap at which :data:`EARLY_STOP_TOLERANCES` stops the
#: full-LMI gamma solve: the vehicle designs' gamma iterates creep down for the last 25 of
#: 55 iterations (the infimum is not attained), and 1e-6 is where the gap first passes.
EARLY_STOP_GAP = 1e-6
#: ``stage_tolerances`` preset (off by default: it moves gamma, by +0.06 % / +0.37 % on the
#: LPV+ULM / LPV-only vehicle designs, 60 / 71 full-LMI iterations instead of 84 / 87; see
#: ``benchmarks/bench_synthesis.py --options``).
EARLY_STOP_TOLERANCES: dict[str, dict[str, Any]] = {
    "gamma_region": {"tol_gap_rel": EARLY_STOP_GAP, "tol_gap_abs": EARLY_STOP_GAP}}
#: ``stage_tolerances`` preset (the vehicle designs', set in ``configs/default.yaml``) that switches
#: off Clarabel's iterative refinement of the KKT solutions in the two full-LMI stages: the
#: refinement's sparse products are about a third of an LPV+ULM full-LMI iteration, and the
#: a-posteriori checks of the certificate and the closed loops stay the gate. A solve that
#: stops numerically without it is tried again with it (:func:`timed_solve`): on the LMI
#: Control Toolbox missile the full-LMI solves at the back-offs stop numerically without it,
#: and the retries certify the gamma the "exact" preset does. On the vehicle designs (both
#: verified) gamma moves by +0.037 % / -0.027 % and the pair of designs synthesises about 2x
#: faster (``benchmarks/bench_synthesis.py --options --parallel`` measures both). Combined
#: with :data:`EARLY_STOP_TOLERANCES` gamma moved by -1.5 % / +2.1 %: the two do not add
#: up, use one.
NO_REFINEMENT_TOLERANCES: dict[str, dict[str, Any]] = {
    stage: {"iterative_refinement_enable": False} for stage in ("gamma_region", "controller")}
#: The ``stage_tolerances`` presets by the name a scenario gives them (``synthesis.solver_preset``;
#: the default :data:`ulmlpv.defaults.SOLVER_PRESET` is "exact", which keeps Clarabel's iterative refinement on).
STAGE_TOLERANCE_PRESETS: dict[str, dict[str, dict[str, Any]]] = {
    "exact": {}, "no_refinement": NO_REFINEMENT_TOLERANCES, "early_stop": EARLY_STOP_TOLERANCES}
#: Solver statuses after which a solve is retried.
RETRY_STATUSES = (SolverStatus.NUMERICAL_ERROR, SolverStatus.INSUFFICIENT_PROGRESS)
#: ``||Theta|| <= lyap_bound ** CTRL_BOUND_EXPONENT`` in the ``"bounded_lyapunov"`` step:
#: the controller variables scale like ``X^1.5`` under a state scaling of the pair.
CTRL_BOUND_EXPONENT = 1.5
#: Back-offs of the ``"excess_backoff"`` steps, tried after ``larger_backoff`` for those
#: above it and below ``max_gamma_ratio`` (then ``max_gamma_ratio`` itself): a controller at
#: a known multiple of the optimum (with a :class:`GammaExcessWarning`) before the
#: bounded-Lyapunov step, whose gamma is
#: whatever its bound allows. Measured on the LMI Control Toolbox missile autopilot with
#: OpenBLAS's Haswell kernels: every full-LMI solve at 1.003, 1.01 and 1.05 x gamma_opt
#: stopped with NumericalError, 1.12 x verified, the bounded-Lyapunov step certified 17 x.
EXCESS_BACKOFFS = (1.1, 1.15, 1.2, 1.3, 1.5, 1.75, 2.0)
#: Back-offs tried between ``widened_backoff`` and ``larger_backoff`` (step
#: ``"intermediate_backoff"``). On the LPVTools Wu96 grid design at the defaults the controllers
#: at 1.003 and 1.01 x gamma_opt had frozen poles at 1e5 rad/s (unstable), 1.02 x verifies
#: (0.924) where the ladder otherwise jumped to 1.05 x (0.951).
INTERMEDIATE_BACKOFFS = (1.02,)
#: A refinement pass counts only if it lowers gamma by this fraction (solver noise below).
REFINE_MIN_DECREASE = 1e-6
#: A returned gamma more than this factor above the optimum (or the certified lower bound)
#: warns, unless the requested back-off is larger (:func:`excess_limit`).
RETURNED_GAP_LIMIT = 1.005


def no_solution(plants: list[Plant], region: Any, status: str, what: str, hint: str,
                details: dict[str, Any]) -> NumericalError:
    """The error for a gamma solve that found no point: :class:`~ulmlpv.errors.InfeasibleError`
    only with a certificate checked here, independently of the solver (a mode of a vertex
    plant that is unstable or outside the pole region and uncontrollable from B2 or
    unobservable from C2: no controller can move it); otherwise
    :class:`~ulmlpv.errors.UndecidedError` (the solver's status proves nothing).

    Parameters
    ----------
    plants : list of Plant
        The vertex (or grid) plants, original coordinates.
    region : PoleRegion
        The pole region of the synthesis (inactive: stability only).
    status : str
        The solver's status.
    what : str
        The LMIs' name in the message.
    hint : str
        What to check when it is undecided.
    details : dict
        Goes into the error's details, with ``status`` and ``certificate``.
    """
    kw = {"max_modulus": region.r_max, "min_decay": region.alpha_min, "min_damping": region.zeta_min}
    for i, P in enumerate(plants):
        fixed = fixed_modes(P.A, P.B2, P.C2, **kw)
        if fixed:
            cert = f"vertex {i}: {fixed[0].describe()}"
            return InfeasibleError(f"{what} have no solution: {cert}; no controller can move it",
                                   details={**details, "status": status, "certificate": cert})
    return UndecidedError(f"{what}: the solver stopped without a solution (status {status}), and no mode is "
                          f"fixed (every unstable mode, and every mode outside the pole region, is controllable "
                          f"and observable): whether a controller exists is unknown",
                          hint=hint, details={**details, "status": status, "certificate": None})


def excess_limit(opts: Any) -> float:
    """The largest returned gamma / optimum that passes without a warning:
    ``max(RETURNED_GAP_LIMIT, gamma_backoff * (1 + gap_rtol))`` (1.005 at the defaults).

    Parameters
    ----------
    opts : SynthesisOptions
        ``gamma_backoff``, ``gap_rtol``.
    """
    return max(RETURNED_GAP_LIMIT, opts.gamma_backoff * (1.0 + opts.gap_rtol))
#: Balanced coordinates whose transformation is worse conditioned than this are refused.
BALANCE_MAX_COND = 1e12


#: Each solve and each controller step, as it ends (INFO; silent unless a handler is attached).
LOG = logging.getLogger("ulmlpv.synthesis")


class GammaExcessWarning(UserWarning):
    """The controller that verified certifies a gamma well above the LMI optimum.

    Examples
    --------
    >>> import warnings
    >>> from ulmlpv.synthesis import GammaExcessWarning
    >>> with warnings.catch_warnings():
    ...     warnings.simplefilter("ignore", GammaExcessWarning)   # accept a level beyond larger_backoff silently
    ...     issubclass(GammaExcessWarning, UserWarning)
    True
    """


def add_time(timings: dict[str, float], key: str, t0: float) -> None:
    """Add the wall time since ``t0`` to ``timings[key]``.

    Parameters
    ----------
    timings : dict
        Seconds per stage, updated in place.
    key : str
        The stage (``"build"``, ``"verify"``, ...).
    t0 : float
        ``time.perf_counter()`` at the start of the interval, s.
    """
    timings[key] = timings.get(key, 0.0) + time.perf_counter() - t0


def solver_settings(opts: Any, key: str) -> dict[str, Any]:
    """The Clarabel settings of one stage: ``opts.tolerances``, the stage's own over them.

    Parameters
    ----------
    opts : SynthesisOptions
        ``tolerances`` and ``stage_tolerances``.
    key : str
        The stage's timing key (one of :data:`STAGE_KEYS`, or any other: no stage entry).
    """
    return {**opts.tolerances, **opts.stage_tolerances.get(key, {})}


def timed_solve(prob: LMIProblem, opts: Any, timings: dict[str, float], key: str,
                retries: Retries = REGULARISATION_RETRIES) -> SolveResult:
    """Solve ``prob``, retrying with the settings of ``retries`` on a numerical stop.

    Parameters
    ----------
    prob : LMIProblem
        The problem.
    opts : SynthesisOptions
        ``backend``, ``tolerances`` and ``stage_tolerances`` (:func:`solver_settings`;
        the user's override the retries') and ``blas_threads`` are used.
    timings : dict
        ``timings[key + "_solver"]`` and ``[key + "_setup"]`` accumulate the seconds of
        every try.
    key : str
        Stage name of the timings.
    retries : tuple of dict
        Clarabel settings tried in turn while the solve has no solution and stopped with
        one of :data:`RETRY_STATUSES` (clarabel back-end only; ``()``: none of these). When
        the stage's preset switches Clarabel's iterative refinement off
        (:data:`NO_REFINEMENT_TOLERANCES`) and ``opts.tolerances`` does not set it, a
        numerical stop is first retried with the refinement on, and so are the retries after
        it.

    Returns
    -------
    SolveResult
        The last try; ``extra["retried_after"]`` names the status that caused a retry.
    """
    tol = solver_settings(opts, key)
    r = solve(prob, backend=opts.backend, tolerances=tol, blas_threads=opts.blas_threads)
    ladder = [{**retry, **tol} for retry in retries]
    if (opts.stage_tolerances.get(key, {}).get("iterative_refinement_enable") is False
            and "iterative_refinement_enable" not in opts.tolerances):
        # a preset switched the refinement off for speed: a numerical stop is retried with it on
        # first, then along the ladder with it on ("exact"'s tries)
        exact = {k: v for k, v in tol.items() if k != "iterative_refinement_enable"}
        ladder = [exact] + [{**retry, **exact} for retry in retries]
    for settings in ladder if opts.backend == "clarabel" else ():
        if r.x is not None or r.status not in RETRY_STATUSES:
            break
        r2 = solve(prob, backend=opts.backend, tolerances=settings, blas_threads=opts.blas_threads)
        r2.solve_time += r.solve_time
        r2.setup_time += r.setup_time
        r2.extra["retried_after"] = r.status
        r = r2
    timings[key + "_solver"] = timings.get(key + "_solver", 0.0) + r.solve_time
    timings[key + "_setup"] = timings.get(key + "_setup", 0.0) + r.setup_time
    return r


def solve_recorded(build: Callable[[], LMIProblem], opts: Any, timings: dict[str, float],
                   info: dict[str, Any], key: str, stage: str, form: str,
                   retries: Retries = REGULARISATION_RETRIES,
                   **fields: Any) -> tuple[LMIProblem, SolveResult]:
    """Build a problem (timed as ``"build"``), solve it and record the solve in ``info``.

    Parameters
    ----------
    build : callable
        ``build() -> LMIProblem``.
    opts : SynthesisOptions
        Back-end and tolerances.
    timings : dict
        Seconds per stage, updated in place.
    info : dict
        ``info["solves"]`` gets ``{"stage", "form", **fields, "status", "iterations",
        "seconds"}``.
    key : str
        Timing key of the solve (:func:`timed_solve`).
    stage : str
        Stage name in the record.
    form : {"projected", "full"}
        Which LMIs were solved.
    retries : tuple of dict
        See :func:`timed_solve`.
    **fields
        Extra entries of the record (``lyap_bound``, ``coupling_min``).

    Returns
    -------
    (LMIProblem, SolveResult)
    """
    t0 = time.perf_counter()
    prob = build()
    add_time(timings, "build", t0)
    r = timed_solve(prob, opts, timings, key, retries)
    info["solves"].append({"stage": stage, "form": form, **fields, "status": r.status,
                           "iterations": r.iterations, "seconds": r.solve_time})
    LOG.info("%s solve %d: %s, %d it, %.1f s", stage, len(info["solves"]), r.status, r.iterations,
             r.solve_time + r.setup_time)
    return prob, r


def without_d22(P: Plant) -> Plant:
    """The plant with D22 removed (the LMIs work on D22 = 0; see ``d22_transform``).

    Parameters
    ----------
    P : Plant
        Generalised plant.
    """
    return P.replace(D22=np.zeros_like(P.D22))


def scale_plants(plants: list[Plant], opts: Any, timings: dict[str, float]
                 ) -> tuple[list[Plant], Scaling, list[Plant]]:
    """Stage 1: drop D22 and scale (one scaling common to all plants).

    Parameters
    ----------
    plants : list of Plant
        Vertex or grid-point plants, original coordinates.
    opts : SynthesisOptions
        ``scale`` switches the scaling off (identity).
    timings : dict
        ``timings["scaling"]`` gets the seconds.

    Returns
    -------
    P0 : list of Plant
        The plants with D22 = 0, unscaled.
    sc : Scaling
        The scaling (z factor 1 until :func:`scale_z`).
    Ps : list of Plant
        ``sc.apply(P)`` for each of ``P0``.
    """
    P0 = [without_d22(p) for p in plants]
    t0 = time.perf_counter()
    sc = compute_scaling(P0) if opts.scale else identity_scaling(P0[0])
    Ps = [sc.apply(p) for p in P0]
    timings["scaling"] = time.perf_counter() - t0
    return P0, sc, Ps


def scale_z(sc: Scaling, P0: list[Plant], Ps: list[Plant], g_opt: float, opts: Any,
            info: dict[str, Any]) -> tuple[Scaling, list[Plant], float]:
    """One common power of two on z so that gamma ~ 1 (after the first gamma solve).

    The ``-gamma I`` blocks then have the size of the identity in the coupling LMI (a
    gamma of 1e3 made the margin invisible); ``gamma_atol`` floors the factor (an optimum
    of 0). Sets ``info["gamma_first"]`` and, when it scales, ``info["scaling"]["z"]``.

    Parameters
    ----------
    sc : Scaling
        The state/input/output scaling.
    P0 : list of Plant
        Unscaled plants with D22 = 0.
    Ps : list of Plant
        ``sc.apply`` of ``P0`` (returned unchanged when there is no z scaling).
    g_opt : float
        Optimum of the first gamma solve, scaled units.
    opts : SynthesisOptions
        ``scale`` and ``gamma_atol``.
    info : dict
        Updated in place.

    Returns
    -------
    (Scaling, list of Plant, float)
        The scaling with its z factor, the rescaled plants and gamma in the new units.
    """
    info["gamma_first"] = sc.unscale_gamma(g_opt)
    if opts.scale and g_opt > 0:
        cz = float(2.0 ** np.round(np.log2(max(sc.unscale_gamma(g_opt), opts.gamma_atol))))
        sc = Scaling(sc.T, sc.Su, sc.Sy, cz)
        Ps = [sc.apply(p) for p in P0]
        g_opt = info["gamma_first"] / cz
        info["scaling"]["z"] = cz
    return sc, Ps, g_opt


def solve_gamma(build: Callable[[float | None], LMIProblem], opts: Any,
                timings: dict[str, float], info: dict[str, Any], stage: str, form: str,
                retries: Retries = REGULARISATION_RETRIES) -> tuple[LMIProblem, SolveResult]:
    """Minimise gamma, trying the Lyapunov bounds of :data:`GAMMA_LYAP_BOUNDS` in turn.

    Parameters
    ----------
    build : callable
        ``build(lyap_bound) -> LMIProblem`` (``lyap_bound`` None: unbounded).
    opts : SynthesisOptions
        Back-end and tolerances.
    timings : dict
        Seconds per stage, updated in place.
    info : dict
        Every solve is recorded in ``info["solves"]``.
    stage : str
        Timing key and record name.
    form : {"projected", "full"}
        Which LMIs ``build`` gives.
    retries : tuple of dict
        See :func:`timed_solve`.

    Returns
    -------
    (LMIProblem, SolveResult)
        The last problem and its result (``x`` None when every bound failed).
    """
    for bound in GAMMA_LYAP_BOUNDS:
        prob, r = solve_recorded(partial(build, bound), opts, timings, info, stage, stage,
                                 form, retries, lyap_bound=bound)
        if r.x is not None:
            break
    return prob, r


def is_certificate(name: str) -> bool:
    """Whether the LMI named ``name`` is part of the certificate.

    The certificate is H-inf at each vertex (or grid point and rate vertex), coupling and
    pole region; the others (bounds, conditioning targets and margins) only shape which
    certificate is returned.

    Parameters
    ----------
    name : str
        LMI name as given to :meth:`LMIProblem.add_lmi`.
    """
    return name == "coupling" or name.startswith(("hinf", "coupling[", "decay[", "disk[",
                                                   "sector["))


def certificate_ok(prob: LMIProblem, x: FloatArray, tol: float, eps: float = 0.0
                   ) -> tuple[bool, dict[str, Any]]:
    """Check the certificate's LMIs at ``x`` from their own functions (not the solver's slacks).

    When the problem carries a stronger coupling requirement in place of the plain
    ``[[X, I], [I, Y]] > 0`` (margin ``d`` or target ``c``), the plain one is evaluated
    here; bounds and conditioning constraints are reported, not required.

    Parameters
    ----------
    prob : LMIProblem
        The problem solved.
    x : ndarray, shape (prob.nv,)
        The solver's point.
    tol : float
        Passes if every certificate LMI has ``min eig >= -tol * max(1, ||F||)``.
    eps : float
        Strictness margin of the plain coupling LMI when it is evaluated here.

    Returns
    -------
    ok : bool
    report : dict
        ``worst_rel_margin``, ``worst_lmi`` and ``lmis`` (every LMI's figures).
    """
    eigs = prob.lmi_eigs(x)
    if "coupling" not in eigs and "X" in prob.variables and prob.variables["X"].shape[0] > 0:
        v = prob.values(x)
        n = v["X"].shape[0]
        F = np.block([[v["X"], np.eye(n)], [np.eye(n), v["Y"]]]) - eps * np.eye(2 * n)
        ev = np.linalg.eigvalsh(0.5 * (F + F.T))
        eigs["coupling"] = {"min_eig": float(ev[0]),
                            "rel_margin": float(ev[0] / max(1.0, float(np.max(np.abs(ev)))))}
    cert = {k: e for k, e in eigs.items() if is_certificate(k)}
    worst_name = min(cert, key=lambda k: cert[k]["rel_margin"]) if cert else None
    worst = cert[worst_name]["rel_margin"] if worst_name is not None else 0.0
    return worst >= -tol, {"worst_rel_margin": worst, "worst_lmi": worst_name, "lmis": eigs}


def lyapunov_balance(X: FloatArray, Y: FloatArray
                     ) -> tuple[FloatArray, FloatArray] | tuple[None, None]:
    """T with ``T^-1 X T^-T = T^T Y T = diag(sigma)``: the balanced coordinates of the pair.

    Parameters
    ----------
    X, Y : ndarray, shape (n, n)
        The Lyapunov pair (symmetrised here).

    Returns
    -------
    (T, sigma)
        ``T`` of shape (n, n) and ``sigma`` of shape (n,); ``(None, None)`` if X or Y is
        not positive definite or T is worse conditioned than :data:`BALANCE_MAX_COND`.
    """
    try:
        Lx = np.linalg.cholesky(0.5 * (X + X.T))
        Ly = np.linalg.cholesky(0.5 * (Y + Y.T))
    except np.linalg.LinAlgError:
        return None, None
    _, s, Vt = np.linalg.svd(Ly.T @ Lx)
    T = (Lx @ Vt.T) / np.sqrt(s)[None, :]
    if not np.all(np.isfinite(T)) or np.linalg.cond(T) > BALANCE_MAX_COND:
        return None, None
    return T, s


def similarity(P: Plant, T: FloatArray) -> Plant:
    """The plant in the state coordinates ``x = T x_new`` (same transfer function).

    Parameters
    ----------
    P : Plant
        Generalised plant.
    T : ndarray, shape (n, n)
        Invertible state transformation.
    """
    Ti = np.linalg.inv(T)
    return P.replace(A=Ti @ P.A @ T, B1=Ti @ P.B1, B2=Ti @ P.B2, C1=P.C1 @ T, C2=P.C2 @ T)


def coupling_target(projected: Callable[..., LMIProblem], g: float, opts: Any,
                    timings: dict[str, float], info: dict[str, Any],
                    fallback: float | None = None) -> tuple[float | None, dict[str, Any]]:
    """Coupling level ``c`` to impose on the conditioning solve at gamma ``g``.

    Two small solves on the projected LMIs (no controller variables): the smallest ``t``
    with ``X, Y <= t I`` at ``g``, then the largest ``c`` with ``[[X, c I], [c I, Y]] >= 0``
    (``eig(X Y) >= c**2``) and ``X, Y <= margin_bound * t I``; the target is
    ``c = 1 + margin_fraction * (c_max - 1)``. ``c`` is invariant under every scaling the
    pipeline applies (state, u, y, z), so "a fraction of the margin this gamma allows" is
    a scale-free requirement, where a fixed weight on an additive margin was not (it
    traded against ``tr``-like terms whose size changes with the z scaling and stopped
    acting at small back-off).

    Parameters
    ----------
    projected : callable
        ``projected(gamma_fixed=g, objective=None, lyap_bound=None) -> LMIProblem``, the
        projected LMIs of the pipeline (polytope or grid).
    g : float
        The gamma of the conditioning solve, scaled units.
    opts : SynthesisOptions
        ``margin_bound``, ``margin_fraction``, back-end and tolerances.
    timings : dict
        Solver seconds under ``"margin"``.
    info : dict
        Both solves are recorded in ``info["solves"]``.
    fallback : float, optional
        Level returned when the margin solve fails (None: no target).

    Returns
    -------
    c_req : float or None
        None when the reference solve fails, the margin solve fails without a
        ``fallback``, or ``c_max <= 1``; the caller then uses its weighted margin or the
        plain coupling.
    report : dict
        ``ref_status``, ``status``, ``t_ref``, ``c_max``, ``c_req`` as far as computed.
    """
    rep: dict[str, Any] = {}
    pt, rt = solve_recorded(lambda: projected(gamma_fixed=g), opts, timings, info, "margin",
                            "margin_ref", "projected")
    rep["ref_status"] = rt.status
    if rt.x is None:
        return None, rep
    t_ref = float(pt.values(rt.x)["t"])
    pm, rm = solve_recorded(lambda: projected(gamma_fixed=g, objective="margin",
                                              lyap_bound=opts.margin_bound * t_ref),
                            opts, timings, info, "margin", "margin", "projected")
    rep.update(status=rm.status, t_ref=t_ref)
    if rm.x is None:
        if fallback is not None:
            rep["c_req"] = fallback
        return fallback, rep
    c_max = float(pm.values(rm.x)["c"])
    rep["c_max"] = c_max
    if not c_max > 1.0:
        return None, rep
    c_req = 1.0 + opts.margin_fraction * (c_max - 1.0)
    rep["c_req"] = c_req
    return c_req, rep


def backoff_ladder(opts: Any) -> list[tuple[str, float]]:
    """The back-off factors of the controller chain, in the order they are tried.

    Parameters
    ----------
    opts : SynthesisOptions
        ``gamma_backoff``, ``widened_backoff``, ``larger_backoff``, ``max_gamma_ratio``.

    Returns
    -------
    list of (step name, factor)
        ``"backoff"``, ``"widened_backoff"`` (only when it lies strictly between the two
        back-offs), ``"intermediate_backoff"`` (each of :data:`INTERMEDIATE_BACKOFFS` strictly
        between those and ``larger_backoff``), ``"larger_backoff"``, then one ``"excess_backoff"`` per factor of
        :data:`EXCESS_BACKOFFS` in ``(larger_backoff, max_gamma_ratio)`` and one at
        ``max_gamma_ratio`` (when above ``larger_backoff``).
    """
    ladder = [("backoff", opts.gamma_backoff)]
    if opts.gamma_backoff < opts.widened_backoff < opts.larger_backoff:
        ladder.append(("widened_backoff", opts.widened_backoff))
    below = max(opts.gamma_backoff, opts.widened_backoff)
    ladder += [("intermediate_backoff", b) for b in INTERMEDIATE_BACKOFFS if below < b < opts.larger_backoff]
    ladder.append(("larger_backoff", opts.larger_backoff))
    top = opts.max_gamma_ratio
    excess = [b for b in EXCESS_BACKOFFS if opts.larger_backoff < b < top]
    excess += [top] if top > opts.larger_backoff else []
    return ladder + [("excess_backoff", b) for b in excess]


def fallback_steps(g_opt: float, opts: Any, g_floor: float) -> list[Step]:
    """The controller chain (module doc of :mod:`ulmlpv.synthesis.core`, stage 4).

    Parameters
    ----------
    g_opt : float
        The LMI optimum, scaled units.
    opts : SynthesisOptions
        ``gamma_backoff``, ``widened_backoff``, ``larger_backoff``, ``max_gamma_ratio``,
        ``lyap_bound``.
    g_floor : float
        Absolute floor of the back-off levels, scaled units (``gamma_atol / cz``).

    Returns
    -------
    list of (name, builder keyword arguments)
        The back-off steps of :func:`backoff_ladder` at fixed gamma with the conditioning
        objective, then ``"bounded_lyapunov"`` and ``"optimal"``.
    """
    steps: list[Step] = [(name, {"gamma_fixed": max(g_opt * b, g_floor),
                                 "objective": "conditioning"})
                         for name, b in backoff_ladder(opts)]
    return steps + [("bounded_lyapunov", {"objective": "gamma", "lyap_bound": opts.lyap_bound,
                                          "ctrl_bound": opts.lyap_bound ** CTRL_BOUND_EXPONENT}),
                    ("optimal", {"objective": "gamma"})]


def solve_step(name: str, kw: dict[str, Any], att: dict[str, Any],
               build: Callable[[dict[str, Any]], LMIProblem],
               coupling: Callable[[float], tuple[float | None, dict[str, Any]]],
               opts: Any, timings: dict[str, float], info: dict[str, Any],
               retries: Retries = REGULARISATION_RETRIES) -> tuple[LMIProblem, SolveResult]:
    """Solve one step of the chain: with the coupling target first, without it if that fails.

    Parameters
    ----------
    name : str
        Step name (recorded as ``"controller:<name>"``).
    kw : dict
        The step's builder keyword arguments (:func:`fallback_steps`).
    att : dict
        The step's attempt report, updated in place (``margin``, ``status``,
        ``iterations``, ``coupling_target_used``).
    build : callable
        ``build(keyword arguments) -> LMIProblem``, the full LMIs of the pipeline.
    coupling : callable
        ``coupling(gamma_fixed) -> (c_req, report)`` (:func:`coupling_target`), called for
        the conditioning steps when ``opts.margin_fraction > 0``.
    opts : SynthesisOptions
        ``margin_fraction``, back-end and tolerances.
    timings : dict
        Solver seconds under ``"controller"``.
    info : dict
        Every solve is recorded in ``info["solves"]``.
    retries : tuple of dict
        See :func:`timed_solve`.

    Returns
    -------
    (LMIProblem, SolveResult)
        The last problem tried and its result.
    """
    tries: list[dict[str, Any]] = [{}]
    if kw["objective"] == "conditioning" and opts.margin_fraction > 0:
        c_req, att["margin"] = coupling(kw["gamma_fixed"])
        if c_req is not None:
            tries = [{"coupling_min": c_req}, {}]
    for extra in tries:
        prob, r = solve_recorded(partial(build, {**kw, **extra}), opts, timings, info,
                                 "controller", f"controller:{name}", "full", retries,
                                 coupling_min=extra.get("coupling_min"))
        att.update(status=r.status, iterations=r.iterations, coupling_target_used=bool(extra))
        if r.x is not None:
            break
    return prob, r


def _accept(att: dict[str, Any], ok: bool, gamma: float, g_ref: float, opts: Any) -> bool:
    """Refuse a verified step whose gamma is beyond ``max_gamma_ratio`` times the optimum.

    A bounded Lyapunov pair once "verified" a gamma 1735x the optimum; ``gamma_atol``
    keeps an optimum of 0 (found as ~1e-8) from refusing every verified controller.
    """
    att["gamma_ratio"] = gamma / g_ref if g_ref > 0 else np.inf
    if ok and not (att["gamma_ratio"] <= opts.max_gamma_ratio
                   or gamma <= opts.larger_backoff * opts.gamma_atol):
        ok = False
        att["rejected"] = (f"certified gamma {gamma:.6g} is {att['gamma_ratio']:.3g} x "
                           f"gamma_opt {g_ref:.6g} (> max_gamma_ratio "
                           f"{opts.max_gamma_ratio:g})")
    att["verified"] = bool(ok)
    att["gamma"] = gamma
    return ok


#: ``evaluate(name, kw, prob, x, att)`` of :func:`run_chain`: None when the step failed
#: (``att["failed"]`` set), else ``(verified, certified gamma, result entries)``.
Evaluate = Callable[[str, dict[str, Any], LMIProblem, FloatArray, dict[str, Any]],
                    tuple[bool, float, dict[str, Any]] | None]


def run_chain(steps: list[Step], solve_one: Callable[[str, dict[str, Any], dict[str, Any]],
                                                     tuple[LMIProblem, SolveResult]],
              evaluate: Evaluate, diagnose: Callable[[dict[str, Any]], str], g_ref: float,
              opts: Any) -> tuple[dict[str, Any] | None, list[dict[str, Any]]]:
    """Try the steps in turn; the first that verifies within ``max_gamma_ratio`` wins.

    Parameters
    ----------
    steps : list of (name, keyword arguments)
        From :func:`fallback_steps`.
    solve_one : callable
        ``solve_one(name, kw, att) -> (prob, result)`` (:func:`solve_step` bound to the
        pipeline's builders).
    evaluate : callable
        Reconstruction and verification of a solved step (see :data:`Evaluate`).
    diagnose : callable
        ``diagnose(att) -> str``: why a step that did not verify failed.
    g_ref : float
        The LMI optimum, original units (denominator of ``gamma_ratio``).
    opts : SynthesisOptions
        ``max_gamma_ratio``, ``larger_backoff``, ``gamma_atol``.

    Returns
    -------
    result : dict or None
        ``gamma``, the entries from ``evaluate``, ``step``, ``verified``, ``attempt``, of
        the winning step or else the last one evaluated (None: none got that far).
    attempts : list of dict
        One report per step tried.
    """
    attempts: list[dict[str, Any]] = []
    result = None
    for k, (name, kw) in enumerate(steps, 1):
        LOG.info("optimum gamma %.5g; controller step %d of %d (%s)", g_ref, k, len(steps), name)
        att: dict[str, Any] = {"step": name}
        attempts.append(att)
        prob, r = solve_one(name, kw, att)
        if r.x is None:
            att["failed"] = f"solver status {r.status}"
            continue
        evaluated = evaluate(name, kw, prob, r.x, att)
        if evaluated is None:
            continue
        ok, gamma, entries = evaluated
        ok = _accept(att, ok, gamma, g_ref, opts)
        LOG.info("step %s: gamma %.5g %s", name, gamma, "verified" if ok else "rejected")
        result = {"gamma": gamma, **entries, "step": name, "verified": bool(ok), "attempt": att}
        if ok:
            break
        att["failed"] = att.get("rejected") or diagnose(att)
    return result, attempts


def conclude_chain(result: dict[str, Any] | None, attempts: list[dict[str, Any]],
                   info: dict[str, Any], timings: dict[str, float], t_start: float, opts: Any,
                   what: str, stacklevel: int, lower_bound: Callable[[float], float | None] | None = None
                   ) -> dict[str, Any]:
    """Close the timings, raise when no step verified, warn on a gamma well above the optimum.

    Parameters
    ----------
    result : dict or None
        From :func:`run_chain`.
    attempts : list of dict
        From :func:`run_chain`.
    info : dict
        Gets ``timings``, ``attempts``, ``gamma_ratio``, ``step``, ``verified``,
        ``gamma``, ``verification`` and, when it warns (a winning step more than
        :func:`excess_limit` above the optimum), ``gamma_excess``.
    timings : dict
        Gets ``total``, ``solver_total`` and ``overhead_ratio``.
    t_start : float
        ``time.perf_counter()`` at the start of the synthesis, s.
    opts : SynthesisOptions
        ``raise_on_failure``, ``larger_backoff``, ``gamma_atol``.
    what : str
        The chain's name in the error message.
    stacklevel : int
        Of the :class:`GammaExcessWarning`, counted from the caller of this function.
    lower_bound : callable, optional
        Called only when it warns: a certified lower bound on the optimum (or None), which the
        warning states with the returned gamma (``info["gamma_lower_bound"]``).

    Returns
    -------
    dict
        ``result`` (not None).

    Raises
    ------
    VerificationError
        No step was evaluated, or none verified and ``opts.raise_on_failure``.
    """
    timings["total"] = time.perf_counter() - t_start
    solver_total = sum(v for k, v in timings.items() if k.endswith("_solver"))
    timings["solver_total"] = solver_total
    timings["overhead_ratio"] = timings["total"] / solver_total if solver_total > 0 else np.nan
    info.update(timings=timings, attempts=attempts)
    if result is None or not result["verified"]:
        diag = "; ".join(f"{a['step']}: {a.get('failed', 'not verified')}" for a in attempts)
        if result is None or opts.raise_on_failure:
            raise VerificationError(f"no step of the {what} passed verification ({diag})",
                                    details={"info": info})
    ratio = result["attempt"].get("gamma_ratio", np.nan)
    info["gamma_ratio"] = ratio
    if result["verified"] and ratio > excess_limit(opts) and \
            result["gamma"] > opts.larger_backoff * opts.gamma_atol:
        info["gamma_excess"] = (f"step {result['step']!r} certifies gamma "
                                f"{result['gamma']:.6g} = {ratio:.3g} x gamma_opt "
                                f"{info['gamma_opt']:.6g}; the back-off steps failed "
                                f"({'; '.join(a.get('failed', '') for a in attempts[:-1])})")
        lb = lower_bound(result["gamma"]) if lower_bound is not None else None
        if lb:
            info["gamma_lower_bound"] = lb
            info["gamma_excess"] += (f"; certified lower bound {lb:.6g} (the largest optimum of the frozen "
                                     f"plants): the optimum lies in [{lb:.6g}, {result['gamma']:.6g}]")
        warnings.warn(info["gamma_excess"], GammaExcessWarning, stacklevel=stacklevel + 1)
    info.update(step=result["step"], verified=result["verified"], gamma=result["gamma"],
                verification=result["attempt"])
    return result
