"""A user plant end to end through the CLI: identify, the diagnosis before any solve, and the full pipeline.

The plant is tests/plants/shiftcar.py (pure Python: 20 ms actuator, 6 gears with a 0.15 s
torque interruption per shift, brake gain ~5x the top-gear throttle gain).
"""

import json
import os
import time
from pathlib import Path

import pytest
from conftest import ROOT, run_cli

ENV = {"PYTHONPATH": os.pathsep.join([str(ROOT / "tests"), os.environ.get("PYTHONPATH", "")])}
SHIFTCAR = ROOT / "tests" / "data" / "shiftcar.yaml"


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    return tmp_path_factory.mktemp("results")


@pytest.fixture(scope="module")
def only_plant(tmp_path_factory):
    p = tmp_path_factory.mktemp("scenario") / "only.yaml"
    p.write_text("vehicle:\n  plant: plants.shiftcar:ShiftCar\n")
    return p


def test_identify_writes_the_nominal_file_and_is_cached(only_plant, results, tmp_path):
    out = tmp_path / "nominal.json"
    res = run_cli("identify", only_plant, "-o", out, "--results-dir", results, "--format", "json", env=ENV)
    assert res.returncode == 0, res.stderr[-2000:]
    got = json.loads(res.stdout)
    assert got["nominal_file"] == str(out) and "bench points" in res.stderr
    nom = json.loads(out.read_text())
    assert nom["meta"]["vehicle"] == "plants.shiftcar:ShiftCar" and abs(nom["T"] - 0.0195) < 2e-3
    again = run_cli("identify", only_plant, "--results-dir", results, "--format", "json", env=ENV)
    assert again.returncode == 0 and json.loads(again.stdout)["stages"][0]["cache_hit"]


def test_only_a_plant_at_alpha_5_stops_with_the_diagnosis_before_any_solve(only_plant, results):
    t0 = time.perf_counter()
    res = run_cli("compare", only_plant, "--results-dir", results, "--format", "json", env=ENV)
    seconds = time.perf_counter() - t0
    print(f"compare on the only-plant scenario stopped after {seconds:.1f} s")
    assert res.returncode == 3 and "Traceback" not in res.stderr
    out = json.loads(res.stdout)
    assert out["error"].startswith("lpv_ulm: no controller can place the closed loop")
    assert "ulm.alpha = 10 passes this check" in out["error"]  # the hint is part of the rendered message
    rec = json.loads(Path(out["run_record"]).read_text())
    assert rec["status"] == "failed" and [s["stage"] for s in rec["stages"]] == ["identify"]


def test_alpha_auto_climbs_past_what_the_pre_check_refuses_and_designs(only_plant, results):
    """ulm.alpha_auto on the plant the paper's alpha 5 is refused for: the command climbs the ladder itself."""
    res = run_cli("synth", only_plant, "--set", "ulm.alpha_auto=true", "--results-dir", results, "--format", "json",
                  "-j", "2", env=ENV, timeout=900)
    assert res.returncode == 0, res.stderr[-2000:]
    said = [line for line in res.stderr.splitlines() if "ulm.alpha_auto: alpha" in line]
    assert said[0].startswith("ulm.alpha_auto: alpha 5 refused: lpv_ulm: no controller can place"), said
    assert said[-1] == "ulm.alpha_auto: alpha 10 (2 smaller refused)"  # 7.071 fails the pre-check too
    out = json.loads(res.stdout)
    assert out["synth"]["lpv_ulm"]["verified"] and out["synth"]["lpv_only"]["verified"]
    ulm = [(s["key"], s["cache_hit"]) for s in out["stages"] if s["stage"] == "synth"]
    assert len(ulm) == 2 and ulm[0][0] == ulm[1][0] and ulm[1][1]  # the command's design is the ladder's, cached
    rec = json.loads(Path(out["run_record"]).read_text())
    assert rec["config"]["ulm"]["alpha"] == 10.0 and rec["config"]["ulm"]["alpha_auto"] is False
    assert [r["alpha"] for r in rec["alpha_auto"]["refused"]] == [5.0, 7.071] and rec["alpha_auto"]["alpha"] == 10.0
    # the chosen design is the one an explicit ulm.alpha = 10 names: the same cache key
    again = run_cli("synth", only_plant, "--set", "ulm.alpha=10", "--results-dir", results, "--format", "json",
                    env=ENV, timeout=900)
    assert again.returncode == 0 and [s["key"] for s in json.loads(again.stdout)["stages"]
                                      if s["stage"] == "synth"] == [ulm[0][0]]


@pytest.fixture(scope="module")
def pipeline(results):
    """synth (both designs, -j 2), simulate, compare on tests/data/shiftcar.yaml (alpha = 20): once for
    the module (about 45 s on 2 cores, two cold syntheses of a plant nobody here tuned for)."""
    t0 = time.perf_counter()
    out = {}
    for cmd in ("synth", "simulate", "compare"):
        res = run_cli(cmd, SHIFTCAR, "--results-dir", results, "--format", "json", "-j", "2", env=ENV, timeout=900)
        out[cmd] = (res.returncode, json.loads(res.stdout) if res.stdout.strip() else {}, res.stderr)
    out["seconds"] = time.perf_counter() - t0
    return out


@pytest.mark.slow
def test_the_whole_pipeline_runs_on_the_user_plant(pipeline):
    print(f"synth + simulate + compare on ShiftCar: {pipeline['seconds']:.1f} s")
    for cmd in ("synth", "simulate", "compare"):
        code, out, err = pipeline[cmd]
        assert code == 0, f"{cmd}: {err[-2000:]}"
    syn = pipeline["synth"][1]["synth"]
    assert syn["lpv_ulm"]["verified"] and syn["lpv_only"]["verified"]
    cmp_ = pipeline["compare"][1]
    assert cmp_["n_runs"] == 2 and cmp_["metrics"]["lpv_ulm"]["mae"] > 0
    print(f"ShiftCar, 2 runs: MAE LPV+ULM {cmp_['metrics']['lpv_ulm']['mae']:.4f}, LPV-only "
          f"{cmp_['metrics']['lpv_only']['mae']:.4f}, LPV+FF {cmp_['metrics']['lpv_ff']['mae']:.4f} m/s; "
          f"reduction vs LPV-only {cmp_['reduction']['mae']:.1f} %")
    report = (Path(cmp_["artefacts"]) / "report.md").read_text()
    assert "user plant `plants.shiftcar:ShiftCar`" in report and "preset" not in report
