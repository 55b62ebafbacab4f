"""Batched runs give the same numbers as runs one by one (the stage's results cannot depend on
the route), in task order, with the preset parsed once."""

import numpy as np
import pytest

from ulmlpv.config.loader import load_scenario
from ulmlpv.experiments.batch import run_simulations
from ulmlpv.experiments.profiles import profile_specs
from ulmlpv.experiments.tasks import simulate_task, tasks_for
from ulmlpv.vehicle import scenario as vehicle_scenario

SCENARIO = "tests/data/ip_only.yaml"


@pytest.fixture(scope="module")
def tasks(tmp_path_factory):
    sc = load_scenario(SCENARIO, ["simulation.random.count=5", "simulation.random.duration_s=30"]).scenario
    nominal = tmp_path_factory.mktemp("nominal") / "nominal.json"
    vehicle_scenario.nominal_model(sc).save(nominal)
    return tasks_for(sc, nominal, {}, ["ip"], profile_specs(sc), keep=lambda k: k == 0)


@pytest.mark.parametrize("jobs", [1, 2])
def test_batched_equals_one_by_one(tasks, jobs):
    one = [simulate_task(t) for t in tasks]
    batched = run_simulations(tasks, jobs=jobs, quiet=True)
    assert [r["profile"] for r in batched] == [r["profile"] for r in one]
    for a, b in zip(one, batched):
        for k in ("mae", "rms", "max", "pedal_activity", "switches", "outside_band", "diverged"):
            assert a[k] == b[k], k
    assert set(batched[0]["series"]) == set(one[0]["series"])
    for c in one[0]["series"]:
        np.testing.assert_array_equal(batched[0]["series"][c], one[0]["series"][c])
    assert all("series" not in r for r in batched[1:])


def test_chunks_keep_task_order(tasks, monkeypatch):
    import ulmlpv.experiments.batch as batch

    monkeypatch.setattr(batch, "CHUNK", 2)
    shuffled = [tasks[i] for i in (3, 0, 4, 1, 2)]
    out = run_simulations(shuffled, jobs=1, quiet=True)
    assert [r["profile"] for r in out] == [f"random-{i}" for i in (3, 0, 4, 1, 2)]


def test_even_chunks_split_a_group_evenly_and_keep_every_index_once():
    from ulmlpv.experiments.batch import even_chunks

    assert [len(c) for c in even_chunks(list(range(20)), 16)] == [10, 10]
    assert [len(c) for c in even_chunks(list(range(40)), 16)] == [14, 13, 13]
    assert even_chunks(list(range(5)), 16) == [list(range(5))]
    assert even_chunks([], 4) == []
    for n in range(1, 50):
        for size in (1, 3, 16):
            chunks = even_chunks(list(range(n)), size)
            assert sum(chunks, []) == list(range(n)) and max(map(len, chunks)) <= size
            assert max(map(len, chunks)) - min(map(len, chunks)) <= 1
