"""Typed profile specs: their seeds come from the root seed by position, and their canonical
forms are the tuples earlier versions used (so nothing keyed on them changes)."""

import pytest

from ulmlpv.config.loader import load_scenario
from ulmlpv.errors import ConfigError
from ulmlpv.experiments.parallel import run_seeds
from ulmlpv.experiments.profiles import CycleSpec, RandomSpec, make_profile, profile_specs, with_random_count

FAST = "tests/data/fast.yaml"


def test_specs_are_seeded_by_position_with_the_old_canonical_form():
    sc = with_random_count(load_scenario(FAST).scenario, 2, ["udds"])
    seeds = run_seeds(sc.seed, 3)
    specs = profile_specs(sc)
    assert specs == [RandomSpec(0, seeds[0], run_seeds(seeds[0], 1)[0]),
                     RandomSpec(1, seeds[1], run_seeds(seeds[1], 1)[0]),
                     CycleSpec("udds", run_seeds(seeds[2], 1)[0])]
    assert specs[0].canonical() == ("random", 0, seeds[0], run_seeds(seeds[0], 1)[0])
    assert specs[2].canonical() == ("file", "udds", run_seeds(seeds[2], 1)[0])
    repeated = profile_specs(sc, cycle_repeats=3)[2:]
    assert [s.canonical() for s in repeated] == [("file", "udds", j, z) for j, z in enumerate(run_seeds(seeds[2], 3))]
    assert repeated[0].noise_seed == specs[2].noise_seed  # the first repeat is the single run
    assert make_profile(sc, specs[1]).name == "random-1" and make_profile(sc, specs[2]).name == "udds"


def test_no_profiles_is_a_config_error():
    with pytest.raises(ConfigError, match="no profiles"):
        profile_specs(with_random_count(load_scenario(FAST).scenario, 0, []))
