"""LTI H-infinity synthesis by LMIs, with the signature of ``control.hinfsyn``."""

from __future__ import annotations

import warnings
from typing import TYPE_CHECKING, Any

import numpy as np

from ulmlpv.errors import InfeasibleError, UsageError, VerificationError
from ulmlpv.synthesis.blas_threads import limited_blas_threads
from ulmlpv.synthesis.chain import GAMMA_EXCESS_TOLERANCE, GammaExcessWarning, backoff_ladder
from ulmlpv.synthesis.core import GammaGapWarning, SynthesisOptions, synthesise
from ulmlpv.synthesis.plant import Plant, partition
from ulmlpv.synthesis.riccati_fallback import STEP, riccati_fallback, stalled
from ulmlpv.synthesis.verify import closed_loop_matrices

if TYPE_CHECKING:
    import control

__all__ = ["hinfsyn", "HinfInfo"]


class HinfInfo(dict):
    """The ``info`` dict, which also reads as python-control's ``rcond`` 4-vector.

    ``control.hinfsyn`` returns ``rcond``: reciprocal condition estimates of the control
    and measurement transformations and of the X and Y Riccati solutions. The LMI route
    has no Riccati equations; its analogues are the reciprocal condition numbers of the
    factors M, N of ``I - X Y`` (the controller's state transformation) and of the
    Lyapunov pair X, Y (on the full-information route: 1, 1 and twice the reciprocal
    condition number of its one Lyapunov matrix). ``np.asarray(info)`` (and so ``np.testing.assert_allclose``, or
    ``mixsyn``'s ``info[1]``) gives ``info["rcond"]``; everything else is the dict.
    """

    def __array__(self, dtype: Any = None, copy: Any = None) -> np.ndarray:
        """``info["rcond"]`` as an array (``copy`` is accepted for numpy 2 and ignored)."""
        return np.asarray(self["rcond"], dtype=dtype)


def hinfsyn(P: control.StateSpace, nmeas: int, ncon: int, **options: Any
            ) -> tuple[control.StateSpace, control.StateSpace, float, HinfInfo]:
    """Full-order H-infinity output-feedback controller by LMIs.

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
        ``full_information`` defaults to True here (a plant whose measurement recovers
        the disturbance is solved by :mod:`ulmlpv.synthesis.full_information` first) and
        ``frequency_scaling`` to ``"auto"`` (:mod:`ulmlpv.synthesis.frequency`).
        ``riccati_fallback`` (only here, not an option of the polytopic entry point):
        ``"failure"`` (default; or ``True``): without a pole region, when the LMI
        pipeline raises, does not verify or certifies only beyond ``larger_backoff``
        (with a :class:`GammaExcessWarning`), the central Riccati controller at the
        back-offs from the Riccati optimum (:mod:`ulmlpv.synthesis.riccati_fallback`;
        those of :func:`~ulmlpv.synthesis.chain.backoff_ladder`, the ones beyond
        ``larger_backoff`` with a :class:`GammaExcessWarning`), through the same
        verification gate, is returned instead when it verifies at a lower gamma
        (``info["step"]`` is ``"riccati_central"``); ``"stalled"``: also when the LMI's verified gamma is more
        than 0.5 % above what the back-off from the Riccati optimum gives (one existence
        test decides; the LMI controller is replaced only by a lower verified gamma);
        ``False``: the LMI pipeline alone (its error is raised).

    Returns
    -------
    K : control.StateSpace
        Controller, positive feedback ``u = K y`` (python-control's convention).
    CL : control.StateSpace
        Closed loop from w to z.
    gamma : float
        The certified level: ``||CL||_inf <= gamma`` by the LMIs, and checked
        independently (``info["verification"]``). It is ``gamma_backoff`` times the LMI
        optimum ``info["gamma_opt"]`` when the first step of the chain wins.
    info : HinfInfo (a dict)
        ``gamma_opt``, ``step`` (which step of the fallback chain won), ``verified``,
        ``verification`` (LMI margins, closed-loop poles and norm, conditioning),
        ``solves`` (status and iterations of each solver call), ``timings`` (s),
        ``attempts``, ``closed_loop_norm`` (the achieved norm, beside the certified
        ``gamma``), ``gamma_lower_bound`` (SB10AD's optimum, when slycot is installed),
        ``rcond`` (see :class:`HinfInfo`: as an array, ``info`` is this 4-vector, the one
        place where python-control returns something else). When the Riccati fallback
        won (``step == "riccati_central"``), ``gamma_opt`` is the Riccati optimum it
        backed off from, ``lmi`` holds the LMI pipeline's figures and
        ``riccati_fallback`` the bisection and the back-offs tried; ``rcond`` is then
        that of ``I - Y X / gamma**2`` (twice) and of the Riccati X, Y.

    Raises
    ------
    InfeasibleError
        The LMIs have no solution.
    VerificationError
        No controller of the fallback chain passed the a-posteriori checks.
    """
    mode = _fallback_mode(options.pop("riccati_fallback", "failure"))
    opts = SynthesisOptions.from_kwargs({"full_information": True,
                                         "frequency_scaling": "auto", **options})
    plant = partition(P, nmeas, ncon)
    res = _lmi_then_riccati(plant, opts, mode == "stalled") if mode and \
        not opts.region.active else synthesise([plant], opts)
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


