"""``ulmlpv tune-baseline``: each LPV baseline's own weights, by a stated procedure.

"Same weights" is not a fair baseline: the ULM loop changes the H-infinity problem (docs/method.md §7).
Procedure, for every baseline b in ``tune_baseline.controllers``::

    grid   W_z1 = (0.5 s + k)/(s + k/100),  k in z1_corner  (1/s; the default weights: k = 0.5)
           W_z2 = level,                    level in z2_level
           pole-region radius x s,          s in region_scale
    eval   MAE_b(p), PA_b(p) = means over the tuning runs (random profiles from tune_baseline.seed,
           never the evaluation seed) of the mean |v_ref - v| (m/s) and the pedal activity
           mean |du/dt| (%/s) at each point p
    choose argmin MAE_b  over the points whose synthesis is verified, whose runs neither
           diverge nor oscillate, and with PA_b <= cap
           (cap = pedal_cap, or pedal_cap_ratio x LPV+ULM's own pedal activity on the same runs)
    search on every axis given more than one value, from b's chosen point: a point at the edge
           of the values tried gets a neighbour beyond it (one step of the last spacing further),
           and a neighbour further than resolution away gets the geometric midpoint; evaluate,
           choose again, and repeat until nothing is added (at most search_rounds rounds)
    cap    no admissible point within the cap: exit 3 with the figures (cap_unmet: error), or
           the least active admissible point, said in the report (cap_unmet: least_active)

Every point is a cached synthesis (one per design structure: LPV-only serves LPV-only and
LPV + feedforward, the 2-DOF design has its own), so a widened or refined search reuses the points
it has; the whole result is a cached stage keyed on the tuning section and the coarse grid's
synthesis keys. LPV+ULM keeps the scenario's weights (a deliberate choice: tuning only the
baselines can only shrink the reported reduction), and is evaluated over ``ulm_alphas`` for the
effort (Pareto) picture. W_z1's level is not an axis of its own: with the two performance
outputs z1 = W_z1 e and z2 = W_z2 u_LPV, scaling W_z1 by c is scaling W_z2 by 1/c and gamma by c.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np

from ulmlpv.config.loader import LoadedScenario
from ulmlpv.config.schema import Scenario, TransferFunction
from ulmlpv.design.vehicle import DESIGN_OF
from ulmlpv.errors import ConfigError, NumericalError
from ulmlpv.experiments.alpha import with_alpha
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


#: The axes of a tuning point, in order: W_z1's corner k (1/s), W_z2's level (1/%), and the pole
#: region's radius as a multiple of the scenario's (``synthesis.pole_region.max_modulus``, or 0.5/h).
AXES = ("z1_corner", "z2_level", "region_scale")

#: How far the search may widen each axis (a point beyond is not proposed; the choice then stays at
#: the edge, reported as ``edge`` and warned of).
AXIS_BOUNDS = {"z1_corner": (1.0e-3, 1.0e3), "z2_level": (1.0e-5, 10.0), "region_scale": (0.05, 2.0)}

#: Significant digits of a proposed value (a midpoint of 8 and 16 is 11.3, not 11.3137...).
PROPOSAL_DIGITS = 3


def grid_points(t) -> list[dict]:
    """The coarse tuning grid as ``{z1_corner, z2_level, region_scale}`` dicts, in a fixed order.

    Parameters
    ----------
    t : TuneBaselineConfig
        The ``tune_baseline`` section (``z1_corner``, ``z2_level``, ``region_scale``).
    """
    return [{"z1_corner": float(k), "z2_level": float(lv), "region_scale": float(r)}
            for k in t.z1_corner for lv in t.z2_level for r in t.region_scale]


def searched_axes(t) -> tuple[str, ...]:
    """The axes the search moves along: those given more than one value (the others are fixed).

    Parameters
    ----------
    t : TuneBaselineConfig
        The ``tune_baseline`` section.
    """
    return tuple(a for a in AXES if len(set(getattr(t, a))) > 1)


def loaded_with_weights(loaded: LoadedScenario, point: dict) -> LoadedScenario:
    """The scenario at a tuning point: its W_z1, W_z2 and pole-region radius (everything else unchanged).

    A point at ``region_scale`` 1 leaves the synthesis section as it is (the same cache key as the
    scenario's own designs).

    Parameters
    ----------
    loaded : LoadedScenario
        The scenario.
    point : dict
        A tuning point ``{z1_corner, z2_level, region_scale}``.
    """
    sc = loaded.scenario
    w = sc.design.weights.model_copy(update={"W_z1": TransferFunction(**z1_weight(point["z1_corner"])),
                                             "W_z2": TransferFunction(**z2_weight(point["z2_level"]))})
    update: dict = {"design": sc.design.model_copy(update={"weights": w})}
    scale = float(point["region_scale"])
    if scale != 1.0:
        pr = sc.synthesis.pole_region
        radius = pr.max_modulus if pr.max_modulus is not None else 0.5 / sc.simulation.controller_dt
        pr = pr.model_copy(update={"max_modulus": scale * radius})
        update["synthesis"] = sc.synthesis.model_copy(update={"pole_region": pr})
    sc = sc.model_copy(update=update)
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
                             hint="widen tune_baseline.z1_corner / z2_level / region_scale")
    within = [p for p in ok if p[controller]["pedal_activity"] <= cap]
    if within:
        best = min(within, key=lambda p: p[controller]["mae"])
        return {**best, "cap_met": True}
    best = min(ok, key=lambda p: p[controller]["pedal_activity"])
    return {**best, "cap_met": False}


def _close(x: float, y: float) -> bool:
    """Two axis values are the same point (up to rounding)."""
    return abs(x - y) <= 1e-9 * max(abs(x), abs(y))


def _line(points: list[dict], at: dict, axis: str) -> list[float]:
    """The values of ``axis`` tried with every other coordinate of ``at``, sorted."""
    return sorted({p[axis] for p in points if all(_close(p[a], at[a]) for a in AXES if a != axis)})


def _neighbours(points: list[dict], at: dict, axis: str) -> tuple[float | None, float | None]:
    """The nearest values of ``axis`` tried below and above ``at``'s (None at an edge)."""
    v = at[axis]
    line = [x for x in _line(points, at, axis) if not _close(x, v)]
    below, above = [x for x in line if x < v], [x for x in line if x > v]
    return (below[-1] if below else None), (above[0] if above else None)


def _round(v: float) -> float:
    """A proposed value to :data:`PROPOSAL_DIGITS` significant digits."""
    return float(f"{v:.{PROPOSAL_DIGITS}g}")


def axis_proposals(points: list[dict], at: dict, axis: str, resolution: float) -> list[float]:
    """New values of one axis around a chosen point (see the module docstring, "search").

    An edge gets a neighbour one step of the spacing on its other side further (``resolution``
    squared when there is none); a neighbour more than ``resolution`` away gets the geometric
    midpoint. Values outside :data:`AXIS_BOUNDS` are not proposed.

    Parameters
    ----------
    points : list of dict
        The points tried so far.
    at : dict
        The chosen point.
    axis : str
        One of :data:`AXES`.
    resolution : float
        The finest ratio between neighbouring values (> 1).

    Returns
    -------
    list of float
        The new values, lower first.

    Examples
    --------
    >>> pts = [{"z1_corner": k, "z2_level": 0.01, "region_scale": 1.0} for k in (0.5, 2.0, 8.0, 16.0)]
    >>> axis_proposals(pts, pts[3], "z1_corner", 2.0)
    [32.0]
    >>> axis_proposals(pts, pts[2], "z1_corner", 2.0)
    [4.0]
    """
    v = at[axis]
    lo, hi = _neighbours(points, at, axis)
    out = []
    if lo is None:
        out.append(v / (hi / v if hi is not None else resolution ** 2))
    elif v / lo > resolution * (1 + 1e-9):
        out.append(math.sqrt(v * lo))
    if hi is None:
        out.append(v * (v / lo if lo is not None else resolution ** 2))
    elif hi / v > resolution * (1 + 1e-9):
        out.append(math.sqrt(v * hi))
    bounds = AXIS_BOUNDS[axis]
    tried = [v, *(x for x in (lo, hi) if x is not None)]
    # rounded to PROPOSAL_DIGITS unless that lands on a value tried already (a fine resolution)
    out = [r if not any(_close(r, x) for x in tried) else x for x, r in ((x, _round(x)) for x in out)]
    return [r for r in out if bounds[0] <= r <= bounds[1] and not any(_close(r, x) for x in tried)]


def proposals(points: list[dict], controllers, cap: float, axes, resolution: float) -> list[dict]:
    """The points to try next: around each baseline's current choice, along every searched axis.

    Parameters
    ----------
    points : list of dict
        The points tried so far, each with the baselines' evaluations (see :func:`choose`).
    controllers : iterable of str
        The baselines.
    cap : float
        The pedal-activity cap (%/s).
    axes : iterable of str
        The searched axes (:func:`searched_axes`).
    resolution : float
        The finest ratio between neighbouring values.

    Returns
    -------
    list of dict
        New points ``{z1_corner, z2_level, region_scale}``, none tried before; empty when every
        choice is interior and resolved (or at a bound).
    """
    out: list[dict] = []
    for c in controllers:
        try:
            best = choose(points, c, cap)
        except NumericalError:
            continue
        for axis in axes:
            for v in axis_proposals(points, best, axis, resolution):
                q = {a: (v if a == axis else float(best[a])) for a in AXES}
                if not any(all(_close(q[a], p[a]) for a in AXES) for p in points + out):
                    out.append(q)
    return out


def position(points: list[dict], at: dict, axes) -> dict:
    """Where a chosen point lies on each searched axis: ``interior`` (tried values on both sides)
    or ``edge``.

    Parameters
    ----------
    points : list of dict
        The points tried.
    at : dict
        The chosen point.
    axes : iterable of str
        The searched axes.
    """
    return {a: "interior" if None not in _neighbours(points, at, a) else "edge" for a in axes}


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
        LPV+ULM fails on the tuning runs, no point works for a baseline, or (``cap_unmet: error``)
        no admissible point of a baseline meets the pedal cap.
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
                         + [(with_alpha(loaded, a), "lpv_ulm") for a in alphas])
    upstream = {"identify": ident.key}
    points = _designs_at(sctx, loaded, grid_points(t), structures, upstream)
    ulm_designs = _ulm_designs(sctx, loaded, alphas, upstream)

    def write(folder: Path) -> dict:
        ulm_curve = _ulm_curve(ctx, loaded, nominal, ulm_designs)
        ref = ulm_curve[0]
        if not ref["ok"]:
            raise NumericalError(f"tune-baseline: LPV+ULM at alpha = {sc.ulm.alpha} fails on the tuning runs "
                                 f"({ref.get('note')}); its pedal activity sets the cap")
        cap = float(t.pedal_cap) if t.pedal_cap is not None else t.pedal_cap_ratio * float(ref["pedal_activity"])
        for p in points:
            _evaluate_point(ctx, sc, nominal, p, controllers)
        search = _search(ctx, loaded, nominal, points, structures, cap)
        points.sort(key=lambda p: tuple(p[a] for a in AXES))
        chosen = {c: _choice(points, c, cap) for c in controllers}
        search["position"] = {c: position(points, chosen[c], search["axes"]) for c in controllers}
        table = [{k: v for k, v in p.items() if k != "synth"}
                 | {"synth": {s: {kk: vv for kk, vv in v.items() if kk != "path"} for s, v in p["synth"].items()}}
                 for p in points]
        ratio = "" if t.pedal_cap_ratio == 1.0 else f"{t.pedal_cap_ratio:g} x "
        alpha = (f"alpha = {sc.ulm.alpha:g}" if sc.ulm.alpha_gain_ratio is None
                 else f"alpha following the pedal gain, ratio {sc.ulm.alpha_gain_ratio:g}")
        summary = {"procedure": __doc__.split("Procedure, ")[1].split("Every point is")[0].strip(),
                   "tuning_seed": t.seed, "tuning_runs": t.runs, "pedal_cap": cap,
                   "pedal_cap_source": "tune_baseline.pedal_cap" if t.pedal_cap is not None
                   else f"{ratio}LPV+ULM's pedal activity at {alpha} on the tuning runs",
                   "search": search, "points": table, "lpv_ulm": ulm_curve, "chosen": chosen}
        summary = to_jsonable(summary)
        write_json(folder / "tune_baseline.json", summary)
        pareto_figure(folder / "pareto.png", summary, title=f"{sc.name}: MAE against pedal activity "
                      f"({t.runs} tuning runs, seed {t.seed})")
        return summary

    out = ctx.run_stage("tune-baseline", tuning_config(loaded), write, upstream=upstream)
    _say_choices(ctx, out.summary, t.cap_unmet)  # on every run, the cached ones too
    return out


