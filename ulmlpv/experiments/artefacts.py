"""The files every cache entry of a stage must contain.

``cache verify`` and every load check an entry against this list as well as against
its own ``meta.json``: an entry whose ``meta.json`` was emptied or edited, and whose
artefact was deleted, is corrupt (and recomputed), not "ok". A stage writes more than
this (figures named after the first profile, time series, Parquet copies); these are
the files later stages and readers open by name.
"""

from __future__ import annotations

#: The files every synthesis entry holds (one entry per design structure).
DESIGN_FILES = ("controller.npz", "controller.mat", "verification.json", "summary.json", "design.png")
#: stage -> files (relative to the entry folder) that the stage always writes.
STAGE_FILES: dict[str, tuple[str, ...]] = {
    "identify": ("nominal.json",),
    "synth": DESIGN_FILES,
    "synth-lpv_only": DESIGN_FILES,
    "synth-lpv_2dof": DESIGN_FILES,
    "simulate": ("runs.json",),
    "compare": ("compare.json", "report.md", "runs.csv"),
    "robustness": ("robustness.json", "robustness.md"),
    "tune-alpha": ("tune.json",),
    "tune-eval": (),
    "tune-baseline": ("tune_baseline.json", "pareto.png"),
    "export-fmu": ("export.json",),
}


def stages_matching(name: str) -> tuple[str, ...]:
    """The stages ``cache clear --stage NAME`` means: ``synth`` is every synthesis, ``tune`` both tune-alpha stages.

    Parameters
    ----------
    name : str
        A stage name, ``synth`` or ``tune``.

    Returns
    -------
    tuple of str
        Empty for an unknown name.
    """
    if name == "synth":
        return tuple(s for s in STAGE_FILES if s == "synth" or s.startswith("synth-"))
    if name == "tune":
        return ("tune-alpha", "tune-eval")
    return (name,) if name in STAGE_FILES else ()
