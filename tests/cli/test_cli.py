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
