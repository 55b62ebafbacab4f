"""An FMI 2.0 co-simulation FMU as the truth plant: identified, designed for and compared on,
with every FMU problem named before any work.

The FMU is built at test time from ``tests/plants/fmu/car.c`` with the system C compiler
(``tests/plants/fmu_car.py``); its truth: lag T = 0.1 s, throttle 60 N/%, brake 120 N/%.
"""

import json
import sys
import textwrap
from pathlib import Path

import pytest
from conftest import ROOT, run_cli

pytest.importorskip("fmpy", reason="FMU plants need the fmi extra (pip install 'ulmlpv[fmi]')")
sys.path.insert(0, str(ROOT / "tests" / "plants"))
from fmu_car import build_car_fmu, compiler  # noqa: E402

#: one worker runs them all (bootstrap.py's --dist loadgroup): the later tests reuse the first one's designs
pytestmark = [pytest.mark.skipif(compiler() is None, reason="no C compiler to build the test FMU"),
              pytest.mark.xdist_group("fmu_plant")]

PLANT = """\
  plant:
    fmu: {fmu}
    inputs: {{throttle: gas, brake: brake}}
    outputs: {{speed: v, acceleration: a}}
    start_speed: v0
    mass: mass
"""


def _scenario(folder: Path, fmu: str = "car.fmu", plant: str = PLANT, extra: str = "") -> Path:
    p = folder / "fmu.yaml"
    p.write_text("extends: default\nname: fmu-car\nseed: 7\nvehicle:\n" + plant.format(fmu=fmu) + textwrap.dedent("""\
        synthesis:
          grid_points: 3
        simulation:
          random:
            count: 2
            duration_s: 20
          controllers: [lpv_ulm, lpv_only, lpv_ff]
        compare:
          runs: 2
          tuned_baselines: false
          baselines: [lpv_only, lpv_ff]
        """) + textwrap.dedent(extra))
    return p


@pytest.fixture(scope="module")
def car(tmp_path_factory):
    folder = tmp_path_factory.mktemp("fmu")
    build_car_fmu(folder)
    return folder


def test_identify_synth_and_compare_run_on_an_fmu_plant(car):
    """The three commands end to end through fmpy (about 45 s on 2 cores: the bench points are FMU
    steps, then two cold syntheses and a short comparison; the point is the whole path)."""
    results = car / "results"
    ident = run_cli("identify", _scenario(car), "--results-dir", results, "--format", "json", timeout=300)
    assert ident.returncode == 0, ident.stderr[-2000:]
    nominal = json.loads(Path(json.loads(ident.stdout)["nominal_file"]).read_text())
    assert abs(nominal["T"] - 0.1) <= 0.005  # the lag within 5 % of the truth
    b_lo, b_hi = json.loads(ident.stdout)["identify"]["b_range"]
    assert abs(b_hi - 120.0) <= 6.0 and abs(b_lo - 60.0) <= 3.0  # brake and throttle gains, N/%
    assert nominal["mass"] == 1500.0  # read from the FMU's parameter
    res = run_cli("compare", _scenario(car), "--results-dir", results, "-j", "2", "--format", "json", timeout=900)
    assert res.returncode == 0, res.stderr[-2000:]
    doc = json.loads(res.stdout)
    assert doc["n_runs"] == 2 and set(doc["metrics"]) == {"lpv_ulm", "lpv_only", "lpv_ff"}
    assert all(s["stage"] != "identify" or s["cache_hit"] for s in doc["stages"])
    # the key holds the FMU's content: the same bytes elsewhere are a hit, other bytes are not
    moved = car / "moved"
    moved.mkdir(exist_ok=True)
    (moved / "car.fmu").write_bytes((car / "car.fmu").read_bytes())
    again = run_cli("identify", _scenario(moved), "--results-dir", results, "--format", "json", timeout=300)
    assert json.loads(again.stdout)["stages"][0]["cache_hit"]


