"""tune-baseline: the procedure's pieces, its cache key and its seeds."""

from pathlib import Path

import pytest

from ulmlpv.config.loader import load_scenario
from ulmlpv.errors import ConfigError, NumericalError
from ulmlpv.experiments.baselines import (
    _check_disjoint,
    choose,
    grid_points,
    loaded_with_weights,
    tuning_config,
    tuning_scenario,
    z1_weight,
)
from ulmlpv.experiments.cache import cache_key
from ulmlpv.experiments.stages import synth_config

PAPER = Path(__file__).resolve().parents[2] / "scenarios" / "paper.yaml"


def _key(*overrides):
    loaded = load_scenario(PAPER, list(overrides))
    return cache_key("tune-baseline", tuning_config(loaded), {"identify": "x"})


def test_cache_key_covers_the_procedure_and_nothing_downstream():
    base = _key()
    for o in ("tune_baseline.z1_corner=[1, 4]", "tune_baseline.z2_level=[0.02]", "tune_baseline.pedal_cap=80",
              "tune_baseline.runs=3", "tune_baseline.seed=5", "tune_baseline.controllers=[lpv_only]",
              "tune_baseline.ulm_alphas=[8]", "vehicle.payload_kg=100", "ulm.alpha=8",
              "simulation.random.duration_s=60", "design.input_filter_tau=0.06"):
        assert _key(o) != base, o
    for o in ("compare.runs=7", "compare.baselines=[lpv_only]", "seed=3", "tune_alpha.runs=2",
              "robustness.runs=3", "simulation.files=[ulmlpv/data/drive-cycles/udds.csv]",
              "simulation.random.count=3", "simulation.controllers=[lpv_ulm]"):
        assert _key(o) == base, o


def test_every_grid_point_is_its_own_synthesis_and_the_default_point_is_the_untuned_design():
    loaded = load_scenario(PAPER, ["tune_baseline.z1_corner=[0.5, 8]", "tune_baseline.z2_level=[0.01, 0.03]"])
    pts = grid_points(loaded.scenario.tune_baseline)
    assert [(p["z1_corner"], p["z2_level"]) for p in pts] == [(0.5, 0.01), (0.5, 0.03), (8, 0.01), (8, 0.03)]
    keys = {cache_key("synth-lpv_only", synth_config(loaded_with_weights(loaded, p), "lpv_only")) for p in pts}
    assert len(keys) == 4
    # the default weights are the grid point k = 0.5, W_z2 = 0.01: the untuned synthesis is reused
    assert cache_key("synth-lpv_only", synth_config(loaded_with_weights(loaded, pts[0]), "lpv_only")) == \
        cache_key("synth-lpv_only", synth_config(loaded, "lpv_only"))
    w = loaded_with_weights(loaded, pts[3]).scenario.design.weights
    assert w.W_z1.num == [0.5, 8.0] and w.W_z1.den == [1.0, 0.08] and w.W_z2.num == [0.03]
    assert z1_weight(0.5) == {"num": [0.5, 0.5], "den": [1.0, 0.005]}


def _pt(k, mae, pa, ok=True):
    return {"z1_corner": k, "z2_level": 0.01, "lpv_only": {"ok": ok, "mae": mae, "pedal_activity": pa}}


def test_choice_is_least_mae_within_the_cap_among_admissible_points():
    pts = [_pt(0.5, 0.37, 59), _pt(2, 0.16, 76), _pt(8, 0.085, 84), _pt(16, 0.079, 95), _pt(32, 0.01, 50, ok=False)]
    c = choose(pts, "lpv_only", cap=90.0)
    assert c["z1_corner"] == 8 and c["cap_met"]
    assert choose(pts, "lpv_only", cap=200.0)["z1_corner"] == 16
    low = choose(pts, "lpv_only", cap=10.0)  # nothing within the cap: least effort, flagged
    assert low["z1_corner"] == 0.5 and not low["cap_met"]
    with pytest.raises(NumericalError):
        choose([_pt(1, 0.1, 10, ok=False)], "lpv_only", cap=100.0)


def test_tuning_runs_on_other_seeds_than_the_evaluation():
    loaded = load_scenario(PAPER)
    sc = loaded.scenario
    t = tuning_scenario(sc)
    assert t.seed == sc.tune_baseline.seed != sc.seed
    assert t.simulation.random.count == sc.tune_baseline.runs and t.simulation.files == []
    _check_disjoint(sc)
    with pytest.raises(ConfigError, match="tune_baseline.seed must differ"):
        load_scenario(PAPER, [f"tune_baseline.seed={sc.seed}"])
