"""tune-baseline: the procedure's pieces, its cache key and its seeds."""

from pathlib import Path

import pytest

from ulmlpv.config.loader import load_scenario
from ulmlpv.errors import ConfigError, NumericalError
from ulmlpv.experiments.baselines import (
    _check_disjoint,
    axis_proposals,
    choose,
    grid_points,
    loaded_with_weights,
    position,
    proposals,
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
              "tune_baseline.pedal_cap_ratio=1.2", "tune_baseline.region_scale=[0.5, 1]",
              "tune_baseline.resolution=1.5", "tune_baseline.search_rounds=0",
              "simulation.random.duration_s=60", "design.input_filter_tau=0.06"):
        assert _key(o) != base, o
    for o in ("compare.runs=7", "compare.baselines=[lpv_only]", "seed=3", "tune_alpha.runs=2",
              "robustness.runs=3", "simulation.files=[ulmlpv/data/drive-cycles/udds.csv]",
              "simulation.random.count=3", "simulation.controllers=[lpv_ulm]", "tune_baseline.cap_unmet=least_active"):
        assert _key(o) == base, o


def test_every_grid_point_is_its_own_synthesis_and_the_default_point_is_the_untuned_design():
    loaded = load_scenario(PAPER, ["tune_baseline.z1_corner=[0.5, 8]", "tune_baseline.z2_level=[0.01, 0.03]"])
    pts = grid_points(loaded.scenario.tune_baseline)
    assert [(p["z1_corner"], p["z2_level"], p["region_scale"]) for p in pts] == [
        (0.5, 0.01, 1), (0.5, 0.03, 1), (8, 0.01, 1), (8, 0.03, 1)]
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


def test_a_region_scale_moves_only_the_pole_region_radius():
    loaded = load_scenario(PAPER)
    pt = {"z1_corner": 0.5, "z2_level": 0.01, "region_scale": 0.5}
    sc = loaded_with_weights(loaded, pt).scenario
    assert sc.synthesis.pole_region.max_modulus == pytest.approx(0.5 * 0.5 / sc.simulation.controller_dt)
    assert sc.synthesis.model_copy(update={"pole_region": loaded.scenario.synthesis.pole_region}) == \
        loaded.scenario.synthesis
    with_radius = load_scenario(PAPER, ["synthesis.pole_region.max_modulus=20"])
    assert loaded_with_weights(with_radius, pt).scenario.synthesis.pole_region.max_modulus == 10.0


def _line(ks, **ev):
    return [{"z1_corner": k, "z2_level": 0.01, "region_scale": 1.0, **ev} for k in ks]


def test_an_edge_is_widened_by_the_last_spacing_and_a_wide_gap_is_halved():
    pts = _line([0.5, 2.0, 8.0, 16.0])
    assert axis_proposals(pts, pts[3], "z1_corner", 2.0) == [32.0]  # top edge, spacing x2
    assert axis_proposals(pts, pts[0], "z1_corner", 2.0) == [0.125, 1.0]  # bottom edge x4, gap of 4 halved
    assert axis_proposals(pts, pts[1], "z1_corner", 2.0) == [1.0, 4.0]
    assert axis_proposals(pts, pts[1], "z1_corner", 4.0) == []  # neighbours within the resolution
    assert axis_proposals(_line([8.0]), _line([8.0])[0], "z1_corner", 2.0) == [2.0, 32.0]  # alone: resolution^2
    one = [{"z1_corner": 8.0, "z2_level": 0.01, "region_scale": r} for r in (1.0, 1.5)]
    assert axis_proposals(one, one[0], "region_scale", 2.0) == [0.667]
    assert axis_proposals(one, one[1], "region_scale", 2.0) == []  # 2.25 is past the bound 2
    fine = _line([1.0, 1.004])  # a midpoint that rounds onto a tried value keeps its digits
    assert axis_proposals(fine, fine[0], "z1_corner", 1.001)[1] == pytest.approx(1.004 ** 0.5)


def _evaluated(ks, mae, pa=lambda k: 10.0 * k):
    return [p | {"lpv_only": {"ok": True, "mae": mae(p["z1_corner"]), "pedal_activity": pa(p["z1_corner"])}}
            for p in _line(ks)]


def test_the_search_walks_past_the_grid_to_an_interior_optimum():
    """A least MAE at k = 40, outside the coarse grid: the search widens, then refines around it."""
    import math

    def mae(k):
        return 0.03 + (math.log(k) - math.log(40.0)) ** 2

    pts = _evaluated([0.5, 2.0, 8.0, 16.0], mae)
    for _ in range(10):
        new = proposals(pts, ["lpv_only"], 1e9, ["z1_corner"], 2.0)
        if not new:
            break
        pts += _evaluated([q["z1_corner"] for q in new], mae)
    best = choose(pts, "lpv_only", 1e9)
    assert position(pts, best, ["z1_corner"]) == {"z1_corner": "interior"}
    assert 40 / 2 ** 0.5 <= best["z1_corner"] <= 40 * 2 ** 0.5 and not new
    # with a cap at k = 20 the search stops where the cap binds, with a tried point beyond it
    pts = _evaluated([0.5, 2.0, 8.0, 16.0], mae)
    for _ in range(10):
        new = proposals(pts, ["lpv_only"], 200.0, ["z1_corner"], 2.0)
        pts += _evaluated([q["z1_corner"] for q in new], mae)
    best = choose(pts, "lpv_only", 200.0)
    assert best["cap_met"] and 11.3 <= best["z1_corner"] <= 20 and position(pts, best, ["z1_corner"])[
        "z1_corner"] == "interior"


def test_a_fixed_axis_is_not_searched_and_a_failed_point_bounds_the_search():
    pts = _evaluated([0.5, 2.0, 8.0, 16.0], lambda k: 1.0 / k)
    pts[-1]["lpv_only"] = {"ok": False, "mae": None, "pedal_activity": None}  # k = 16 oscillates
    assert proposals(pts, ["lpv_only"], 1e9, [], 2.0) == []
    # the failed k = 16 is the neighbour above: no widening past it; the gap of 4 below is halved
    assert [q["z1_corner"] for q in proposals(pts, ["lpv_only"], 1e9, ["z1_corner"], 2.0)] == [4.0]
