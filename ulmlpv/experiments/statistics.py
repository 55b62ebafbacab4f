"""Reductions between controllers with bootstrap confidence intervals over seeds.

The reduction of a metric against a baseline is ``1 - mean(metric_ULM) / mean(metric_base)``
over the runs (ratio of means: every run weighs by its size, not by its ratio). Its
confidence interval resamples the runs with replacement, *paired* (both controllers ran
on the same profile and noise), and takes percentiles of the resampled reductions.

An interval needs at least :data:`MIN_CI_RUNS` runs: below that a percentile bootstrap has
too few distinct resamples to mean anything (2 runs give 3 distinct values), so the interval
is undefined and reported as "n/a (n runs)".
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ulmlpv.report.fields import MIN_CI_RUNS
from ulmlpv.simulation.metrics import switch_indices


@dataclass(frozen=True)
class Reduction:
    """Percent reduction with its bootstrap interval."""

    value: float
    ci_low: float
    ci_high: float
    n: int

    def as_json(self, prefix: str) -> dict:
        """The reduction as JSON fields named after the metric.

        Parameters
        ----------
        prefix : str
            The metric name: ``<m>``, ``<m>_ci_low``, ``<m>_ci_high``, ``<m>_n``.
        """
        return {prefix: self.value, f"{prefix}_ci_low": self.ci_low, f"{prefix}_ci_high": self.ci_high,
                f"{prefix}_n": self.n}


def reduction(ours: np.ndarray, base: np.ndarray, *, resamples: int = 2000, confidence: float = 0.95,
              seed: int = 0) -> Reduction:
    """1 - mean(ours)/mean(base), in percent, with a paired percentile bootstrap CI.

    Parameters
    ----------
    ours, base : (n,) arrays
        The metric per run for the two controllers, paired by run.
    resamples : int
    confidence : float
        Two-sided level, e.g. 0.95.
    seed : int
        Seed of the resampling (results are reproducible).

    Returns
    -------
    Reduction
        ``ci_low``, ``ci_high`` NaN with fewer than :data:`MIN_CI_RUNS` runs, or when too many
        resamples have an all-zero baseline.
    """
    ours = np.asarray(ours, float)
    base = np.asarray(base, float)
    if ours.shape != base.shape or ours.ndim != 1 or ours.size == 0:
        raise ValueError("need two paired, non-empty 1-D arrays")
    n = ours.size
    point = 100.0 * (1.0 - ours.mean() / base.mean())
    if n < MIN_CI_RUNS:
        return Reduction(float(point), float("nan"), float("nan"), n)
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, n, size=(resamples, n))
    bm = base[idx].mean(axis=1)
    # a resample whose baseline is all zero (a rare event metric, e.g. time outside the band)
    # has no reduction; the interval is taken over the others and widened to "unknown" if they are few
    ok = bm > 0
    r = 100.0 * (1.0 - ours[idx][ok].mean(axis=1) / bm[ok])
    a = (1.0 - confidence) / 2.0
    if ok.mean() < 1.0 - a:
        return Reduction(float(point), float("nan"), float("nan"), n)
    lo, hi = np.quantile(r, [a, 1.0 - a])
    return Reduction(float(point), float(lo), float(hi), n)


def pedal_activity(u: np.ndarray, dt: float) -> float:
    """Mean absolute pedal rate, % per second.

    Parameters
    ----------
    u : ndarray, shape (n,)
        The pedal (%) at each controller sample.
    dt : float
        The controller sample time (s).
    """
    u = np.asarray(u, float)
    if u.size < 2:
        return 0.0
    return float(np.mean(np.abs(np.diff(u))) / dt)


def pedal_switches(u: np.ndarray, band: float = 1.0) -> int:
    """Throttle/brake switches: sign changes of the pedal outside a +-band (%) dead zone.

    Parameters
    ----------
    u : ndarray, shape (n,)
        The pedal (%) at each controller sample.
    band : float
        The dead zone (%) around zero pedal.
    """
    return int(switch_indices(u, band).size)
