"""The controller boundary: a design result becomes the run-time controller in one call.

:func:`runtime_controller` packs a :class:`~ulmlpv.design.lpv.DesignResult` into the
kernel of :mod:`ulmlpv.design.scheduled` (a :class:`ulmlpv.boundary.Controller`). What the
synthesis fixed is read from the design, never passed again:

* the sample time h is the design's (``DesignResult.h``);
* alpha: a fixed-alpha design runs at its own alpha (a run-time alpha, if given, must
  equal it); a design scheduled over alpha (third parameter ``inv_alpha`` = 1/alpha over
  [1/alpha_hi, 1/alpha_lo]) runs at the run-time alpha, which must lie in that range and
  becomes the frozen third scheduling value rho_3 = 1/alpha; a design whose alpha follows
  the pedal gain (alpha_pct = r b / m, ``DesignResult.alpha`` NaN and no ``inv_alpha``) needs
  the ratio r at run time.

Anything else is a :class:`~ulmlpv.errors.ConfigError` naming both values. The Fliess-Join
iPI baseline has no synthesis: :func:`ip_design` writes its PI as a one-state "design" so
that it goes through the same call.
"""

from __future__ import annotations

import math

import numpy as np

from ulmlpv.design.lpv import DesignResult
from ulmlpv.design.scheduled import GainTables, KernelController, UlmRuntime, pack_params
from ulmlpv.errors import ConfigError
from ulmlpv.ulm.law import alpha_pct

#: Name of the scheduling parameter 1/alpha in a design scheduled over alpha.
INV_ALPHA = "inv_alpha"
#: Vertices of the iPI's (constant) two-parameter box.
_IP_VERTICES = 4


def alpha_range(result: DesignResult) -> tuple[float, float] | None:
    """The alpha range (paper units) a design is scheduled over, or None for a design without it.

    Parameters
    ----------
    result : DesignResult
        The synthesised design; its ``inv_alpha`` row of ``bounds`` is [1/alpha_hi, 1/alpha_lo].
    """
    if INV_ALPHA not in result.rho_names:
        return None
    lo, hi = result.bounds[result.rho_names.index(INV_ALPHA)]
    return 1.0 / hi, 1.0 / lo


def runtime_alpha(result: DesignResult, alpha: float | None, ulm: UlmRuntime) -> tuple[float, float | None]:
    """alpha of the kernel and the frozen scheduling value 1/alpha, checked against the design.

    Parameters
    ----------
    result : DesignResult
        The design the controller runs.
    alpha : float or None
        The run-time alpha (paper units, m/s^2 per full pedal); None takes the design's.
    ulm : UlmRuntime
        The run-time ULM settings (``alpha_gain_ratio`` decides for a gain-following design).

    Returns
    -------
    alpha : float
        The alpha packed into the kernel.
    rho_extra : float or None
        1/alpha for a design scheduled over alpha, else None.

    Raises
    ------
    ConfigError
        The run-time alpha differs from a fixed-alpha design's, lies outside a scheduled
        design's range, is missing for a scheduled design, or the gain-following setting
        does not match the design.
    """
    scheduled = alpha_range(result)
    if scheduled is not None:
        if alpha is None:
            raise ConfigError(f"{result.name}: the design is scheduled over alpha in [{scheduled[0]:g}, "
                              f"{scheduled[1]:g}]; give the run-time alpha")
        i = result.rho_names.index(INV_ALPHA)
        lo, hi = result.bounds[i]
        if not lo <= 1.0 / alpha <= hi:
            raise ConfigError(f"{result.name}: run-time alpha = {alpha:g} lies outside the design's scheduled range "
                              f"[{scheduled[0]:g}, {scheduled[1]:g}]",
                              hint="choose ulm.alpha inside ulm.alpha_range, or widen the range and synthesise again")
        return float(alpha), 1.0 / alpha
    if math.isfinite(result.alpha):
        if ulm.alpha_gain_ratio is not None:
            raise ConfigError(f"{result.name}: the design has the fixed alpha = {result.alpha:g}, but the run-time "
                              f"alpha follows the pedal gain (alpha_gain_ratio = {ulm.alpha_gain_ratio:g})")
        if alpha is not None and alpha != result.alpha:
            raise ConfigError(f"{result.name}: run-time alpha = {alpha:g} differs from the design's alpha = "
                              f"{result.alpha:g}", hint="synthesise again at this alpha, or schedule alpha")
        return float(result.alpha), None
    if ulm.alpha_gain_ratio is None:
        raise ConfigError(f"{result.name}: the design has no fixed alpha and is not scheduled over alpha (its "
                          "alpha follows the pedal gain); give alpha_gain_ratio at run time")
    return (1.0 if alpha is None else float(alpha)), None


