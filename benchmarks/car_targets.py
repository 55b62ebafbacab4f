"""Drivability targets (docs/results.md), measured for every controller of the comparison alike.

Usage::

    python benchmarks/car_targets.py scenarios/paper.yaml [--set key=value ...] [--seed N] [--runs 20]
        [--figures DIR] [--json FILE]

For one scenario (vehicle, ULM options, actuation layer), with the same profiles and noise for
every controller (LPV+ULM, LPV-only, LPV+FF, iPI):

* ``--runs`` seeded random profiles from ``--seed`` (not the scenario's root seed, so that a
  fresh seed can be given): MAE, pedal activity, throttle/brake switches per minute, and the
  LPV+ULM MAE reduction against LPV+FF with its 95 % paired bootstrap interval;
* brake > 5 % while the reference accelerates within +-1 s of an upshift (events, max brake);
* launch from standstill to 15 and to 25 m/s: fastest pedal reversal in the first 5 s (Hz);
* the same random profiles on a +5 % and a -5 % grade: runs flagged oscillating;
* a 60 km/h cruise of 120 s: gear changes per minute after 20 s.

The reference of every figure is the LPV+FF column of the same run (same profiles, noise and
machine load). Designs are synthesised once and kept in ``$TMPDIR/ulmlpv-car-designs`` keyed by
everything a synthesis reads (and the source of the packages that build it).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from ulmlpv.config.loader import load_scenario
from ulmlpv.design import vehicle as vehicle_design
from ulmlpv.design.lpv import design, load_controller, save_controller
from ulmlpv.experiments.parallel import run_seeds
from ulmlpv.experiments.statistics import reduction
from ulmlpv.experiments.tasks import summarise_run
from ulmlpv.report.figures import event_zoom
from ulmlpv.simulation.actuation import from_config
from ulmlpv.simulation.closed_loop import simulate
from ulmlpv.simulation.events import brake_near_upshifts, fastest_reversal_hz, gear_changes_per_minute
from ulmlpv.simulation.profiles import constant_profile, step_profile
from ulmlpv.vehicle import scenario as vehicle_scenario

NAMES = ("lpv_ulm", "lpv_only", "lpv_ff", "ip")
ROOT = Path(__file__).resolve().parents[1]


def _source_hash(subs=("design", "ulm", "synthesis", "vehicle")) -> str:
    h = hashlib.sha256()
    for sub in subs:
        for f in sorted((ROOT / "ulmlpv" / sub).glob("*.py")):
            h.update(f.read_bytes())
    return h.hexdigest()[:16]


def _designs(loaded, nm, log) -> dict:
    from ulmlpv.experiments.stages import synth_config

    sc = loaded.scenario
    folder = Path(tempfile.gettempdir()) / "ulmlpv-car-designs"
    folder.mkdir(exist_ok=True)
    specs = vehicle_design.design_specs(sc, nm)
    out = {}
    for name in ("lpv_ulm", "lpv_only"):
        # the LPV-only design reads no ULM code: its key leaves the ULM sources out
        src = _source_hash() if name == "lpv_ulm" else _source_hash(("synthesis", "vehicle"))
        key = hashlib.sha256(json.dumps([synth_config(loaded, name), src], sort_keys=True).encode()).hexdigest()[:20]
        path = folder / f"{name}-{key}.npz"
        if path.exists():
            out[name] = load_controller(path)
            continue
        t0 = time.perf_counter()
        r = design(specs[name], name, options=vehicle_design.synthesis_options(sc))
        save_controller(path, r)
        log(f"synth {name}: gamma {r.gamma:.4g} in {time.perf_counter() - t0:.0f} s")
        out[name] = r
    return out


def _run(sc, ctrls, nm, prof, seed, grade=None):
    act = from_config(sc.simulation.actuation)
    res = {}
    for n, c in ctrls.items():
        veh = vehicle_scenario.build_vehicle(sc, seed=seed)
        r = simulate(veh, c, prof, seed=seed, dt=sc.simulation.plant_dt, grade=grade, actuation=act)
        res[n] = (r, summarise_run(r, prof, n, False))
    return res


def measure(loaded, seed: int, runs: int, log=print, figures: Path | None = None, design_loaded=None) -> dict:
    """All figures for one scenario; ``design_loaded`` (default ``loaded``) is the scenario the
    designs are synthesised for (an ablation runs run-time options on another scenario's design)."""
    sc = loaded.scenario
    nm = vehicle_scenario.nominal_model(sc)
    designs = _designs(design_loaded or loaded, nm, log)
    ctrls = vehicle_design.runtime_controllers(sc, designs, nm, NAMES)
    seeds = run_seeds(seed, runs)
    rsc = sc.simulation.random
    per = {n: {"mae": [], "pedal_activity": [], "switches_per_min": [], "shift_events": 0, "upshifts": 0,
               "max_shift_brake": 0.0, "oscillating": 0, "oscillating_grade+5": 0, "oscillating_grade-5": 0}
           for n in NAMES}
    first = None
    for i, s in enumerate(seeds):
        ps, ns = s, run_seeds(s, 1)[0]
        from ulmlpv.simulation.profiles import random_profile

        prof = random_profile(ps, duration=rsc.duration_s, dt=sc.simulation.controller_dt, v_min=rsc.v_min,
                              v_max=rsc.v_max, a_max=rsc.a_max, jerk_max=rsc.jerk_max, hold_min=rsc.hold_min_s,
                              hold_max=rsc.hold_max_s, name=f"random-{i}")
        res = _run(sc, ctrls, nm, prof, ns)
        if first is None:
            first = (prof, res)
        a_ref = prof.resample(sc.simulation.controller_dt).a
        for n, (r, m) in res.items():
            d = r.data
            q = per[n]
            q["mae"].append(m["mae"])
            q["pedal_activity"].append(m["pedal_activity"])
            q["switches_per_min"].append(60.0 * m["switch_rate"])
            q["oscillating"] += bool(m["oscillating"] or m["diverged"])
            ev = brake_near_upshifts(d["t"], d["gear"], d["brake"], a_ref[:len(d["t"])])
            q["shift_events"] += ev["events"]
            q["upshifts"] += ev["upshifts"]
            q["max_shift_brake"] = max(q["max_shift_brake"], ev["max_brake"])
        for g in (+5, -5):
            if i >= max(runs // 2, 1):
                continue  # half the profiles on each grade keeps the run short
            resg = _run(sc, ctrls, nm, prof, ns, grade=g / 100.0)
            for n, (_r, m) in resg.items():
                per[n][f"oscillating_grade{g:+d}"] += bool(m["oscillating"] or m["diverged"])
    launch = {}
    for v1 in (15.0, 25.0):
        prof = step_profile(0.0, v1, 1.0, 30.0, dt=sc.simulation.controller_dt, name=f"launch-{v1:g}")
        res = _run(sc, ctrls, nm, prof, seeds[0])
        for n, (r, _m) in res.items():
            launch.setdefault(n, []).append(fastest_reversal_hz(r.data["t"], r.data["u"], 1.0, 5.0))
        if figures is not None and v1 == 15.0:

            event_zoom(figures / "launch.png", {n: r.data for n, (r, _) in res.items()}, 0.0, 8.0,
                       title=f"{sc.name} ({sc.vehicle.preset}): launch 0 -> {v1:g} m/s")
    cruise = _run(sc, ctrls, nm, constant_profile(60 / 3.6, 120.0, dt=sc.simulation.controller_dt, name="cruise-60"),
                  seeds[0])
    out = {"seed": seed, "runs": runs, "vehicle": sc.vehicle.preset, "controllers": {}}
    for n in NAMES:
        q = per[n]
        out["controllers"][n] = {
            "mae": float(np.mean(q["mae"])), "pedal_activity": float(np.mean(q["pedal_activity"])),
            "switches_per_min": float(np.mean(q["switches_per_min"])), "shift_brake_events": q["shift_events"],
            "upshifts": q["upshifts"], "max_shift_brake": q["max_shift_brake"], "oscillating": q["oscillating"],
            "oscillating_grade+5": q["oscillating_grade+5"], "oscillating_grade-5": q["oscillating_grade-5"],
            "grade_runs": max(runs // 2, 1),
            "launch_reversal_hz": launch[n],
            "cruise60_gear_changes_per_min": gear_changes_per_minute(cruise[n][0].data["t"], cruise[n][0].data["gear"],
                                                                     20.0),
        }
    red = reduction(np.array(per["lpv_ulm"]["mae"]), np.array(per["lpv_ff"]["mae"]), seed=seed)
    out["mae_reduction_vs_lpv_ff"] = [red.value, red.ci_low, red.ci_high]
    if figures is not None and first is not None:

        prof, res = first
        d = res["lpv_ulm"][0].data
        from ulmlpv.simulation.events import upshift_times

        ups = upshift_times(d["t"], d["gear"])
        if len(ups):
            event_zoom(figures / "shift.png", {n: r.data for n, (r, _) in res.items()}, ups[0] - 2.0, ups[0] + 3.0,
                       title=f"{sc.name} ({sc.vehicle.preset}): {prof.name}, upshift at {ups[0]:.1f} s")
    return out


def table(out: dict) -> str:
    c = out["controllers"]
    rows = [("MAE (m/s)", "mae", "{:.4f}"), ("pedal activity (%/s)", "pedal_activity", "{:.1f}"),
            ("throttle/brake switches per min", "switches_per_min", "{:.2f}"),
            ("upshifts (all runs)", "upshifts", "{}"),
            ("upshifts with brake > 5 % (accelerating ref)", "shift_brake_events", "{}"),
            ("max brake near such upshifts (%)", "max_shift_brake", "{:.1f}"),
            ("oscillating runs (flat)", "oscillating", "{}"),
            ("oscillating runs (+5 % grade)", "oscillating_grade+5", "{}"),
            ("oscillating runs (-5 % grade)", "oscillating_grade-5", "{}"),
            ("launch 0->15 / 0->25: fastest reversal (Hz)", "launch_reversal_hz", None),
            ("60 km/h cruise: gear changes per min", "cruise60_gear_changes_per_min", "{:.2f}")]
    lines = [f"vehicle {out['vehicle']}, seed {out['seed']}, {out['runs']} random profiles "
             f"(grade runs: {c['lpv_ulm']['grade_runs']} per grade)", ""]
    lines.append(f"{'':<46}" + "".join(f"{n:>12}" for n in NAMES))
    for label, k, fmt in rows:
        cells = []
        for n in NAMES:
            v = c[n][k]
            cells.append("/".join(f"{x:.2f}" for x in v) if fmt is None else fmt.format(v))
        lines.append(f"{label:<46}" + "".join(f"{x:>12}" for x in cells))
    ratio = c["lpv_ulm"]["pedal_activity"] / c["lpv_ff"]["pedal_activity"]
    r = out["mae_reduction_vs_lpv_ff"]
    lines += ["", f"pedal activity LPV+ULM / LPV+FF: {ratio:.2f} (target <= 1.3)",
              f"MAE reduction vs LPV+FF: {r[0]:.1f} % [{r[1]:.1f}, {r[2]:.1f}] (target: CI low > 0)"]
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario")
    ap.add_argument("--set", dest="overrides", action="append", default=[])
    ap.add_argument("--runtime-set", dest="runtime", action="append", default=[],
                    help="override applied at run time only (the designs are those of the --set scenario)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--figures", type=Path)
    ap.add_argument("--json", type=Path)
    a = ap.parse_args(argv)
    design_loaded = load_scenario(a.scenario, a.overrides)
    loaded = load_scenario(a.scenario, a.overrides + a.runtime)
    if a.figures:
        a.figures.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    out = measure(loaded, a.seed, a.runs, log=lambda s: print(s, file=sys.stderr), figures=a.figures,
                  design_loaded=design_loaded)
    out["overrides"] = a.overrides
    out["runtime_overrides"] = a.runtime
    out["seconds"] = time.perf_counter() - t0
    print(table(out))
    if a.json:
        a.json.write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    os.environ.setdefault("PYTHONHASHSEED", "0")
    raise SystemExit(main())
