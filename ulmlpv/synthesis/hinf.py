"""LTI H-infinity synthesis with the signature of ``control.hinfsyn``: Glover-Doyle gamma
iteration for regular problems, LMIs for the rest, a certified bracket on every regular one."""

from __future__ import annotations

import warnings
from typing import TYPE_CHECKING, Any

import numpy as np

from ulmlpv.errors import InfeasibleError, UndecidedError, UsageError, VerificationError
from ulmlpv.synthesis.blas_threads import limited_blas_threads
from ulmlpv.synthesis.central import riccati_optimum
from ulmlpv.synthesis.chain import GammaExcessWarning, backoff_ladder, excess_limit, without_d22
from ulmlpv.synthesis.core import GammaGapWarning, SynthesisOptions, check_finite, synthesise
from ulmlpv.synthesis.dgkf import BISECTION_RTOL, STEP, central_synthesis, stalled
from ulmlpv.synthesis.lower_bound import frequency_parrott_bound, full_information_bound
from ulmlpv.synthesis.plant import Plant, partition
from ulmlpv.synthesis.result import SynthesisSummary
from ulmlpv.synthesis.verify import closed_loop_matrices

if TYPE_CHECKING:
    import control

__all__ = ["hinfsyn", "HinfInfo", "HINFSYN_DEFAULTS"]

#: The two options :func:`hinfsyn` defaults differently from :class:`SynthesisOptions` (whose
#: defaults are :mod:`ulmlpv.defaults`'): both are off on the polytopic and grid routes, which
#: have a scheduled plant (no full-information shortcut) and may have a pole region.
HINFSYN_DEFAULTS: dict[str, object] = {"full_information": True, "frequency_scaling": "auto"}

#: ``certified_by`` of a bound from the full-information or full-control optimum
#: (:func:`~ulmlpv.synthesis.lower_bound.full_information_bound`).
FULL_INFORMATION = "full-information / full-control riccati"


class HinfInfo:
    """The 4th value of :func:`hinfsyn`: python-control's ``rcond`` 4-vector, and the rest by name.

    ``control.hinfsyn`` returns ``rcond``: reciprocal condition estimates of the control
    and measurement transformations and of the X and Y Riccati solutions. On the gamma
    iteration they are those of ``I - Y X / gamma**2`` (twice) and of the Riccati X, Y; the LMI
    route has no Riccati equations, its analogues are the reciprocal condition numbers of the
    factors M, N of ``I - X Y`` (the controller's state transformation) and of the Lyapunov
    pair X, Y (on the full-information route: 1, 1 and twice the reciprocal condition number
    of its one Lyapunov matrix).

    As a sequence it is that vector (``info[0]``, ``len(info) == 4``, iteration,
    ``np.asarray(info)``); a string key or an attribute reads the synthesis' figures
    (``info["gamma_lower_bound"]``, ``info.step``, ``"riccati" in info``, :meth:`get`,
    :meth:`keys`, :meth:`to_dict`).
    """

    __slots__ = ("_d",)

    def __init__(self, figures: dict[str, Any]) -> None:
        self._d = dict(figures)

    @property
    def rcond(self) -> np.ndarray:
        """The 4-vector, shape (4,)."""
        return np.asarray(self._d["rcond"], dtype=float)

    def __len__(self) -> int:
        return 4

    def __iter__(self) -> Any:
        return iter(self.rcond.tolist())

    def __getitem__(self, key: Any) -> Any:
        if isinstance(key, str):
            return self._d[key]
        return self.rcond[key]

    def __setitem__(self, key: str, value: Any) -> None:
        self._d[key] = value

    def __contains__(self, key: Any) -> bool:
        return key in self._d if isinstance(key, str) else key in self.rcond.tolist()

    def __getattr__(self, name: str) -> Any:
        if name.startswith("_"):
            raise AttributeError(name)
        try:
            return self._d[name]
        except KeyError:
            raise AttributeError(f"HinfInfo has no figure {name!r}") from None

    def __array__(self, dtype: Any = None, copy: Any = None) -> np.ndarray:
        """The rcond vector as an array (``copy`` is accepted for numpy 2 and ignored)."""
        return np.asarray(self._d["rcond"], dtype=dtype)

    def __repr__(self) -> str:
        return (f"HinfInfo(rcond={self.rcond.tolist()}, step={self._d.get('step')!r}, "
                f"gamma={self._d.get('gamma')!r}, gamma_lower_bound={self._d.get('gamma_lower_bound')!r})")

    def get(self, key: str, default: Any = None) -> Any:
        """A figure by name, or ``default``.

        Parameters
        ----------
        key : str
            The figure's name.
        default : object
            Returned when there is no such figure.
        """
        return self._d.get(key, default)

    def keys(self) -> Any:
        """The figures' names."""
        return self._d.keys()

    def items(self) -> Any:
        """``(name, value)`` of every figure."""
        return self._d.items()

    @property
    def summary(self) -> SynthesisSummary:
        """The figures, typed (:class:`~ulmlpv.synthesis.result.SynthesisSummary`)."""
        return SynthesisSummary.from_info(float(self._d["gamma"]), self._d)

    def to_dict(self) -> dict[str, Any]:
        """Every figure as a plain dict (a copy)."""
        return dict(self._d)


