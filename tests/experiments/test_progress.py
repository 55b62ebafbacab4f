"""The overall progress line of long commands: "design k of n", elapsed time, time left."""

import pytest
from conftest import ROOT

from ulmlpv.config import load_scenario
from ulmlpv.experiments.compare import planned_designs
from ulmlpv.experiments.runs import Progress, _clock


def test_clock_formats_minutes_and_hours():
    assert _clock(0) == "0:00" and _clock(59.6) == "1:00" and _clock(754) == "12:34"
    assert _clock(3 * 3600 + 5) == "3:00:05"


def test_progress_counts_designs_and_estimates_from_computed_ones(monkeypatch):
    clock = iter([30.0, 50.0, 200.0, 201.0])
    monkeypatch.setattr("ulmlpv.experiments.runs.time.perf_counter", lambda: next(clock))
    p = Progress(started=0.0)
    p.plan(4)
    p.plan(9)  # an inner stage does not override the outer plan
    first = p.step("synth", hit=True, seconds=0.01)
    assert first.startswith("[design 1 of 4] synth from the cache; 0:30 elapsed")
    assert "left" not in first  # nothing computed yet: no estimate
    second = p.step("synth-lpv_only", hit=False, seconds=20.0)
    assert second == "[design 2 of 4] synth-lpv_only computed in 20.0 s; 0:50 elapsed, at most about 0:40 left"
    p.step("synth-lpv_ff", hit=False, seconds=100.0)
    p.step("synth-lpv_2dof", hit=True, seconds=0.0)
    assert p.done == 4 and p.computed == 2 and p.computed_seconds == pytest.approx(120.0)


def test_progress_without_a_plan_or_past_it_only_counts():
    p = Progress()
    assert p.step("synth", hit=False, seconds=1.0).startswith("[design 1] synth computed in 1.0 s")
    p.plan(1)
    p.step("synth", hit=True, seconds=0.0)
    assert p.step("synth", hit=True, seconds=0.0).startswith("[design 3] ")  # past the plan: no "of n"


def test_the_demo_plans_every_design_it_goes_through():
    """paper.yaml: its own two (LPV+ULM, LPV-only with LPV+ULM's weights), the tuning grid (4
    corners x 2 structures) and LPV+ULM at its 3 tuning alphas, then the 3 tuned baselines; 11 of
    the 16 are distinct syntheses, the other 5 cache hits of the same keys."""
    sc = load_scenario(ROOT / "scenarios" / "paper.yaml").scenario
    names = ["lpv_ulm", *sc.compare.baselines]
    assert planned_designs(sc, names) == 2 + 4 * 2 + 3 + 3
