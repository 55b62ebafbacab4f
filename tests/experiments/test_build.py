"""Scenario -> library objects: the synthesis options a scenario's ``synthesis`` section sets."""

import inspect
from dataclasses import replace
from pathlib import Path

import pytest
from pydantic import ValidationError

from ulmlpv import defaults
from ulmlpv.config.loader import load_scenario
from ulmlpv.config.schema import Scenario
from ulmlpv.design.vehicle import synthesis_options
from ulmlpv.errors import UsageError
from ulmlpv.synthesis import SynthesisOptions, hinfsyn_polytopic
from ulmlpv.synthesis.chain import NO_REFINEMENT_TOLERANCES, STAGE_KEYS, STAGE_TOLERANCE_PRESETS
from ulmlpv.synthesis.solve import DEFAULT_TOLERANCES

ROOT = Path(__file__).resolve().parents[2]


def test_the_exact_preset_passes_no_stage_tolerances():
    opts = synthesis_options(Scenario.model_validate({"synthesis": {"solver_preset": "exact"}}))
    assert isinstance(opts, SynthesisOptions) and opts.stage_tolerances == {}
    assert opts.tolerances == {"tol_gap_abs": 1e-9, "tol_gap_rel": 1e-9, "tol_feas": 1e-9}


def test_the_vehicle_base_scenario_switches_off_the_kkt_refinement_of_the_full_lmi_solves():
    stages = synthesis_options(load_scenario(ROOT / "scenarios" / "paper.yaml").scenario).stage_tolerances
    assert stages == NO_REFINEMENT_TOLERANCES
    assert {k: v["iterative_refinement_enable"] for k, v in stages.items()} == {
        "gamma_region": False, "controller": False}


def test_one_default_per_synthesis_knob():
    """A scenario that sets nothing and the library with no options: the same settings,
    every option field included (the schema's defaults are the library's)."""
    from_scenario, library = synthesis_options(Scenario()), SynthesisOptions.from_kwargs({})
    assert replace(from_scenario, tolerances={}) == library
    assert {**DEFAULT_TOLERANCES, **from_scenario.tolerances} == {**DEFAULT_TOLERANCES, **library.tolerances}
    syn = Scenario().synthesis
    assert (syn.gamma_backoff, syn.solver_preset, syn.tolerance, syn.lyapunov_bound, syn.grid_points) == (
        defaults.GAMMA_BACKOFF, defaults.SOLVER_PRESET, defaults.TOLERANCE, defaults.LYAPUNOV_BOUND,
        defaults.GRID_CHECK_POINTS)
    assert SynthesisOptions().tolerances == {} and DEFAULT_TOLERANCES["tol_feas"] == defaults.TOLERANCE
    assert inspect.signature(hinfsyn_polytopic).parameters["grid_points"].default == defaults.GRID_CHECK_POINTS


@pytest.mark.parametrize("name", ["no_refinement", "early_stop"])
def test_a_named_preset_reaches_the_synthesis(name):
    sc = Scenario.model_validate({"synthesis": {"solver_preset": name}})
    opts = synthesis_options(sc)
    assert opts.stage_tolerances == STAGE_TOLERANCE_PRESETS[name]
    assert set(opts.stage_tolerances) <= set(STAGE_KEYS)
    assert STAGE_TOLERANCE_PRESETS["no_refinement"] is NO_REFINEMENT_TOLERANCES
    assert SynthesisOptions.from_kwargs(opts.keywords()) == opts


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


def test_options_over_a_base_keep_its_preset_unless_told():
    """``hinfsyn_polytopic(..., options=base, **kw)``: the base's resolved preset and back-offs are
    taken over as they are; a new ``solver_preset`` or ``gamma_backoff`` is resolved again."""
    base = SynthesisOptions.from_kwargs({"solver_preset": "no_refinement", "gamma_backoff": 1.02})
    over = SynthesisOptions.from_kwargs({"r_max": 50.0}, base=base)
    assert replace(over, r_max=None) == base and over.r_max == 50.0
    assert SynthesisOptions.from_kwargs({"solver_preset": "exact"}, base=base).stage_tolerances == {}
    assert SynthesisOptions.from_kwargs({"gamma_backoff": 1.08}, base=base).larger_backoff == 1.08
    with pytest.raises(UsageError):
        SynthesisOptions.from_kwargs({"gamma_backoff": 0.9}, base=base)
