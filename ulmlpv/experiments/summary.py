"""The numbers of a comparison: per-controller means and LPV+ULM's reductions against each baseline.

Over one group of runs (paired by position within each controller: every controller ran
the same profiles with the same noise)::

    metrics[c][m]     = mean over c's non-diverged runs of m          (m in METRICS)
    reduction_vs_b[m] = 1 - mean(m_lpv_ulm) / mean(m_b)  in %, with a paired bootstrap CI
                        (:func:`ulmlpv.experiments.statistics.reduction`), m a tracking metric
    reduction_vs_b[m_ratio] = mean(m_lpv_ulm) / mean(m_b),  m an effort metric

No reduction is computed when either side diverged in any run of the group (a note says
so). A reduction is ``valid`` only when neither side oscillated in any run of the group either
(:data:`~ulmlpv.experiments.tasks.OSCILLATION_SWITCH_RATE`): one against, or of, a limit cycle
is kept for inspection, marked invalid with a note, and fails ``compare --fail-below``. Used by
``compare`` (the random profiles, and each drive cycle) and ``compare --robustness`` (each case).
"""

from __future__ import annotations

import numpy as np

from ulmlpv.experiments.statistics import reduction
from ulmlpv.io import to_jsonable
from ulmlpv.report.fields import EFFORT_METRICS, LEGACY_KEYS, METRICS, TRACKING_METRICS, reduction_key

#: The profile-name prefix of the seeded random profiles (their group is the headline).
RANDOM_PREFIX = "random-"


def summarise(runs: list[dict], names: list[str], resamples: int, confidence: float, seed: int) -> dict:
    """Per-controller metric means, per-run rows and the reductions against each baseline.

    The top-level figures are over the random profiles (over every run when there are none);
    ``cycles`` holds the same per drive cycle (its repeats over noise seeds).

    Parameters
    ----------
    runs : list of dict
        Every run summary of the comparison.
    names : list of str
        Controllers, LPV+ULM first, then the baselines.
    resamples : int
        Bootstrap resamples.
    confidence : float
        Two-sided level of the intervals, e.g. 0.95.
    seed : int
        Seed of the resampling.
    """
    random = [r for r in runs if str(r["profile"]).startswith(RANDOM_PREFIX)]
    head = random or runs
    out = group(head, names, resamples, confidence, seed)
    out.update({"profiles": [r["profile"] for r in head if r["controller"] == "lpv_ulm"], "controllers": names,
                "confidence": confidence, "resamples": resamples})
    cycles = {p: group([r for r in runs if r["profile"] == p], names, resamples, confidence, seed)
              for p in dict.fromkeys(r["profile"] for r in runs if not str(r["profile"]).startswith(RANDOM_PREFIX))}
    if cycles and (random or len(cycles) > 1):
        out["cycles"] = cycles
    out["runs"] = [{k: r[k] for k in ("controller", "profile", "diverged", "oscillating", *METRICS)} for r in runs]
    return to_jsonable(out)


def group(runs: list[dict], names: list[str], resamples: int, confidence: float, seed: int) -> dict:
    """Metrics and reductions over one group of runs (see the module docstring).

    Parameters
    ----------
    runs : list of dict
        The group's run summaries.
    names : list of str
        Controllers, LPV+ULM first, then the baselines.
    resamples : int
        Bootstrap resamples.
    confidence : float
        Two-sided level of the intervals.
    seed : int
        Seed of the resampling.
    """
    by = {n: [r for r in runs if r["controller"] == n] for n in names}
    per_controller = {}
    for n, rs in by.items():
        ok = [r for r in rs if not r["diverged"]]
        per_controller[n] = {m: (float(np.mean([r[m] for r in ok])) if ok else None) for m in METRICS}
        per_controller[n]["diverged_runs"] = len(rs) - len(ok)
        per_controller[n]["oscillating_runs"] = sum(r["oscillating"] for r in rs)
    out = {"metrics": per_controller, "n_runs": len(by["lpv_ulm"])}
    ours = by["lpv_ulm"]
    ours_bad = sum(r["diverged"] for r in ours)
    for base in names[1:]:
        theirs = by[base]
        if ours_bad:
            red = {"valid": False, "note": f"lpv_ulm diverged in {ours_bad} of {len(ours)} runs; no reduction computed"}
        elif any(r["diverged"] for r in theirs):
            red = {"valid": False, "note": f"{base} diverged in {sum(r['diverged'] for r in theirs)} of "
                                           f"{len(theirs)} runs; no reduction computed"}
        else:
            red = reductions(ours, theirs, resamples, confidence, seed)
            osc = [f"{n} oscillated in {k} of {len(rs)} runs" for n, rs in (("lpv_ulm", ours), (base, theirs))
                   if (k := sum(bool(r["oscillating"]) for r in rs))]
            red["valid"] = not osc
            if osc:
                red["note"] = "; ".join(osc)
        out[reduction_key(base)] = red
        if base in LEGACY_KEYS:
            out[LEGACY_KEYS[base]] = red
    return out


def invalid_reductions(summary: dict, names: list[str]) -> dict[str, str]:
    """Baseline -> why its reduction is not a result (a diverged or oscillating run), over a summary's
    groups: the random profiles and each drive cycle.

    Parameters
    ----------
    summary : dict
        :func:`summarise`'s output.
    names : list of str
        Controllers, LPV+ULM first.
    """
    out = {}
    groups = [("", summary), *((f" on {p}", g) for p, g in (summary.get("cycles") or {}).items())]
    for base in names[1:]:
        for where, g in groups:
            red = g.get(reduction_key(base)) or {}
            if red.get("valid") is False:
                out.setdefault(base, f"{red.get('note', 'not a result')}{where}")
    return out


def reductions(ours: list[dict], theirs: list[dict], resamples: int, confidence: float, seed: int) -> dict:
    """LPV+ULM's reductions of the tracking metrics and its effort ratios against one baseline.

    Parameters
    ----------
    ours : list of dict
        LPV+ULM's runs.
    theirs : list of dict
        The baseline's runs, paired with ``ours`` by position.
    resamples : int
        Bootstrap resamples.
    confidence : float
        Two-sided level of the intervals.
    seed : int
        Seed of the resampling.
    """
    red: dict = {"n_runs": len(ours)}
    for m in TRACKING_METRICS:
        a = np.array([r[m] for r in ours], float)
        b = np.array([r[m] for r in theirs], float)
        if not np.all(np.isfinite(a)) or not np.all(np.isfinite(b)) or b.mean() <= 0:
            red[m] = None
            continue
        red.update(reduction(a, b, resamples=resamples, confidence=confidence, seed=seed).as_json(m))
    for m in EFFORT_METRICS:  # effort of LPV+ULM relative to the baseline's
        a = float(np.mean([r[m] for r in ours]))
        b = float(np.mean([r[m] for r in theirs]))
        red[f"{m}_ratio"] = a / b if b > 0 else None
    return red
