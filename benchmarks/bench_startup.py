"""Start-up time of the CLI: ``ulmlpv --help`` against a bare interpreter and an eager import.

    python benchmarks/bench_startup.py [--repeat 15]

Prints a table of median / min wall-clock times. The references, measured in
the same run: ``python -c pass`` (the floor) and ``python -c "import cvxpy, control,
matplotlib.pyplot, pandas"`` (what eager imports would cost).
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time


def timeit(cmd: list[str], repeat: int) -> tuple[float, float]:
    subprocess.run(cmd, capture_output=True)  # warm the file cache
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        subprocess.run(cmd, capture_output=True, check=False)
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts), min(ts)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=15)
    n = ap.parse_args().repeat
    py = sys.executable
    rows = [
        ("python -c pass (floor)", [py, "-c", "pass"]),
        ("ulmlpv --help", [py, "-m", "ulmlpv", "--help"]),
        ("ulmlpv synth --help", [py, "-m", "ulmlpv", "synth", "--help"]),
        ("eager heavy imports (reference)", [py, "-c", "import cvxpy, control, matplotlib.pyplot, pandas, numba"]),
    ]
    print(f"{'command':<34} {'median ms':>10} {'min ms':>8}")
    for name, cmd in rows:
        med, mn = timeit(cmd, n)
        print(f"{name:<34} {med * 1e3:>10.0f} {mn * 1e3:>8.0f}")


if __name__ == "__main__":
    main()
