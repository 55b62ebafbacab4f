"""Identification of a pure-Python 1 kHz plant through reset/step.

    python benchmarks/bench_identify.py [--slow-us 145]

Plants: ``tests/plants/shiftcar.py`` as written (a few us per step), and the same car made
slow by busy work in every step (``--slow-us`` microseconds, the cost per step of a slow
third-party plant).
Reference measured in the same run: the fixed-settle procedure (4 s per point, 1 s
average, as on the built-in roller) on the fast plant. Prints wall time, plant steps and
steps per second; the slow plant's fixed-settle time is its step count at the measured
rate (running it would take minutes).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from plants.shiftcar import ShiftCar  # noqa: E402
from plants.slowcar import SlowShiftCar  # noqa: E402

from ulmlpv.vehicle import identify_nominal  # noqa: E402


def slow_car(us: float):
    return type("SlowShiftCar", (SlowShiftCar,), {"us": us})()


def run(plant, **kw):
    t0 = time.perf_counter()
    nom = identify_nominal(plant, **kw)
    return time.perf_counter() - t0, nom.meta["plant_steps"], nom


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--slow-us", type=float, default=145.0)
    us = ap.parse_args().slow_us
    rows = []
    s, n, nom = run(ShiftCar())
    rows.append(("ShiftCar, lag-set settle (default)", s, n, nom.meta["settle_s"]))
    s_ref, n_ref, _ = run(ShiftCar(), settle_s=4.0, average_s=1.0)
    rows.append(("ShiftCar, fixed 4 s settle (reference)", s_ref, n_ref, 4.0))
    s_slow, n_slow, nom_slow = run(slow_car(us))
    rows.append((f"slow ShiftCar ({us:g} us/step), lag-set settle", s_slow, n_slow, nom_slow.meta["settle_s"]))
    print(f"{'plant, procedure':<44} {'wall s':>8} {'plant steps':>12} {'steps/s':>10} {'settle s':>9}")
    for name, sec, steps, settle in rows:
        print(f"{name:<44} {sec:>8.2f} {steps:>12d} {steps / sec:>10.0f} {settle:>9.2f}")
    est = n_ref * s_slow / n_slow
    print(f"\nslow plant, fixed 4 s settle: {n_ref} steps -> about {est:.0f} s at the measured rate "
          f"(ratio {est / s_slow:.1f}x); fast plant ratio fixed/lag-set {s_ref / s:.1f}x")


if __name__ == "__main__":
    main()
