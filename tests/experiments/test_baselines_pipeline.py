"""tune-baseline -> compare (tuned, 2-DOF, untuned row) -> robustness, in process, end to end.

The syntheses are replaced by a fixed PI-type design whose gain grows with the W_z1 corner
(so the tuning has a real choice): this test covers the plumbing of the stages, their cache
entries and the JSON, not the H-infinity synthesis (tested in tests/synthesis and by the
CLI pipeline test).
"""

from pathlib import Path

import numpy as np
import pytest

from ulmlpv.config.loader import load_scenario
from ulmlpv.design.lpv import DesignResult, with_input_filter
from ulmlpv.errors import NumericalError
from ulmlpv.experiments import stages
from ulmlpv.experiments.baselines import tune_baseline
from ulmlpv.experiments.compare import compare
from ulmlpv.experiments.runs import Context
from ulmlpv.report.compare import table_text
from ulmlpv.report.robustness import robustness_markdown
from ulmlpv.report.tuning import tune_baseline_text

FAST = Path(__file__).resolve().parents[1] / "data" / "fast.yaml"
OVERRIDES = [
    "compare.runs=2", "compare.tuned_baselines=true",
    "compare.baselines=[lpv_only, lpv_ff, lpv_2dof, ip, lpv_only_untuned]",
    "tune_baseline.z1_corner=[0.5, 8]", "tune_baseline.runs=1", "tune_baseline.pedal_cap_ratio=0.3",
    "simulation.random.duration_s=30",
    "robustness.runs=1",
    "robustness.cases={step: {grade_step: {at_s: 10, to_pct: 4}}, fade: {brake_fade: 0.5}, heavy: {payload_kg: 300}}",
]


def _fake_design(task):
    name, spec = task[:2]
    corner = -float(spec.weights.W_z1.A[0, 0]) * 100.0
    kp, ki = 10.0 + corner, 2.0 + 0.2 * corner
    ny = spec.nmeas
    B = np.zeros((1, ny))
    B[0, 0] = 1.0
    D = np.zeros((1, ny))
    D[0, 0] = kp
    if ny == 2:
        D[0, 1] = 5.0
    m = with_input_filter(np.array([[-1e-3]]), B, np.array([[ki]]), D, spec.tau_in)
    nv = 2 ** len(spec.bounds)
    AK, BK, CK, DK = (np.stack([x] * nv) for x in m)
    return DesignResult(name=name, AK=AK, BK=BK, CK=CK, DK=DK, rho_vertices=np.zeros((nv, len(spec.bounds))),
                        rho_names=spec.rho_names, bounds=spec.bounds, gamma=1.0 + corner, alpha=5.0, h=spec.h,
                        tau_in=spec.tau_in, info={"verified": True, "grid": {"ok": True, "points": 4},
                                                  "seconds": 0.0, "step": "test double"})


@pytest.fixture(scope="module")
def out(tmp_path_factory):
    mp = pytest.MonkeyPatch()
    mp.setattr(stages, "design_task", _fake_design)
    mp.setattr(stages, "precheck", lambda spec, name: {"placement": "not checked (test double)"})
    try:
        ctx = Context(tmp_path_factory.mktemp("res"), quiet=True)
        loaded = load_scenario(FAST, OVERRIDES)
        r = compare(ctx, loaded, robustness=True)
        res = r.to_dict()
        res["text"] = table_text(res)
        res["markdown"] = r.report + "\n\n" + robustness_markdown(r.robustness)
        again = Context(ctx.results_dir, quiet=True)
        compare(again, loaded, robustness=True)
        res["tune_summary"] = tune_baseline(Context(ctx.results_dir, quiet=True), loaded).summary
        res["tune_text"] = tune_baseline_text(res["tune_summary"])
        res["results_dir"] = ctx.results_dir
        yield res, ctx, again
    finally:
        mp.undo()


