"""Brake applications and kick-downs of LPV+ULM and LPV+FF on car_targets' random profiles.

Usage::

    python benchmarks/car_brake_events.py scenarios/car.yaml --seed 7 [--set key=value ...]

For each controller, over the ``--runs`` random profiles of ``benchmarks/car_targets.py`` (same
profiles, noise and designs): the brake applications (brake > 0), those shorter than 1 s, how
many of those start within 1 s of an upshift and how many within 3 s after a downshift (the
kick-down chain), the time from the last throttle release to each short one, and the gear
activity (downshifts, upshifts, downshifts undone by an upshift within 3 s).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import car_targets as ct  # noqa: E402  (the sibling benchmark: same profiles, runs and design cache)

from ulmlpv.config.loader import load_scenario  # noqa: E402
from ulmlpv.design import vehicle as vehicle_design  # noqa: E402
from ulmlpv.experiments.parallel import run_seeds  # noqa: E402
from ulmlpv.simulation.events import downshift_times, upshift_times  # noqa: E402
from ulmlpv.simulation.profiles import random_profile  # noqa: E402
from ulmlpv.vehicle import scenario as vehicle_scenario  # noqa: E402


def brake_applications(t, brake, throttle, gear, short_s: float = 1.0) -> list[dict]:
    """One dict per brake application: start (s), duration (s), peak (%), time since the throttle's
    release (s), distance to the nearest upshift (s), a downshift in the 3 s before (bool)."""
    on = np.asarray(brake) > 0
    ups, downs = upshift_times(t, gear), downshift_times(t, gear)
    starts = np.nonzero(on[1:] & ~on[:-1])[0] + 1
    out = []
    for k in starts:
        j = k + int(np.argmax(~on[k:])) if np.any(~on[k:]) else len(t)
        thr = np.nonzero(np.asarray(throttle[:k]) > 0)[0]
        out.append({"t": float(t[k]), "dur": float(t[j - 1] - t[k] + (t[1] - t[0])), "peak": float(np.max(brake[k:j])),
                    "since_throttle": float(t[k] - t[thr[-1]]) if len(thr) else np.inf,
                    "near_upshift": float(np.min(np.abs(ups - t[k]))) if len(ups) else np.inf,
                    "after_kickdown": bool(np.any((downs < t[k]) & (downs > t[k] - 3.0)))})
    return out


def gear_activity(t, gear) -> tuple[int, int, int]:
    """(downshifts, upshifts, downshifts followed by an upshift within 3 s)."""
    ups, downs = upshift_times(t, gear), downshift_times(t, gear)
    return len(downs), len(ups), int(sum(np.any((ups > d) & (ups < d + 3.0)) for d in downs))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario")
    ap.add_argument("--set", dest="overrides", action="append", default=[])
    ap.add_argument("--seed", type=int, default=99)
    ap.add_argument("--runs", type=int, default=20)
    a = ap.parse_args(argv)
    loaded = load_scenario(a.scenario, a.overrides)
    sc = loaded.scenario
    nm = vehicle_scenario.nominal_model(sc)
    names = ("lpv_ulm", "lpv_ff")
    designs = ct._designs(loaded, nm, lambda s: print(s, file=sys.stderr))
    ctrls = vehicle_design.runtime_controllers(sc, designs, nm, names)
    rsc = sc.simulation.random
    apps: dict[str, list] = {n: [] for n in names}
    gears = {n: np.zeros(3, int) for n in names}
    for i, s in enumerate(run_seeds(a.seed, a.runs)):
        prof = random_profile(s, duration=rsc.duration_s, dt=sc.simulation.controller_dt, v_min=rsc.v_min,
                              v_max=rsc.v_max, a_max=rsc.a_max, jerk_max=rsc.jerk_max, hold_min=rsc.hold_min_s,
                              hold_max=rsc.hold_max_s, name=f"random-{i}")
        res = ct._run(sc, ctrls, nm, prof, run_seeds(s, 1)[0])
        for n in names:
            d = res[n][0].data
            apps[n] += brake_applications(d["t"], d["brake"], d["throttle"], d["gear"])
            gears[n] += gear_activity(d["t"], d["gear"])
    for n in names:
        short = [x for x in apps[n] if x["dur"] < 1.0]
        print(f"{n}: {len(apps[n])} brake applications, {len(short)} shorter than 1 s, "
              f"{sum(x['near_upshift'] < 1.0 for x in short)} of them within 1 s of an upshift, "
              f"{sum(x['after_kickdown'] for x in short)} within 3 s after a downshift; "
              f"downshifts / upshifts / downshift -> upshift within 3 s: {' / '.join(map(str, gears[n]))}")
        print(f"   time from throttle release to each short one (s): "
              f"{np.round(sorted(x['since_throttle'] for x in short), 2).tolist()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
