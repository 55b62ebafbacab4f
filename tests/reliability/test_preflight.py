"""Every configuration error is found before any work starts, and nothing is written."""

import json

import pytest
from conftest import ROOT, run_cli
from userplant import scenario, write_plant

SCEN = ROOT / "tests" / "data" / "ip_only.yaml"
PAPER = ROOT / "scenarios" / "paper.yaml"


def _bad_csv(tmp_path):
    f = tmp_path / "bad.csv"
    f.write_text("t_s,v_kmh\n0,10\n1,abc\n")
    return f


CASES = {
    "bad_profile": lambda t: ("simulate", SCEN, "--profile", _bad_csv(t)),
    "missing_profile": lambda t: ("compare", PAPER, "--profile", t / "nope.csv"),
    "no_profiles": lambda t: ("simulate", SCEN, "--set", "simulation.random.count=0"),
    "compare_no_profiles": lambda t: ("compare", PAPER, "--set", "compare.runs=0"),
    "unknown_preset": lambda t: ("synth", PAPER, "--set", "vehicle.preset=nope"),
    "wref_degree": lambda t: ("synth", PAPER, "--set", "design.weights.W_ref={num: [1], den: [0.25, 1, 1]}"),
    "plant_import": lambda t: ("simulate", SCEN, "--set", "vehicle.plant=no_such_module_xyz:Car",
                               "--set", "nominal.source=config",
                               "--set", f"nominal.file={ROOT / 'tests' / 'data' / 'nominal_sedan.json'}"),
    "controller_dt": lambda t: ("synth", PAPER, "--set", "simulation.controller_dt=0.02"),
    "nominal_file": lambda t: ("synth", PAPER, "--set", "nominal.source=config",
                               "--set", f"nominal.file={t / 'n.json'}"),
}
EXPECT = {
    "bad_profile": "bad.csv:3", "missing_profile": "nope.csv", "no_profiles": "no profiles",
    "compare_no_profiles": "compare.runs", "unknown_preset": "unknown preset", "wref_degree": "relative degree",
    "plant_import": "no_such_module_xyz", "controller_dt": "controller_dt", "nominal_file": "n.json",
}


@pytest.mark.parametrize("case", list(CASES))
def test_configuration_error_before_any_stage_and_nothing_written(tmp_path, case):
    results = tmp_path / "results"
    res = run_cli(*CASES[case](tmp_path), "--results-dir", results, "--format", "json", timeout=60)
    assert res.returncode == 2, (res.returncode, res.stderr)
    assert EXPECT[case] in res.stderr
    assert "Traceback" not in res.stderr
    assert "identify:" not in res.stderr and "synth:" not in res.stderr  # no stage started
    assert not results.exists()  # nothing written, not even a run record
    assert json.loads(res.stdout)["exit_code"] == 2


def test_preflight_accepts_what_the_simulator_accepts():
    """The pre-flight's controller_dt range is the simulator's."""
    from ulmlpv.errors import ConfigError
    from ulmlpv.experiments.preflight import CONTROLLER_DT_RANGE
    from ulmlpv.simulation.closed_loop import _check_controller

    class C:
        name, kernel, params, out_names, initial_state, reference_extras = "c", None, None, (), None, None

    lo, hi = CONTROLLER_DT_RANGE
    for h, ok in ((lo, True), (hi, True), (lo * 0.9, False), (hi * 1.1, False)):
        C.h = h
        try:
            _check_controller(C, 1e-4)
            accepted = True
        except ConfigError as exc:
            accepted = "outside" not in str(exc)
        assert accepted == ok, h


def test_user_plant_scenario_passes_preflight_quickly(tmp_path):
    import sys

    from ulmlpv.config.loader import load_scenario
    from ulmlpv.experiments.preflight import preflight

    write_plant(tmp_path, name="pfplant")
    sc = scenario(tmp_path)
    sc.write_text(sc.read_text().replace("toyplant:Toy", "pfplant:Toy"))
    sys.path.insert(0, str(tmp_path))
    try:
        loaded = load_scenario(sc)
        preflight(loaded, "simulate", tmp_path / "res")
    finally:
        sys.path.remove(str(tmp_path))
    assert loaded.inputs["plant"] and loaded.inputs["nominal"]


def test_an_unknown_robustness_preset_is_found_before_any_work(tmp_path):
    import yaml

    data = yaml.safe_load((ROOT / "scenarios" / "paper.yaml").read_text())
    data["robustness"]["cases"]["other"] = {"preset": "nope"}
    f = tmp_path / "rob.yaml"
    f.write_text(yaml.safe_dump(data))
    res = run_cli("compare", f, "--robustness", "--results-dir", tmp_path / "res", "--format", "json", timeout=60)
    assert res.returncode == 2, res.stderr
    err = json.loads(res.stdout)["error"]
    assert "robustness.cases.other.preset: unknown preset 'nope'" in err and str(f) in err
    assert not (tmp_path / "res" / "runs").exists()


def test_a_pre_flight_error_names_the_override_that_caused_it(tmp_path):
    res = run_cli("simulate", ROOT / "tests" / "data" / "ip_only.yaml", "--set", "simulation.controller_dt=0.02",
                  "--results-dir", tmp_path / "res", timeout=60)
    assert res.returncode == 2
    assert res.stderr.startswith("error: --set simulation.controller_dt=0.02: simulation.controller_dt: 0.02 s")


def test_unknown_cache_stage_lists_each_stage_once(tmp_path):
    res = run_cli("cache", "clear", "--stage", "bogus", "--results-dir", tmp_path)
    assert res.returncode == 2
    known = res.stderr.split("known: ", 1)[1].strip().split(", ")
    assert len(known) == len(set(known)) and "synth" in known and "synth-lpv_only" in known
