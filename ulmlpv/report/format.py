"""Cells and tables: how one number, interval or reduction is written, and one markdown table writer.

Every renderer of :mod:`ulmlpv.report` writes its cells with these functions, so that a
reduction reads the same in the terminal table, the rich table, ``report.md`` and the
robustness table.
"""

from __future__ import annotations

import math

from ulmlpv.report.fields import MIN_CI_RUNS, reduction_key


def ci_text(lo, hi, n: int | None) -> str:
    """An interval for a table: "[lo, hi]", "n/a (n runs)" below MIN_CI_RUNS, else "undefined".

    Parameters
    ----------
    lo, hi : float or None
        The interval's bounds (%); None or NaN when undefined.
    n : int or None
        Runs behind the interval.
    """
    if n is not None and n < MIN_CI_RUNS:
        return f"n/a ({n} run{'s' if n != 1 else ''})"
    if lo is None or hi is None or not (math.isfinite(lo) and math.isfinite(hi)):
        return "[CI undefined: too few events]"
    return f"[{lo:+.1f}, {hi:+.1f}]"


def reduction_cell(red: dict | None, m: str) -> str:
    """A reduction with its interval, e.g. "+38.0 % [+30.1, +44.2]"; the block's note for MAE, else "n/a";
    ", not a result" after an invalid one (a side oscillated), with the note for MAE.

    Parameters
    ----------
    red : dict or None
        A ``reduction_vs_<baseline>`` block.
    m : str
        The metric.
    """
    if not red or red.get(m) is None:
        return (red or {}).get("note", "n/a") if m == "mae" else "n/a"
    ci = ci_text(red.get(m + "_ci_low"), red.get(m + "_ci_high"), red.get(m + "_n", red.get("n_runs")))
    if red.get("valid") is False:  # against (or of) a limit cycle: shown, but not a result
        return f"{red[m]:+.1f} % {ci}, not a result" + (f" ({red['note']})" if m == "mae" and red.get("note") else "")
    return f"{red[m]:+.1f} % {ci}"


def effort_cell(red: dict | None) -> str:
    """LPV+ULM's effort over the baseline's, e.g. "pedal x1.20, switches x0.95".

    Parameters
    ----------
    red : dict or None
        A ``reduction_vs_<baseline>`` block.
    """
    r = (red or {}).get("pedal_activity_ratio")
    s = (red or {}).get("switches_ratio")
    return ("pedal x" + (f"{r:.2f}" if r is not None else "n/a") + ", switches x"
            + (f"{s:.2f}" if s is not None else "n/a"))


def matched_cell(v: dict | None, key: str = "mae_baseline_at_effort") -> str:
    """An effort-matched reduction (:mod:`ulmlpv.experiments.effort`) with the MAE it is taken at.

    Parameters
    ----------
    v : dict or None
        The matched reduction (``reduction``, ``key``, ``pedal_range``).
    key : str
        Which MAE the reduction is taken at: the baseline's at LPV+ULM's activity
        (``mae_baseline_at_effort``) or LPV+ULM's at the baseline's (``mae_ulm_at_effort``).
    """
    if not v:
        return "n/a"
    if v["reduction"] is None:
        rng = v.get("pedal_range")
        return (f"n/a (outside the swept pedal-activity range {rng[0]:.0f}-{rng[1]:.0f} %/s)" if rng else "n/a")
    who = "baseline" if key == "mae_baseline_at_effort" else "LPV+ULM"
    return f"{v['reduction']:+.1f} % ({who} MAE {v[key]:.4f} m/s at equal pedal activity)"


def metric_value(m: str, v: float | None) -> str:
    """A metric mean as a table shows it (4 significant digits): the band fraction in %, "diverged" for no value.

    Parameters
    ----------
    m : str
        The metric (``outside_band`` is a fraction, shown in %).
    v : float or None
        The mean; None when every run diverged.
    """
    if v is None:
        return "diverged"
    return f"{(100 * v if m == 'outside_band' else v):.4g}"


def bases(res: dict) -> list[str]:
    """The baselines of a comparison result that have a reduction block.

    Parameters
    ----------
    res : dict
        A comparison result (``controllers``, ``reduction_vs_<b>``).
    """
    return [b for b in res["controllers"][1:] if reduction_key(b) in res]


def md_row(cells) -> str:
    """One markdown table row.

    Parameters
    ----------
    cells : iterable
        The cells, each written with ``str``.
    """
    return "| " + " | ".join(str(c) for c in cells) + " |"


def md_table(header, rows) -> list[str]:
    """A markdown table as lines: header, rule, rows.

    Parameters
    ----------
    header : sequence of str
        Column titles.
    rows : iterable of sequences
        The cells of each row.
    """
    return [md_row(header), "|" + "---|" * len(header), *(md_row(r) for r in rows)]
