"""Identification on several workers gives the model of one: the built-in roller's points on numba
threads, a user plant's points on worker processes with an instance of the plant each."""

import json
from pathlib import Path

import numpy as np

from ulmlpv.vehicle import Vehicle
from ulmlpv.vehicle.bench import PlantBench
from ulmlpv.vehicle.identification import steady_state_map


def test_the_built_in_roller_gives_the_same_map_on_any_number_of_threads():
    veh = Vehicle.from_preset("sedan")
    v, u = np.array([0.0, 5.0, 12.0, 30.0]), np.array([0.0, 20.0, 60.0, -40.0])
    one = steady_state_map(veh, v, u, settle_s=0.5, average_s=0.1, threads=1)
    two = steady_state_map(veh, v, u, settle_s=0.5, average_s=0.1, threads=2)
    assert np.array_equal(one, two) and np.all(np.isfinite(one))


def test_a_user_plant_identified_on_worker_processes_is_the_serial_model(tmp_path, monkeypatch):
    """Forced onto the workers (threshold 0): the same nominal file, byte for byte."""
    import ulmlpv

    scen = Path(__file__).resolve().parents[1] / "data" / "shiftcar.yaml"
    serial = ulmlpv.identify(scen, jobs=1, results_dir=tmp_path / "one")
    monkeypatch.setattr(PlantBench, "parallel_min_s", 0.0)
    from ulmlpv.experiments import stages

    calls = []

    def spy(fn, tasks, **kw):
        calls.append((kw["label"], kw["jobs"], len(tasks)))
        return real(fn, tasks, **kw)

    real = stages.run_tasks
    monkeypatch.setattr(stages, "run_tasks", spy)
    parallel = ulmlpv.identify(scen, jobs=2, results_dir=tmp_path / "two")
    assert calls and all(c[:2] == ("identify bench", 2) and c[2] > 1 for c in calls), calls
    assert json.dumps(serial.to_dict(), sort_keys=True) == json.dumps(parallel.to_dict(), sort_keys=True)
    assert serial.meta["plant_steps"] == parallel.meta["plant_steps"] > 0
