"""``ulmlpv compare``: LPV+ULM against its baselines on the same profiles and noise (docs/method.md §7).

Baselines: LPV-only (the paper's 38 % is measured against it), LPV + nominal feedforward
(the honest measure of what the ULM itself adds), the 2-DOF LPV design that measures the
acceleration error as the ULM does, the Fliess-Join iPI, and LPV-only with LPV+ULM's own
weights (``lpv_only_untuned``). With ``compare.tuned_baselines`` each
LPV baseline runs with the weights :mod:`ulmlpv.experiments.baselines` chose for it on its tuning runs.
Every controller runs on the same seeded random profiles and drive cycles with the same noise
realisation per run; each drive cycle is repeated ``compare.runs`` times over noise seeds.
Reductions are ``1 - mean(metric_ULM)/mean(metric_base)`` in percent with a paired bootstrap
CI over the runs (:mod:`ulmlpv.experiments.summary`), reported for the random profiles (the headline) and
per drive cycle, each beside its run count and the effort ratio (pedal activity and
throttle/brake switches of LPV+ULM over the baseline's).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from ulmlpv.config.loader import LoadedScenario
from ulmlpv.config.schema import Scenario
from ulmlpv.design.vehicle import DESIGN_OF
from ulmlpv.errors import EXIT_GATE, EXIT_OK, ConfigError
from ulmlpv.experiments.baselines import tune_baseline_stage, tuned_loaded, tuning_designs
from ulmlpv.experiments.batch import Stopwatch, run_simulations
from ulmlpv.experiments.effort import matched_at_baseline, matched_reduction
from ulmlpv.experiments.failures import divergence_error, keep_failed_runs
from ulmlpv.experiments.profiles import compare_scenario, profile_specs
from ulmlpv.experiments.robustness import robustness_stage
from ulmlpv.experiments.runs import Context
from ulmlpv.experiments.stages import stage_config, synth_stage
from ulmlpv.experiments.summary import invalid_reductions, summarise
from ulmlpv.experiments.tasks import tasks_for
from ulmlpv.io import preload_pyarrow, write_json, write_rows
from ulmlpv.report.compare import report_markdown
from ulmlpv.report.fields import METRICS
from ulmlpv.report.figures import event_figures, paper_figures
from ulmlpv.report.mpl import preload_matplotlib
from ulmlpv.vehicle.scenario import plant_description

#: The LPV baselines ``compare.tuned_baselines`` runs with the weights tune-baseline chose for them.
TUNED = ("lpv_only", "lpv_ff", "lpv_2dof")
#: The controllers whose failed runs fail the comparison (the others' are reported as notes).
MUST_NOT_FAIL = ("lpv_ulm", "lpv_only")
#: The columns of ``runs.csv`` / ``runs.parquet``.
RUN_COLUMNS = ("controller", "profile", "diverged", "diverged_at", "oscillating", "switch_rate",
               "saturated_fraction", *METRICS)


@dataclass(frozen=True)
class CompareDesigns:
    """The designs a comparison runs on.

    Parameters
    ----------
    nominal : Path
        The identified nominal model file.
    paths : dict
        Controller -> its synthesis folder (a tuned baseline has its own).
    upstream : dict
        The upstream keys of the comparison (identify and every synthesis, tune-baseline).
    tuned : dict or None
        The tune-baseline summary when ``compare.tuned_baselines`` is on.
    """

    nominal: Path
    paths: dict
    upstream: dict
    tuned: dict | None


def planned_designs(sc: Scenario, names: list[str]) -> int:
    """How many designs :func:`compare_designs` goes through (cache hits included): the
    scenario's own, and with tuned baselines the tuning's and each tuned baseline's.

    Parameters
    ----------
    sc : Scenario
        The scenario.
    names : list of str
        The compared controllers.
    """
    lpv = [n for n in names if n in DESIGN_OF]
    plain = [n for n in lpv if not (sc.compare.tuned_baselines and n in TUNED)]
    wanted = [n for n in lpv if n not in plain]
    own = len(dict.fromkeys(DESIGN_OF[n] for n in plain))
    return own + (tuning_designs(sc) + len(wanted) if wanted else 0)


def compare_designs(ctx: Context, loaded: LoadedScenario, names: list[str]) -> CompareDesigns:
    """Synthesise (or reuse) every design the compared controllers run on.

    LPV+ULM and ``lpv_only_untuned`` use the scenario's weights; with ``compare.tuned_baselines``
    the LPV baselines use the weights tune-baseline chose for each.

    Parameters
    ----------
    ctx : Context
        Where to write and how.
    loaded : LoadedScenario
        The scenario.
    names : list of str
        The compared controllers.
    """
    sc = loaded.scenario
    ctx.progress.plan(planned_designs(sc, names))
    tuned = None
    lpv = [n for n in names if n in DESIGN_OF]
    plain = [n for n in lpv if not (sc.compare.tuned_baselines and n in TUNED)]
    syn = synth_stage(ctx, loaded, names=tuple(dict.fromkeys(DESIGN_OF[n] for n in plain)))
    upstream = dict(syn.keys)
    paths = {n: syn.paths[DESIGN_OF[n]] for n in plain}
    wanted = [n for n in lpv if n not in plain]
    if wanted:
        missing = [n for n in wanted if n not in sc.tune_baseline.controllers]
        if missing:
            raise ConfigError(f"compare.tuned_baselines: {', '.join(missing)} not in tune_baseline.controllers",
                              hint="add them to tune_baseline.controllers or set compare.tuned_baselines: false")
        tout = tune_baseline_stage(ctx, loaded)
        tuned = dict(tout.summary)
        upstream["tune-baseline"] = tout.key
        for n in wanted:
            s = synth_stage(ctx, tuned_loaded(loaded, tuned, n), names=(DESIGN_OF[n],))
            paths[n] = s.paths[DESIGN_OF[n]]
            upstream[f"synth_{n}"] = s.outcomes[DESIGN_OF[n]].key
    return CompareDesigns(syn.nominal_file, paths, upstream, tuned)


@dataclass(frozen=True)
class CompareResult:
    """What ``ulmlpv compare`` produced.

    Parameters
    ----------
    summary : dict
        The ``compare.json`` document (metrics, reductions, runs, timings, tuning).
    artefacts : str
        The compare stage's folder.
    report : str
        The content of ``report.md``.
    exit_code : int
        0, or :data:`ulmlpv.errors.EXIT_GATE` when the ``--fail-below`` gate failed.
    robustness : dict or None
        The ``robustness.json`` document of ``--robustness``.
    robustness_artefacts : str or None
        The robustness stage's folder.
    """

    summary: dict
    artefacts: str
    report: str
    exit_code: int = EXIT_OK
    robustness: dict | None = None
    robustness_artefacts: str | None = None

    def to_dict(self) -> dict:
        """The result as JSON-ready data (the CLI's ``--format json`` fields, and ``exit_code``)."""
        out = dict(self.summary)
        if self.robustness is not None:
            out["robustness"] = self.robustness
            out["robustness_artefacts"] = self.robustness_artefacts
        out["exit_code"] = self.exit_code
        out["artefacts"] = self.artefacts
        return out


def compare(ctx: Context, loaded: LoadedScenario, fail_below: float | None = None,
            robustness: bool = False) -> CompareResult:
    """Run (or reuse) the comparison of the module docstring, and the robustness cases if asked.

    Parameters
    ----------
    ctx : Context
        Where to write and how.
    loaded : LoadedScenario
        The scenario.
    fail_below : float, optional
        The gate: exit :data:`~ulmlpv.errors.EXIT_GATE` when the MAE reduction against
        LPV-only (%) is below it or undefined, or when any reduction is not a result (a side
        diverged or oscillated in a run: :func:`~ulmlpv.experiments.summary.invalid_reductions`).
    robustness : bool
        Also run ``robustness.cases`` (truth plant changed, nominal model and designs fixed).

    Raises
    ------
    DivergenceError
        LPV+ULM or LPV-only failed a run (evidence in the run folder).
    """
    sc = compare_scenario(loaded.scenario)
    names = ["lpv_ulm", *[b for b in sc.compare.baselines if b != "lpv_ulm"]]
    des = compare_designs(ctx, loaded, names)
    syn_summary = {n: _synth_summary(p) for n, p in des.paths.items()}

    def write(folder: Path) -> dict:
        clock = Stopwatch()
        preload_matplotlib()
        preload_pyarrow()
        specs = profile_specs(sc, cycle_repeats=max(sc.compare.runs, 1))
        tasks = tasks_for(sc, des.nominal, des.paths, names, specs, keep=lambda k: k == 0)
        ctx.log(f"compare: {len(specs)} profiles x {len(names)} controllers = {len(tasks)} runs")
        runs = run_simulations(tasks, backend=ctx.backend, jobs=ctx.jobs, scheduler=ctx.scheduler,
                               label="compare", quiet=ctx.quiet)
        clock.lap("runs")
        series = {r["controller"]: r.pop("series") for r in runs if "series" in r}
        err = divergence_error(runs, MUST_NOT_FAIL)
        if err is not None:
            keep_failed_runs(ctx, runs, tasks, err)
            raise err
        result = summarise(runs, names, sc.compare.bootstrap.resamples, sc.compare.bootstrap.confidence, sc.seed)
        if des.tuned is not None:
            result["tuning"] = tuning_digest(des.tuned)
        clock.lap("statistics")
        _write_runs_table(folder, runs)
        clock.lap("write")
        first = runs[0]["profile"]
        paper_figures(folder / f"figures_{first}.png", series, title=f"{sc.name}: {first} (representative run)")
        event_figures(folder, series, f"{sc.name}: {first}")
        clock.lap("figures")
        result["timings"] = clock.timings(runs)
        (folder / "report.md").write_text(report_markdown(sc, result, syn_summary, first, plant_description(sc)))
        write_json(folder / "compare.json", result)
        return result

    out = ctx.run_stage("compare", stage_config(loaded, "compare"), write, upstream=des.upstream)
    summary = dict(out.summary)
    report = (out.path / "report.md").read_text()
    rob = rob_path = None
    if robustness:
        rstage = robustness_stage(ctx, loaded, des.nominal, des.paths, names, des.upstream)
        rob, rob_path = dict(rstage.summary), str(rstage.path)
    code = EXIT_OK
    red = summary.get("reduction", {}).get("mae")
    invalid = invalid_reductions(summary, names)
    if fail_below is not None and (red is None or red < fail_below):
        shown = "n/a" if red is None else f"{red:.2f}"
        ctx.warn(f"gate: MAE reduction vs LPV-only {shown} % is below {fail_below:g} %")
        code = EXIT_GATE
    if fail_below is not None and invalid:
        ctx.warn("gate: not a result: " + "; ".join(f"vs {b}: {why}" for b, why in invalid.items()))
        code = EXIT_GATE
    return CompareResult(summary, str(out.path), report, code, rob, rob_path)


def _synth_summary(path: str) -> dict:
    """A synthesis folder's ``summary.json`` ({} when there is none)."""
    f = Path(path) / "summary.json"
    return json.loads(f.read_text()) if f.is_file() else {}


def tuning_digest(tuned: dict) -> dict:
    """What compare reports of the tuning: the choice per baseline and the effort-matched reductions
    (LPV+ULM at the scenario's alpha against each baseline's frontier, on the tuning runs).

    Parameters
    ----------
    tuned : dict
        The tune-baseline summary (``lpv_ulm``, ``points``, ``chosen``, the cap and the seed).
    """
    ref = tuned["lpv_ulm"][0]
    ulm = [r for r in tuned["lpv_ulm"] if r["ok"]]
    matched, at_base = {}, {}
    for c, ch in tuned["chosen"].items():
        pts = [p[c] for p in tuned["points"] if p[c]["ok"]]
        matched[c] = matched_reduction([p["pedal_activity"] for p in pts], [p["mae"] for p in pts],
                                       ref["pedal_activity"], ref["mae"]) if ref["ok"] and pts else None
        at_base[c] = matched_at_baseline([r["pedal_activity"] for r in ulm], [r["mae"] for r in ulm],
                                         ch["pedal_activity"], ch["mae"]) if len(ulm) > 1 else None
    return {"tuning_seed": tuned["tuning_seed"], "tuning_runs": tuned["tuning_runs"], "pedal_cap": tuned["pedal_cap"],
            "pedal_cap_source": tuned["pedal_cap_source"], "chosen": tuned["chosen"], "search": tuned.get("search"),
            "lpv_ulm": {"mae": ref.get("mae"), "pedal_activity": ref.get("pedal_activity")},
            "effort_matched": matched, "effort_matched_at_baseline": at_base}


def _write_runs_table(folder: Path, runs: list[dict]) -> None:
    """``runs.csv`` and ``runs.parquet``: one row per run."""
    write_rows(folder / "runs.csv", runs, RUN_COLUMNS, parquet=True)