def _search(ctx: Context, loaded: LoadedScenario, nominal: Path, points: list[dict], structures, cap: float) -> dict:
    """The search of the module docstring, from the evaluated coarse grid: new points into ``points``."""
    t = loaded.scenario.tune_baseline
    axes = searched_axes(t)
    coarse, rounds = len(points), 0
    while axes and rounds < t.search_rounds:
        new = proposals(points, t.controllers, cap, axes, t.resolution)
        if not new:
            break
        rounds += 1
        ctx.log(f"tune-baseline: search round {rounds}, {len(new)} new points: " + "; ".join(
            ", ".join(f"{a} {q[a]:g}" for a in axes) for q in new))
        ctx.progress.extend(len(new) * len(structures))
        sctx = presynthesise(ctx, [(loaded_with_weights(loaded, q), s) for q in new for s in structures])
        added = _designs_at(sctx, loaded, new, structures, {})
        for p in added:
            _evaluate_point(ctx, loaded.scenario, nominal, p, list(t.controllers))
        points.extend(added)
    return {"axes": list(axes), "fixed": {a: float(getattr(t, a)[0]) for a in AXES if a not in axes},
            "resolution": t.resolution, "rounds": rounds, "rounds_max": t.search_rounds,
            "coarse_points": coarse, "points": len(points),
            "converged": None if t.search_rounds == 0 else not proposals(points, t.controllers, cap, axes,
                                                                         t.resolution)}


