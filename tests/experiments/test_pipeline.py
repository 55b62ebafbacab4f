"""End to end through the CLI: synth -> simulate -> compare -> tune-alpha on a small scenario.

One synthesis (about 1.5 min on the CI machine) is shared by every test through the cache.
"""

import json
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT, run_cli

from ulmlpv.experiments.stages import read_series_table

FAST = ROOT / "tests" / "data" / "fast.yaml"
UDDS = ROOT / "ulmlpv" / "data" / "drive-cycles" / "udds.csv"


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    return tmp_path_factory.mktemp("results")


@pytest.fixture(scope="module")
def synth_out(results):
    """The module's designs, synthesised once (about 30 s on 2 cores) and shared by its tests."""
    res = run_cli("synth", FAST, "--results-dir", results, "--format", "json", "-j", "2", timeout=900)
    assert res.returncode == 0, res.stderr[-2000:]
    return json.loads(res.stdout)


def _stage(out, name):
    return next(s for s in out["stages"] if s["stage"] == name)


def test_synth_writes_verified_controllers(synth_out):
    assert synth_out["status"] == "ok"
    for name, stage in (("lpv_ulm", "synth"), ("lpv_only", "synth-lpv_only")):
        s = synth_out["synth"][name]
        assert s["verified"] and s["vertices"] == 4 and s["gamma"] > 0
        folder = Path(_stage(synth_out, stage)["path"])
        z = np.load(folder / "controller.npz", allow_pickle=False)
        for key in ("AK", "BK", "CK", "DK", "rho_vertices", "rho_names", "alpha", "gamma", "Ts"):
            assert key in z.files
        nv, nx, _ = z["AK"].shape
        assert nv == 4 and z["BK"].shape == (4, nx, 1) and z["CK"].shape == (4, 1, nx)
        assert list(z["rho_names"]) == ["b", "P_d"] and float(z["Ts"]) == 0.01
        for f in ("controller.mat", "verification.json", "design.png"):
            assert (folder / f).stat().st_size > 0
        ver = json.loads((folder / "verification.json").read_text())
        assert ver["grid"]["ok"] and ver["grid"]["points"] == 9
    # the ULM design's LPV controller is its own synthesis, never the LPV-only one
    a = np.load(Path(_stage(synth_out, "synth")["path"]) / "controller.npz")["AK"]
    b = np.load(Path(_stage(synth_out, "synth-lpv_only")["path"]) / "controller.npz")["AK"]
    assert a.shape != b.shape or not np.allclose(a, b)


def test_second_synth_is_a_cache_hit(synth_out, results):
    res = run_cli("synth", FAST, "--results-dir", results, "--format", "json")
    out = json.loads(res.stdout)
    assert res.returncode == 0 and all(s["cache_hit"] for s in out["stages"])
    assert out["synth"] == synth_out["synth"]


def test_loader_gives_statespace_at_rho(synth_out):
    import control

    from ulmlpv.design.lpv import controller_at, load_controller

    d = load_controller(Path(_stage(synth_out, "synth")["path"]) / "controller.npz")
    rho = d.bounds.mean(axis=1)
    K = controller_at(d, rho)
    Kd = controller_at(d, rho, discrete=True)
    assert isinstance(K, control.StateSpace) and Kd.dt == 0.01
    # implementable at the sample time: every pole well below the Nyquist rate pi/h
    # (a controller pole may sit slightly right of 0: the near-integral W_z1; the closed loop is what is verified)
    assert np.max(np.abs(np.linalg.eigvals(K.A))) * 0.01 < 1.0
    # the corner value equals the vertex controller
    K0 = controller_at(d, d.rho_vertices[0])
    np.testing.assert_allclose(K0.A, d.AK[0])


def test_simulate_reports_metrics_and_writes_series(synth_out, results):
    res = run_cli("simulate", FAST, "--results-dir", results, "--format", "json", "-j", "2")
    assert res.returncode == 0, res.stderr[-2000:]
    out = json.loads(res.stdout)
    runs = out["runs"]
    assert {r["controller"] for r in runs} == {"lpv_ulm", "lpv_only", "lpv_ff"} and len(runs) == 6
    for r in runs:
        assert not r["diverged"] and not r["oscillating"]
        assert 0 < r["mae"] < 1.0 and r["max"] < 3.0
    folder = Path(_stage(out, "simulate")["path"])
    import pandas as pd

    table = pd.read_parquet(folder / "timeseries.parquet")
    runs_in_table = table.groupby(["controller", "profile"], observed=True).size()
    assert len(runs_in_table) == 6 and runs_in_table.nunique() == 1
    one = read_series_table(folder / "timeseries.parquet", "lpv_ulm", "random-0")
    for col in ("t", "v_ref", "v", "e", "u", "throttle", "brake", "gear", "u_lpv", "u_ulm", "rho_b", "rho_pd"):
        assert col in one and len(one[col]) == runs_in_table.iloc[0]
    by = {(r["controller"], r["profile"]): r for r in runs}
    assert np.mean(np.abs(one["e"])) == pytest.approx(by["lpv_ulm", "random-0"]["mae"], rel=1e-12)
    timings = _stage(out, "simulate")["summary"]["timings"]
    assert set(timings) >= {"runs", "write", "figures", "per_run", "real_time_factor"}
    assert (folder / "figures_random-0.png").stat().st_size > 0


