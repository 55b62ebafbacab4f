"""Glover-Doyle (DGKF) gamma iteration: the central Riccati controller, backed off from the
Riccati optimum, with a certified bracket on the optimum.

:func:`ulmlpv.synthesis.hinfsyn` takes this route first for a regular LTI problem without a
pole region (D12 full column rank, D21 full row rank, no zero on the imaginary axis: the
conditions of :func:`ulmlpv.synthesis.central.normalise` and
:func:`ulmlpv.synthesis.central.regular`), and as the LMI pipeline's fallback when that
raised, returned an unverified controller, or stalled (:func:`stalled`). The level is found
by a geometric bisection on the Riccati existence test
(:func:`ulmlpv.synthesis.central.riccati_optimum`), which also returns a *certified* lower
bound: the highest level at which the test failed by more than its error estimate. Then the
central controller (:func:`ulmlpv.synthesis.central.controller_at`) is built at::

    gamma = b * gamma_riccati,   b in (gamma_backoff, widened_backoff, larger_backoff)

and the first whose closed loop passes the same a-posteriori gate as every LMI controller
(:func:`ulmlpv.synthesis.verify.check_closed_loop`: stable, ``||T_zw||_inf <= gamma (1 +
verify_rtol)``) is returned. Nothing of the Riccati computation is trusted beyond that gate.
"""

from __future__ import annotations

import logging
import time
from typing import Any

from ulmlpv.errors import NumericalError
from ulmlpv.synthesis.central import controller_candidates, existence, riccati_optimum
from ulmlpv.synthesis.chain import without_d22
from ulmlpv.synthesis.lower_bound import frequency_parrott_bound, full_information_bound
from ulmlpv.synthesis.plant import Plant
from ulmlpv.synthesis.reconstruct import d22_transform
from ulmlpv.synthesis.verify import check_closed_loop

__all__ = ["stalled", "central_synthesis", "frozen_lower_bound", "REPLACE_GAIN", "BISECTION_RTOL", "STEP"]

#: The LMI result counts as stalled when the Riccati test passes at a level this fraction
#: below ``gamma / gamma_backoff`` (0.5 %: a result that far above the optimum is worth replacing).
REPLACE_GAIN = 0.005
#: Relative width of the bracket at which the bisection stops (below any back-off).
BISECTION_RTOL = 1e-6
#: ``info["step"]`` of a controller from this route.
STEP = "riccati_central"
#: The synthesis' progress logger (the LMI chain's, :data:`ulmlpv.synthesis.chain.LOG`).
LOG = logging.getLogger("ulmlpv.synthesis")


def stalled(plant: Plant, gamma: float, backoff: float) -> bool:
    """Whether a controller exists at ``gamma / (backoff (1 + REPLACE_GAIN))``.

    One existence test (two Riccati equations): True says the LMI result ``gamma``
    (certified at ``backoff`` times its optimum) is more than :data:`REPLACE_GAIN` above
    what the same back-off from the Riccati optimum would give.

    Parameters
    ----------
    plant : Plant
        Original coordinates, D22 as given.
    gamma : float
        The LMI pipeline's verified gamma.
    backoff : float
        ``gamma_backoff`` of the options.
    """
    if not gamma > 0:
        return False
    return existence(without_d22(plant), gamma / (backoff * (1.0 + REPLACE_GAIN)))[2] is not None


