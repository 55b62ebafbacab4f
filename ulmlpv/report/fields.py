"""The vocabulary of the result documents: field names that the experiments write and the renderers read.

``compare.json`` and ``robustness.json`` hold, per group of runs, ``metrics`` (per controller,
the means of :data:`METRICS`) and one reduction block per baseline under
:func:`reduction_key` (``reduction_vs_<baseline>``); three blocks also appear under their
earlier names (:data:`LEGACY_KEYS`). A confidence interval over fewer than
:data:`MIN_CI_RUNS` runs is not reported.
"""

from __future__ import annotations

#: The per-run metrics a comparison reports, in table order: tracking (m/s, fraction of the
#: time outside the band) and effort (pedal activity %/s, throttle/brake switches).
METRICS = ("mae", "rms", "max", "outside_band", "pedal_activity", "switches")
#: The metrics whose reductions carry a bootstrap interval (the others are effort ratios).
TRACKING_METRICS = ("mae", "rms", "max", "outside_band")
#: The effort metrics, reported as LPV+ULM's over the baseline's.
EFFORT_METRICS = ("pedal_activity", "switches")
#: Earlier names of three reduction blocks, kept beside ``reduction_vs_<name>``.
LEGACY_KEYS = {"lpv_only": "reduction", "lpv_ff": "reduction_vs_feedforward", "ip": "reduction_vs_ip"}
#: Fewest runs for which a confidence interval is reported.
MIN_CI_RUNS = 5


def reduction_key(base: str) -> str:
    """The field of the reductions of LPV+ULM against one baseline.

    Parameters
    ----------
    base : str
        The baseline controller's name.
    """
    return f"reduction_vs_{base}"
