"""``ulmlpv tune-baseline``: each LPV baseline's own weights, by a stated procedure.

"Same weights" is not a fair baseline: the ULM loop changes the H-infinity problem (docs/method.md §7).
Procedure, for every baseline b in ``tune_baseline.controllers``::

    grid   W_z1 = (0.5 s + k)/(s + k/100),  k in z1_corner  (1/s; the default weights: k = 0.5)
           W_z2 = level,                    level in z2_level
    eval   MAE_b(k, level), PA_b(k, level) = means over the tuning runs (random profiles from
           tune_baseline.seed, never the evaluation seed) of the mean |v_ref - v| (m/s) and the
           pedal activity mean |du/dt| (%/s)
    choose argmin MAE_b  over the points whose synthesis is verified, whose runs neither
           diverge nor oscillate, and with PA_b <= pedal_cap
           (pedal_cap None: LPV+ULM's own pedal activity on the same runs)

Every grid point is a cached synthesis (one per design structure: LPV-only serves LPV-only and
LPV + feedforward, the 2-DOF design has its own); the whole result is a cached stage keyed on
the grid's synthesis keys. LPV+ULM keeps the scenario's weights (a deliberate choice: tuning
only the baselines can only shrink the reported reduction), and is evaluated over ``ulm_alphas``
for the effort (Pareto) picture.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from ulmlpv.config.loader import LoadedScenario
from ulmlpv.config.schema import Scenario, TransferFunction
from ulmlpv.design.vehicle import DESIGN_OF
from ulmlpv.errors import ConfigError, NumericalError
from ulmlpv.experiments.cache import cache_key
from ulmlpv.experiments.parallel import run_tasks
from ulmlpv.experiments.profiles import RandomSpec, compare_scenario, profile_specs, with_random_count
from ulmlpv.experiments.runs import Context, StageOutcome, StageResult
from ulmlpv.experiments.stages import SYNTH_STAGES, identify, stage_config, synth_config, synth_stage
from ulmlpv.experiments.tasks import simulate_task, tasks_for
from ulmlpv.io import to_jsonable, write_json
from ulmlpv.report.figures import pareto_figure

#: W_z1's high-frequency gain and its DC gain over it (the corner k moves, these stay).
Z1_HF_GAIN = 0.5
Z1_DC_OVER_CORNER = 100.0


def z1_weight(k: float) -> dict:
    """W_z1 = (0.5 s + k)/(s + k/100): high-frequency gain 0.5, DC gain 100, corner near k rad/s.

    Parameters
    ----------
    k : float
        The corner (rad/s).
    """
    return {"num": [Z1_HF_GAIN, float(k)], "den": [1.0, float(k) / Z1_DC_OVER_CORNER]}


def z2_weight(level: float) -> dict:
    """W_z2 = level, a static weight on u_LPV.

    Parameters
    ----------
    level : float
        The weight's gain (1/%).
    """
    return {"num": [float(level)], "den": [1.0]}


def grid_points(t) -> list[dict]:
    """The tuning grid as (k, level) dicts, in a fixed order.

    Parameters
    ----------
    t : TuneBaselineConfig
        The ``tune_baseline`` section (``z1_corner``, ``z2_level``).
    """
    return [{"z1_corner": float(k), "z2_level": float(lv)} for k in t.z1_corner for lv in t.z2_level]


def loaded_with_weights(loaded: LoadedScenario, point: dict) -> LoadedScenario:
    """The scenario with W_z1, W_z2 of a grid point (everything else unchanged).

    Parameters
    ----------
    loaded : LoadedScenario
        The scenario.
    point : dict
        A grid point ``{z1_corner, z2_level}``.
    """
    sc = loaded.scenario
    w = sc.design.weights.model_copy(update={"W_z1": TransferFunction(**z1_weight(point["z1_corner"])),
                                             "W_z2": TransferFunction(**z2_weight(point["z2_level"]))})
    sc = sc.model_copy(update={"design": sc.design.model_copy(update={"weights": w})})
    return LoadedScenario(sc, loaded.path, loaded.raw, loaded.overrides, loaded.sources)


def loaded_with_alpha(loaded: LoadedScenario, alpha: float) -> LoadedScenario:
    """The scenario with another ``ulm.alpha`` (everything else unchanged).

    Parameters
    ----------
    loaded : LoadedScenario
        The scenario.
    alpha : float
        The new alpha (m/s^2 per full pedal).
    """
    sc = loaded.scenario
    sc = sc.model_copy(update={"ulm": sc.ulm.model_copy(update={"alpha": float(alpha)})})
    return LoadedScenario(sc, loaded.path, loaded.raw, loaded.overrides, loaded.sources)


def tuning_scenario(sc: Scenario) -> Scenario:
    """The scenario the tuning runs on: tune_baseline.runs random profiles from tune_baseline.seed.

    The copy's ``tune_baseline.seed`` holds the evaluation seed (the two seeds swap places), so it
    stays a valid scenario (they must differ) and nothing in it points back at the evaluation runs.

    Parameters
    ----------
    sc : Scenario
        The evaluation scenario.
    """
    t = sc.tune_baseline
    sim = with_random_count(sc, t.runs, []).simulation
    return sc.model_copy(update={"seed": t.seed, "simulation": sim,
                                 "tune_baseline": t.model_copy(update={"seed": sc.seed})})


def design_structures(controllers) -> tuple[str, ...]:
    """The design structures (syntheses) the controllers run on, each once, in order.

    Parameters
    ----------
    controllers : iterable of str
        LPV controller names (keys of :data:`ulmlpv.design.vehicle.DESIGN_OF`).
    """
    return tuple(dict.fromkeys(DESIGN_OF[c] for c in controllers))


def choose(points: list[dict], controller: str, cap: float) -> dict:
    """The admissible point of least MAE for one controller (see the module docstring).

    When no point meets the cap, the admissible point of least pedal activity, with
    ``cap_met`` False.

    Parameters
    ----------
    points : list of dict
        Grid points; ``points[i][controller]`` holds ``mae``, ``pedal_activity``, ``ok``
        (verified synthesis and no diverged or oscillating run).
    controller : str
        The baseline.
    cap : float
        The pedal-activity cap (%/s).

    Returns
    -------
    dict
        The chosen point with ``cap_met``.
    """
    ok = [p for p in points if p.get(controller) and p[controller]["ok"]]
    if not ok:
        raise NumericalError(f"tune-baseline: no grid point gives {controller} a verified, non-diverging controller",
                             hint="widen tune_baseline.z1_corner / z2_level")
    within = [p for p in ok if p[controller]["pedal_activity"] <= cap]
    if within:
        best = min(within, key=lambda p: p[controller]["mae"])
        return {**best, "cap_met": True}
    best = min(ok, key=lambda p: p[controller]["pedal_activity"])
    return {**best, "cap_met": False}


def _evaluate(ctx: Context, loaded_sc: Scenario, nominal: Path, synth_paths: dict, names: list[str]) -> dict:
    """Mean MAE, pedal activity and switches of each controller on the tuning runs."""
    sc = tuning_scenario(loaded_sc)
    tasks = tasks_for(sc, nominal, synth_paths, names, profile_specs(sc))
    runs = run_tasks(simulate_task, tasks, backend=ctx.backend, jobs=ctx.jobs, scheduler=ctx.scheduler,
                     label="tune-baseline", quiet=True)
    out = {}
    for n in names:
        rs = [r for r in runs if r["controller"] == n]
        bad = [r for r in rs if r["diverged"] or r["oscillating"]]
        out[n] = {
            "ok": not bad,
            "mae": float(np.mean([r["mae"] for r in rs])) if not bad else None,
            "pedal_activity": float(np.mean([r["pedal_activity"] for r in rs])) if not bad else None,
            "switches": float(np.mean([r["switches"] for r in rs])) if not bad else None,
            "note": f"{len(bad)} of {len(rs)} runs diverged or oscillated" if bad else "",
        }
    return out


def _synth_task(task):
    """Worker: one cached synthesis (the cache's per-key lock makes concurrent writers safe)."""
    results_dir, force, sc_json, path, name = task
    ctx = Context(Path(results_dir), force=force, quiet=True)
    loaded = LoadedScenario(Scenario.model_validate(sc_json), Path(path), {})
    try:
        synth_stage(ctx, loaded, names=(name,))
    except NumericalError as exc:
        return exc.message
    return None


def tuning_designs(sc: Scenario) -> int:
    """How many designs :func:`tune_baseline_stage` goes through (cache hits included): every
    grid point for each design structure, and LPV+ULM at each alpha.

    Parameters
    ----------
    sc : Scenario
        The evaluation scenario (its ``tune_baseline`` section and ``ulm.alpha``).
    """
    t = sc.tune_baseline
    alphas = dict.fromkeys([float(sc.ulm.alpha), *map(float, t.ulm_alphas)])
    return len(grid_points(t)) * len(design_structures(list(t.controllers))) + len(alphas)


def presynthesise(ctx: Context, jobs: list[tuple]) -> Context:
    """Compute the uncached designs of ``[(loaded, name), ...]`` on ``ctx.jobs`` workers.

    Serial when the cache is off.

    Parameters
    ----------
    ctx : Context
        Where to write and how (``jobs`` workers).
    jobs : list of (LoadedScenario, str)
        Scenario and design structure of each design.

    Returns
    -------
    Context
        The context to publish and read the designs with afterwards (``force`` then off, so
        that what was just computed is not computed again).
    """
    if not ctx.use_cache or ctx.jobs <= 1 or not jobs:
        return ctx
    ident = identify(ctx, jobs[0][0])
    todo = [(lp, n) for lp, n in jobs
            if ctx.force or ctx.cache.get(cache_key(SYNTH_STAGES[n], synth_config(lp, n), {"identify": ident.key}),
                                          warn=ctx.warn) is None]
    if todo:
        ctx.log(f"tune-baseline: {len(todo)} syntheses on {min(ctx.jobs, len(todo))} workers")
        run_tasks(_synth_task, [(str(ctx.results_dir), ctx.force, lp.scenario.model_dump(mode="json"),
                                 str(lp.path), n) for lp, n in todo],
                  jobs=min(ctx.jobs, len(todo)), label="tune-baseline synth", quiet=ctx.quiet)
    return replace(ctx, force=False, outcomes=ctx.outcomes) if ctx.force else ctx


def tune_baseline_stage(ctx: Context, loaded: LoadedScenario) -> StageOutcome:
    """Run (or reuse) the tuning of the module docstring.

    Parameters
    ----------
    ctx : Context
        Where to write and how.
    loaded : LoadedScenario
        The evaluation scenario.

    Raises
    ------
    ConfigError
        The tuning profiles overlap the evaluation profiles.
    NumericalError
        LPV+ULM fails on the tuning runs, or no grid point works for a baseline.
    """
    sc = loaded.scenario
    t = sc.tune_baseline
    controllers = list(t.controllers)
    structures = design_structures(controllers)
    ctx.progress.plan(tuning_designs(sc))
    ident = identify(ctx, loaded)
    nominal = ident.path / "nominal.json"
    _check_disjoint(sc)
    alphas = list(dict.fromkeys([float(sc.ulm.alpha), *map(float, t.ulm_alphas)]))
    sctx = presynthesise(ctx, [(loaded_with_weights(loaded, pt), s) for pt in grid_points(t) for s in structures]
                         + [(loaded_with_alpha(loaded, a), "lpv_ulm") for a in alphas])
    upstream = {"identify": ident.key}
    points = _grid_designs(sctx, loaded, structures, upstream)
    ulm_designs = _ulm_designs(sctx, loaded, alphas, upstream)

    def write(folder: Path) -> dict:
        ulm_curve = _ulm_curve(ctx, loaded, nominal, ulm_designs)
        ref = ulm_curve[0]
        if not ref["ok"]:
            raise NumericalError(f"tune-baseline: LPV+ULM at alpha = {sc.ulm.alpha} fails on the tuning runs "
                                 f"({ref.get('note')}); its pedal activity sets the cap")
        cap = float(t.pedal_cap) if t.pedal_cap is not None else float(ref["pedal_activity"])
        for p in points:
            _evaluate_point(ctx, sc, nominal, p, controllers)
        chosen = {c: _choice(points, c, cap) for c in controllers}
        table = [{k: v for k, v in p.items() if k != "synth"}
                 | {"synth": {s: {kk: vv for kk, vv in v.items() if kk != "path"} for s, v in p["synth"].items()}}
                 for p in points]
        summary = {"procedure": __doc__.split("Procedure, ")[1].split("Every grid point")[0].strip(),
                   "tuning_seed": t.seed, "tuning_runs": t.runs, "pedal_cap": cap,
                   "pedal_cap_source": "tune_baseline.pedal_cap" if t.pedal_cap is not None
                   else f"LPV+ULM's pedal activity at alpha = {sc.ulm.alpha:g} on the tuning runs",
                   "points": table, "lpv_ulm": ulm_curve, "chosen": chosen}
        summary = to_jsonable(summary)
        write_json(folder / "tune_baseline.json", summary)
        pareto_figure(folder / "pareto.png", summary, title=f"{sc.name}: MAE against pedal activity "
                      f"({t.runs} tuning runs, seed {t.seed})")
        return summary

    out = ctx.run_stage("tune-baseline", tuning_config(loaded), write, upstream=upstream)
    for c, v in (out.summary.get("chosen") or {}).items():  # said on every run, the cached ones too
        if not v.get("cap_met", True):
            ctx.warn(f"tune-baseline: no grid point of {c} meets the pedal cap {out.summary['pedal_cap']:.1f} %/s "
                     f"({out.summary.get('pedal_cap_source')}); the least active point is used (k = "
                     f"{v['z1_corner']:g}, W_z2 = {v['z2_level']:g}: pedal activity {v['pedal_activity']:.1f} %/s, "
                     f"MAE {v['mae']:.4f} m/s)")
    return out


def _grid_designs(sctx: Context, loaded: LoadedScenario, structures, upstream: dict) -> list[dict]:
    """Every grid point with its syntheses (verified, gamma, folder, or the failure); their keys into ``upstream``."""
    points = []
    for i, pt in enumerate(grid_points(loaded.scenario.tune_baseline)):
        lp = loaded_with_weights(loaded, pt)
        entry = {**pt, "synth": {}}
        for s in structures:
            try:
                syn = synth_stage(sctx, lp, names=(s,))
            except NumericalError as exc:
                entry["synth"][s] = {"verified": False, "note": exc.message}
                continue
            entry["synth"][s] = {"verified": bool(syn.summary[s]["verified"]), "gamma": syn.summary[s]["gamma"],
                                 "path": syn.paths[s]}
            upstream[f"point{i}_{s}"] = syn.outcomes[s].key
        points.append(entry)
    return points


def _ulm_designs(sctx: Context, loaded: LoadedScenario, alphas: list[float], upstream: dict) -> dict:
    """LPV+ULM's synthesis at each alpha (folder and gamma, or the failure); their keys into ``upstream``."""
    out = {}
    for a in alphas:
        try:
            syn = synth_stage(sctx, loaded_with_alpha(loaded, a), names=("lpv_ulm",))
        except NumericalError as exc:
            out[a] = {"note": exc.message}
            continue
        out[a] = {"path": syn.paths["lpv_ulm"], "gamma": syn.summary["lpv_ulm"]["gamma"]}
        upstream[f"ulm_alpha_{a:g}"] = syn.outcomes["lpv_ulm"].key
    return out


def _ulm_curve(ctx: Context, loaded: LoadedScenario, nominal: Path, ulm_designs: dict) -> list[dict]:
    """LPV+ULM on the tuning runs at each alpha (the scenario's first): the effort picture and the cap."""
    curve = []
    for a, d in ulm_designs.items():
        if "path" not in d:
            curve.append({"alpha": a, "ok": False, "note": d["note"]})
            continue
        ev = _evaluate(ctx, loaded_with_alpha(loaded, a).scenario, nominal, {"lpv_ulm": d["path"]}, ["lpv_ulm"])
        curve.append({"alpha": a, **ev["lpv_ulm"]})
    return curve


def _evaluate_point(ctx: Context, sc: Scenario, nominal: Path, p: dict, controllers: list[str]) -> None:
    """Every baseline on the tuning runs at one grid point, into ``p[controller]`` (``ok``: a verified design)."""
    paths = {s: v["path"] for s, v in p["synth"].items() if v.get("verified")}
    names = [c for c in controllers if DESIGN_OF[c] in paths]
    ev = _evaluate(ctx, sc, nominal, paths, names) if names else {}
    for c in controllers:
        syn_ok = DESIGN_OF[c] in paths
        p[c] = ev.get(c, {"ok": False, "mae": None, "pedal_activity": None, "switches": None,
                          "note": "synthesis failed or not verified"})
        p[c]["ok"] = bool(p[c]["ok"] and syn_ok)
    ctx.log(f"tune-baseline: k {p['z1_corner']:g}, W_z2 {p['z2_level']:g}: " + ", ".join(
        f"{c} MAE {p[c]['mae']:.4f} PA {p[c]['pedal_activity']:.0f}" if p[c]["ok"] else f"{c} failed"
        for c in controllers))


def _choice(points: list[dict], controller: str, cap: float) -> dict:
    """The chosen point of one baseline (:func:`choose`) as the summary reports it, with its weights."""
    best = choose(points, controller, cap)
    return {"z1_corner": best["z1_corner"], "z2_level": best["z2_level"], "cap_met": best["cap_met"],
            "mae": best[controller]["mae"], "pedal_activity": best[controller]["pedal_activity"],
            "weights": {"W_z1": z1_weight(best["z1_corner"]), "W_z2": z2_weight(best["z2_level"])}}


def tuning_config(loaded: LoadedScenario) -> dict:
    """The tuning's cache-key input: its sections, with the simulation section as the tuning runs use
    it (no drive-cycle files, tune_baseline.runs profiles, no controller list), so that a compare
    with other evaluation profiles or controllers reuses the tuning.

    Parameters
    ----------
    loaded : LoadedScenario
        The evaluation scenario.
    """
    cfg = stage_config(loaded, "tune-baseline")
    sim = tuning_scenario(loaded.scenario).simulation.model_dump(mode="json")
    sim.pop("controllers", None)
    cfg["simulation"] = sim
    return cfg


def _check_disjoint(sc: Scenario) -> None:
    """The tuning profiles share no seed with the evaluation profiles."""
    ev = {s.profile_seed for s in profile_specs(compare_scenario(sc)) if isinstance(s, RandomSpec)}
    tu = {s.profile_seed for s in profile_specs(tuning_scenario(sc)) if isinstance(s, RandomSpec)}
    if ev & tu:
        raise ConfigError("tune_baseline.seed: the tuning profiles overlap the evaluation profiles",
                          hint="choose another tune_baseline.seed")


def tuned_loaded(loaded: LoadedScenario, tuned_summary: dict, controller: str) -> LoadedScenario:
    """The scenario with the weights tune-baseline chose for ``controller``.

    Parameters
    ----------
    loaded : LoadedScenario
        The evaluation scenario.
    tuned_summary : dict
        The tune-baseline summary (its ``chosen`` points).
    controller : str
        The baseline.
    """
    c = tuned_summary["chosen"][controller]
    return loaded_with_weights(loaded, {"z1_corner": c["z1_corner"], "z2_level": c["z2_level"]})


def tune_baseline(ctx: Context, loaded: LoadedScenario) -> StageResult:
    """``ulmlpv tune-baseline``: run (or reuse) the tuning.

    Parameters
    ----------
    ctx : Context
        Where to write and how.
    loaded : LoadedScenario
        The evaluation scenario.
    """
    out = tune_baseline_stage(ctx, loaded)
    return StageResult.of(out)