def _say_choices(ctx: Context, s: dict, cap_unmet: str) -> None:
    """Warn of a choice at the edge of the search; choices that miss the cap fail together (or are warned of)."""
    misses, missed = [], []
    for c, v in (s.get("chosen") or {}).items():
        where = f"k = {v['z1_corner']:g}, W_z2 = {v['z2_level']:g}, region x{v['region_scale']:g}"
        if not v.get("cap_met", True):
            missed.append(c)
            misses.append(f"{c}'s least active point is {where}: pedal activity {v['pedal_activity']:.1f} %/s, "
                          f"MAE {v['mae']:.4f} m/s")
            continue
        edges = [a for a, w in ((s.get("search") or {}).get("position", {}).get(c) or {}).items() if w == "edge"]
        if edges and (s.get("search") or {}).get("rounds_max"):  # search_rounds 0: the grid only, as asked
            ctx.warn(f"tune-baseline: {c}'s best point lies at the edge of the search on {', '.join(edges)} ({where}; "
                     f"{s['search']['rounds']} of {s['search']['rounds_max']} rounds): widen tune_baseline's lists")
    if not misses:
        return
    what = (f"no admissible point of {', '.join(missed)} meets the pedal cap "
            f"{s['pedal_cap']:.1f} %/s ({s['pedal_cap_source']})")
    if cap_unmet == "error":
        raise NumericalError(f"tune-baseline: {what}; " + "; ".join(misses),
                             hint="raise tune_baseline.pedal_cap_ratio (or pedal_cap), add less active points "
                             "(smaller z1_corner, larger z2_level), or set tune_baseline.cap_unmet: least_active "
                             "to compare against the least active point")
    for m in misses:
        ctx.warn(f"tune-baseline: {what}: {m}; that point is used (tune_baseline.cap_unmet: least_active)")


