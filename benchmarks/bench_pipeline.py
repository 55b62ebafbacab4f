"""End-to-end stage timings and memory against the kernel's own speed, measured in the same run.

    python benchmarks/bench_pipeline.py [--jobs 2] [--scenario scenarios/paper.yaml] [--set KEY=VALUE] [--tune] [--big]

Runs the real CLI in subprocesses against a fresh results folder and prints a table:

* cold ``synth`` (identify + both designs), then warm ``synth`` (cache hits);
* ``simulate`` on the WLTC class 3b cycle (1800 s), both controllers, syntheses cached, against
  the reference: the compiled closed loop alone on the same driving (in this process);
* ``compare`` with 20 runs x 4 controllers (9600 s of driving), syntheses cached, against the
  same kernel-only reference, and warm (every stage a cache hit);
* ``--big``: peak RSS of ``compare --runs 200`` and of ``simulate`` on a 1-hour cycle (the WLTC
  twice), against the peak RSS of ``ulmlpv --help``;
* ``--tune``: cold ``tune-alpha --grid`` over 7 alphas and Algorithm 1 from alpha0 = 20.

Peak RSS is each command's own (``wait4`` from a small launcher); stage seconds come from the JSON
``stages`` timings.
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
WLTC = ROOT / "ulmlpv" / "data" / "drive-cycles" / "wltc_class3b.csv"


#: Runs one command and prints its peak RSS. A small launcher, because Linux carries the
#: forking process's own peak RSS into the child's ``ru_maxrss`` across exec.
_LAUNCHER = (
    "import os, sys\n"
    "pid = os.posix_spawn(sys.argv[1], sys.argv[1:], os.environ)\n"
    "_, status, usage = os.wait4(pid, 0)\n"
    "print(usage.ru_maxrss, os.waitstatus_to_exitcode(status), file=sys.stderr)\n"
)


def run_rss(args: list[str]) -> tuple[float, float, dict | None]:
    """(wall s, the command's own peak RSS in MB, its JSON output) of one CLI call."""
    t0 = time.perf_counter()
    res = subprocess.run([sys.executable, "-c", _LAUNCHER, sys.executable, "-m", "ulmlpv", *args], cwd=ROOT,
                         capture_output=True)
    dt = time.perf_counter() - t0
    last = res.stderr.decode().strip().splitlines()[-1]
    rss_kb, code = (int(x) for x in last.split())
    if code != 0:
        sys.exit(f"failed ({code}): {' '.join(args)}\n{res.stderr.decode()[-2000:]}")
    try:
        data = json.loads(res.stdout)
    except ValueError:
        data = None
    return dt, rss_kb / 1024.0, data


def kernel_reference(scenario: str, sets: list[str], results: str, controllers: list[str], profiles: list,
                     jobs: int) -> float:
    """Seconds of the compiled closed loop alone on the same driving (designs from the cache)."""
    from ulmlpv.config.loader import load_scenario
    from ulmlpv.design import vehicle as vehicle_design
    from ulmlpv.design.lpv import load_controller
    from ulmlpv.experiments.batch import batch_runs
    from ulmlpv.vehicle import scenario as vehicle_scenario
    from ulmlpv.vehicle.nominal import NominalModel

    sc = load_scenario(scenario, sets).scenario
    cache = Path(results) / "cache"
    metas = [json.loads(m.read_text()) for m in cache.glob("*/meta.json")]
    by_stage = {m.get("stage"): cache / m["key"] for m in metas if "key" in m}
    nm = NominalModel.load(by_stage["identify"] / "nominal.json")
    designs = {"lpv_ulm": load_controller(by_stage["synth"] / "controller.npz"),
               "lpv_only": load_controller(by_stage["synth-lpv_only"] / "controller.npz")}
    ctrls = vehicle_design.runtime_controllers(sc, designs, nm, controllers)
    veh = vehicle_scenario.build_vehicle(sc)
    seeds = list(range(len(profiles)))
    batch_runs(veh, ctrls[controllers[0]], profiles[:1], seeds[:1], sc.simulation.plant_dt, jobs)  # warm
    t0 = time.perf_counter()
    for name in controllers:
        batch_runs(veh, ctrls[name], profiles, seeds, sc.simulation.plant_dt, jobs)
    return time.perf_counter() - t0


def stage(out: dict, name: str) -> dict:
    return next(s for s in out["stages"] if s["stage"] == name)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--scenario", default="scenarios/paper.yaml")
    ap.add_argument("--tune", action="store_true", help="also time tune-alpha (cold syntheses: minutes)")
    ap.add_argument("--big", action="store_true", help="also the peak RSS of compare --runs 200 and a 1-hour cycle")
    ap.add_argument("--set", dest="sets", action="append", default=[], help="scenario override for every command")
    a = ap.parse_args()
    sys.path.insert(0, str(ROOT))
    from ulmlpv.config.loader import load_scenario
    from ulmlpv.experiments.profiles import make_profile, profile_specs, with_random_count
    from ulmlpv.simulation.profiles import drive_cycle

    rows: list[tuple[str, str, str]] = []
    with tempfile.TemporaryDirectory() as tmp:
        common = ["--results-dir", tmp, "--format", "json", "--quiet", "-j", str(a.jobs),
                  *(x for kv in a.sets for x in ("--set", kv))]
        help_t, help_rss, _ = run_rss(["--help"])
        rows.append(("reference: ulmlpv --help", f"{help_t:.2f} s", f"{help_rss:.0f} MB"))
        t, rss, cold = run_rss(["synth", a.scenario, *common])
        parts = ", ".join(f"{s['stage']} {s['seconds']:.1f}" for s in cold["stages"])
        rows.append(("synth, cold (both designs)", f"{t:.1f} s", f"{rss:.0f} MB; {parts}"))
        t, rss, _ = run_rss(["synth", a.scenario, *common])
        rows.append(("synth, warm", f"{t:.2f} s", f"{rss:.0f} MB"))

        sc = load_scenario(a.scenario, a.sets).scenario
        h = sc.simulation.controller_dt
        cycle = [drive_cycle(str(WLTC), dt=h)]
        sim_ctrl = ["lpv_ulm", "lpv_only"]
        ref = kernel_reference(a.scenario, a.sets, tmp, sim_ctrl, cycle, a.jobs)
        t, rss, out = run_rss(["simulate", a.scenario, "--profile", str(WLTC),
                               "--set", f"simulation.controllers=[{', '.join(sim_ctrl)}]", *common])
        tim = stage(out, "simulate")["summary"]["timings"]
        rows.append(("simulate WLTC 3b 1800 s, 2 controllers, synth cached", f"{t:.2f} s",
                     f"kernel alone {ref:.2f} s (ratio {t / ref:.1f}); stage: "
                     + ", ".join(f"{k} {v}" for k, v in tim.items())))

        runs = 20
        cmp_sc = load_scenario(a.scenario, [*a.sets, f"compare.runs={runs}"]).scenario
        specs = profile_specs(with_random_count(cmp_sc, runs, []))
        profs = [make_profile(cmp_sc, sp) for sp in specs]
        cmp_ctrl = ["lpv_ulm", *cmp_sc.compare.baselines]
        ref = kernel_reference(a.scenario, a.sets, tmp, cmp_ctrl, profs, a.jobs)
        driven = sum(float(p.t[-1] - p.t[0]) for p in profs) * len(cmp_ctrl)
        t, rss, out = run_rss(["compare", a.scenario, "--runs", str(runs), *common])
        tim = stage(out, "compare")["summary"]["timings"]
        rows.append((f"compare {runs} runs x {len(cmp_ctrl)} controllers ({driven:.0f} s), synth cached",
                     f"{t:.2f} s", f"kernel alone {ref:.2f} s (ratio {t / ref:.1f}); {rss:.0f} MB; stage: "
                     + ", ".join(f"{k} {v}" for k, v in tim.items())))
        t, rss, _ = run_rss(["compare", a.scenario, "--runs", str(runs), *common])
        rows.append(("compare, warm", f"{t:.2f} s", f"{rss:.0f} MB"))

        if a.big:
            t, rss, _ = run_rss(["compare", a.scenario, "--runs", "200", *common])
            rows.append(("compare --runs 200 (peak RSS)", f"{t:.1f} s", f"{rss:.0f} MB"))
            hour = Path(tmp) / "wltc_twice.csv"
            lines = WLTC.read_text().splitlines()
            head, body = lines[0], [ln.split(",") for ln in lines[1:] if ln.strip()]
            t_end = float(body[-1][0]) + 1.0
            body2 = body + [[f"{float(r[0]) + t_end:g}", *r[1:]] for r in body]
            hour.write_text("\n".join([head, *(",".join(r) for r in body2)]) + "\n")
            t, rss, _ = run_rss(["simulate", a.scenario, "--profile", str(hour), *common])
            rows.append(("simulate 1-hour cycle, 2 controllers (peak RSS)", f"{t:.1f} s", f"{rss:.0f} MB"))

        if a.tune:
            grid = "[3, 5, 8, 12, 20, 35, 50]"
            t, rss, out = run_rss(["tune-alpha", a.scenario, "--set", f"tune_alpha.grid={grid}",
                                   "--set", "tune_alpha.method=grid", *common])
            best = min((e for e in out["evaluations"] if e["J"] is not None), key=lambda e: e["J"])
            rows.append(("tune-alpha --grid, 7 alphas, cold", f"{t:.1f} s",
                         f"best alpha {best['alpha']:g}, J {best['J']:.4f}"))
            t, rss, out = run_rss(["tune-alpha", a.scenario, "--set", "tune_alpha.method=algorithm1",
                                   "--set", "tune_alpha.alpha0=20", *common])
            ev = sorted(out["evaluations"], key=lambda e: e.get("order", 0))
            within = next((i + 1 for i, e in enumerate(ev)
                           if e["J"] is not None and e["J"] <= 1.01 * best["J"]), None)
            rows.append(("tune-alpha Algorithm 1 from alpha0 = 20 (grid cached)", f"{t:.1f} s",
                         f"chose {out['chosen_alpha']:.4g} (J {out['J_chosen']:.4f}) after {out['syntheses']} "
                         f"syntheses; within 1 % of the grid's best at synthesis {within}"))

    w = max(len(r[0]) for r in rows)
    print(f"{'case':<{w}}  {'wall':>8}  notes")
    for case, wall, note in rows:
        print(f"{case:<{w}}  {wall:>8}  {note}")


if __name__ == "__main__":
    main()
