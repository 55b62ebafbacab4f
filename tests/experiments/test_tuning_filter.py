"""tune-alpha over the ULM filter's T_i: the grid's scenarios, its checks and its rendering."""

import pytest

from ulmlpv.config.loader import load_scenario
from ulmlpv.errors import ConfigError
from ulmlpv.experiments.stages import synth_config
from ulmlpv.experiments.tuning import Evaluator, alpha_filter_grid, filter_t_field
from ulmlpv.report.figures import alpha_filter_curves
from ulmlpv.report.tuning import tune_alpha_markdown, tune_alpha_text

PAPER = "scenarios/paper.yaml"


def test_each_grid_point_is_its_own_design_at_alpha_and_t_i():
    loaded = load_scenario(PAPER, [])
    a = Evaluator(None, loaded, filter_T=0.2)._loaded_at(3.0)
    b = Evaluator(None, loaded, filter_T=0.05)._loaded_at(3.0)
    assert a.scenario.ulm.alpha == 3.0 and a.scenario.ulm.filter.tau == 0.2
    assert b.scenario.ulm.filter.tau == 0.05
    assert synth_config(a, "lpv_ulm") != synth_config(b, "lpv_ulm")  # T_i is a design input
    assert Evaluator(None, loaded)._loaded_at(3.0).scenario.ulm.filter == loaded.scenario.ulm.filter


def test_t_i_is_the_paper_filters_T_for_kind_paper_and_absent_for_the_delay():
    paper = load_scenario(PAPER, ["ulm.filter.kind=paper"])
    assert filter_t_field(paper.scenario) == "T"
    assert Evaluator(None, paper, filter_T=0.08)._loaded_at(5.0).scenario.ulm.filter.T == 0.08
    with pytest.raises(ConfigError, match="has none"):
        filter_t_field(load_scenario(PAPER, ["ulm.filter.kind=delay"]).scenario)


def test_filter_grid_needs_the_grid_method_and_positive_values():
    with pytest.raises(ConfigError, match="method: grid"):
        load_scenario(PAPER, ["tune_alpha.filter_grid=[0.1]", "tune_alpha.method=algorithm1"])
    with pytest.raises(ConfigError, match="filter_grid"):
        load_scenario(PAPER, ["tune_alpha.filter_grid=[-0.1]", "tune_alpha.method=grid"])


def test_a_t_i_below_the_sample_time_is_refused_before_any_synthesis():
    loaded = load_scenario(PAPER, ["tune_alpha.filter_grid=[0.1, 0.001]", "tune_alpha.method=grid"])
    with pytest.raises(ConfigError, match="below the controller sample time"):
        alpha_filter_grid(None, loaded)


SUMMARY = {
    "method": "grid", "chosen_alpha": 5.0, "chosen_filter_T": 0.2, "filter_parameter": "ulm.filter.tau",
    "J_chosen": 0.51, "next": "ulmlpv compare SCENARIO --set ulm.alpha=5 --set ulm.filter.tau=0.2",
    "evaluations": [
        {"alpha": 2.0, "T_i": 0.1, "J": None, "mae": None, "note": "diverged"},
        {"alpha": 5.0, "T_i": 0.1, "J": 0.55, "mae": 0.041},
        {"alpha": 2.0, "T_i": 0.2, "J": 0.60, "mae": 0.050},
        {"alpha": 5.0, "T_i": 0.2, "J": 0.51, "mae": 0.039},
    ],
}


def test_the_grid_renders_as_alpha_by_t_i_with_the_choice():
    text = tune_alpha_text(SUMMARY)
    lines = text.splitlines()
    assert "0.1" in lines[1] and "0.2" in lines[1]
    row5 = next(ln for ln in lines if ln.strip().startswith("5 "))
    assert "0.55 (0.0410)" in row5 and "0.51 (0.0390)" in row5
    assert "inf" in next(ln for ln in lines if ln.strip().startswith("2 "))
    assert "alpha 5, ulm.filter.tau = 0.2 s" in lines[-1]
    md = tune_alpha_markdown(SUMMARY)
    assert "ulm.filter.tau = 0.2 s: J (MAE m/s)" in md and "**0.2 s**" in md


def test_the_family_of_curves_is_drawn(tmp_path):
    curves = {0.1: ([2.0, 5.0], [float("nan"), 0.55], [float("nan"), 0.041]),
              0.2: ([2.0, 5.0], [0.60, 0.51], [0.05, 0.039])}
    p = alpha_filter_curves(tmp_path / "c.png", curves, (5.0, 0.2), "ulm.filter.tau")
    assert p.exists() and p.stat().st_size > 1000
