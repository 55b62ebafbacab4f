"""Effort-matched comparison: a baseline's MAE at the pedal activity LPV+ULM uses.

A controller's weight sweep gives points (PA_i, MAE_i): pedal activity mean |du/dt| (%/s)
and mean absolute tracking error (m/s). Its *frontier* is the set of points not dominated
(no other point has both less activity and less error), sorted by activity. The baseline's
error at activity PA is the piecewise-linear interpolation of MAE over the frontier at PA::

    MAE_b(PA) = MAE_i + (PA - PA_i) (MAE_{i+1} - MAE_i) / (PA_{i+1} - PA_i),  PA_i <= PA <= PA_{i+1}

and the effort-matched reduction is ``100 (1 - MAE_ULM / MAE_b(PA_ULM))``; read the other way,
LPV+ULM's own curve over alpha at the baseline's activity gives ``100 (1 - MAE_ULM(PA_b) / MAE_b)``
(:func:`matched_at_baseline`). Outside the
frontier's activity range there is no interpolation (no extrapolation either): the result is
None with the range, so a reduction bought with more effort than any baseline point used is
never reported as if it were matched.
"""

from __future__ import annotations

import numpy as np


def frontier(pedal, mae) -> tuple[np.ndarray, np.ndarray]:
    """The non-dominated points, sorted by pedal activity (%/s, m/s; shapes (n,) -> (m,)).

    Parameters
    ----------
    pedal : array_like, shape (n,)
        Pedal activity of each point (%/s).
    mae : array_like, shape (n,)
        MAE of each point (m/s).
    """
    pts = sorted(zip(np.asarray(pedal, float), np.asarray(mae, float)))
    fx, fy = [], []
    for x, y in pts:
        if not fy or y < fy[-1]:
            fx.append(x)
            fy.append(y)
    return np.array(fx), np.array(fy)


def mae_at_effort(pedal, mae, effort: float) -> float | None:
    """The frontier's MAE at pedal activity ``effort`` (%/s), or None outside its range.

    Parameters
    ----------
    pedal : array_like, shape (n,)
        Pedal activity of each point (%/s).
    mae : array_like, shape (n,)
        MAE of each point (m/s).
    effort : float
        The pedal activity to read the frontier at (%/s).
    """
    fx, fy = frontier(pedal, mae)
    if fx.size == 0 or effort < fx[0] or effort > fx[-1]:
        return None
    return float(np.interp(effort, fx, fy))


def matched_reduction(pedal, mae, ulm_pedal: float, ulm_mae: float) -> dict:
    """Reduction of LPV+ULM against a baseline's frontier at LPV+ULM's own pedal activity.

    Returns ``{"mae_baseline_at_effort", "reduction", "pedal_range"}``; the first two None when
    LPV+ULM's activity is outside the range the baseline's sweep covers.

    Parameters
    ----------
    pedal : array_like, shape (n,)
        The baseline's pedal activity over its sweep (%/s).
    mae : array_like, shape (n,)
        The baseline's MAE over its sweep (m/s).
    ulm_pedal : float
        LPV+ULM's pedal activity (%/s).
    ulm_mae : float
        LPV+ULM's MAE (m/s).
    """
    fx, _ = frontier(pedal, mae)
    m = mae_at_effort(pedal, mae, ulm_pedal)
    return {"mae_baseline_at_effort": m,
            "reduction": None if m is None or m <= 0 else 100.0 * (1.0 - ulm_mae / m),
            "pedal_range": [float(fx[0]), float(fx[-1])] if fx.size else None}


def matched_at_baseline(ulm_pedal, ulm_mae, base_pedal: float, base_mae: float) -> dict:
    """Reduction of LPV+ULM's frontier (over alpha) against one baseline point, at the baseline's activity.

    Returns ``{"mae_ulm_at_effort", "reduction", "pedal_range"}`` (None outside LPV+ULM's range).

    Parameters
    ----------
    ulm_pedal : array_like, shape (n,)
        LPV+ULM's pedal activity over alpha (%/s).
    ulm_mae : array_like, shape (n,)
        LPV+ULM's MAE over alpha (m/s).
    base_pedal : float
        The baseline's pedal activity (%/s).
    base_mae : float
        The baseline's MAE (m/s).
    """
    fx, _ = frontier(ulm_pedal, ulm_mae)
    m = mae_at_effort(ulm_pedal, ulm_mae, base_pedal)
    return {"mae_ulm_at_effort": m,
            "reduction": None if m is None or base_mae <= 0 else 100.0 * (1.0 - m / base_mae),
            "pedal_range": [float(fx[0]), float(fx[-1])] if fx.size else None}
