import json
import subprocess
import sys

import pytest

HEAVY = ("cvxpy", "control", "matplotlib", "pandas", "numba", "scipy")


@pytest.mark.parametrize("args", [["--help"], ["synth", "--help"], ["compare", "--help"], ["cache", "--help"]])
def test_help_imports_no_heavy_module(args):
    code = (
        "import sys, runpy\n"
        f"sys.argv = ['ulmlpv', *{args!r}]\n"
        "try:\n    runpy.run_module('ulmlpv', run_name='__main__')\n"
        "except SystemExit:\n    pass\n"
        f"print('HEAVY=' + ','.join(m for m in {HEAVY!r} if m in sys.modules))\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert "HEAVY=\n" in res.stdout or res.stdout.rstrip().endswith("HEAVY="), res.stdout[-300:]


def test_version(cli):
    res = cli("--version")
    assert res.returncode == 0 and res.stdout.startswith("ulmlpv ")


def test_config_show_resolves_extends_and_overrides(cli, paper_yaml):
    res = cli("config", "show", paper_yaml, "--set", "ulm.alpha=3", "--seed", "9", "--format", "json")
    assert res.returncode == 0, res.stderr
    cfg = json.loads(res.stdout)
    assert cfg["ulm"]["alpha"] == 3.0 and cfg["seed"] == 9
    assert cfg["simulation"]["controller_dt"] == 0.01  # from configs/default.yaml


def test_cache_commands_on_empty_results(cli, tmp_path):
    res = cli("cache", "verify", "--results-dir", tmp_path, "--format", "json")
    assert res.returncode == 0 and json.loads(res.stdout)["ok"] == 0
    res = cli("cache", "ls", "--results-dir", tmp_path, "--format", "json")
    assert json.loads(res.stdout) == {"status": "ok", "entries": []}


def test_results_dir_env_var(cli, tmp_path, paper_yaml):
    res = cli("cache", "ls", "--format", "json", env={"ULMLPV_RESULTS_DIR": str(tmp_path)})
    assert res.returncode == 0


def test_cache_verify_cli_reports_truncated_entry(cli, tmp_path):
    import numpy as np

    from ulmlpv.experiments.cache import Cache
    from ulmlpv.io import save_npz

    e = Cache(tmp_path / "cache").publish("d" * 64, "synth", lambda d: save_npz(d / "x.npz", x=np.ones(999)))
    (e.path / "x.npz").write_bytes(b"PK")
    res = cli("cache", "verify", "--results-dir", tmp_path, "--format", "json")
    assert res.returncode == 1
    out = json.loads(res.stdout)
    assert out["status"] == "corrupt" and out["corrupt"][0]["key"] == "d" * 64


def test_usage_error_exit_code(cli):
    res = cli("synth")
    assert res.returncode == 2 and "Traceback" not in res.stderr


def test_tune_alpha_filter_grid_reaches_the_scenario_and_is_checked(cli, paper_yaml, tmp_path):
    """--filter-grid sets tune_alpha.filter_grid with the grid method; a T_i below h and a filter without
    T_i are clear errors before any synthesis."""
    res = cli("tune-alpha", paper_yaml, "--filter-grid", "0.1,0.001", "--results-dir", tmp_path, "--quiet")
    assert res.returncode == 2 and "T_i = 0.001 s is below the controller sample time" in res.stderr
    res = cli("tune-alpha", paper_yaml, "--filter-grid", "0.1", "--method", "bounded", "--set", "ulm.filter.kind=delay",
              "--results-dir", tmp_path, "--quiet")
    assert res.returncode == 2 and "has none" in res.stderr and "Traceback" not in res.stderr


def _record(results, command, status, stages=()):
    from ulmlpv.experiments.runs import RunRecord, StageOutcome

    rec = RunRecord(results, command, [command, "scenarios/paper.yaml"])
    for name, hit in stages:
        rec.add_stage(StageOutcome(name, name[0] * 64, results / "cache" / name, hit, 1.5, {}))
    rec.save()
    if status != "running":
        rec.finish(status, None if status == "ok" else "stopped", exit_code=0 if status == "ok" else 130)
    return rec


def test_runs_list_and_show(cli, tmp_path):
    ok = _record(tmp_path, "compare", "ok", [("identify", True), ("synth", False)])
    killed = _record(tmp_path, "synth", "running")
    (tmp_path / "runs" / "not-a-run").mkdir()  # no run.json: skipped
    res = cli("runs", "list", "--results-dir", tmp_path, "--format", "json")
    assert res.returncode == 0, res.stderr
    runs = json.loads(res.stdout)["runs"]
    assert [r["id"] for r in runs] == [ok.id, killed.id]
    assert runs[0]["status"] == "ok" and runs[0]["stages"] == 2 and runs[0]["cache_hits"] == 1
    assert runs[1]["status"] == "running" and runs[1]["seconds"] is None
    table = cli("runs", "list", "--results-dir", tmp_path, "--last", "1")
    assert killed.id in table.stdout and ok.id not in table.stdout

    shown = cli("runs", "show", ok.id[:-3], "--results-dir", tmp_path)
    assert shown.returncode == 0, shown.stderr
    assert "ulmlpv compare scenarios/paper.yaml" in shown.stdout and "status    ok, exit 0" in shown.stdout
    assert "identify" in shown.stdout and "hit" in shown.stdout and "computed" in shown.stdout
    latest = json.loads(cli("runs", "show", "latest", "--results-dir", tmp_path, "--format", "json").stdout)
    assert latest["run"]["id"] == killed.id and latest["run"]["status"] == "running"


def test_runs_show_unknown_or_ambiguous_id_is_exit_2(cli, tmp_path):
    a, b = _record(tmp_path, "synth", "ok"), _record(tmp_path, "synth", "ok")
    common = a.id[: next(i for i, (x, y) in enumerate(zip(a.id, b.id)) if x != y)]
    for run_id, says in (("nope", "no run 'nope'"), (common, "matches 2 runs")):
        res = cli("runs", "show", run_id, "--results-dir", tmp_path, "--format", "json")
        assert res.returncode == 2 and "Traceback" not in res.stderr
        assert says in json.loads(res.stdout)["error"]
    empty = cli("runs", "list", "--results-dir", tmp_path / "none", "--format", "json")
    assert empty.returncode == 0 and json.loads(empty.stdout)["runs"] == []


def test_help_lists_every_command_with_examples(cli):
    top = cli("--help").stdout
    for name in ("identify", "synth", "simulate", "tune-alpha", "tune-baseline", "compare", "config", "cache", "runs"):
        assert name in top, name
    for name in ("identify", "synth", "simulate", "tune-alpha", "tune-baseline", "compare"):
        text = cli(name, "--help").stdout
        assert "Example" in text and "SCENARIO" in text, name
    assert "KEY=VALUE" in cli("compare", "--help").stdout
