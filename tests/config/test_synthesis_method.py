"""synthesis.method / synthesis.grid: validation, and cache keys of polytopic scenarios unchanged."""

import pytest

from ulmlpv.config import load_scenario
from ulmlpv.config.loader import section
from ulmlpv.errors import ConfigError


def test_polytopic_default_keeps_the_synthesis_section_of_before(paper_yaml):
    sc = load_scenario(paper_yaml).scenario
    assert sc.synthesis.method == "polytopic"
    syn = section(sc, "synthesis")
    # the grid options are not read by the polytopic design: they stay out of every cache key
    assert "method" not in syn and "grid" not in syn
    assert set(syn) == {"gamma_backoff", "lyapunov_bound", "pole_region", "grid_points", "tolerance", "solver_preset"}


def test_grid_method_enters_the_key_with_its_settings(paper_yaml):
    base = section(load_scenario(paper_yaml).scenario, "synthesis")
    g = section(load_scenario(paper_yaml, ["synthesis.method=grid"]).scenario, "synthesis")
    g2 = section(load_scenario(paper_yaml, ["synthesis.method=grid", "synthesis.grid.rate_bounds={P_d: 2}"]).scenario,
                 "synthesis")
    assert g["method"] == "grid" and g["grid"]["basis"] == ["P_d"] and g["grid"]["rate_bounds"] == {"P_d": 4.0}
    assert {k: v for k, v in g.items() if k not in ("method", "grid")} == base
    assert g2["grid"]["rate_bounds"] == {"P_d": 2.0} and g2 != g


@pytest.mark.parametrize("overrides, fragments", [
    (["synthesis.method=lmi"], ["synthesis.method", "'polytopic'", "'grid'"]),
    (["synthesis.grid.basis=[P_d, inv_alpha]"], ["inv_alpha", "needs a finite rate bound", "unbounded"]),
    (["synthesis.grid.basis=[speed]"], ["unknown scheduling parameter 'speed'"]),
    (["synthesis.grid.rate_bounds={P_d: 4, b: 10}"], ["rate_bounds.b", "not in synthesis.grid.basis"]),
    (["synthesis.grid.points={P_d: 1}"], ["points.P_d = 1", "2 to 25"]),
    (["synthesis.grid.rate_bounds={P_d: -1}"], ["rate_bounds.P_d = -1", ">= 0"]),
    (["synthesis.grid.constant=XY"], ["synthesis.grid.constant"]),
    (["synthesis.grid.basis=[P_d, P_d]"], ["repeats"]),
])
def test_bad_grid_settings_are_config_errors(paper_yaml, overrides, fragments):
    with pytest.raises(ConfigError) as e:
        load_scenario(paper_yaml, overrides)
    for frag in fragments:
        assert frag in e.value.message, (frag, e.value.message)


def test_alpha_auto_off_is_not_part_of_the_ulm_section_so_fixed_alpha_keys_do_not_see_it(paper_yaml):
    ulm = section(load_scenario(paper_yaml).scenario, "ulm")
    assert "alpha_auto" not in ulm
    assert section(load_scenario(paper_yaml, ["ulm.alpha_auto=true"]).scenario, "ulm")["alpha_auto"] is True