#: The returned gamma may exceed the lower bound by this factor (or by the requested back-off,
#: when that is larger) before :func:`_warn_returned_gap` says so.
RETURNED_GAP_LIMIT = 1.005


def _warn_returned_gap(info: dict[str, Any], opts: SynthesisOptions) -> None:
    """A :class:`GammaGapWarning` when the *returned* gamma is more than :data:`RETURNED_GAP_LIMIT`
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
    if (info.get("riccati") or {}).get("inconsistent") or gamma <= opts.gamma_atol:
        return  # the bound is not the optimum of this plant, or the optimum is ~0
    limit = max(RETURNED_GAP_LIMIT, opts.gamma_backoff * (1.0 + opts.gap_rtol))
    if gamma <= limit * lb or "gamma_gap" in info or "gamma_excess" in info:
        return
    info["gamma_gap"] = (f"returned gamma {gamma:.6g} is {gamma / lb:.4g} x the lower bound {lb:.6g} (SB10AD's "
                         f"Riccati optimum of the same problem), step {info.get('step')!r}: the synthesis stopped "
                         f"short of the optimum on this realisation; the controller is verified at {gamma:.6g}, "
                         f"but a better one exists")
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


def _lmi_then_riccati(plant: Plant, opts: SynthesisOptions, on_stall: bool) -> dict[str, Any]:
    """The LMI pipeline, then :func:`~ulmlpv.synthesis.riccati_fallback.riccati_fallback`
    when it raised, did not verify, certified a gamma beyond ``larger_backoff`` (its
    ``gamma_excess``) or (``on_stall``) :func:`~ulmlpv.synthesis.riccati_fallback.stalled`.

    The LMI's error is raised again (with ``details["riccati_fallback"]``) when the
    fallback does not verify either; its warnings are shown unless the fallback replaced
    its result (then a gap or excess warning no longer describes what is returned).
    """
    failure: InfeasibleError | VerificationError | None = None
    res: dict[str, Any] | None = None
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            res = synthesise([plant], opts)
        except (InfeasibleError, VerificationError) as exc:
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
        # the LMI chain's back-offs, up to its acceptance limit max_gamma_ratio (a verified
        # level beyond larger_backoff comes with a GammaExcessWarning, as in the LMI chain)
        backoffs = tuple(b for _, b in backoff_ladder(opts))
        with limited_blas_threads(opts.blas_threads):  # 33x33 solves: threads only spin
            fb = riccati_fallback(plant, backoffs, float(guess), opts.verify_rtol)
        fb["reason"] = reason
        if fb["verified"] and (not lmi_ok or res is None or fb["gamma"] < res["gamma"]):
            ric = failure.details.get("riccati") if failure is not None else \
                lmi_info.get("riccati")
            res = _fallback_result(fb, lmi_info, ric)
            caught = [m for m in caught
                      if not issubclass(m.category, (GammaGapWarning, GammaExcessWarning))]
            b = fb["attempt"]["backoff"]
            if b > opts.larger_backoff * GAMMA_EXCESS_TOLERANCE:
                res["info"]["gamma_excess"] = (
                    f"step {STEP!r} certifies gamma {fb['gamma']:.6g} = {b:.3g} x the Riccati "
                    f"optimum {fb['gamma_riccati']:.6g}; the smaller back-offs failed ("
                    f"{'; '.join(a.get('failed', '') for a in fb['attempts'][:-1])})")
                warnings.warn(res["info"]["gamma_excess"], GammaExcessWarning, stacklevel=3)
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
                     ric: dict[str, Any] | None) -> dict[str, Any]:
    """The result dict of :func:`ulmlpv.synthesis.core.synthesise` for the fallback's
    controller: ``gamma_opt`` is the Riccati optimum it backed off from, the LMI's
    figures stay under ``lmi``."""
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
        info["riccati"] = ric
        lb = ric.get("lower_bound")
        if lb is not None and lb > 0:
            info["gamma_lower_bound"] = lb
            info["gamma_opt_vs_lower_bound"] = info["gamma_opt"] / lb
            info["gamma_vs_lower_bound"] = info["gamma"] / lb
    return {"gamma": fb["gamma"], "controllers": [fb["controller"]],
            "controllers0": [fb["controller0"]], "info": info}