def hinfsyn(P: control.StateSpace, nmeas: int, ncon: int, **options: Any
            ) -> tuple[control.StateSpace, control.StateSpace, float, HinfInfo]:
    """Full-order H-infinity output-feedback controller, with a certified bracket on the optimum.

    A regular problem without a pole region (D12 full column rank, D21 full row rank, no
    zero on the imaginary axis) is solved by Glover-Doyle gamma iteration
    (:mod:`ulmlpv.synthesis.dgkf`): a bisection on the two Riccati equations and the
    spectral-radius test, the central controller at ``gamma_backoff`` times the optimum found,
    checked by the same a-posteriori gate as every controller. Singular problems, pole
    regions and a central controller that does not verify go to the LMI pipeline
    (:mod:`ulmlpv.synthesis.core`).

    Parameters
    ----------
    P : control.StateSpace
        Continuous-time generalised plant, inputs ``[w; u]``, outputs ``[z; y]``.
    nmeas : int
        Number of measurements (last outputs of P).
    ncon : int
        Number of control inputs (last inputs of P).
    **options
        See :class:`ulmlpv.synthesis.core.SynthesisOptions` (``gamma_backoff``,
        ``alpha_min``, ``r_max``, ``zeta_min``, ``lyap_bound``, ``tolerances``, ...);
        Two default differently here (:data:`HINFSYN_DEFAULTS`): ``full_information`` is True
        (a plant whose measurement recovers the disturbance is solved by
        :mod:`ulmlpv.synthesis.full_information` first on the LMI route) and
        ``frequency_scaling`` is ``"auto"`` (:mod:`ulmlpv.synthesis.frequency`).
        Only here, not options of the polytopic entry point:
        ``method``: ``"auto"`` (default; as above), ``"riccati"`` (the gamma iteration
        only: a :class:`~ulmlpv.errors.UsageError` for a singular problem or a pole region)
        or ``"lmi"`` (the LMI pipeline; the certified bound is still computed when the
        problem is regular).
        ``riccati_fallback`` (LMI route): ``"failure"`` (default; or ``True``): without a
        pole region, when the LMI pipeline raises, does not verify or certifies only beyond
        ``larger_backoff`` (with a :class:`GammaExcessWarning`), the central Riccati
        controller at the back-offs of :func:`~ulmlpv.synthesis.chain.backoff_ladder` is
        returned instead when it verifies at a lower gamma (``info["step"]`` is
        ``"riccati_central"``); ``"stalled"``: also when the LMI's verified gamma is more
        than 0.5 % above what the back-off from the Riccati optimum gives;
        ``False``: the LMI pipeline alone (its error is raised).

    Returns
    -------
    K : control.StateSpace
        Controller, positive feedback ``u = K y`` (python-control's convention).
    CL : control.StateSpace
        Closed loop from w to z.
    gamma : float
        The certified level: ``||CL||_inf <= gamma``, checked independently of how the
        controller was found (``info["verification"]``). It is ``gamma_backoff`` times the
        optimum found, ``info["gamma_opt"]``, when the first back-off verifies.
    info : HinfInfo
        Reads as python-control's ``rcond`` 4-vector (``info[0]``, ``len(info) == 4``,
        ``np.asarray(info)``) and holds the rest by name (``info["step"]``, ``info.step``):
        ``gamma_opt``, ``step`` (``"riccati_central"`` for the gamma iteration, else the
        LMI chain's step), ``verified``, ``verification`` (closed-loop poles and norm,
        conditioning; LMI margins on the LMI route), ``gamma_lower_bound`` (certified: no
        controller reaches a lower level; regular problems only) and ``gamma_bracket``
        (``lower``, ``upper``, ``certified_by``, or ``why_not``), ``closed_loop_norm`` (the
        achieved norm, beside the certified ``gamma``), ``timings`` (s), and on the LMI
        route ``solves`` and ``attempts``. When the LMI pipeline ran before the gamma
        iteration won, ``lmi`` holds its figures and ``riccati_fallback`` the bisection
        and the back-offs tried.

    Raises
    ------
    InfeasibleError
        No controller exists: a mode no controller can move (unstable or outside the pole
        region, and uncontrollable or unobservable), checked independently of any solver.
    UndecidedError
        The LMI solver found no solution and nothing proves there is none.
    VerificationError
        No controller passed the a-posteriori checks.
    UsageError
        Non-finite data, an unknown option, or ``method="riccati"`` on a problem it does not
        apply to.

    Examples
    --------
    >>> import control as ct
    >>> from ulmlpv.synthesis import hinfsyn
    >>> s = ct.tf("s")
    >>> P = ct.augw(ct.ss(1 / (s + 1)), ct.ss(ct.tf(0.5, 1)), ct.ss(ct.tf(0.1, 1)))
    >>> K, CL, gamma, info = hinfsyn(ct.ss(P), 1, 1)
    >>> bool(info["verified"]), info["step"]
    (True, 'riccati_central')
    >>> bool(info["gamma_lower_bound"] <= gamma <= 1.005 * info["gamma_lower_bound"])
    True
    >>> len(info), bool(info[0] > 0)
    (4, True)
    """
    method = _method(options.pop("method", "auto"))
    mode = _fallback_mode(options.pop("riccati_fallback", "failure"))
    opts = SynthesisOptions.from_kwargs({**HINFSYN_DEFAULTS, **options})
    plant = partition(P, nmeas, ncon)
    check_finite([plant])
    dg = None
    if method != "lmi" and not opts.region.active:
        with limited_blas_threads(opts.blas_threads):  # small dense solves: threads only spin
            dg = central_synthesis(plant, _backoffs(opts), 1.0, opts.verify_rtol, opts.gamma_atol)
    if dg is not None and dg["verified"]:
        res = _fallback_result(dg, {}, None, opts)
        lb = dg["bracket"].get("certified_lower") or 0.0
        if method == "auto" and (dg["attempt"]["backoff"] > opts.gamma_backoff
                                 or dg["gamma"] > excess_limit(opts) * lb):
            res = _lower_with_lmi(plant, opts, res, dg)
    elif method == "riccati":
        raise _riccati_failure(dg)
    else:
        res = _lmi_then_riccati(plant, opts, mode == "stalled", dg) if mode and \
            not opts.region.active else synthesise([plant], opts)
    _certify(res["info"], plant, opts, dg)
    if res["info"].get("step") == STEP and "gamma_excess" in res["info"]:
        lb = res["info"].get("gamma_lower_bound")
        if lb:
            res["info"]["gamma_excess"] += (f"; certified lower bound {lb:.6g}: the optimum lies in "
                                            f"[{lb:.6g}, {res['gamma']:.6g}]")
        warnings.warn(res["info"]["gamma_excess"], GammaExcessWarning, stacklevel=2)
    _warn_returned_gap(res["info"], opts)
    K = res["controllers"][0]
    A, B, C, D = closed_loop_matrices(plant, K)
    import control  # heavy (1.1 s: matplotlib, scipy.signal), needed only here
    CL = control.ss(A, B, C, D)
    info = HinfInfo(res["info"])
    info["closed_loop_norm"] = info["verification"]["vertices"][0].get("norm", np.inf)
    c = info["verification"].get("conditioning", {})
    # M and N come from the balanced split of I - X Y: cond(N) = cond(M)
    # the full-information route has one Lyapunov matrix and no I - X Y to factor (its
    # controller state is the plant-state estimate: cond_M is 1)
    keys = ("cond_M", "cond_M", "cond_X", "cond_Y" if "cond_Y" in c else "cond_X")
    info["rcond"] = np.array([1.0 / c.get(k, np.inf) for k in keys])
    return K.to_statespace(), CL, float(res["gamma"]), info