def test_simulate_on_a_drive_cycle_file(synth_out, results):
    res = run_cli("simulate", FAST, "--profile", UDDS, "--set", "simulation.controllers=[lpv_ulm, lpv_only]",
                  "--results-dir", results, "--format", "json")
    assert res.returncode == 0, res.stderr[-2000:]
    runs = json.loads(res.stdout)["runs"]
    assert [r["profile"] for r in runs] == ["udds", "udds"]
    by = {r["controller"]: r for r in runs}
    assert by["lpv_ulm"]["outside_band"] < 0.02  # within the +-2 mph / +-1 s band 98 % of the time
    assert by["lpv_ulm"]["mae"] < by["lpv_only"]["mae"]


def test_compare_machine_interface_and_gate(synth_out, results):
    res = run_cli("compare", FAST, "--results-dir", results, "--format", "json", "-j", "2", "--runs", "5")
    assert res.returncode == 0, res.stderr[-2000:]
    out = json.loads(res.stdout)
    for key in ("reduction", "reduction_vs_feedforward", "reduction_vs_lpv_only", "reduction_vs_ip"):
        r = out[key]
        assert r["mae_ci_low"] <= r["mae"] <= r["mae_ci_high"] and r["mae_n"] == 5
    assert out["reduction"]["mae"] > out["reduction_vs_feedforward"]["mae"] > 0
    assert set(out["metrics"]) == {"lpv_ulm", "lpv_only", "lpv_ff", "ip"}
    assert len(out["runs"]) == 5 * 4
    folder = Path(_stage(out, "compare")["path"])
    for f in ("runs.csv", "report.md", "compare.json"):
        assert (folder / f).stat().st_size > 0
    gate = run_cli("compare", FAST, "--results-dir", results, "--fail-below", "99.9", "--format", "json")
    assert gate.returncode == 1 and json.loads(gate.stdout)["status"] == "gate_failed"
    ok = run_cli("compare", FAST, "--results-dir", results, "--fail-below", "1", "--format", "md")
    assert ok.returncode == 0 and "| lpv_only |" in ok.stdout
    assert "n/a (3 runs)" in ok.stdout  # fast.yaml's 3 runs: no interval (the 5-run rule)


def test_synth_progress_counts_its_designs(synth_out, results):
    res = run_cli("synth", FAST, "--results-dir", results)
    assert res.returncode == 0, res.stderr[-2000:]
    lines = [ln for ln in res.stderr.splitlines() if ln.startswith("[design ")]
    assert [ln.split("]")[0] for ln in lines] == ["[design 1 of 2", "[design 2 of 2"]
    assert all("from the cache" in ln and "elapsed" in ln for ln in lines)
    quiet = run_cli("synth", FAST, "--results-dir", results, "--quiet")
    assert quiet.returncode == 0 and "[design" not in quiet.stderr


def test_compare_out_folder_latest_link_and_report_path(synth_out, results, tmp_path):
    out = tmp_path / "report"
    res = run_cli("compare", FAST, "--results-dir", results, "-j", "2", "--runs", "5", "--out", out)
    assert res.returncode == 0, res.stderr[-2000:]
    assert Path(res.stdout.strip().splitlines()[-1]) == out / "report.md"
    latest = results / "latest" / "compare"
    assert latest.is_symlink()
    entry = latest.resolve()
    assert entry.parent == (results / "cache").resolve()
    assert (out / "report.md").read_text() == (entry / "report.md").read_text()
    assert (out / "compare.json").is_file() and (out / "runs.csv").is_file()
    assert [f.name for f in entry.glob("*.png")] and all((out / f.name).is_file() for f in entry.glob("*.png"))
    assert not (out / "meta.json").exists()
    # a file where the folder should be: refused before any work, nothing written
    blocker = tmp_path / "a-file"
    blocker.write_text("keep")
    bad = run_cli("compare", FAST, "--results-dir", tmp_path / "fresh", "--out", blocker)
    assert bad.returncode == 2 and "--out" in bad.stderr and "Traceback" not in bad.stderr
    assert blocker.read_text() == "keep" and not (tmp_path / "fresh" / "cache").exists()
    # the run is listed and shown with the stages it ran
    listed = json.loads(run_cli("runs", "list", "--results-dir", results, "--format", "json").stdout)["runs"]
    mine = [r for r in listed if r["command"] == "compare" and r["status"] == "ok"][-1]
    shown = run_cli("runs", "show", mine["id"][:-2], "--results-dir", results)
    assert shown.returncode == 0, shown.stderr
    assert f"run       {mine['id']}" in shown.stdout and "compare" in shown.stdout and "hit" in shown.stdout