def central_synthesis(plant: Plant, backoffs: tuple[float, ...], guess: float,
                      verify_rtol: float, atol: float = 0.0) -> dict[str, Any]:
    """Bisection, central controller at each back-off in turn, the gate; the first that passes.

    Parameters
    ----------
    plant : Plant
        Original coordinates, D22 as given (restored by
        :func:`ulmlpv.synthesis.reconstruct.d22_transform`).
    backoffs : tuple of float
        Multiples of the Riccati optimum tried in turn (the options' back-offs).
    guess : float
        Start of the bisection (the LMI's gamma when there is one), > 0.
    verify_rtol : float
        Slack of the norm check (the options' ``verify_rtol``).
    atol : float
        Absolute floor of the bisection (the options' ``gamma_atol``): an optimum below it is
        reported as ``atol`` and every back-off targets at least ``atol``.

    Returns
    -------
    dict
        ``verified`` (bool), ``gamma_riccati`` (upper end of the final bracket, or None),
        ``bracket`` (the bisection's report; ``certified_lower`` is a proved lower bound on
        the optimum), ``attempts`` (per back-off: ``backoff``,
        ``gamma``, ``existence`` report, ``vertices`` (the gate's figures) or ``failed``),
        ``seconds``; when verified also ``gamma``, ``controller``
        (:class:`ControllerMatrices`, D22 restored), ``controller0`` (before that),
        ``attempt`` (the winning one; ``candidate`` says which of
        :func:`~ulmlpv.synthesis.central.controller_candidates` passed, ``balanced`` whether
        in :func:`~ulmlpv.synthesis.central.schur_balanced` coordinates, tried when the given
        ones give no controller that passes).
    """
    t0 = time.perf_counter()
    P0 = without_d22(plant)
    out: dict[str, Any] = {"verified": False, "attempts": []}
    g_ric, bracket = riccati_optimum(P0, guess, rtol=BISECTION_RTOL, atol=atol)
    out.update(gamma_riccati=g_ric, bracket=bracket)
    LOG.info("riccati bisection: %d tests, optimum gamma %.5g, certified lower bound %.5g",
             bracket.get("tests", 0), g_ric if g_ric is not None else float("nan"),
             bracket.get("certified_lower") or 0.0)
    for b in backoffs:
        if g_ric is None:  # no level up to the bisection's ceiling
            break
        gamma = max(b * g_ric, atol)
        att: dict[str, Any] = {"step": STEP, "backoff": b, "gamma": gamma}
        out["attempts"].append(att)
        failures: list[str] = []
        for balanced in (False, True):  # the given coordinates, then the Schur-balanced ones
            candidates, rep = controller_candidates(P0, gamma, balanced=balanced)
            if not balanced:
                att["existence"] = rep
                att["conditioning"] = rep.get("conditioning", {})
            if not candidates:
                failures.append(rep.get("failed") or "existence test failed")
                continue
            for k, K0 in enumerate(candidates):
                try:
                    K = d22_transform(K0, plant.D22)
                except NumericalError as exc:
                    failures.append(f"D22 transformation: {exc}")
                    continue
                chk = check_closed_loop(plant, K, gamma, rtol=verify_rtol)
                att.update(vertices=[chk.record()], candidate=k, balanced=balanced,
                           controller_poles_max_modulus=K.max_pole_modulus(), verified=chk.ok)
                LOG.info("step %s: gamma %.5g %s", STEP, gamma, "verified" if chk.ok else "rejected")
                if chk.ok:
                    out.update(verified=True, gamma=gamma, controller=K, controller0=K0, attempt=att)
                    break
                failures.append(f"closed loop {chk.failure()}")
            if out["verified"]:
                break
        if out["verified"]:
            break
        att["failed"] = failures[0] if len(set(failures)) == 1 else "; ".join(dict.fromkeys(failures))
    out["seconds"] = time.perf_counter() - t0
    return out


def frozen_lower_bound(plants: list[Plant], atol: float = 0.0, upper: float | None = None) -> float | None:
    """The largest certified lower bound of the plants' LTI optima (:func:`riccati_optimum`, or
    for a singular plant the larger of
    :func:`~ulmlpv.synthesis.lower_bound.frequency_parrott_bound` and, with ``upper``,
    :func:`~ulmlpv.synthesis.lower_bound.full_information_bound`): a lower bound on any gamma a
    polytopic or gridded design certifies, since its closed loop frozen at each vertex or grid
    point has a norm at most that gamma.

    Parameters
    ----------
    plants : list of Plant
        The frozen plants (original coordinates, D22 as given).
    atol : float
        The bisection's absolute floor (``gamma_atol``).
    upper : float, optional
        A level every frozen plant is known to reach (the design's gamma).

    Returns
    -------
    float or None
        None when nothing is proved above 0.
    """
    best: float | None = None
    for P in plants:
        _, br = riccati_optimum(without_d22(P), 1.0, rtol=BISECTION_RTOL, atol=atol)
        lb = br.get("certified_lower")
        if not lb:  # singular: the weaker proofs
            lb = frequency_parrott_bound(P)[0]
            if upper:
                lb = max(lb, full_information_bound(without_d22(P), upper))
        if lb:
            best = max(best or 0.0, float(lb))
    return best
