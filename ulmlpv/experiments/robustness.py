"""``compare --robustness``: the truth plant changes, the nominal model and the controllers do not.

Each case of the ``robustness`` section changes only what the controllers cannot know: the
truth vehicle (another preset, payload, road grade constant or stepped, road friction, brake
fade) or its accelerometer (noise level, offset). The nominal model stays the one identified
on the scenario's vehicle and every controller keeps its synthesis (no re-identification, no
re-design: a ``--set vehicle.payload_kg=400`` compare re-identifies and so is not a robustness
test). Every case runs on ``robustness.runs`` random profiles from the evaluation seed, the
same profiles and noise for every controller, plus the unchanged plant as the ``nominal`` row.
The reductions are those of :mod:`ulmlpv.experiments.summary` within each case; the
truth changes that the vehicle section cannot express are :mod:`ulmlpv.experiments.truth`'s.
"""

from __future__ import annotations

from pathlib import Path

from ulmlpv.config.loader import LoadedScenario
from ulmlpv.config.schema import RobustnessCase
from ulmlpv.experiments.cases import VEHICLE_KEYS, case_scenario
from ulmlpv.experiments.parallel import run_tasks
from ulmlpv.experiments.preflight import check_robustness
from ulmlpv.experiments.profiles import profile_specs, with_random_count
from ulmlpv.experiments.runs import Context, StageOutcome
from ulmlpv.experiments.stages import stage_config
from ulmlpv.experiments.summary import group
from ulmlpv.experiments.tasks import simulate_task, tasks_for
from ulmlpv.experiments.truth import truth_changes
from ulmlpv.io import to_jsonable, write_json
from ulmlpv.report.robustness import robustness_markdown


def describe(case: RobustnessCase) -> str:
    """What a case changes, in words (``unchanged`` for the nominal row).

    Parameters
    ----------
    case : RobustnessCase
        One robustness case.
    """
    parts = [f"{k} {getattr(case, k)}" for k in VEHICLE_KEYS if getattr(case, k) is not None]
    if case.grade_step is not None:
        parts.append(f"grade step to {case.grade_step.to_pct} % at {case.grade_step.at_s} s")
    if case.brake_fade is not None:
        parts.append(f"brake torque x{case.brake_fade}")
    if case.accel_bias is not None:
        parts.append(f"accelerometer offset {case.accel_bias:+g} m/s^2")
    if case.fmu_parameters:
        parts.append("FMU parameters " + ", ".join(f"{k} = {v:g}" for k, v in case.fmu_parameters.items()))
    return ", ".join(parts) or "unchanged"


def robustness_stage(ctx: Context, loaded: LoadedScenario, nominal: Path, paths: dict, names: list[str],
                     upstream: dict) -> StageOutcome:
    """Run (or reuse) every case; the summary maps case -> {what, n_runs, metrics, reduction_vs_<b>}.

    Parameters
    ----------
    ctx : Context
        Where to write and how.
    loaded : LoadedScenario
        The scenario of the comparison.
    nominal : Path
        The nominal model file the controllers were designed on.
    paths : dict
        Synthesis folder per controller (as compare ran them).
    names : list of str
        Controllers, LPV+ULM first.
    upstream : dict
        The comparison's upstream keys (identify and every synthesis).

    Raises
    ------
    ConfigError
        No cases, or a user plant (the cases change the built-in vehicle).
    """
    sc0 = loaded.scenario
    rb = sc0.robustness
    check_robustness(sc0)  # the pre-flight's check, for library callers
    sc = with_random_count(sc0, rb.runs, [])
    cases = {"nominal": RobustnessCase(), **rb.cases}

    def write(folder: Path) -> dict:
        specs = profile_specs(sc)
        tasks, index = [], []
        for cname, case in cases.items():
            more = tasks_for(case_scenario(sc, case), nominal, paths, names, specs, truth=truth_changes(case))
            tasks += more
            index += [cname] * len(more)
        ctx.log(f"robustness: {len(cases)} cases x {len(specs)} profiles x {len(names)} controllers "
                f"= {len(tasks)} runs")
        runs = run_tasks(simulate_task, tasks, backend=ctx.backend, jobs=ctx.jobs, scheduler=ctx.scheduler,
                         label="robustness", quiet=ctx.quiet)
        res = {"controllers": names, "runs_per_case": rb.runs, "seed": sc.seed, "case_order": list(cases),
               "cases": {}}
        bs = sc.compare.bootstrap
        for cname, case in cases.items():
            rs = [r for r, c in zip(runs, index) if c == cname]
            g = group(rs, names, bs.resamples, bs.confidence, sc.seed)
            res["cases"][cname] = {"what": describe(case), **g}
        res = to_jsonable(res)
        write_json(folder / "robustness.json", res)
        (folder / "robustness.md").write_text(robustness_markdown(res))
        return res

    return ctx.run_stage("robustness", stage_config(loaded, "robustness"), write, upstream=upstream)
