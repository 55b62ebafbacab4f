"""Scenario -> library objects: the synthesis options a scenario's ``synthesis`` section sets."""

import pytest
from pydantic import ValidationError

from ulmlpv.config.schema import Scenario
from ulmlpv.design.vehicle import synthesis_options
from ulmlpv.errors import UsageError
from ulmlpv.synthesis import SynthesisOptions
from ulmlpv.synthesis.chain import NO_REFINEMENT_TOLERANCES, STAGE_KEYS, STAGE_TOLERANCE_PRESETS


def test_the_exact_preset_passes_no_stage_tolerances():
    opts = synthesis_options(Scenario.model_validate({"synthesis": {"solver_preset": "exact"}}))
    assert SynthesisOptions.from_kwargs(opts).stage_tolerances == {}
    assert opts["tolerances"] == {"tol_gap_abs": 1e-9, "tol_gap_rel": 1e-9, "tol_feas": 1e-9}


def test_the_default_preset_switches_off_the_kkt_refinement_of_the_full_lmi_solves():
    stages = SynthesisOptions.from_kwargs(synthesis_options(Scenario())).stage_tolerances
    assert stages == NO_REFINEMENT_TOLERANCES
    assert {k: v["iterative_refinement_enable"] for k, v in stages.items()} == {
        "gamma_region": False, "controller": False}


@pytest.mark.parametrize("name", ["no_refinement", "early_stop"])
def test_a_named_preset_reaches_the_synthesis(name):
    sc = Scenario.model_validate({"synthesis": {"solver_preset": name}})
    opts = SynthesisOptions.from_kwargs(synthesis_options(sc))
    assert opts.stage_tolerances == STAGE_TOLERANCE_PRESETS[name]
    assert set(opts.stage_tolerances) <= set(STAGE_KEYS)
    assert STAGE_TOLERANCE_PRESETS["no_refinement"] is NO_REFINEMENT_TOLERANCES


def test_an_unknown_preset_is_refused():
    with pytest.raises(ValidationError):
        Scenario.model_validate({"synthesis": {"solver_preset": "fastest"}})


def test_a_gamma_backoff_above_the_larger_one_carries_it_along():
    """The last back-off step is never below the first: one rule, in the options."""
    assert SynthesisOptions.from_kwargs({"gamma_backoff": 1.08}).larger_backoff == 1.08
    assert SynthesisOptions.from_kwargs({"gamma_backoff": 1.02}).larger_backoff == SynthesisOptions().larger_backoff
    with pytest.raises(UsageError):
        SynthesisOptions.from_kwargs({"gamma_backoff": 1.08, "larger_backoff": 1.05})
    with pytest.raises(UsageError, match="solver_preset"):
        SynthesisOptions.from_kwargs({"solver_preset": "fastest"})
