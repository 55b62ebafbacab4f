"""End-to-end pipeline timings: a 100-profile compare with a cold and a warm cache, and a warm synth.

    python benchmarks/bench_pipeline.py [--runs 100] [--jobs 2] [--scenario scenarios/paper.yaml]

Runs the real CLI in subprocesses against a fresh results folder and prints a table:

* cold compare (identify + both syntheses + runs x 4 controllers), with the stage breakdown;
* warm compare (every stage a cache hit);
* warm synth (the cache-hit path of ``ulmlpv synth``);
* the reference measured in the same run: ``ulmlpv --help`` (the CLI's start-up floor).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def run(args: list[str]) -> tuple[float, dict | None]:
    t0 = time.perf_counter()
    res = subprocess.run([sys.executable, "-m", "ulmlpv", *args], cwd=ROOT, capture_output=True, text=True)
    dt = time.perf_counter() - t0
    if res.returncode != 0:
        sys.exit(f"failed ({res.returncode}): {' '.join(args)}\n{res.stderr[-2000:]}")
    try:
        return dt, json.loads(res.stdout)
    except ValueError:
        return dt, None


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=100)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--scenario", default="scenarios/paper.yaml")
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        common = ["--results-dir", tmp, "--format", "json", "--quiet", "-j", str(a.jobs)]
        help_t = min(run(["--help"])[0] for _ in range(5))
        cold_t, cold = run(["compare", a.scenario, "--runs", str(a.runs), *common])
        warm_t, warm = run(["compare", a.scenario, "--runs", str(a.runs), *common])
        synth_t, synth = run(["synth", a.scenario, *common])
    assert all(s["cache_hit"] for s in warm["stages"]) and all(s["cache_hit"] for s in synth["stages"])
    n_sim = a.runs * len(cold["controllers"])
    print(f"{'case':<44} {'wall s':>8}")
    print(f"{'reference: ulmlpv --help':<44} {help_t:>8.2f}")
    print(f"{f'compare, {a.runs} profiles, cold cache':<44} {cold_t:>8.1f}")
    for s in cold["stages"]:
        print(f"{'  stage ' + s['stage']:<44} {s['seconds']:>8.1f}")
    sim = next(s for s in cold["stages"] if s["stage"] == "compare")
    print(f"{f'  = {n_sim} closed-loop runs':<44} {sim['seconds'] / n_sim * 1e3:>6.0f} ms/run")
    print(f"{f'compare, {a.runs} profiles, warm cache':<44} {warm_t:>8.2f}")
    print(f"{'synth, warm cache':<44} {synth_t:>8.2f}")
    print(f"\nMAE reduction vs LPV-only {cold['reduction']['mae']:.1f} %, "
          f"vs LPV + feedforward {cold['reduction_vs_feedforward']['mae']:.1f} %")


if __name__ == "__main__":
    main()