def runtime_controller(result: DesignResult, tables: GainTables, *, ulm: UlmRuntime | None = None,
                       alpha: float | None = None, name: str | None = None, add_ff: bool = False,
                       band: float = 0.5, u_floor: float = 5.0, u_nomref=None,
                       gain_tau: float = 0.0) -> KernelController:
    """The run-time controller of a design: u = u_LPV + u_ULM + c_add u_nomref (:mod:`ulmlpv.design.scheduled`).

    Parameters
    ----------
    result : DesignResult
        Vertex controllers (input filter included), box, sample time h (s) and alpha of the synthesis.
    tables : GainTables
        Pedal-to-force gain tables for the run-time scheduling, N per % pedal.
    ulm : UlmRuntime or None
        The ULM's run-time settings; None runs the LPV part alone.
    alpha : float or None
        Run-time alpha (paper units), checked against the design (:func:`runtime_alpha`); None:
        the design's. Ignored without ``ulm``.
    name : str or None
        Label in logs and tables (default ``result.name``).
    add_ff : bool
        Add the nominal feedforward u_nomref to the command (c_add = 1).
    band : float
        Hysteresis half-width of the throttle / brake scheduling side, % pedal.
    u_floor : float
        Pedal below which the gain tables are read at the floor, %.
    u_nomref : callable or None
        ``u_nomref(profile) -> (n,)`` nominal reference pedal (%) at the controller rate;
        None when the controller uses no u_nomref.
    gain_tau : float
        Lag on falls of the pedal gain b that schedules the LPV matrices, s (rises at once; 0: none).

    Raises
    ------
    ConfigError
        The run-time alpha does not fit the design (:func:`runtime_alpha`).
    """
    a, rho_extra = runtime_alpha(result, alpha, ulm) if ulm is not None else (1.0, None)
    p = pack_params(result.vertex_controllers, tables, h=result.h, ulm=ulm, alpha=a, rho_extra=rho_extra,
                    add_ff=add_ff, band=band, u_floor=u_floor, gain_tau=gain_tau)
    return KernelController(name or result.name, result.h, p, u_nomref)


def ip_design(kp: float, ki: float, alpha: float, h: float) -> DesignResult:
    """The Fliess-Join iPI's PI part as a design: x' = e, u = (K_I x + K_P e) / alpha_pct, the same at every rho.

    With the ULM in its "disturbance" form and no u_nomref the kernel then computes
    u = G[u] + (a_ref - a_m + K_P e + K_I int e) / alpha_pct, the original iP law.

    Parameters
    ----------
    kp : float
        Proportional gain K_P, 1/s (m/s^2 per m/s of error).
    ki : float
        Integral gain K_I, 1/s^2.
    alpha : float
        alpha of the law, paper units (m/s^2 per full pedal).
    h : float
        Controller sample time, s.
    """
    ap = alpha_pct(alpha)
    nv = _IP_VERTICES
    bounds = np.array([[0.0, 1.0], [0.0, 1.0]])
    return DesignResult(name="ip", AK=np.zeros((nv, 1, 1)), BK=np.ones((nv, 1, 1)), CK=np.full((nv, 1, 1), ki / ap),
                        DK=np.full((nv, 1, 1), kp / ap), rho_vertices=np.array([[0, 0], [0, 1], [1, 0], [1, 1]], float),
                        rho_names=["b", "P_d"], bounds=bounds, gamma=float("nan"), alpha=float(alpha), h=float(h),
                        tau_in=0.0)
