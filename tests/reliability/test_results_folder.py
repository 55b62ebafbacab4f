"""Unwritable results folders name the path and the cause (exit 2), and
``--format json`` prints one JSON object on every exit, usage errors included."""

import json
import os
import resource

import pytest
from conftest import ROOT, run_cli
from userplant import env, scenario, write_plant

SCEN = ROOT / "tests" / "data" / "ip_only.yaml"


def _one_json(stdout: str) -> dict:
    lines = [ln for ln in stdout.splitlines() if ln.strip()]
    assert len(lines) == 1, stdout
    return json.loads(lines[0])


def test_results_path_is_a_file(tmp_path):
    f = tmp_path / "results"
    f.write_text("not a folder")
    for args in (("simulate", SCEN), ("cache", "verify"), ("cache", "ls"), ("cache", "clear")):
        res = run_cli(*args, "--results-dir", f, "--format", "json")
        assert res.returncode == 2, (args, res.returncode, res.stderr)
        assert str(f) in res.stderr and "not a folder" in res.stderr and "traceback" not in res.stderr
        assert _one_json(res.stdout)["exit_code"] == 2


def test_results_path_under_a_file(tmp_path):
    (tmp_path / "f").write_text("x")
    res = run_cli("simulate", SCEN, "--results-dir", tmp_path / "f" / "results", "--format", "json")
    assert res.returncode == 2 and str(tmp_path / "f" / "results") in res.stderr, res.stderr
    assert _one_json(res.stdout)["status"] == "error"


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_read_only_results_folder(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        res = run_cli("simulate", SCEN, "--results-dir", ro, "--format", "json")
    finally:
        ro.chmod(0o755)
    assert res.returncode == 2 and str(ro) in res.stderr and "not writable" in res.stderr


def test_file_size_limit_mid_run_is_exit_2_naming_the_file(tmp_path):
    """``ulimit -f`` (EFBIG, what a full disk looks like to a writer) during the simulate stage."""
    write_plant(tmp_path)
    sc = scenario(tmp_path)
    import subprocess
    import sys

    def limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (60_000, 60_000))

    e = dict(os.environ, MPLBACKEND="Agg", **env(tmp_path))
    e.pop("ULMLPV_RESULTS_DIR", None)
    res = subprocess.run([sys.executable, "-m", "ulmlpv", "simulate", str(sc), "--results-dir", str(tmp_path / "res"),
                          "--format", "json"], cwd=ROOT, env=e, capture_output=True, text=True, timeout=120,
                         preexec_fn=limit)
    assert res.returncode == 2, res.stderr
    assert "cannot write" in res.stderr and str(tmp_path / "res") in res.stderr
    assert "internal error" not in res.stderr and "Traceback" not in res.stderr
    assert _one_json(res.stdout)["exit_code"] == 2
    verify = run_cli("cache", "verify", "--results-dir", tmp_path / "res", "--format", "json")
    assert verify.returncode == 0 and json.loads(verify.stdout)["corrupt"] == []


def test_running_out_of_memory_is_named_not_an_internal_error(tmp_path):
    """A 90 000 s profile (allowed by an explicit simulation.max_profile_s) under a 2.5 GB address-space limit."""
    write_plant(tmp_path)
    sc = scenario(tmp_path)
    long = tmp_path / "long.csv"
    long.write_text("t_s,v_kmh\n0,30\n90000,30\n")
    import subprocess
    import sys

    def limit():
        resource.setrlimit(resource.RLIMIT_AS, (2_500_000_000, 2_500_000_000))

    e = dict(os.environ, MPLBACKEND="Agg", **env(tmp_path))
    e.pop("ULMLPV_RESULTS_DIR", None)
    res = subprocess.run([sys.executable, "-m", "ulmlpv", "simulate", str(sc), "--profile", str(long),
                          "--set", "simulation.max_profile_s=1e5", "--results-dir", str(tmp_path / "res"),
                          "--format", "json"], cwd=ROOT, env=e, capture_output=True, text=True, timeout=300,
                         preexec_fn=limit)
    assert res.returncode == 2, res.stderr[-1500:]
    assert _one_json(res.stdout)["error"].startswith("out of memory")
    assert "internal error" not in res.stderr and "Traceback" not in res.stderr
    rec = json.loads(next((tmp_path / "res" / "runs").glob("*/run.json")).read_text())
    assert rec["status"] == "failed" and rec["exit_code"] == 2


@pytest.mark.parametrize("args", [
    ("compare", str(SCEN), "--runs", "0"),
    ("simulate", str(SCEN), "--jobs", "0"),
    ("synth", str(SCEN), "--no-such-option"),
    ("synth",),
    ("cache", "clear", "--stage", "nope"),
    ("simulate", "/no/such/scenario.yaml"),
])
def test_json_on_every_exit(tmp_path, args):
    res = run_cli(*args, "--format", "json", "--results-dir", tmp_path / "r")
    assert res.returncode == 2, (res.returncode, res.stderr)
    out = _one_json(res.stdout)
    assert out["status"] == "error" and out["exit_code"] == 2 and out["error"]
    assert "Traceback" not in res.stderr


@pytest.mark.skipif(os.name != "posix", reason="byte file names are POSIX's")
def test_a_results_folder_whose_name_is_not_utf8_under_the_c_locale(tmp_path):
    name = os.fsdecode(b"res\xff")  # one undecodable byte, kept as a surrogate escape
    res = run_cli("simulate", SCEN, "--results-dir", name, "--format", "json", cwd=tmp_path,
                  env={"LC_ALL": "C", "LANG": "C"})
    assert res.returncode == 0, res.stderr[-1500:]
    out = json.loads(res.stdout)
    folder = tmp_path / name / "cache"
    assert out["status"] == "ok" and len(out["runs"]) == 4
    assert [p for p in folder.rglob("*.parquet")] and [p for p in folder.rglob("*.png")]