def _method(value: Any) -> str:
    """The ``method`` option checked: ``"auto"``, ``"riccati"`` or ``"lmi"``."""
    if value not in ("auto", "riccati", "lmi"):
        raise UsageError(f"method must be 'auto', 'riccati' or 'lmi', not {value!r}")
    return str(value)


def _backoffs(opts: SynthesisOptions) -> tuple[float, ...]:
    """The back-offs the central controller is tried at: the LMI chain's, up to its acceptance
    limit ``max_gamma_ratio`` (a level beyond ``larger_backoff`` comes with a
    :class:`GammaExcessWarning`)."""
    return tuple(b for _, b in backoff_ladder(opts))


def _lower_with_lmi(plant: Plant, opts: SynthesisOptions, res: dict[str, Any], dg: dict[str, Any]
                    ) -> dict[str, Any]:
    """The gamma iteration verified only beyond the first back-off (on ill-conditioned plants its
    central controller can miss the level by a few per cent), or its bracket is wider than
    :func:`~ulmlpv.synthesis.chain.excess_limit` (undecided tests pushed its optimum up): the
    LMI pipeline is tried too and
    the lower verified gamma is returned; the LMI's warnings are shown only when it wins."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            lmi = synthesise([plant], opts)
        except (InfeasibleError, UndecidedError, VerificationError) as exc:
            res["info"]["lmi"] = {"failed": f"{type(exc).__name__}: {str(exc)[:300]}"}
            return res
    if not (lmi["info"].get("verified") and lmi["gamma"] < res["gamma"]):
        res["info"]["lmi"] = {k: lmi["info"].get(k) for k in ("gamma", "gamma_opt", "step", "verified")}
        return res
    for m in caught:
        warnings.warn_explicit(m.message, m.category, m.filename, m.lineno)
    lmi["info"]["riccati_fallback"] = {**_summary(dg), "reason": "the LMI route verified a lower gamma"}
    return lmi


def _riccati_failure(dg: dict[str, Any] | None) -> InfeasibleError | VerificationError | UsageError:
    """The error of ``method="riccati"`` when the gamma iteration returned no verified controller."""
    if dg is None:
        return UsageError("method='riccati' has no pole region: give the region to method='lmi' or 'auto'")
    br = dg.get("bracket", {})
    if dg.get("gamma_riccati") is None:
        why = br.get("failed", "no level passes")
        if "not a regular problem" in why or "singular problem" in why or "rank deficient" in why:
            return UsageError(f"method='riccati' needs a regular problem: {why}; use method='lmi' or 'auto'")
        return VerificationError(f"the Riccati existence test passes at no level: {why}",
                                 details={"riccati_fallback": _summary(dg)})
    return VerificationError("no central controller of the back-offs verified: " +
                             "; ".join(a.get("failed", "") for a in dg["attempts"]),
                             details={"riccati_fallback": _summary(dg)})


def _certify(info: dict[str, Any], plant: Plant, opts: SynthesisOptions, dg: dict[str, Any] | None) -> None:
    """Put the certified lower bound on the optimum beside the returned gamma: from the gamma
    iteration's bracket (run here when the LMI route was asked for), or, where that has no
    certificate (a singular problem), the frequency-wise Parrott bound; a bracket still wider
    than :func:`~ulmlpv.synthesis.chain.excess_limit` is tightened by the full-information and
    full-control optima where they prove more (:mod:`ulmlpv.synthesis.lower_bound`);
    ``info["gamma_lower_bound"]`` and ``info["gamma_bracket"]`` (``lower``, ``upper``,
    ``certified_by``)."""
    if dg is None:
        with limited_blas_threads(opts.blas_threads):
            g, br = riccati_optimum(without_d22(plant), float(info.get("gamma") or 1.0), rtol=BISECTION_RTOL,
                                    atol=opts.gamma_atol)
    else:
        g, br = dg.get("gamma_riccati"), dg.get("bracket", {})
    gamma = float(info["gamma"])
    if g is None and not br.get("certified_lower"):
        # no Riccati certificate (a singular problem, or no level passed): the frequency-wise
        # Parrott bound still proves something on every plant
        lb, w = frequency_parrott_bound(plant)
        info["gamma_bracket"] = {"lower": lb, "upper": gamma, "certified_by": "frequency-wise Parrott bound",
                                 "at_frequency": w, "why_not_riccati": br.get("failed", "no certificate")}
    else:
        lb = float(br.get("certified_lower") or 0.0)
        info["gamma_bracket"] = {"lower": lb, "upper": gamma, "certified_by": "riccati", "tests": br.get("tests"),
                                 "unknown": br.get("unknown"), "riccati_optimum": g}
    if gamma > excess_limit(opts) * lb and info.get("verified"):
        # a wide bracket: the full-information and full-control optima bound it too (one side
        # regular is enough)
        fi = full_information_bound(without_d22(plant), gamma)
        if fi > lb:
            lb = fi
            info["gamma_bracket"].update(lower=fi, certified_by=FULL_INFORMATION)
            info["gamma_bracket"].pop("at_frequency", None)  # the Parrott bound's; why_not_riccati stays true
    if lb > 0:
        info["gamma_lower_bound"] = lb
        info["gamma_vs_lower_bound"] = gamma / lb
        if gamma < lb * (1.0 - opts.verify_rtol):
            info["gamma_bracket"]["inconsistent"] = (
                f"a controller verified at {gamma:.6g}, below the certified lower bound {lb:.6g}")


def _warn_returned_gap(info: dict[str, Any], opts: SynthesisOptions) -> None:
    """A :class:`GammaGapWarning` when the *returned* gamma is more than :func:`~ulmlpv.synthesis.chain.excess_limit`
    (or the requested back-off) above the lower bound, on any path (LMI, back-off steps, Riccati
    fallback), unless a gap or excess warning already described this gamma; ``info["gamma_gap"]``
    then holds the message.

    Parameters
    ----------
    info : dict
        The result's information (``gamma``, ``gamma_lower_bound`` when there is one).
    opts : SynthesisOptions
        The options (``gamma_backoff``, ``gap_rtol``).
    """
    lb = info.get("gamma_lower_bound")
    gamma = info.get("gamma")
    if not (isinstance(lb, float) and lb > 0 and isinstance(gamma, float)) or not info.get("verified"):
        return
    if opts.region.active or gamma <= opts.gamma_atol:
        return  # a pole region raises the optimum legitimately; an optimum of ~0
    limit = excess_limit(opts)
    if gamma <= limit * lb or "gamma_gap" in info or "gamma_excess" in info:
        return
    by = (info.get("gamma_bracket") or {}).get("certified_by", "riccati")
    why = "" if by in ("riccati", FULL_INFORMATION) else " (a singular problem: the Riccati certificate does " \
        "not apply, and the frequency-wise Parrott bound is all that is proved)"
    info["gamma_gap"] = (f"returned gamma {gamma:.6g} is {gamma / lb:.4g} x the certified lower bound {lb:.6g} "
                         f"(step {info.get('step')!r}, bound: {by}{why}): the optimum lies in [{lb:.6g}, {gamma:.6g}]; "
                         f"the controller is verified at {gamma:.6g}, a better one may exist")
    warnings.warn(info["gamma_gap"], GammaGapWarning, stacklevel=3)


def _fallback_mode(value: Any) -> str:
    """``""`` (off), ``"failure"`` or ``"stalled"`` from the ``riccati_fallback`` option."""
    if value is False or value is None:
        return ""
    if value is True or value == "failure":
        return "failure"
    if value == "stalled":
        return "stalled"
    raise UsageError(f"riccati_fallback must be False, True, 'failure' or 'stalled', not "
                     f"{value!r}")


def _lmi_then_riccati(plant: Plant, opts: SynthesisOptions, on_stall: bool, tried: dict[str, Any] | None
                      ) -> dict[str, Any]:
    """The LMI pipeline, then :func:`~ulmlpv.synthesis.dgkf.central_synthesis`
    when it raised, did not verify, certified a gamma beyond ``larger_backoff`` (its
    ``gamma_excess``) or (``on_stall``) :func:`~ulmlpv.synthesis.dgkf.stalled`.
    ``tried``: the gamma iteration's result when it already ran (and verified nothing): it is
    reported, not run again.

    The LMI's error is raised again (with ``details["riccati_fallback"]``) when the
    fallback does not verify either; its warnings are shown unless the fallback replaced
    its result (then a gap or excess warning no longer describes what is returned).
    """
    failure: InfeasibleError | UndecidedError | VerificationError | None = None
    res: dict[str, Any] | None = None
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            res = synthesise([plant], opts)
        except (InfeasibleError, UndecidedError, VerificationError) as exc:
            failure = exc
    lmi_ok = res is not None and bool(res["info"].get("verified"))
    reason = ("LMI " + type(failure).__name__ + ": " + str(failure)[:300]) if failure else \
        "LMI result not verified" if not lmi_ok else ""
    # a verified LMI level far above its optimum (a GammaExcessWarning) may be beaten by the
    # central controller's back-offs
    if not reason and res is not None and "gamma_excess" in res["info"]:
        reason = f"LMI gamma_excess: {res['info']['gamma_excess']}"
    # an LMI gamma at the absolute floor gamma_atol (an optimum of ~0) is not a stall
    if on_stall and lmi_ok and res is not None and \
            res["gamma"] > opts.larger_backoff * opts.gamma_atol and \
            stalled(plant, float(res["gamma"]), opts.gamma_backoff):
        reason = f"LMI gamma {res['gamma']:.6g} stalled above the Riccati optimum"
    fb = None
    if reason:
        lmi_info = res["info"] if res is not None else failure.details.get("info", {}) \
            if failure is not None else {}
        guess = lmi_info.get("gamma_opt") or lmi_info.get("gamma_first") or 1.0
        if tried is not None:
            fb = tried
        else:
            with limited_blas_threads(opts.blas_threads):  # 33x33 solves: threads only spin
                fb = central_synthesis(plant, _backoffs(opts), float(guess), opts.verify_rtol, opts.gamma_atol)
        fb["reason"] = reason
        if fb["verified"] and (not lmi_ok or res is None or fb["gamma"] < res["gamma"]):
            ric = failure.details.get("riccati") if failure is not None else \
                lmi_info.get("riccati")
            res = _fallback_result(fb, lmi_info, ric, opts)
            caught = [m for m in caught
                      if not issubclass(m.category, (GammaGapWarning, GammaExcessWarning))]
        elif failure is not None:
            failure.details["riccati_fallback"] = _summary(fb)
    for m in caught:
        warnings.warn_explicit(m.message, m.category, m.filename, m.lineno)
    if res is None:
        assert failure is not None
        raise failure
    if fb is not None and res["info"].get("step") != STEP:
        res["info"]["riccati_fallback"] = _summary(fb)
    return res


def _summary(fb: dict[str, Any]) -> dict[str, Any]:
    """The fallback's report without the controllers (it goes into ``info``)."""
    return {k: v for k, v in fb.items() if k not in ("controller", "controller0")}


