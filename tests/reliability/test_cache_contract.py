"""``cache verify`` against what a stage writes; the smaller defects."""

import json

from conftest import ROOT, run_cli

from ulmlpv.config.loader import load_scenario
from ulmlpv.experiments.cache import Cache

SCEN = ROOT / "tests" / "data" / "ip_only.yaml"


def _entry(root, key, stage, files):
    def write(folder):
        for f in files:
            (folder / f).write_text("x")
    e, _ = Cache(root / "cache").get_or_compute(key, stage, write)
    getattr(Cache, "release_all", lambda: None)()
    return e


def test_verify_checks_the_stage_files_not_only_meta(tmp_path):
    e = _entry(tmp_path, "c" * 64, "identify", ["nominal.json"])
    meta = json.loads((e.path / "meta.json").read_text())
    meta["files"] = {}
    (e.path / "meta.json").write_text(json.dumps(meta))
    (e.path / "nominal.json").unlink()
    res = run_cli("cache", "verify", "--results-dir", tmp_path, "--format", "json")
    assert res.returncode == 1
    assert [c["key"] for c in json.loads(res.stdout)["corrupt"]] == ["c" * 64]
    # and a load treats it as corrupt (recompute), not as a valid entry
    from ulmlpv.experiments.artefacts import STAGE_FILES

    assert Cache(tmp_path / "cache", required=STAGE_FILES).get("c" * 64) is None


def test_verify_flags_an_unlisted_file(tmp_path):
    e = _entry(tmp_path, "d" * 64, "identify", ["nominal.json"])
    (e.path / "extra.bin").write_text("planted")
    res = run_cli("cache", "verify", "--results-dir", tmp_path, "--format", "json")
    assert res.returncode == 1 and "extra.bin" in res.stdout


def test_clear_stage_synth_takes_both_syntheses_and_unknown_stage_fails(tmp_path):
    files = ("controller.npz", "controller.mat", "verification.json", "summary.json", "design.png")
    _entry(tmp_path, "1" * 64, "synth", files)
    _entry(tmp_path, "2" * 64, "synth-lpv_only", files)
    _entry(tmp_path, "3" * 64, "identify", ["nominal.json"])
    res = run_cli("cache", "clear", "--stage", "nope", "--results-dir", tmp_path)
    assert res.returncode == 2 and "unknown stage" in res.stderr
    ls = run_cli("cache", "ls", "--results-dir", tmp_path)
    lines = ls.stdout.splitlines()
    # columns line up: every row's key starts where the header's does
    col = lines[0].index("key")
    assert all(ln[col:col + 12] in ("key".ljust(12), "1" * 12, "2" * 12, "3" * 12) for ln in lines), ls.stdout
    res = run_cli("cache", "clear", "--stage", "synth", "--results-dir", tmp_path, "--format", "json")
    assert res.returncode == 0 and json.loads(res.stdout)["removed"] == 2
    left = json.loads(run_cli("cache", "ls", "--results-dir", tmp_path, "--format", "json").stdout)["entries"]
    assert [e["stage"] for e in left] == ["identify"]


def test_exponent_numbers_in_set_and_files(tmp_path):
    """1e3 is a number (YAML 1.2), not the string '1e3' that an integer field refuses."""
    loaded = load_scenario(SCEN, ["seed=1e3", "synthesis.tolerance=1e-9"])
    assert loaded.scenario.seed == 1000 and loaded.scenario.synthesis.tolerance == 1e-9
    assert loaded.raw["seed"] == 1000.0
    sc = tmp_path / "s.yaml"
    sc.write_text("extends: default\ncompare:\n  runs: 2E+1\n")
    assert load_scenario(sc).scenario.compare.runs == 20


def test_seed_option_is_named_as_typed():
    res = run_cli("config", "show", SCEN, "--seed", "-1")
    assert res.returncode == 2 and "--seed -1" in res.stderr and "--set seed" not in res.stderr
    res = run_cli("simulate", SCEN, "--seed", "-1")
    assert res.returncode == 2 and "--seed -1" in res.stderr and "--set seed" not in res.stderr


def test_set_override_is_blamed_not_the_file_line():
    res = run_cli("config", "show", SCEN, "--set", "simulation.controller_dt=0.0015")
    assert res.returncode == 2
    assert "--set simulation.controller_dt=0.0015" in res.stderr, res.stderr
    assert "ip_only.yaml:" not in res.stderr


def test_alpha_hint_only_for_an_oscillating_ulm_loop():
    from ulmlpv.experiments.failures import divergence_error as _divergence

    base = {"profile": "p", "diverged_at": None, "divergence_signal": None, "switch_rate": 0.1,
            "saturated_fraction": 0.0, "oscillating": False, "diverged": False}
    nan = dict(base, controller="ip", diverged=True, diverged_at=3.0, divergence_signal="state (non-finite)")
    assert "alpha" not in (_divergence([nan]).hint or "")
    unreachable = dict(base, controller="lpv_ulm", oscillating=True, saturated_fraction=0.9, switch_rate=0.05)
    assert "alpha" not in (_divergence([unreachable]).hint or "")
    osc = dict(base, controller="lpv_ulm", oscillating=True, switch_rate=3.0)
    assert "alpha" in _divergence([osc]).hint
