"""Runs killed at random moments never leave an entry that a later run loads; reruns complete.

Each case starts a real ``ulmlpv simulate`` (identify + four closed-loop runs, no synthesis),
kills it after a random delay with SIGKILL, SIGTERM or SIGINT, checks the cache with
``ulmlpv cache verify``, reruns, and compares with an uninterrupted reference run.
"""

import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import ROOT, run_cli

SCEN = ROOT / "tests" / "data" / "ip_only.yaml"


def _start(results: Path, *extra) -> subprocess.Popen:
    env = dict(os.environ, MPLBACKEND="Agg")
    return subprocess.Popen(
        [sys.executable, "-m", "ulmlpv", "simulate", str(SCEN), "--results-dir", str(results), "--format", "json",
         *extra],
        cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )


def _metrics(stdout: str) -> list:
    out = json.loads(stdout)
    return [(r["controller"], r["profile"], r["mae"], r["max"]) for r in out["runs"]]


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    res = run_cli("simulate", SCEN, "--results-dir", tmp_path_factory.mktemp("ref"), "--format", "json")
    assert res.returncode == 0, res.stderr
    return _metrics(res.stdout)


def _verify_clean(results: Path):
    res = run_cli("cache", "verify", "--results-dir", results, "--format", "json")
    rep = json.loads(res.stdout)
    assert res.returncode == 0 and rep["corrupt"] == [], rep
    # an incomplete folder (no meta.json) may only exist under .tmp, never as an entry
    assert rep["incomplete"] == []
    return rep


CASES = [(sig, seed) for seed in range(3) for sig in (signal.SIGKILL, signal.SIGTERM, signal.SIGINT)]


@pytest.mark.parametrize("sig, seed", CASES, ids=[f"{s.name}-{k}" for s, k in CASES])
def test_kill_at_a_random_moment_then_rerun(tmp_path, reference, sig, seed):
    rng = random.Random(1000 * seed + int(sig))
    results = tmp_path / "results"
    p = _start(results)
    time.sleep(rng.uniform(0.3, 5.0))
    p.send_signal(sig)
    out, err = p.communicate(timeout=120)
    assert "Traceback" not in err
    if p.returncode == 0:
        pass  # finished before the signal: still a valid outcome
    elif sig == signal.SIGINT:
        assert p.returncode in (130, -signal.SIGINT), (p.returncode, err)
        if p.returncode == 130:
            assert "interrupted" in err
    elif sig == signal.SIGTERM:
        assert p.returncode in (143, -signal.SIGTERM), (p.returncode, err)
    _verify_clean(results)
    again = run_cli("simulate", SCEN, "--results-dir", results, "--format", "json")
    assert again.returncode == 0, again.stderr
    assert _metrics(again.stdout) == reference
    _verify_clean(results)


def test_interrupted_run_record_says_so(tmp_path):
    results = tmp_path / "r"
    p = _start(results)
    # wait until the run record exists, then interrupt
    deadline = time.time() + 30
    while time.time() < deadline and not list(results.glob("runs/*/run.json")):
        time.sleep(0.05)
    time.sleep(0.5)
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=60)
    if p.returncode == 0:
        pytest.skip("the run finished before the signal arrived")
    assert p.returncode == 130 and "interrupted" in err
    rec = json.loads(next(results.glob("runs/*/run.json")).read_text())
    assert rec["status"] == "interrupted" and rec["exit_code"] == 130
    assert json.loads(out)["status"] == "error"


def test_concurrent_runs_share_one_cache(tmp_path, reference):
    """Two processes on the same scenario and folder: both succeed, the work is stored once."""
    results = tmp_path / "shared"
    procs = [_start(results) for _ in range(2)]
    outs = [p.communicate(timeout=180) for p in procs]
    for p, (out, err) in zip(procs, outs):
        assert p.returncode == 0, err
        assert _metrics(out) == reference
    hits = [[s["cache_hit"] for s in json.loads(o)["stages"]] for o, _ in outs]
    # per stage, exactly one process computed it
    for stage_hits in zip(*hits):
        assert sorted(stage_hits) == [False, True]
    entries = json.loads(run_cli("cache", "ls", "--results-dir", results, "--format", "json").stdout)["entries"]
    assert sorted(e["stage"] for e in entries) == ["identify", "simulate"]
    _verify_clean(results)


def test_concurrent_different_scenarios(tmp_path, reference):
    results = tmp_path / "shared"
    a = _start(results)
    b = _start(results, "--set", "seed=12")
    (oa, ea), (ob, eb) = a.communicate(timeout=180), b.communicate(timeout=180)
    assert a.returncode == 0 and b.returncode == 0, (ea, eb)
    assert _metrics(oa) == reference and _metrics(ob) != reference
    _verify_clean(results)


def test_corrupt_entry_is_reported_and_recomputed(tmp_path, reference):
    results = tmp_path / "r"
    first = run_cli("simulate", SCEN, "--results-dir", results, "--format", "json")
    sim = next(s for s in json.loads(first.stdout)["stages"] if s["stage"] == "simulate")
    victim = Path(sim["path"]) / "runs.json"
    victim.write_text(victim.read_text().replace("random", "RANDOM", 1))
    rep = json.loads(run_cli("cache", "verify", "--results-dir", results, "--format", "json").stdout)
    assert [c["key"] for c in rep["corrupt"]] == [sim["key"]]
    again = run_cli("simulate", SCEN, "--results-dir", results, "--format", "json")
    assert again.returncode == 0 and "corrupt" in again.stderr
    st = {s["stage"]: s["cache_hit"] for s in json.loads(again.stdout)["stages"]}
    assert st == {"identify": True, "simulate": False}
    assert _metrics(again.stdout) == reference
    _verify_clean(results)
