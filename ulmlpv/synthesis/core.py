"""The synthesis pipeline shared by the LTI and the polytopic entry points.

Stages (timings and figures of each go to ``info``; the machinery the grid pipeline shares
is in :mod:`ulmlpv.synthesis.chain`, each stage below is one function of this module:
:func:`_gamma_stage`, :func:`_refine`, :func:`_gamma_region_stage`,
:func:`_controller_stage` with :func:`_evaluate_step`, :func:`_cross_check`):

1. **scale** the plant(s) (:mod:`ulmlpv.synthesis.scaling`), drop D22 (restored at the end,
   see :func:`ulmlpv.synthesis.reconstruct.d22_transform`);
2. **gamma**: minimise gamma on the projected LMIs (X, Y, gamma only). On badly scaled
   plants the gamma-optimal Lyapunov pair runs off to infinity in some directions (the
   infimum is not attained), the interior-point iterates stall and the gamma returned is
   several per cent high (SP Example 2.11: 1.418 against 1.3659).
3. **refine**, on the projected LMIs: solve the bounded problem ``min t, X <= tI, Y <= tI``
   at a gamma slightly above the estimate, move to the state coordinates in which that X
   and Y are equal and diagonal (``T^-1 X T^-T = T^T Y T = Sigma``, the "balanced"
   coordinates of the Lyapunov pair), and minimise gamma again there. Keep the lower of
   the values whose LMIs check out; stop when a pass gains less than 1e-5.
   **With a pole region** the projected optimum is only a lower bound (the region couples
   the controller variables); gamma is then minimised once on the full LMIs, in the
   balanced coordinates, where it no longer stalls: on the vehicle designs this one solve
   lands within 0.05 % of what two full-LMI refinement passes reached, at a quarter of
   the cost (``info["solves"]`` records the ``form`` of every solve).
4. **controller**, a fallback chain, first step that verifies wins (``info["step"]``):
   ``"backoff"``: full LMIs at ``gamma_backoff * gamma_opt`` minimising the conditioning
   objective of :func:`ulmlpv.synthesis.formulation.full_problem`, with the scale-free coupling target
   ``eig(X Y) >= c**2`` of :func:`ulmlpv.synthesis.chain.coupling_target` (half the
   margin that gamma allows; ``info["verification"]["margin"]``). Without it the pair sat on ``eig(X Y) = 1`` at
   0.3 % back-off and the controller poles reached 1e7-1e10 rad/s;
   ``"widened_backoff"``: the same at ``widened_backoff * gamma_opt`` (only when that
   lies between the two back-offs: the default starts at 0.3 % and widens on failure);
   ``"intermediate_backoff"``: the same at 2 % (:data:`ulmlpv.synthesis.chain.INTERMEDIATE_BACKOFFS`);
   ``"larger_backoff"``: the same at ``larger_backoff * gamma_opt``;
   ``"bounded_lyapunov"``: minimise gamma with ``X, Y <= lyap_bound I`` and bounded
   controller variables;
   ``"optimal"``: minimise gamma on the full LMIs, no bounds; accepted only if it verifies.
5. **verify** (:mod:`ulmlpv.synthesis.verify`): LMI eigenvalues at the point, closed-loop stability and
   H-inf norm at every vertex (and on the grid, for a polytope), pole region.
6. **cross-check** (:mod:`ulmlpv.synthesis.riccati`, only with ``cross_check=True``, for
   diagnosis): SB10AD's Riccati optimum of every vertex, started in a subprocess before
   stage 2 and collected here, reported in ``info["riccati"]``. Nothing is decided on it;
   the LTI entry point certifies its own lower bound (:mod:`ulmlpv.synthesis.dgkf`).

Input is checked before any solve: NaN/Inf anywhere, no disturbance (nw = 0) or no
performance output (nz = 0) are a :class:`~ulmlpv.errors.UsageError`. An optimum of 0
(a closed loop that can be made exactly zero) is handled with the absolute floor
``gamma_atol``: the back-off targets ``max(b gamma_opt, gamma_atol)``.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ulmlpv import defaults
from ulmlpv.errors import InfeasibleError, NumericalError, UndecidedError, UsageError, VerificationError
from ulmlpv.synthesis import riccati
from ulmlpv.synthesis.chain import (
    REFINE_MIN_DECREASE,
    STAGE_KEYS,
    STAGE_TOLERANCE_PRESETS,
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
)
from ulmlpv.synthesis.dgkf import frozen_lower_bound
from ulmlpv.synthesis.formulation import DEFAULT_CTRL_WEIGHT, DEFAULT_EPS, PoleRegion, full_problem, projected_problem
from ulmlpv.synthesis.frequency import auto_frequency, time_scale
from ulmlpv.synthesis.frequency import unscale_controller as unscale_frequency
from ulmlpv.synthesis.full_information import applicable, synthesise_full_information
from ulmlpv.synthesis.lmi import LMIProblem
from ulmlpv.synthesis.plant import BLOCKS, ControllerMatrices, Plant
from ulmlpv.synthesis.reconstruct import balance_controllers, d22_transform, reconstruct, split_mn
from ulmlpv.synthesis.scaling import Scaling
from ulmlpv.synthesis.solve import DEFAULT_BLAS_THREADS, SolveResult
from ulmlpv.synthesis.verify import check_closed_loop

__all__ = ["SynthesisOptions", "synthesise", "check_common", "check_finite", "GammaGapWarning",
           "GridCheck", "REFINE_GAMMA_FACTOR", "REFINE_MIN_GAIN", "COMMON_RTOL"]

FloatArray = NDArray[np.float64]
#: ``grid(controllers0, controller_transform, gamma) -> report`` (report has ``ok``): the
#: extra verification of :func:`synthesise` (the polytopic interior grid check).
GridCheck = Callable[[list[ControllerMatrices], Callable[[ControllerMatrices], ControllerMatrices], float],
                     dict[str, Any]]

#: Stage 3 solves the bounded problem at this multiple of the current gamma estimate:
#: close enough that the pair is the near-optimal one, far enough that it is bounded.
REFINE_GAMMA_FACTOR = 1.02
#: Stage 3 stops when a pass lowers gamma by less than this fraction (below any back-off,
#: so it cannot change the certified result).
REFINE_MIN_GAIN = 1e-5
#: Relative tolerance of :func:`check_common` on the blocks that must be vertex-independent.
COMMON_RTOL = 1e-10


class GammaGapWarning(UserWarning):
    """The returned gamma is further above the certified lower bound on the optimum than the
    requested back-off explains (:func:`ulmlpv.synthesis.hinfsyn`).

    Examples
    --------
    >>> import warnings
    >>> from ulmlpv.synthesis import GammaGapWarning
    >>> with warnings.catch_warnings():
    ...     warnings.simplefilter("error", GammaGapWarning)   # a gap above the certified bound: an error
    ...     issubclass(GammaGapWarning, UserWarning)
    True
    """


@dataclass
class SynthesisOptions:
    """Options of :func:`ulmlpv.synthesis.hinfsyn_polytopic`, ``hinfsyn_grid`` and ``hinfsyn``.

    The defaults of the knobs a scenario sets (``gamma_backoff``, ``solver_preset``,
    ``lyap_bound``, the tolerances) are :mod:`ulmlpv.defaults`', the scenario schema's too;
    :func:`~ulmlpv.synthesis.hinfsyn` has two of its own
    (:data:`~ulmlpv.synthesis.hinf.HINFSYN_DEFAULTS`).

    Parameters
    ----------
    gamma_backoff : float
        The controller is computed at ``gamma_backoff * gamma_opt`` with a conditioning
        objective. Larger values give better-conditioned, slower controllers; the returned
        ``gamma`` is this backed-off level (the certified bound).
    widened_backoff : float
        Back-off of the second step, used when ``gamma_backoff < widened_backoff <
        larger_backoff``.
    larger_backoff : float
        Back-off of the third step of the fallback chain.
    lyap_bound : float
        ``X, Y <= lyap_bound I`` (and ``||Theta|| <= lyap_bound**1.5``) in the
        ``"bounded_lyapunov"`` step, in the scaled, balanced coordinates.
    alpha_min, r_max, zeta_min : float, optional
        Closed-loop pole region (see :class:`ulmlpv.synthesis.formulation.PoleRegion`), rad/s.
    eps : float
        Strictness margin on every LMI (scaled coordinates).
    scale : bool
        State/input/output scaling of the plant before the LMIs.
    refine : int
        Passes of stage 3 (re-solve gamma on the projected LMIs in the Lyapunov-balanced
        coordinates); 0 skips.
    ctrl_weight : float
        Weight of the controller-variable bound in the conditioning objective.
    margin_weight : float
        Weight of the coupling margin ``[[X, I], [I, Y]] >= d I`` in the conditioning
        objective (see :func:`ulmlpv.synthesis.formulation.full_problem`); used only when the scale-free
        coupling target below cannot be computed.
    margin_fraction : float
        The conditioning solves require ``eig(X Y) >= c**2`` with
        ``c = 1 + margin_fraction * (c_max - 1)``, ``c_max`` the largest level allowed at
        that gamma with ``X, Y <= margin_bound * t_ref`` (``t_ref``: smallest bound on the
        Lyapunov pair at that gamma); see :func:`ulmlpv.synthesis.chain.coupling_target`.
        0 disables.
    margin_bound : float
        See ``margin_fraction``.
    tolerances : dict
        Clarabel settings (see :data:`ulmlpv.synthesis.solve.DEFAULT_TOLERANCES`).
    stage_tolerances : dict
        Clarabel settings of single stages over ``tolerances``, by the stage's timing key
        (:data:`ulmlpv.synthesis.chain.STAGE_KEYS`), e.g.
        :data:`ulmlpv.synthesis.chain.EARLY_STOP_TOLERANCES`, which stops the full-LMI
        gamma solve at a gap of 1e-6 (fewer iterations, a slightly higher gamma; the
        controller is verified as always). Empty by default.
    solver_preset : {"exact", "no_refinement", "early_stop"}
        A named ``stage_tolerances`` (:data:`ulmlpv.synthesis.chain.STAGE_TOLERANCE_PRESETS`),
        used when ``stage_tolerances`` is empty: ``"exact"`` (the default, nothing changed),
        ``"no_refinement"`` (Clarabel's iterative refinement off in the two full-LMI solves,
        switched on again for a retry after a numerical stop),
        ``"early_stop"`` (the full-LMI gamma solve stopped at a gap of 1e-6).
    backend : {"clarabel", "cvxpy"}
        Solver route (:func:`ulmlpv.synthesis.solve.solve`); both end in Clarabel.
    blas_threads : int or None
        Cap on the OpenBLAS thread pools during every solve (None: leave them); the
        default 1 gives the same numbers faster (:mod:`ulmlpv.synthesis.blas_threads`).
    verify_rtol : float
        A closed loop passes if its H-inf norm is ``<= gamma (1 + verify_rtol)``.
    lmi_tol : float
        An LMI ``F >= 0`` passes if ``min eig(F) >= -lmi_tol * max(1, ||F||)``.
    raise_on_failure : bool
        Raise :class:`VerificationError` when no step of the chain verifies (else return
        the last attempt with ``info["verified"] = False``).
    max_gamma_ratio : float
        A step whose certified gamma exceeds ``max_gamma_ratio * gamma_opt`` is not
        accepted (the chain goes on; a bounded Lyapunov pair once "verified" a gamma 1735x
        the optimum). A winning gamma above ``larger_backoff * gamma_opt`` (by 1 %) is
        accepted with a :class:`GammaExcessWarning` and ``info["gamma_excess"]``.
    gamma_atol : float
        Absolute floor of the certified level (units of the w -> z gain): the back-off
        steps target ``max(b * gamma_opt, gamma_atol)`` and a step is accepted if its
        gamma is below ``max(max_gamma_ratio * gamma_opt, larger_backoff * gamma_atol)``.
        Without it an optimum of 0 (found as ~1e-8 by the solver) made every relative
        rule refuse a verified controller.
    cross_check : bool
        Diagnosis: compute SLICOT SB10AD's Riccati optimum of each vertex (slycot, in a
        subprocess with a timeout) and report it in ``info["riccati"]``; skipped when slycot
        is not installed (``info["riccati"]["reason"]``). Off by default: SB10AD hangs on
        singular plants (every call then waited for the timeout) and its figure is not always
        the optimum, so nothing depends on it; :func:`ulmlpv.synthesis.hinfsyn` certifies its
        own lower bound.
    cross_check_timeout : float
        Seconds after which the SB10AD subprocess is abandoned.
    gap_rtol : float
        :func:`ulmlpv.synthesis.hinfsyn` warns when the returned gamma exceeds the certified
        lower bound by more than ``max(1.005, gamma_backoff * (1 + gap_rtol))`` (1.005 at the
        default back-off).
    full_information : bool
        One plant without a pole region whose measurement recovers the disturbance
        (``D21`` invertible, ``A - B1 D21^-1 C2`` Hurwitz, e.g. mixed sensitivity with a
        stable G): solve the full-information LMI and use the estimator-based controller
        (:mod:`ulmlpv.synthesis.full_information`) first; the general route runs when it
        does not apply or does not verify (``info["full_information"]`` says which).
        Off here, so the polytopic entry point is unchanged; ``hinfsyn`` turns it on.
    frequency_scaling : {None, "auto"} or float
        Solve for ``P(w0 s)`` and return ``K(s) = K_s(s / w0)``, verified on the original
        plants (:mod:`ulmlpv.synthesis.frequency`): a float is ``w0`` (rad/s), ``"auto"``
        picks it from the fastest pole (1, i.e. nothing, unless that is beyond ~8e3
        rad/s). Not with a pole region. None (off) here, so the polytopic entry point is
        unchanged unless asked; ``hinfsyn`` uses ``"auto"``.

    Examples
    --------
    >>> from ulmlpv.synthesis import SynthesisOptions
    >>> o = SynthesisOptions.from_kwargs({"gamma_backoff": 1.1})
    >>> o.gamma_backoff, o.larger_backoff, SynthesisOptions().gamma_backoff, o.solver_preset
    (1.1, 1.1, 1.003, 'exact')
    """

    gamma_backoff: float = defaults.GAMMA_BACKOFF
    widened_backoff: float = 1.01
    larger_backoff: float = 1.05
    lyap_bound: float = defaults.LYAPUNOV_BOUND
    alpha_min: float | None = None
    r_max: float | None = None
    zeta_min: float | None = None
    eps: float = DEFAULT_EPS
    scale: bool = True
    refine: int = 2
    ctrl_weight: float = DEFAULT_CTRL_WEIGHT
    margin_weight: float = 1000.0
    margin_fraction: float = 0.5
    margin_bound: float = 10.0
    tolerances: dict[str, Any] = field(default_factory=dict)
    stage_tolerances: dict[str, dict[str, Any]] = field(default_factory=dict)
    solver_preset: str = defaults.SOLVER_PRESET
    backend: str = "clarabel"
    blas_threads: int | None = DEFAULT_BLAS_THREADS
    verify_rtol: float = 1e-3
    lmi_tol: float = 1e-7
    raise_on_failure: bool = True
    max_gamma_ratio: float = 2.0
    gamma_atol: float = 1e-4
    cross_check: bool = False
    cross_check_timeout: float = riccati.DEFAULT_TIMEOUT
    gap_rtol: float = 0.002
    full_information: bool = False
    frequency_scaling: str | float | None = None

    def __post_init__(self) -> None:
        # a preset named without stage tolerances means its stage tolerances, however the
        # options are made (the constructor, ``replace``, :meth:`from_kwargs`)
        if not self.stage_tolerances and self.solver_preset in STAGE_TOLERANCE_PRESETS:
            self.stage_tolerances = _preset_stages(self.solver_preset)

    @classmethod
    def from_kwargs(cls, kw: dict[str, Any], base: SynthesisOptions | None = None) -> SynthesisOptions:
        """Options from the keyword arguments of an entry point, checked.

        Parameters
        ----------
        kw : dict
            Option names (the fields above) and values; missing ones take ``base``'s, or the defaults.
        base : SynthesisOptions, optional
            Options to start from, every field as it is (a ``solver_preset`` in ``kw`` replaces
            the base's stage tolerances with its own, unless ``kw`` gives ``stage_tolerances``;
            a ``gamma_backoff`` above the base's ``larger_backoff`` carries that along).

        Raises
        ------
        UsageError
            An unknown option name, back-offs not ordered ``1 <= gamma_backoff <=
            larger_backoff`` (a ``gamma_backoff`` above the default ``larger_backoff`` raises
            that too unless ``larger_backoff`` is given), an unknown stage in
            ``stage_tolerances``, an unknown ``solver_preset`` or a bad ``frequency_scaling``.
        """
        known = set(cls.__dataclass_fields__)
        bad = sorted(set(kw) - known)
        if bad:
            raise UsageError(f"unknown synthesis option(s): {', '.join(bad)}",
                             hint=f"known options: {', '.join(sorted(known))}")
        o = cls(**{**(base.keywords() if base is not None else {}), **kw})
        if "larger_backoff" not in kw and o.gamma_backoff > o.larger_backoff:
            o.larger_backoff = o.gamma_backoff  # the last back-off step never below the first
        if o.gamma_backoff < 1.0 or o.larger_backoff < o.gamma_backoff:
            raise UsageError("need 1 <= gamma_backoff <= larger_backoff")
        if o.solver_preset not in STAGE_TOLERANCE_PRESETS:
            raise UsageError(f"unknown solver_preset {o.solver_preset!r}",
                             hint=f"one of {', '.join(STAGE_TOLERANCE_PRESETS)}")
        if base is not None and "solver_preset" in kw and "stage_tolerances" not in kw:
            # a new preset over a base (without a base, __post_init__ has resolved it)
            o.stage_tolerances = _preset_stages(o.solver_preset)
        fs = o.frequency_scaling
        if not (fs is None or fs == "auto" or (isinstance(fs, (int, float)) and fs > 0)):
            raise UsageError(f"frequency_scaling must be None, 'auto' or a positive "
                             f"frequency, got {fs!r}")
        stages = sorted(set(o.stage_tolerances) - set(STAGE_KEYS))
        if stages:
            raise UsageError(f"unknown stage(s) in stage_tolerances: {', '.join(stages)}",
                             hint=f"known stages: {', '.join(STAGE_KEYS)}")
        return o

    def keywords(self) -> dict[str, Any]:
        """Every option as the keyword arguments of an entry point (``hinfsyn_polytopic(..., **kw)``).

        ``SynthesisOptions.from_kwargs(o.keywords())`` is ``o`` again (the preset's stage
        tolerances and the back-offs are passed as they are, not derived again).

        Examples
        --------
        >>> from ulmlpv.synthesis import SynthesisOptions
        >>> o = SynthesisOptions.from_kwargs({"solver_preset": "no_refinement", "gamma_backoff": 1.02})
        >>> SynthesisOptions.from_kwargs(o.keywords()) == o
        True
        """
        kw = {f: getattr(self, f) for f in self.__dataclass_fields__}
        kw["tolerances"] = dict(self.tolerances)
        kw["stage_tolerances"] = {k: dict(v) for k, v in self.stage_tolerances.items()}
        return kw

    @property
    def region(self) -> PoleRegion:
        """The closed-loop pole region of ``alpha_min``, ``r_max``, ``zeta_min``."""
        return PoleRegion(self.alpha_min, self.r_max, self.zeta_min)


def _preset_stages(name: str) -> dict[str, dict[str, Any]]:
    """A copy of the stage tolerances of the preset ``name`` (never the module's table itself)."""
    return {k: dict(v) for k, v in STAGE_TOLERANCE_PRESETS[name].items()}


_COMMON = ("B2", "C2", "D12", "D21", "D22")
_FILTER_HINT = {
    "B2": "put an input filter in front of the plant (ulmlpv.synthesis.add_input_filter)",
    "D12": "put an input filter in front of the plant (ulmlpv.synthesis.add_input_filter)",
    "C2": "put an output (measurement) filter after the plant",
    "D21": "put an output (measurement) filter after the plant",
    "D22": "put an input filter in front of the plant (it moves D22 into C2)",
}


def check_common(plants: list[Plant], rtol: float = COMMON_RTOL) -> None:
    """Refuse vertices that differ in B2, C2, D12, D21 or D22, or in their dimensions.

    Parameters
    ----------
    plants : list of Plant
        Vertex plants (one plant passes trivially).
    rtol : float
        A block differs when its largest entrywise difference from vertex 0 exceeds
        ``rtol * max(1, max |block of vertex 0|)``.

    Raises
    ------
    UsageError
        With a hint naming the filter that makes the block common.
    """
    dims = plants[0].dims
    for i, p in enumerate(plants):
        if p.dims != dims:
            raise UsageError(f"vertex {i} has dimensions (n, nw, nu, nz, ny) = {p.dims}, "
                             f"vertex 0 has {dims}")
    for name in _COMMON:
        ref = getattr(plants[0], name)
        scale = max(1.0, float(np.max(np.abs(ref))) if ref.size else 1.0)
        for i, p in enumerate(plants[1:], start=1):
            diff = float(np.max(np.abs(getattr(p, name) - ref))) if ref.size else 0.0
            if diff > rtol * scale:
                raise UsageError(
                    f"vertex plants differ in {name} (vertex {i} vs vertex 0, max difference "
                    f"{diff:.3g}); the polytopic LMIs with one controller per vertex need "
                    f"{', '.join(_COMMON)} independent of the parameters",
                    hint=_FILTER_HINT[name])


def check_finite(plants: list[Plant]) -> None:
    """Refuse NaN/Inf in any block and empty performance channels, before any solve.

    A NaN made the solver report "no solution", which is a different diagnosis.

    Parameters
    ----------
    plants : list of Plant
        Vertex plants (or the one LTI plant).

    Raises
    ------
    UsageError
        A non-finite entry (block, vertex and position named), or ``nw = 0`` / ``nz = 0``.
    """
    for i, p in enumerate(plants):
        for name in BLOCKS:
            M = getattr(p, name)
            bad = ~np.isfinite(M)
            if np.any(bad):
                r, c = (int(k) for k in np.argwhere(bad)[0])
                where = f" of vertex {i}" if len(plants) > 1 else ""
                raise UsageError(f"plant block {name}{where} has a non-finite entry "
                                 f"({M[r, c]}) at ({r}, {c}); {int(bad.sum())} in all",
                                 hint="check the model data (a division by zero, an "
                                 "unset parameter)")
    n, nw, nu, nz, ny = plants[0].dims
    if nw == 0 or nz == 0:
        what = "no disturbance input w (nw = 0)" if nw == 0 else \
            "no performance output z (nz = 0)"
        raise UsageError(f"the plant has {what}: the closed-loop w -> z map is empty, its "
                         f"H-infinity norm is 0 for any stabilising controller, so there is "
                         f"nothing to optimise", hint="check nmeas/ncon against the plant's "
                         "outputs/inputs; for stabilisation alone use a pole-placement or "
                         "H2 design")


def synthesise(plants: list[Plant], opts: SynthesisOptions, grid: GridCheck | None = None
               ) -> dict[str, Any]:
    """Run the pipeline on vertex plants (unscaled, possibly D22 != 0).

    Parameters
    ----------
    plants : list of Plant
        One (LTI) or more (polytope vertices) generalised plants.
    opts : SynthesisOptions
        Back-offs, pole region, tolerances and checks of every stage (see the class).
    grid : callable, optional
        ``grid(controllers0, controller_transform, gamma) -> dict`` extra verification
        (:data:`GridCheck`; the polytopic entry point passes the interior grid check);
        must return a dict with ``ok``.

    Returns
    -------
    dict with ``gamma``, ``controllers`` (list of ControllerMatrices, original coordinates, D22
    restored), ``controllers0`` (before the D22 transformation; the ones to interpolate),
    ``info``.
    """
    check_finite(plants)
    check_common(plants)
    job = riccati.start(plants, timeout=opts.cross_check_timeout) if opts.cross_check else None
    w0 = _frequency(plants, opts)
    try:
        if w0 == 1.0:
            return _synthesise(plants, opts, grid, job)
        if opts.frequency_scaling != "auto":
            return _synthesise_time_scaled(plants, w0, opts, grid, job)
        return _lower_of(plants, w0, opts, grid, job)
    except (InfeasibleError, UndecidedError, VerificationError) as exc:
        if job is not None:  # the independent optimum belongs beside the failure
            exc.details["riccati"] = riccati.collect(job)
        raise
    finally:
        riccati.cancel(job)  # never leave the subprocess behind


def _frequency(plants: list[Plant], opts: SynthesisOptions) -> float:
    """``w0`` of ``opts.frequency_scaling`` (1.0: none; always 1.0 with a pole region)."""
    fs = opts.frequency_scaling
    if fs is None or opts.region.active:
        return 1.0
    return auto_frequency(plants) if fs == "auto" else float(fs)


def _lower_of(plants: list[Plant], w0: float, opts: SynthesisOptions, grid: GridCheck | None,
              ric_job: riccati.RiccatiJob | None) -> dict[str, Any]:
    """Both the given time unit and ``P(w0 s)``; the lower verified gamma wins.

    On the spinning-disk vertices neither won everywhere (``w0 = 256``: 0.743 / 0.819 /
    0.807 / 0.857 against 0.784 / failed / 0.777 / 0.825 in the given unit). Each
    candidate's gamma or error goes to ``info["frequency_scaling"]["candidates"]``.
    """
    results: list[tuple[dict[str, Any], list[warnings.WarningMessage]]] = []
    cands: dict[str, Any] = {}
    errors: list[Exception] = []
    for w in (1.0, w0):
        with warnings.catch_warnings(record=True) as caught:  # only the winner's are shown
            warnings.simplefilter("always")
            try:
                res = _synthesise(plants, opts, grid, ric_job) if w == 1.0 else \
                    _synthesise_time_scaled(plants, w, opts, grid, ric_job)
            except (InfeasibleError, UndecidedError, VerificationError) as exc:
                cands[f"{w:g}"] = f"{type(exc).__name__}: {exc}"[:300]
                errors.append(exc)
                continue
        cands[f"{w:g}"] = float(res["gamma"]) if res["info"]["verified"] else "not verified"
        results.append((res, caught))
    if not results:
        raise errors[-1]
    best, caught = min(results, key=lambda r: (not r[0]["info"]["verified"], r[0]["gamma"]))
    for m in caught:
        warnings.warn_explicit(m.message, m.category, m.filename, m.lineno)
    best["info"].setdefault("frequency_scaling", {"w0": 1.0})["candidates"] = cands
    return best


def _synthesise_time_scaled(plants: list[Plant], w0: float, opts: SynthesisOptions,
                            grid: GridCheck | None, ric_job: riccati.RiccatiJob | None
                            ) -> dict[str, Any]:
    """:func:`_synthesise` on ``P(w0 s)``; the controllers mapped back to ``K_s(s / w0)``
    and verified again on the original plants (``info["frequency_scaling"]``)."""
    scaled = [time_scale(p, w0) for p in plants]
    grid_s: GridCheck | None = None
    if grid is not None:
        outer = grid

        def grid_mapped(Ks: list[ControllerMatrices], tf: Callable[[ControllerMatrices],
                        ControllerMatrices], gamma: float) -> dict[str, Any]:
            return outer([unscale_frequency(k, w0) for k in Ks], tf, gamma)

        grid_s = grid_mapped
    res = _synthesise(scaled, opts, grid_s, ric_job)
    res["controllers"] = [unscale_frequency(k, w0) for k in res["controllers"]]
    res["controllers0"] = [unscale_frequency(k, w0) for k in res["controllers0"]]
    info = res["info"]
    checks = [check_closed_loop(P, K, res["gamma"], rtol=opts.verify_rtol).record()
              for P, K in zip(plants, res["controllers"])]
    info["frequency_scaling"] = {"w0": w0, "scaled_vertices": info["verification"]["vertices"]}
    info["verification"]["vertices"] = checks
    if info["verified"] and not all(c["ok"] for c in checks):
        info["verified"] = False
        if opts.raise_on_failure:
            raise VerificationError(f"the controller of the frequency-scaled plant (w0 = "
                                    f"{w0:g} rad/s) verified there but not on the original "
                                    f"plant ({_diagnose({'vertices': checks})})",
                                    details={"info": info})
    return res


@dataclass
class _Run:
    """What every stage of one synthesis reads and writes."""

    plants: list[Plant]
    opts: SynthesisOptions
    timings: dict[str, float] = field(default_factory=dict)
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def region(self) -> PoleRegion:
        """The closed-loop pole region of the options."""
        return self.opts.region


def _synthesise(plants: list[Plant], opts: SynthesisOptions, grid: GridCheck | None,
                ric_job: riccati.RiccatiJob | None) -> dict[str, Any]:
    """:func:`synthesise` after the input checks, with the SB10AD job running (stages 1-6;
    first the full-information route when ``opts.full_information`` and it applies)."""
    t_start = time.perf_counter()
    fi = _full_information_route(plants, opts, ric_job, t_start)
    if fi is not None and fi.get("info", {}).get("verified"):
        return fi
    run = _Run(plants, opts)
    if fi is not None:
        run.info["full_information"] = fi["summary"]
    D22 = plants[0].D22.copy()
    P0, sc, Ps = scale_plants(plants, opts, run.timings)
    run.info.update({"n_vertices": len(plants),
                     "dims": dict(zip(("n", "nw", "nu", "nz", "ny"), plants[0].dims)),
                     "scaling": {"state": sc.T.tolist(), "u": sc.Su.tolist(),
                                 "y": sc.Sy.tolist()},
                     "solves": []})
    sc, Ps, g_opt = _gamma_stage(run, P0, sc, Ps)
    Ps, Tcoord, g_proj = _refine(run, Ps, g_opt)
    run.info["gamma_projected"] = sc.unscale_gamma(g_proj)
    g_opt = _gamma_region_stage(run, Ps, g_proj)
    run.info["gamma_opt"] = sc.unscale_gamma(g_opt)
    result, attempts = _controller_stage(run, Ps, sc, D22, g_opt, g_proj, grid)
    run.info["coordinates_cond"] = float(np.linalg.cond(Tcoord)) if Tcoord.size else 1.0
    result = conclude_chain(result, attempts, run.info, run.timings, t_start, opts,
                            "controller chain", stacklevel=3,
                            lower_bound=lambda g: frozen_lower_bound(run.plants, opts.gamma_atol, g))
    return _with_cross_check(result, run, ric_job)


def _full_information_route(plants: list[Plant], opts: SynthesisOptions,
                            ric_job: riccati.RiccatiJob | None, t_start: float
                            ) -> dict[str, Any] | None:
    """The full-information route (:mod:`ulmlpv.synthesis.full_information`) when enabled
    and applicable: the verified result (``info["full_information"]["used"]``), or a dict
    with only ``summary`` (why it did not apply or did not verify), or None when disabled."""
    if not opts.full_information or len(plants) != 1 or opts.region.active:
        return None
    ok, why = applicable(plants[0])
    summary: dict[str, Any] = {"applicable": ok, "used": False}
    if not ok:
        summary["reason"] = why
        return {"summary": summary}
    run = _Run(plants, opts)
    run.info["n_vertices"] = 1
    run.info["dims"] = dict(zip(("n", "nw", "nu", "nz", "ny"), plants[0].dims))
    result, attempts = synthesise_full_information(plants[0], opts, run.timings, run.info)
    if result is None or not result["verified"]:
        summary["reason"] = run.info.get("full_information_failed") or "; ".join(
            f"{a['step']}: {a.get('failed', 'not verified')}" for a in attempts)
        summary["solves"] = run.info.get("solves", [])
        return {"summary": summary}
    summary["used"] = True
    run.info["full_information"] = summary
    quiet = SynthesisOptions.from_kwargs({**opts.__dict__, "raise_on_failure": False})
    result = conclude_chain(result, attempts, run.info, run.timings, t_start, quiet,
                            "full-information chain", stacklevel=4)
    return _with_cross_check(result, run, ric_job)


def _with_cross_check(result: dict[str, Any], run: _Run, ric_job: riccati.RiccatiJob | None
                      ) -> dict[str, Any]:
    """Stage 6 on a concluded chain: SB10AD's figures into ``run.info`` (when its job ran), which
    becomes ``result["info"]``."""
    if ric_job is not None:
        _cross_check(riccati.collect(ric_job), run.info, run.opts, run.region)
    result["info"] = run.info
    return result


def _gamma_stage(run: _Run, P0: list[Plant], sc: Scaling, Ps: list[Plant]
                 ) -> tuple[Scaling, list[Plant], float]:
    """Stage 2: minimise gamma on the projected LMIs (X, Y, gamma), then scale z (gamma ~ 1).

    Returns the scaling with its z factor, the plants in it and gamma in its units.
    """
    opts = run.opts
    prob1, r1 = solve_gamma(lambda bound: projected_problem(Ps, eps=opts.eps, lyap_bound=bound),
                            opts, run.timings, run.info, "gamma", "projected")
    if r1.x is None:
        raise no_solution(P0, run.region, r1.status, "the H-infinity LMIs",
                          "for a polytope, check that one quadratic Lyapunov function can exist",
                          {"info": run.info})
    return scale_z(sc, P0, Ps, float(prob1.values(r1.x)["g"]), opts, run.info)


def _refine(run: _Run, Ps: list[Plant], g_opt: float
            ) -> tuple[list[Plant], FloatArray, float]:
    """Stage 3: ``opts.refine`` passes of (bounded solve at ``REFINE_GAMMA_FACTOR * g``,
    move to the coordinates where that X and Y are equal and diagonal, re-solve gamma),
    all on the projected LMIs.

    Stops when a pass gains less than :data:`REFINE_MIN_GAIN` (relative): below any
    back-off, so it cannot change the certified result. Returns ``(Ps, Tcoord, g_opt)``;
    the balanced coordinates are kept whatever gamma came out (they suit the controller
    stage).
    """
    opts, timings, info = run.opts, run.timings, run.info
    n = Ps[0].A.shape[0]
    Tcoord = np.eye(n)
    for _ in range(opts.refine if n > 0 else 0):
        pb, rb = solve_recorded(
            partial(projected_problem, Ps, eps=opts.eps, gamma_fixed=g_opt * REFINE_GAMMA_FACTOR),
            opts, timings, info, "refine", "refine_bounded", "projected")
        if rb.x is None:
            break
        v = pb.values(rb.x)
        T, sig = lyapunov_balance(v["X"], v["Y"])
        if T is None or sig is None:
            break
        Pb = [similarity(p, T) for p in Ps]
        p2, r2 = solve_recorded(partial(projected_problem, Pb, eps=opts.eps), opts, timings,
                                info, "refine", "refine_gamma", "projected")
        Ps, Tcoord = Pb, Tcoord @ T
        info["balanced_sigma"] = [float(s) for s in sig]
        if r2.x is None:
            break
        g2 = p2.values(r2.x)["g"]
        ok2, _ = certificate_ok(p2, r2.x, opts.lmi_tol, opts.eps)
        if not (ok2 and g2 < g_opt * (1 - REFINE_MIN_DECREASE)):
            break
        gain = 1.0 - g2 / g_opt
        g_opt = g2
        if gain < REFINE_MIN_GAIN:
            break
    return Ps, Tcoord, g_opt


def _gamma_region_stage(run: _Run, Ps: list[Plant], g_proj: float) -> float:
    """Stage 3b: with a pole region, minimise gamma once on the full LMIs (in the balanced
    coordinates); the projected optimum ``g_proj`` is then only a lower bound. Without a
    region returns ``g_proj``."""
    opts, region, info = run.opts, run.region, run.info
    if not region.active:
        info["first_gamma_solve"] = "projected"
        return g_proj
    info["first_gamma_solve"] = "full"
    pf, rf = solve_gamma(lambda bound: full_problem(Ps, eps=opts.eps, region=region,
                                                    lyap_bound=bound),
                         opts, run.timings, info, "gamma_region", "full")
    if rf.x is None:
        raise no_solution(run.plants, region, rf.status,
                          f"the H-infinity LMIs (with a solution at gamma {info['gamma_projected']:.6g} "
                          f"without the region) with the pole region {region}",
                          "relax the pole region (max_modulus, min_decay, min_damping)", {"info": info})
    return max(float(pf.values(rf.x)["g"]), g_proj)


def _controller_stage(run: _Run, Ps: list[Plant], sc: Scaling, D22: FloatArray, g_opt: float,
                      g_proj: float, grid: GridCheck | None
                      ) -> tuple[dict[str, Any] | None, list[dict[str, Any]]]:
    """Stages 4-5: the fallback chain, each step reconstructed and verified
    (:func:`_evaluate_step`)."""
    opts, region = run.opts, run.region
    # the projected margin ignores the pole region; with one, measure it at the same
    # relative back-off above the region-free optimum (at the region's own level it asked
    # for more than the region allows: NumericalError, one full solve lost)
    margin_ratio = g_proj / g_opt if region.active else 1.0

    def build(kw: dict[str, Any]) -> LMIProblem:
        conditioning = kw["objective"] == "conditioning"
        return full_problem(Ps, eps=opts.eps, region=region, ctrl_weight=opts.ctrl_weight,
                            margin_weight=opts.margin_weight if conditioning else 0.0, **kw)

    def coupling(g: float) -> tuple[float | None, dict[str, Any]]:
        return coupling_target(
            lambda **kw: projected_problem(Ps, eps=opts.eps, **kw), g * margin_ratio, opts,
            run.timings, run.info)

    def solve_one(name: str, kw: dict[str, Any], att: dict[str, Any]
                  ) -> tuple[LMIProblem, SolveResult]:
        return solve_step(name, kw, att, build, coupling, opts, run.timings, run.info)

    def evaluate(name: str, kw: dict[str, Any], prob: LMIProblem, x: FloatArray,
                 att: dict[str, Any]) -> tuple[bool, float, dict[str, Any]] | None:
        return _evaluate_step(run, Ps, sc, D22, grid, kw, prob, x, att)

    steps = fallback_steps(g_opt, opts, opts.gamma_atol / sc.cz)
    return run_chain(steps, solve_one, evaluate, _diagnose, sc.unscale_gamma(g_opt), opts)


def _evaluate_step(run: _Run, Ps: list[Plant], sc: Scaling, D22: FloatArray,
                   grid: GridCheck | None, kw: dict[str, Any], prob: LMIProblem, x: FloatArray,
                   att: dict[str, Any]) -> tuple[bool, float, dict[str, Any]] | None:
    """Stage 5 for one solved step: LMIs at the point, controllers (one per vertex, common
    M, N), unscaled and balanced, D22 restored, closed loops at the vertices and on the
    grid. None when the reconstruction failed (``att["failed"]`` says why)."""
    opts, timings = run.opts, run.timings
    t0 = time.perf_counter()
    vals = prob.values(x)
    g_s = float(kw["gamma_fixed"] if "gamma_fixed" in kw else vals["g"])
    lmi_ok, lmi_info = certificate_ok(prob, x, opts.lmi_tol, opts.eps)
    att["lmi"] = {k: lmi_info[k] for k in ("worst_rel_margin", "worst_lmi")}
    try:
        M, N, cinfo = split_mn(vals["X"], vals["Y"])
        att["conditioning"] = cinfo
        Ks = [reconstruct(Ps[i], vals["X"], vals["Y"], vals[f"Ah{i}"], vals[f"Bh{i}"],
                          vals[f"Ch{i}"], vals[f"Dh{i}"], M, N) for i in range(len(Ps))]
    except (NumericalError, np.linalg.LinAlgError) as exc:
        att["failed"] = f"reconstruction: {exc}"
        add_time(timings, "verify", t0)
        return None
    Ks = balance_controllers([sc.unscale_controller(k) for k in Ks])
    try:
        Kd = [d22_transform(k, D22) for k in Ks]
    except NumericalError as exc:
        att["failed"] = f"D22 transformation: {exc}"
        return None
    gamma = sc.unscale_gamma(g_s)
    vchecks = [check_closed_loop(P, K, gamma, rtol=opts.verify_rtol, region=run.region).record()
               for P, K in zip(run.plants, Kd)]
    att["vertices"] = vchecks
    ok = lmi_ok and all(c["ok"] for c in vchecks)
    if ok and grid is not None:
        gres = grid(Ks, lambda k: d22_transform(k, D22), gamma)
        att["grid"] = gres
        ok = gres["ok"]
    add_time(timings, "verify", t0)
    att["controller_poles_max_modulus"] = max(k.max_pole_modulus() for k in Kd)
    return ok, gamma, {"controllers": Kd, "controllers0": Ks}


def _cross_check(ric: dict[str, Any], info: dict[str, Any], opts: SynthesisOptions,
                 region: PoleRegion) -> None:
    """Put SB10AD's Riccati optimum (asked for with ``cross_check=True``) beside the LMI figures,
    for diagnosis only: ``info["riccati"]``, with ``vs_gamma_opt`` (the LMI optimum over it) and
    ``inconsistent`` when a verified closed loop lies below it (then it is not the optimum:
    SB10AD reports 134 on every spinning-disk vertex, controllers verify at 0.74-0.83).
    Nothing is decided on it: the certified bound of :func:`ulmlpv.synthesis.hinfsyn` comes from
    its own gamma iteration."""
    info["riccati"] = ric
    lb = ric.get("lower_bound")
    if lb is None or not lb > 0:
        return
    ric["vs_gamma_opt"] = info["gamma_opt"] / lb
    if info.get("verified") and info["gamma"] < lb:
        ric["inconsistent"] = (f"SB10AD's {lb:.6g} is above the verified closed-loop level "
                               f"{info['gamma']:.6g}: it is not the optimum of this plant")


def _diagnose(att: dict[str, Any]) -> str:
    """Short text naming the first check that failed, with its figures."""
    lm = att.get("lmi", {})
    if lm and lm.get("worst_rel_margin", 0) < 0:
        msg = f"LMI {lm['worst_lmi']} min eigenvalue {lm['worst_rel_margin']:.3g} (relative)"
    else:
        msg = ""
    for i, c in enumerate(att.get("vertices", [])):
        if not c["ok"]:
            if not c["stable"]:
                return f"vertex {i}: closed loop unstable (max Re pole {c['max_real_pole']:.3g})"
            if not c["norm_ok"]:
                return f"vertex {i}: closed-loop norm {c['norm']:.6g} > gamma {c['gamma']:.6g}"
            return f"vertex {i}: pole region violated {c.get('region')}"
    g = att.get("grid")
    if g is not None and not g["ok"]:
        return g.get("diagnosis", "grid check failed")
    return msg or "unknown"