@pytest.mark.parametrize("case, says", [
    ("missing_output", "outputs.speed = 'vel' is not a variable of the FMU"),
    ("wrong_causality", "inputs.throttle = 'v' has causality output, expected input"),
    ("model_exchange", "a model-exchange FMU"),
    ("fmi3", "FMI 3.0"),
    ("no_file", "no such file"),
    ("step", "the FMU's step is 0.001 s"),
    ("sensors_twice", "the FMU models its sensors"),
])
def test_fmu_problems_are_exit_2_naming_what_is_wrong(car, tmp_path, case, says):
    plant, folder, fmu = PLANT, car, "car.fmu"
    if case == "missing_output":
        plant = PLANT.replace("speed: v,", "speed: vel,")
    elif case == "wrong_causality":
        plant = PLANT.replace("throttle: gas", "throttle: v")
    elif case == "model_exchange":
        build_car_fmu(tmp_path, "me.fmu", model_exchange_only=True)
        fmu = str(tmp_path / "me.fmu")
    elif case == "fmi3":
        build_car_fmu(tmp_path, "three.fmu", version="3.0")
        fmu = str(tmp_path / "three.fmu")
    elif case == "no_file":
        folder, fmu = tmp_path, "nope.fmu"
    elif case == "sensors_twice":
        plant = PLANT + "    models_sensors: true\n"
    scen = _scenario(folder, fmu, plant)
    if case == "step":  # 0.5 ms: not a whole number of the FMU's 1 ms steps
        scen.write_text(scen.read_text().replace("simulation:\n", "simulation:\n  plant_dt: 0.0005\n", 1))
    res = run_cli("identify", scen, "--results-dir", tmp_path / "res", "--format", "json", timeout=120)
    assert res.returncode == 2, (res.returncode, res.stderr[-1500:])
    assert says in res.stderr, res.stderr[-1500:]
    assert "Traceback" not in res.stderr and not (tmp_path / "res" / "runs").exists()


def test_a_snapshot_start_speed_drives_up_once_and_restores_the_state(car, tmp_path):
    """start_speed: snapshot for an FMU without a start-speed parameter (v0 left at 0)."""
    from ulmlpv.config import load_scenario
    from ulmlpv.vehicle.fmu import FmuPlant

    scen = _scenario(car, plant=PLANT.replace("start_speed: v0", "start_speed: snapshot"))
    plant = FmuPlant(load_scenario(scen).scenario.vehicle.plant)
    first = plant.reset(12.0)
    assert abs(first.v - 12.0) < 0.05 and abs(first.a) < 0.02  # steady at the asked speed
    stepped = [plant.step(20.0, 1e-3).v for _ in range(500)]
    again = plant.reset(12.0)  # the saved state again, not a second drive-up
    assert (again.v, again.a) == (first.v, first.a) and len(plant._snapshots) == 1
    assert stepped[-1] > first.v
    res = run_cli("identify", scen, "--results-dir", tmp_path / "res", "--format", "json", timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    nominal = json.loads(Path(json.loads(res.stdout)["nominal_file"]).read_text())
    assert abs(nominal["T"] - 0.1) <= 0.005


def _closed_loop_through_fmpy(fmu_path: Path, scen: Path):
    """The exported controller FMU and the FMU plant in one loop, each stepped through fmpy: the
    controller first in every macro step (inputs set, outputs read, doStep), then the plant."""
    import numpy as np
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    from ulmlpv.config import load_scenario
    from ulmlpv.experiments.profiles import make_profile, profile_specs
    from ulmlpv.vehicle.scenario import build_vehicle

    sc = load_scenario(scen).scenario
    spec = profile_specs(sc)[0]
    prof = make_profile(sc, spec)
    plant = build_vehicle(sc, seed=int(spec.noise_seed))  # the FMU plant with ulmlpv's sensor chain
    md = read_model_description(str(fmu_path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    h = float(md.defaultExperiment.stepSize)
    ctrl = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmu_path)),
                     modelIdentifier=md.coSimulation.modelIdentifier, instanceName="controller")
    ctrl.instantiate()
    ctrl.setupExperiment(startTime=0.0)
    ctrl.enterInitializationMode()
    ctrl.exitInitializationMode()
    dt = sc.simulation.plant_dt
    n_sub = round(h / dt)
    m = plant.reset(float(prof.v[0]))
    ins = [vr[k] for k in ("v_ref", "a_ref", "jerk_ref", "v_m", "a_m")]
    pedal = []
    for k in range(len(prof.t)):
        ctrl.setReal(ins, [prof.v[k], prof.a[k], prof.jerk[k], float(m.v), float(m.a)])
        ctrl.setInteger([vr["gear"]], [int(m.gear)])
        ctrl.setBoolean([vr["shift_in_progress"]], [bool(getattr(m, "shift_in_progress", 0.0) > 0.5)])
        (u,) = ctrl.getReal([vr["pedal"]])
        ctrl.doStep(currentCommunicationPoint=k * h, communicationStepSize=h)
        for _ in range(n_sub):
            m = plant.step(u, dt)
        pedal.append(u)
    ctrl.freeInstance()
    return np.array(pedal)