def _fallback_result(fb: dict[str, Any], lmi_info: dict[str, Any],
                     ric: dict[str, Any] | None, opts: SynthesisOptions) -> dict[str, Any]:
    """The result dict of :func:`ulmlpv.synthesis.core.synthesise` for the gamma iteration's
    controller: ``gamma_opt`` is the Riccati optimum it backed off from, the LMI's
    figures (when the LMI pipeline ran first) stay under ``lmi``; a back-off beyond
    ``larger_backoff`` is described in ``info["gamma_excess"]`` (:func:`hinfsyn` warns with it
    when this result is returned)."""
    att = fb["attempt"]
    info: dict[str, Any] = {
        "step": STEP, "verified": True, "gamma": fb["gamma"],
        "gamma_opt": fb["gamma_riccati"], "gamma_ratio": att["backoff"],
        "verification": att, "riccati_fallback": _summary(fb),
        "lmi": {k: lmi_info[k] for k in ("gamma_opt", "gamma_first", "first_gamma_solve", "step",
                                          "gamma", "verified", "attempts", "solves", "timings")
                if k in lmi_info},
        "timings": {**lmi_info.get("timings", {}), "riccati_fallback": fb["seconds"]},
        "n_vertices": 1}
    if ric is not None:
        info["riccati"] = ric  # SB10AD's figure, when the cross-check was asked for
    b = att["backoff"]
    if b > excess_limit(opts):
        info["gamma_excess"] = (
            f"step {STEP!r} certifies gamma {fb['gamma']:.6g} = {b:.3g} x the Riccati "
            f"optimum {fb['gamma_riccati']:.6g}; the smaller back-offs failed ("
            f"{'; '.join(a.get('failed', '') for a in fb['attempts'][:-1])})")
    return {"gamma": fb["gamma"], "controllers": [fb["controller"]],
            "controllers0": [fb["controller0"]], "info": info}
