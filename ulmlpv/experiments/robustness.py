"""``compare --robustness``: the truth plant changes, the nominal model and the controllers do not.

Each case of the ``robustness`` section changes only what the controllers cannot know: the
truth vehicle (another preset, payload, road grade constant or stepped, road friction, brake
fade) or its accelerometer (noise level, offset). The nominal model stays the one identified
on the scenario's vehicle and every controller keeps its synthesis (no re-identification, no
re-design: a ``--set vehicle.payload_kg=400`` compare re-identifies and so is not a robustness
test). Every case runs on ``robustness.runs`` random profiles from the evaluation seed, the
same profiles and noise for every controller, plus the unchanged plant as the ``nominal`` row.
The reductions are those of :mod:`.compare` within each case.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ulmlpv.experiments.runs import Context

VEHICLE_KEYS = ("preset", "payload_kg", "grade_pct", "mu", "accel_noise_std")
TRUTH_KEYS = ("grade_step", "brake_fade", "accel_bias")


def case_scenario(sc, case):
    """The scenario whose *vehicle* section is the case's truth plant (nothing else changes)."""
    v = sc.vehicle
    upd = {}
    if case.preset is not None:
        upd["preset"] = case.preset
    if case.payload_kg is not None:
        upd["payload_kg"] = case.payload_kg
    if case.grade_pct is not None or case.mu is not None:
        upd["road"] = v.road.model_copy(update={k: getattr(case, k) for k in ("grade_pct", "mu")
                                                if getattr(case, k) is not None})
    if case.accel_noise_std is not None:
        upd["sensors"] = v.sensors.model_copy(update={"accel_noise_std": case.accel_noise_std})
    return sc.model_copy(update={"vehicle": v.model_copy(update=upd)})


def truth_changes(case) -> dict:
    """The changes that the vehicle section cannot express (passed to :func:`truth_run`)."""
    out = {}
    if case.grade_step is not None:
        out["grade_step"] = case.grade_step.model_dump()
    if case.brake_fade is not None:
        out["brake_fade"] = float(case.brake_fade)
    if case.accel_bias is not None:
        out["accel_bias"] = float(case.accel_bias)
    return out


def grade_signal(t: np.ndarray, grade_pct: float, step: dict | None) -> np.ndarray:
    """Grade (rise/run) per controller sample: grade_pct, then step['to_pct'] from step['at_s'] on."""
    g = np.full(np.shape(t), grade_pct / 100.0)
    if step:
        g[np.asarray(t) >= step["at_s"]] = step["to_pct"] / 100.0
    return g


def truth_run(sc, ctrl, prof, seed: int, truth: dict, actuation=None):
    """One closed-loop run on the changed truth plant (``sc.vehicle`` already the case's), through
    the same actuation layer as every run (``actuation``: its parameter vector)."""
    from ulmlpv.experiments import build
    from ulmlpv.simulation.closed_loop import simulate

    over = {}
    if "brake_fade" in truth:
        from ulmlpv.vehicle.presets import load_preset

        base = load_preset(sc.vehicle.preset)["brakes"]["max_torque_nm"]
        over["brakes__max_torque_nm"] = truth["brake_fade"] * base
    veh = build.build_vehicle(sc, seed=seed, **over)
    if "accel_bias" in truth:
        from ulmlpv.simulation.faults import with_accel_bias

        ctrl = with_accel_bias(ctrl, truth["accel_bias"])
    grade = None
    if "grade_step" in truth:
        grade = grade_signal(prof.t, sc.vehicle.road.grade_pct, truth["grade_step"])
    return simulate(veh, ctrl, prof, seed=seed, dt=sc.simulation.plant_dt, grade=grade, actuation=actuation)


def describe(case) -> str:
    parts = [f"{k} {getattr(case, k)}" for k in VEHICLE_KEYS if getattr(case, k) is not None]
    if case.grade_step is not None:
        parts.append(f"grade step to {case.grade_step.to_pct} % at {case.grade_step.at_s} s")
    if case.brake_fade is not None:
        parts.append(f"brake torque x{case.brake_fade}")
    if case.accel_bias is not None:
        parts.append(f"accelerometer offset {case.accel_bias:+g} m/s^2")
    return ", ".join(parts) or "unchanged"