def test_tuning_chooses_per_baseline_and_is_cached(out):
    res, ctx, again = out
    t = res["tuning"]
    assert set(t["chosen"]) == {"lpv_only", "lpv_ff", "lpv_2dof"} and t["tuning_runs"] == 1
    assert t["pedal_cap"] == pytest.approx(0.3 * t["lpv_ulm"]["pedal_activity"])
    assert t["pedal_cap_source"].startswith("0.3 x LPV+ULM's pedal activity")
    assert set(t["effort_matched"]) == set(t["effort_matched_at_baseline"]) == set(t["chosen"])
    tried = {p["z1_corner"] for p in out[0]["tune_summary"]["points"]}
    assert {0.5, 8.0} <= tried and t["search"]["axes"] == ["z1_corner"]
    assert t["search"]["fixed"] == {"z2_level": 0.01, "region_scale": 1.0}
    for b, c in t["chosen"].items():
        assert c["z1_corner"] in tried and c["pedal_activity"] <= t["pedal_cap"] and c["cap_met"]
        assert t["search"]["position"][b] == {"z1_corner": "interior"}
    assert t["search"]["converged"] and t["search"]["rounds"] <= t["search"]["rounds_max"]
    stages_run = [o.stage for o in ctx.outcomes]
    assert stages_run.count("tune-baseline") == 1 and "synth-lpv_2dof" in stages_run
    assert all(o.cache_hit for o in again.outcomes)  # every stage, the tuning included, is a cache hit
    art = Path(next(o.path for o in ctx.outcomes if o.stage == "tune-baseline"))
    assert (art / "pareto.png").stat().st_size > 0 and (art / "tune_baseline.json").is_file()
    assert "chosen for lpv_2dof: k = " in res["tune_text"] and "seed 424242" in res["tune_text"]


def test_a_cap_no_point_meets_fails_with_the_figures_unless_the_least_active_point_is_chosen(out, caplog,
                                                                                              monkeypatch):
    """cap_unmet: error (the default) exits 3 naming the cap and the least active point, on every run (cached
    too); cap_unmet: least_active uses that point and says so."""
    monkeypatch.setattr(stages, "design_task", _fake_design)
    monkeypatch.setattr(stages, "precheck", lambda spec, name: {"placement": "not checked (test double)"})
    low = [*OVERRIDES, "tune_baseline.pedal_cap=1.0", "tune_baseline.search_rounds=0"]
    for _ in range(2):  # computed, then from the cache
        with pytest.raises(NumericalError, match=r"no admissible point of lpv_2dof, lpv_ff, lpv_only meets the "
                           r"pedal cap 1\.0 %/s") as e:
            tune_baseline(Context(out[0]["results_dir"], quiet=True), load_scenario(FAST, low))
        assert "lpv_ff's least active point is k = 0.5" in e.value.message and "least_active" in e.value.hint
    loaded = load_scenario(FAST, [*low, "tune_baseline.cap_unmet=least_active"])
    caplog.clear()
    with caplog.at_level("WARNING", logger="ulmlpv.experiments"):
        tune_baseline(Context(out[0]["results_dir"], quiet=True), loaded)
    said = [r.getMessage() for r in caplog.records if "meets the pedal cap 1.0 %/s" in r.getMessage()]
    assert len(said) == 3 and all("that point is used" in m for m in said), said


def test_compare_carries_every_baseline_and_effort(out):
    res = out[0]
    for b in ("lpv_only", "lpv_ff", "lpv_2dof", "ip", "lpv_only_untuned"):
        r = res[f"reduction_vs_{b}"]
        assert "mae" in r and r["mae_ci_low"] is None and r["n_runs"] == 2  # two runs: no interval
        assert r["pedal_activity_ratio"] > 0
        assert res["metrics"][b]["pedal_activity"] > 0
    assert "n/a (2 runs)" in res["text"]
    assert res["reduction"] == res["reduction_vs_lpv_only"]


def test_robustness_keeps_models_and_changes_the_truth(out):
    rob = out[0]["robustness"]
    assert rob["case_order"] == ["nominal", "step", "fade", "heavy"] and set(rob["cases"]) == set(rob["case_order"])
    nom = rob["cases"]["nominal"]["metrics"]
    for case in ("step", "heavy"):
        m = rob["cases"][case]["metrics"]
        assert m["lpv_only"]["mae"] != nom["lpv_only"]["mae"]
    assert "grade step to 4.0 % at 10.0 s" in rob["cases"]["step"]["what"]
    assert "## Robustness" in out[0]["markdown"]


def test_the_syntheses_go_to_the_dask_backend_when_it_is_chosen(tmp_path, monkeypatch):
    """Several missing designs are one batch of run_tasks on the context's backend and scheduler."""
    monkeypatch.setattr(stages, "design_task", _fake_design)
    monkeypatch.setattr(stages, "precheck", lambda spec, name: {"placement": "not checked (test double)"})
    seen = []

    def spy(fn, tasks, **kw):
        seen.append((kw["backend"], kw["scheduler"], len(tasks), kw["pool"]))
        return [fn(t) for t in tasks]

    monkeypatch.setattr(stages, "run_tasks", spy)
    ctx = Context(tmp_path, quiet=True, backend="dask", scheduler="tcp://127.0.0.1:1", jobs=2)
    syn = stages.synth_stage(ctx, load_scenario(FAST, OVERRIDES), names=("lpv_ulm", "lpv_only"))
    assert seen == [("dask", "tcp://127.0.0.1:1", 2, None)] and set(syn.outcomes) == {"lpv_ulm", "lpv_only"}