def test_the_exported_controller_drives_the_fmu_plant_as_ulmlpv_simulate_does(car, tmp_path):
    """export-fmu on the FMU-plant scenario (its check passes), then a loop of the two FMUs through
    fmpy gives the pedal of ``ulmlpv simulate`` on the same plant, profile and noise, bit for bit."""
    from ulmlpv.experiments.stages import SERIES_FILE, read_series_table

    results = car / "results"  # the designs of the compare test above, when it ran first
    scen = _scenario(car)
    out = tmp_path / "fmus"
    res = run_cli("export-fmu", scen, "--controller", "lpv_ulm", "--out", out, "--results-dir", results,
                  "-j", "2", "--format", "json", timeout=900)
    assert res.returncode == 0, res.stderr[-2000:]
    doc = json.loads(res.stdout)
    assert doc["compiled"] and doc["check"]["bit_identical"] and doc["check"]["replay_matches_run"]
    assert doc["report"] == str(out / "lpv_ulm.fmu") and (out / "lpv_ulm.fmu").is_file()
    again = run_cli("export-fmu", scen, "--results-dir", results, "--format", "json", timeout=300)
    assert json.loads(again.stdout)["stages"][-1]["cache_hit"]
    import ulmlpv  # the library's export is the CLI's entry

    lib = ulmlpv.export_fmu(scen, "lpv_ulm", out=tmp_path / "lib", results_dir=results)
    assert lib.cache_hit and lib.bit_identical and lib.h == 0.01
    assert lib.fmu.read_bytes() == (out / "lpv_ulm.fmu").read_bytes()
    sim = run_cli("simulate", scen, "--set", "simulation.controllers=[lpv_ulm]", "--results-dir", results,
                  "--format", "json", timeout=600)
    assert sim.returncode == 0, sim.stderr[-2000:]
    sim_doc = json.loads(sim.stdout)
    folder = Path(next(s["path"] for s in sim_doc["stages"] if s["stage"] == "simulate"))
    first = sim_doc["runs"][0]["profile"]
    expected = read_series_table(folder / SERIES_FILE, "lpv_ulm", first)["u"]
    got = _closed_loop_through_fmpy(out / "lpv_ulm.fmu", scen)
    assert len(got) == len(expected) and (got == expected).all(), abs(got - expected).max()


def test_export_fmu_refuses_an_unknown_controller_before_any_work(car, tmp_path):
    res = run_cli("export-fmu", _scenario(car), "--controller", "lpv_fast", "--results-dir", tmp_path / "res",
                  timeout=120)
    assert res.returncode == 2 and "one of lpv_ulm, lpv_only, lpv_ff, lpv_2dof, ip" in res.stderr, res.stderr
    assert not (tmp_path / "res").exists()


ROBUSTNESS = """\
    robustness:
      runs: 2
      cases:
        heavy: {fmu_parameters: {mass: 1800.0}}
        noisy: {accel_noise_std: 0.2}
    """


def test_robustness_cases_change_the_fmu_plant_through_its_parameters(car, tmp_path):
    results = car / "results"  # the comparison of the first test, when it ran first
    res = run_cli("compare", _scenario(car, extra=ROBUSTNESS), "--robustness", "--results-dir", results, "-j", "2",
                  "--format", "json", timeout=900)
    assert res.returncode == 0, res.stderr[-2000:]
    folder = Path(next(s["path"] for s in json.loads(res.stdout)["stages"] if s["stage"] == "robustness"))
    rob = json.loads((folder / "robustness.json").read_text())
    assert rob["case_order"] == ["nominal", "heavy", "noisy"]
    assert rob["cases"]["heavy"]["what"] == "FMU parameters mass = 1800"
    mae = {c: rob["cases"][c]["metrics"]["lpv_ulm"]["mae"] for c in rob["case_order"]}
    assert mae["heavy"] != mae["nominal"] and mae["noisy"] != mae["nominal"]  # the truth did change
    for case, says in [("fade: {brake_fade: 0.7}", "robustness.cases.fade.brake_fade: not a change FMU plant "
                                                     "car.fmu can take"),
                       ("bad: {fmu_parameters: {massx: 1.0}}",
                        "parameters.massx = 'massx' is not a variable of the FMU")]:
        extra = "    robustness:\n      runs: 2\n      cases:\n        " + case + "\n"
        bad = run_cli("compare", _scenario(car, extra=extra), "--robustness", "--results-dir", tmp_path / "res",
                      timeout=120)
        assert bad.returncode == 2 and says in bad.stderr and "robustness.cases." in bad.stderr, bad.stderr[-1500:]
        assert not (tmp_path / "res" / "runs").exists()


def test_tune_alpha_runs_on_the_fmu_plant(car):
    """The grid point alpha = 5 is the comparison's own LPV+ULM design: served from the cache."""
    results = car / "results"
    res = run_cli("tune-alpha", _scenario(car, extra="tune_alpha:\n  grid: [5]\n  runs: 2\n"), "--grid",
                  "--results-dir", results, "--format", "json", timeout=900)
    assert res.returncode == 0, res.stderr[-2000:]
    doc = json.loads(res.stdout)
    (ev,) = doc["evaluations"]
    assert doc["chosen_alpha"] == 5.0 and not ev["diverged"] and ev["mae"] < 0.05, doc