def robustness_stage(ctx: Context, loaded, ident, paths: dict, names: list[str], upstream: dict):
    """Run (or reuse) every case; the summary maps case -> {what, n_runs, metrics, reduction_vs_<b>}."""
    from ulmlpv.config.schema import RobustnessCase
    from ulmlpv.errors import ConfigError
    from ulmlpv.experiments import build
    from ulmlpv.experiments.compare import _group
    from ulmlpv.io import to_jsonable, write_json
    from ulmlpv.experiments.parallel import run_tasks
    from ulmlpv.experiments.stages import simulate_task, stage_config

    sc0 = loaded.scenario
    rb = sc0.robustness
    if not rb.cases:
        raise ConfigError("compare --robustness: the scenario has no robustness.cases",
                          hint="see scenarios/paper.yaml for an example section")
    if sc0.vehicle.plant:
        raise ConfigError("compare --robustness needs the built-in vehicle (vehicle.preset), not a user plant")
    sim = sc0.simulation.model_copy(update={"random": sc0.simulation.random.model_copy(update={"count": rb.runs}),
                                            "files": []})
    sc = sc0.model_copy(update={"simulation": sim})
    cases = {"nominal": RobustnessCase(), **rb.cases}

    def write(folder: Path) -> dict:
        specs = build.profile_specs(sc)
        tasks, index = [], []
        for cname, case in cases.items():
            sj = case_scenario(sc, case).model_dump(mode="json")
            tc = truth_changes(case)
            for sp in specs:
                for n in names:
                    tasks.append((sj, str(ident.path / "nominal.json"), paths, n, sp, build.noise_seed(sp), False, tc))
                    index.append(cname)
        ctx.log(f"robustness: {len(cases)} cases x {len(specs)} profiles x {len(names)} controllers = {len(tasks)} runs")
        runs = run_tasks(simulate_task, tasks, backend=ctx.backend, jobs=ctx.jobs, scheduler=ctx.scheduler,
                         label="robustness", quiet=ctx.quiet)
        res = {"controllers": names, "runs_per_case": rb.runs, "seed": sc.seed, "case_order": list(cases),
               "cases": {}}
        bs = sc.compare.bootstrap
        for cname, case in cases.items():
            rs = [r for r, c in zip(runs, index) if c == cname]
            g = _group(rs, names, bs.resamples, bs.confidence, sc.seed)
            res["cases"][cname] = {"what": describe(case), **g}
        res = to_jsonable(res)
        write_json(folder / "robustness.json", res)
        (folder / "robustness.md").write_text(robustness_markdown(res))
        return res

    return ctx.run_stage("robustness", stage_config(loaded, "robustness"), write, upstream=upstream)


def robustness_markdown(res: dict) -> str:
    """Every controller's MAE and LPV+ULM's MAE reductions per case."""
    from ulmlpv.experiments.compare import _fmt_red, reduction_key

    names = res["controllers"]
    bases = names[1:]
    out = [f"## Robustness: truth plant changed, nominal model and controllers fixed ({res['runs_per_case']} runs "
           f"per case, seed {res['seed']})", "",
           "| case | what | " + " | ".join(f"MAE {n}" for n in names) + " | "
           + " | ".join(f"vs {b}" for b in bases) + " |",
           "|---|---|" + "---|" * (len(names) + len(bases))]
    for cname in res.get("case_order") or res["cases"]:
        c = res["cases"][cname]
        maes = []
        for n in names:
            m = c["metrics"][n]
            v = m["mae"]
            flag = (" (div. %d)" % m["diverged_runs"]) if m["diverged_runs"] else (
                " (osc. %d)" % m["oscillating_runs"] if m["oscillating_runs"] else "")
            maes.append(("-" if v is None else f"{v:.4f}") + flag)
        reds = [_fmt_red(c.get(reduction_key(b)), "mae") for b in bases]
        out.append(f"| {cname} | {c['what']} | " + " | ".join(maes) + " | " + " | ".join(reds) + " |")
    return "\n".join(out)
