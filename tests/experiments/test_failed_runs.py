"""A failed run stage keeps the metrics of every run and the logs of the failing ones in the run folder."""

import json

import pandas as pd
from plants.shiftcar import ShiftCar

from ulmlpv.config.schema import Scenario
from ulmlpv.experiments.failures import divergence_error, keep_failed_runs
from ulmlpv.experiments.profiles import profile_specs
from ulmlpv.experiments.runs import Context, RunRecord
from ulmlpv.experiments.tasks import simulate_task, tasks_for
from ulmlpv.vehicle import identify_nominal


def test_failing_runs_are_rerun_with_logging_and_kept(tmp_path):
    sc = Scenario.model_validate({
        "vehicle": {"plant": "plants.shiftcar:ShiftCar"},
        "ulm": {"alpha": 0.5},  # the iPI oscillates at this alpha (paper §2.3)
        "simulation": {"random": {"count": 2, "duration_s": 15}, "controllers": ["ip"]},
    })
    nom = identify_nominal(ShiftCar(), v_grid=[0, 5, 10, 20, 30, 40], u_grid=[0, 25, 50, 75, 100],
                           u_b_grid=[0, 50, 100])
    nom.save(tmp_path / "nominal.json")
    tasks = tasks_for(sc, tmp_path / "nominal.json", {}, ["ip"], profile_specs(sc))
    runs = [simulate_task(t) for t in tasks]
    err = divergence_error(runs)
    assert err is not None and all("series" not in r for r in runs)
    record = RunRecord(tmp_path / "results", "compare", [])
    record.save()
    ctx = Context(results_dir=tmp_path / "results", quiet=True, record=record)
    folder = keep_failed_runs(ctx, runs, tasks, err)
    table = pd.read_csv(record.path.parent / "runs.csv")
    assert len(table) == len(runs) and table["oscillating"].all()
    logs = sorted(p.name for p in folder.glob("*.csv"))
    assert logs == sorted(f"ip__{r['profile']}.csv" for r in runs)
    kept = pd.read_csv(folder / logs[0])
    # the re-run is the failing run itself: same metrics from its log
    r0 = next(r for r in runs if logs[0] == f"ip__{r['profile']}.csv")
    assert abs(kept["e"].abs().mean() - r0["mae"]) < 1e-6
    assert str(folder) in err.message and "runs.csv" in err.message
    json.dumps(err.details)
