"""The pipeline's stages, as functions of (context, scenario).

Each stage reads only the scenario sections listed in
:data:`ulmlpv.config.schema.STAGE_SECTIONS`, keys its cache entry on them and
on its upstream keys, and returns :class:`~ulmlpv.experiments.runs.StageOutcome`.
A stage whose library part has not landed says so and raises
:class:`~ulmlpv.errors.NotAvailableError` (exit 2); it never pretends.
"""

from __future__ import annotations

from ulmlpv.config.loader import LoadedScenario, section
from ulmlpv.config.schema import STAGE_SECTIONS
from ulmlpv.errors import NotAvailableError
from ulmlpv.experiments.runs import Context


def stage_config(loaded: LoadedScenario, stage: str) -> dict:
    """The part of the scenario a stage depends on (its cache-key input)."""
    return {name: section(loaded.scenario, name) for name in STAGE_SECTIONS[stage]}


def _not_yet(stage: str, needs: str) -> NotAvailableError:
    return NotAvailableError(
        f"the '{stage}' stage is not available yet: it needs {needs}, which has not landed in this version",
        hint="see the README's status table",
    )


def synth(ctx: Context, loaded: LoadedScenario) -> dict:
    raise _not_yet("synth", "the vehicle LPV design (issue #5)")


def simulate(ctx: Context, loaded: LoadedScenario) -> dict:
    raise _not_yet("simulate", "the vehicle LPV design (issue #5)")


def compare(ctx: Context, loaded: LoadedScenario, fail_below: float | None = None) -> dict:
    raise _not_yet("compare", "the comparison stage (issue #6)")


def tune_alpha(ctx: Context, loaded: LoadedScenario) -> dict:
    raise _not_yet("tune-alpha", "the alpha tuning stage (issue #6)")