def _designs_at(sctx: Context, loaded: LoadedScenario, pts: list[dict], structures, upstream: dict) -> list[dict]:
    """Every point with its syntheses (verified, gamma, folder, or the failure); their keys into ``upstream``."""
    points = []
    for i, pt in enumerate(pts):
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
            syn = synth_stage(sctx, with_alpha(loaded, a), names=("lpv_ulm",))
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
        ev = _evaluate(ctx, with_alpha(loaded, a).scenario, nominal, {"lpv_ulm": d["path"]}, ["lpv_ulm"])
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
    region = "" if p["region_scale"] == 1.0 else f", region x{p['region_scale']:g}"
    ctx.log(f"tune-baseline: k {p['z1_corner']:g}, W_z2 {p['z2_level']:g}{region}: " + ", ".join(
        f"{c} MAE {p[c]['mae']:.4f} PA {p[c]['pedal_activity']:.0f}" if p[c]["ok"] else f"{c} failed"
        for c in controllers))


def _choice(points: list[dict], controller: str, cap: float) -> dict:
    """The chosen point of one baseline (:func:`choose`) as the summary reports it, with its weights."""
    best = choose(points, controller, cap)
    return {"z1_corner": best["z1_corner"], "z2_level": best["z2_level"],
            "region_scale": best["region_scale"], "cap_met": best["cap_met"],
            "mae": best[controller]["mae"], "pedal_activity": best[controller]["pedal_activity"],
            "weights": {"W_z1": z1_weight(best["z1_corner"]), "W_z2": z2_weight(best["z2_level"])}}


def tuning_config(loaded: LoadedScenario) -> dict:
    """The tuning's cache-key input: its sections, with the simulation section as the tuning runs use
    it (no drive-cycle files, tune_baseline.runs profiles, no controller list), so that a compare
    with other evaluation profiles or controllers reuses the tuning. ``cap_unmet`` is left out: it
    decides what is done with the result, not the result.

    Parameters
    ----------
    loaded : LoadedScenario
        The evaluation scenario.
    """
    cfg = stage_config(loaded, "tune-baseline")
    if isinstance(cfg.get("tune_baseline"), dict):
        cfg["tune_baseline"].pop("cap_unmet", None)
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
    return loaded_with_weights(loaded, {a: c[a] for a in AXES})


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
