"""The typed figures of a synthesis result: what a caller reads, whichever route produced it.

:func:`~ulmlpv.synthesis.hinfsyn`, :func:`~ulmlpv.synthesis.hinfsyn_polytopic` and
:func:`~ulmlpv.synthesis.hinfsyn_grid` each return their route's full record as a mapping
(``info``: every step tried, every solve, the verification's figures); ``.summary`` on each
result is this module's :class:`SynthesisSummary`, the few figures a caller acts on, typed.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

__all__ = ["SynthesisSummary"]


@dataclass(frozen=True)
class SynthesisSummary:
    """The figures of a synthesis result.

    Parameters
    ----------
    gamma : float
        The H-infinity level the returned controller(s) are certified and verified at.
    gamma_opt : float or None
        The optimum the controller backed off from (the gamma iteration's or the LMIs').
    gamma_lower_bound : float or None
        A certified lower bound on the optimum (no controller reaches a lower level), when one
        was proved; ``certified_by`` says how.
    certified_by : str or None
        ``"riccati"`` (a failure of the Riccati existence test) or ``"frequency-wise Parrott
        bound"``; None without a bound.
    verified : bool
        Every closed loop passed the independent gate (stability and norm).
    step : str or None
        The step that returned the controller (``riccati_central``, ``backoff``, ...).
    closed_loop_norm : float or None
        The independently computed H-infinity norm of the closed loop (LTI results).
    seconds : float or None
        Wall time of the synthesis, s (None where the route does not time itself).
    solves : int
        Conic solves (0 on the gamma iteration).
    warnings : tuple of str
        The gap or excess warnings issued for this result, in words.
    timings : Mapping
        Seconds per stage (``gamma_solver``, ``verify``, ...).

    Examples
    --------
    >>> import control as ct
    >>> from ulmlpv.synthesis import hinfsyn
    >>> s = ct.tf("s")
    >>> P = ct.augw(ct.ss(200 / ((10 * s + 1) * (0.05 * s + 1) ** 2)), ct.ss((s / 1.5 + 10) / (s + 1e-3)),
    ...             ct.ss(ct.tf(1, 1)))
    >>> sm = hinfsyn(P, 1, 1)[3].summary
    >>> sm.step, sm.verified, sm.certified_by, round(sm.gamma / sm.gamma_lower_bound, 4)
    ('riccati_central', True, 'riccati', 1.003)
    """

    gamma: float
    gamma_opt: float | None
    gamma_lower_bound: float | None
    certified_by: str | None
    verified: bool
    step: str | None
    closed_loop_norm: float | None
    seconds: float | None
    solves: int
    warnings: tuple[str, ...] = ()
    timings: Mapping[str, float] = field(default_factory=dict)

    @classmethod
    def from_info(cls, gamma: float, info: Mapping[str, Any]) -> SynthesisSummary:
        """The summary of a route's record.

        Parameters
        ----------
        gamma : float
            The result's gamma.
        info : Mapping
            The route's record (``info`` of a result).

        Returns
        -------
        SynthesisSummary
        """
        bracket = info.get("gamma_bracket") or {}
        timings = {k: float(v) for k, v in (info.get("timings") or {}).items() if isinstance(v, (int, float))}
        lb = info.get("gamma_lower_bound")
        norm = info.get("closed_loop_norm")
        return cls(
            gamma=float(gamma),
            gamma_opt=_number(info.get("gamma_opt")),
            gamma_lower_bound=_number(lb),
            certified_by=bracket.get("certified_by") if lb is not None else None,
            verified=bool(info.get("verified")),
            step=info.get("step"),
            closed_loop_norm=_number(norm),
            seconds=timings.get("total", _number(info.get("seconds"))),
            solves=len(info.get("solves") or ()),
            warnings=tuple(str(info[k]) for k in ("gamma_gap", "gamma_excess") if info.get(k)),
            timings=timings,
        )


def _number(value: Any) -> float | None:
    return None if value is None else float(value)
