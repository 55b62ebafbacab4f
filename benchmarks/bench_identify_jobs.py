"""``ulmlpv identify`` on one worker against two: the built-in sedan (its bench points on numba
threads) and a slow user plant (its points on worker processes), the same model each time.

Each case runs the real CLI in a fresh process against a fresh results folder, ``-j 1`` (the
reference) then ``-j 2``, after one warm-up run that compiles the kernels. The slow plant is
``tests/plants/slowcar.py`` (``tests/plants/shiftcar.py`` with ``--slow-us`` microseconds of busy
work a step, the cost of a slow third-party plant) on ``tests/data/shiftcar.yaml``.

Usage: ``python benchmarks/bench_identify_jobs.py [--slow-us 145]``. Exit code 1 if a model differs.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def identify(scenario: Path, jobs: int, folder: Path, env: dict, extra=()) -> tuple[float, bytes]:
    out = folder / f"nominal-{jobs}.json"
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "ulmlpv", "identify", str(scenario), "-j", str(jobs), "--quiet",
                    "--results-dir", str(folder / f"results-{jobs}"), "-o", str(out), *extra],
                   check=True, capture_output=True, env=env, cwd=ROOT)
    return time.perf_counter() - t0, out.read_bytes()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--slow-us", type=float, default=145.0)
    args = ap.parse_args(argv)
    env = {**os.environ, "PYTHONPATH": f"{ROOT}:{ROOT / 'tests'}", "ULMLPV_SLOW_US": str(args.slow_us)}
    cases = [("built-in sedan (scenarios/paper.yaml)", ROOT / "scenarios" / "paper.yaml", ()),
             (f"slow user plant, {args.slow_us:g} us/step (tests/data/shiftcar.yaml)",
              ROOT / "tests" / "data" / "shiftcar.yaml", ("--set", "vehicle.plant=plants.slowcar:SlowShiftCar"))]
    rows, same = [], True
    with tempfile.TemporaryDirectory() as tmp:
        for name, scen, extra in cases:
            folder = Path(tmp) / str(len(rows))
            folder.mkdir()
            if not extra:  # compile the kernels first (the slow plant is plain Python)
                (folder / "warm").mkdir()
                identify(scen, 1, folder / "warm", env, extra)
            one, m1 = identify(scen, 1, folder, env, extra)
            two, m2 = identify(scen, 2, folder, env, extra)
            same = same and m1 == m2
            rows.append((name, one, two, m1 == m2))
    print("| plant | -j 1 (reference) | -j 2 | ratio | same model |")
    print("|---|---|---|---|---|")
    for name, one, two, eq in rows:
        print(f"| {name} | {one:.1f} s | {two:.1f} s | {two / one:.2f} | {'yes' if eq else 'NO'} |")
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