def test_backends_give_identical_metrics(synth_out, results):
    """--jobs 1, --jobs 2 and a real dask LocalCluster: the same numbers, in the same order."""
    from ulmlpv.config import load_scenario
    from ulmlpv.experiments.parallel import run_tasks
    from ulmlpv.experiments.profiles import profile_specs
    from ulmlpv.experiments.tasks import simulate_task, tasks_for

    sc = load_scenario(FAST).scenario
    ident = Path(_stage(synth_out, "identify")["path"]) / "nominal.json"
    paths = {"lpv_ulm": _stage(synth_out, "synth")["path"], "lpv_only": _stage(synth_out, "synth-lpv_only")["path"]}
    tasks = tasks_for(sc, ident, paths, ("lpv_ulm", "lpv_ff"), profile_specs(sc))
    one = run_tasks(simulate_task, tasks, jobs=1, quiet=True)
    two = run_tasks(simulate_task, tasks, jobs=2, quiet=True)
    pytest.importorskip("dask.distributed")
    dask = run_tasks(simulate_task, tasks, backend="dask", jobs=2, quiet=True)
    assert one == two == dask
    assert len({r["mae"] for r in one}) == len(one)  # different runs really differ


def test_destabilising_alpha_is_exit_3_with_a_failed_record(results):
    res = run_cli("simulate", FAST, "--set", "simulation.controllers=[ip]", "--set", "ulm.alpha=0.5",
                  "--results-dir", results, "--format", "json")
    assert res.returncode == 3 and "Traceback" not in res.stderr
    out = json.loads(res.stdout)
    assert "oscillates" in out["error"]
    rec = json.loads(Path(out["run_record"]).read_text())
    assert rec["status"] == "failed" and "oscillates" in rec["reason"] and rec["exit_code"] == 3


def test_tune_alpha_grid(synth_out, results):
    """Two grid points, each an LPV+ULM synthesis and its runs (about 30 s on 2 cores; the one at
    alpha = 5 is the module's cached design)."""
    res = run_cli("tune-alpha", FAST, "--grid", "--results-dir", results, "--format", "json", timeout=900)
    assert res.returncode == 0, res.stderr[-2000:]
    out = json.loads(res.stdout)
    assert [e["alpha"] for e in out["evaluations"]] == [5.0, 10.0]
    assert out["chosen_alpha"] in (5.0, 10.0)
    assert out["J_chosen"] == min(e["J"] for e in out["evaluations"])
    assert (Path(out["artefacts"]) / "alpha_curve.png").stat().st_size > 0


def test_the_library_api_is_the_cli_s_cache(synth_out, results):
    """ulmlpv.synth on the CLI's results folder: the same entry (bit for bit the same controller);
    simulate and compare through the API: typed results, the same numbers as the CLI."""
    import dataclasses

    import ulmlpv
    from ulmlpv.errors import UsageError

    d = ulmlpv.synth(FAST, results_dir=results)
    cli = _stage(synth_out, "synth")
    assert d.cache_hit and d.key == cli["key"] and d.path == Path(cli["path"])
    z = np.load(Path(cli["path"]) / "controller.npz", allow_pickle=False)
    for m in ("AK", "BK", "CK", "DK"):
        assert np.array_equal(getattr(d.controller, m), z[m])
    assert d.verified and d.gamma == synth_out["synth"]["lpv_ulm"]["gamma"]
    K = d.to_control(d.bounds.mean(axis=1))
    assert K.ninputs == 1 and K.noutputs == 1
    assert d.save(results.parent / "K.mat").stat().st_size > 0

    run = ulmlpv.simulate(FAST, d, profile="udds", results_dir=results)
    again = run_cli("simulate", FAST, "--profile", "udds", "--set", "simulation.controllers=[lpv_ulm]",
                    "--results-dir", results, "--format", "json")
    assert again.returncode == 0, again.stderr[-2000:]
    cli_run = json.loads(again.stdout)["runs"][0]
    assert run.profile == "udds" and run.mae == cli_run["mae"] and run.metrics["switches"] == cli_run["switches"]
    frame = run.to_frame()
    assert len(frame) == len(run.series["t"]) and "v_ref" in frame.columns
    with pytest.raises(UsageError, match="another scenario"):
        ulmlpv.simulate(FAST, dataclasses.replace(d, key="0" * 64), profile="udds", results_dir=results)

    res = run_cli("compare", FAST, "--results-dir", results, "-j", "2", "--runs", "5", "--format", "json")
    c = ulmlpv.compare(FAST, runs=5, results_dir=results)
    doc = json.loads(res.stdout)
    assert c.cache_hit and c.metrics == doc["metrics"]
    r = c.reduction("lpv_only")
    assert r.percent == doc["reduction_vs_lpv_only"]["mae"] and r.n == 5
    with pytest.raises(UsageError, match="was not compared"):
        c.reduction("nope")


def test_import_ulmlpv_is_light_and_names_its_api():
    import subprocess
    import sys

    code = ("import sys, ulmlpv; print(sorted(ulmlpv.__all__)); "
            "print(any(m.startswith(('ulmlpv.experiments', 'ulmlpv.api')) or m == 'numpy' for m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60).stdout.split("\n")
    assert {"synth", "simulate", "compare", "identify", "load", "Design", "Simulation"} <= set(eval(out[0]))
    assert out[1] == "False"
