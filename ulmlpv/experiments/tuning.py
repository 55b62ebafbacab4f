"""``ulmlpv tune-alpha``: the paper's Algorithm 1, a bounded scalar minimiser, and a sweep (Fig. 2).

Cost (paper eq. 16, docs/method.md §8), per run i and over its samples k::

    J_i = mean_k( gamma_w |v_ref - v| + |u| / 100 )       (pedal normalised to 1, as the paper)
    J   = mean_i J_i

Algorithm 1 with the descent sign (eq. 17 as printed climbs the gradient)::

    alpha_m = alpha_{m-1} - delta_alpha * dJ/dalpha,   central finite difference of relative step fd_step

stopping when J stops decreasing or after max_steps. Every evaluated alpha is a cached
synthesis (unless alpha is scheduled: then one synthesis serves the whole range) plus a
cached set of simulations. A diverged or failed evaluation has J = inf and is marked.

alpha with the filter's T_i (``tune_alpha.filter_grid``, method grid): J on every (alpha, T_i)
of ``grid`` x ``filter_grid``, T_i being the time constant of the ULM filter G (``ulm.filter.tau``
of the lag 1/(T_i s + 1), or ``ulm.filter.T`` of the paper's eq. 18 family). Every point is its
own synthesis (T_i is in the extended plant); all of them are solved in one parallel batch.
The result is the paper's Fig. 2 as a family of curves J(alpha), one per T_i, and the (alpha,
T_i) of least J.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np

from ulmlpv.config.loader import LoadedScenario
from ulmlpv.errors import ConfigError, NumericalError
from ulmlpv.experiments.batch import run_simulations
from ulmlpv.experiments.profiles import profile_specs, with_random_count
from ulmlpv.experiments.runs import Context, StageResult
from ulmlpv.experiments.stages import DesignFailure, stage_config, synth_many, synth_stage
from ulmlpv.experiments.tasks import tasks_for
from ulmlpv.io import write_json
from ulmlpv.report.figures import alpha_curve, alpha_filter_curves

#: The paper's alpha, reported beside the chosen one when it was evaluated.
PAPER_ALPHA = 5.0
#: Decimal places alpha is rounded to (so that nearby evaluations share a cache entry).
ALPHA_DECIMALS = 6
#: The ULM filter's T_i field for each filter kind (the delay filter has none).
FILTER_T_FIELD = {"lag": "tau", "paper": "T"}
#: J of a diverged evaluation as the bounded minimiser sees it (a finite "very bad").
DIVERGED_J = 1e6


class Evaluator:
    """J(alpha) with every alpha's synthesis and runs cached; :meth:`prefetch` synthesises the
    designs of several alphas in one parallel batch before they are evaluated.

    Parameters
    ----------
    ctx : Context
        Where to write and how.
    loaded : LoadedScenario
        The scenario (its ``tune_alpha`` section).
    filter_T : float or None
        T_i of the ULM filter for every evaluation (s; :func:`filter_t_field`); None keeps the scenario's.
    """

    def __init__(self, ctx: Context, loaded: LoadedScenario, filter_T: float | None = None):
        self.ctx = ctx
        self.loaded = loaded
        self.sc = loaded.scenario
        self.filter_T = filter_T
        self.cache: dict[float, dict] = {}
        self.failed: dict[float, str] = {}

    def clamp(self, alpha: float) -> float:
        """alpha rounded and clamped to ``tune_alpha.bounds`` (and to ``ulm.alpha_range`` when scheduled).

        Parameters
        ----------
        alpha : float
            A candidate alpha (m/s^2 per full pedal).
        """
        t = self.sc.tune_alpha
        lo, hi = t.bounds
        if self.sc.ulm.schedule_alpha:
            lo, hi = max(lo, self.sc.ulm.alpha_range[0]), min(hi, self.sc.ulm.alpha_range[1])
        return min(max(float(round(alpha, ALPHA_DECIMALS)), lo), hi)

    def _loaded_at(self, alpha: float) -> LoadedScenario:
        upd: dict = {"alpha": float(alpha)}
        if self.filter_T is not None:
            upd["filter"] = self.sc.ulm.filter.model_copy(update={filter_t_field(self.sc): float(self.filter_T)})
        sc = self.sc.model_copy(update={"ulm": self.sc.ulm.model_copy(update=upd)})
        return replace(self.loaded, scenario=sc)  # keeps the input files' hashes

    def prefetch(self, alphas) -> None:
        """Synthesise every design the alphas need that is not cached, in parallel (``--jobs``).

        Parameters
        ----------
        alphas : iterable of float
            The alphas about to be evaluated.
        """
        todo = sorted({self.clamp(a) for a in alphas} - set(self.cache) - set(self.failed))
        if len(todo) < 2 or self.sc.ulm.schedule_alpha:  # scheduled: one design serves every alpha
            return
        for a, syn in zip(todo, synth_many(self.ctx, [self._loaded_at(a) for a in todo], ("lpv_ulm",))):
            if isinstance(syn, DesignFailure):
                self.failed[a] = syn.message

    @property
    def syntheses(self) -> int:
        """Distinct designs this tuning asked for (cached or computed): its cost in syntheses."""
        return 1 if self.sc.ulm.schedule_alpha else len(self.cache)

    def __call__(self, alpha: float) -> dict:
        """The evaluation at alpha: ``{alpha, J, mae, pedal_activity, diverged, oscillating, note, order}``.

        Parameters
        ----------
        alpha : float
            The alpha (clamped first).
        """
        alpha = self.clamp(alpha)
        if alpha in self.cache:
            return self.cache[alpha]
        t = self.sc.tune_alpha
        loaded = self._loaded_at(alpha)
        sc = loaded.scenario
        try:
            if alpha in self.failed:
                raise NumericalError(self.failed[alpha])
            syn = synth_stage(self.ctx, loaded, names=("lpv_ulm",))
        except NumericalError as exc:
            res = {"alpha": alpha, "J": math.inf, "mae": None, "diverged": True, "note": f"synthesis: {exc.message}",
                   "order": len(self.cache)}
            if self.filter_T is not None:
                res["T_i"] = float(self.filter_T)
            self.cache[alpha] = res
            self._report(res)
            return res
        cfg = {"alpha": alpha, "runs": t.runs, "gamma_w": t.gamma_w, "seed": sc.seed,
               "simulation": sc.simulation.model_dump(mode="json")}

        def write(folder: Path) -> dict:
            sim_sc = with_random_count(sc, t.runs, [])
            tasks = tasks_for(sim_sc, syn.nominal_file, syn.paths, ["lpv_ulm"], profile_specs(sim_sc))
            runs = run_simulations(tasks, backend=self.ctx.backend, jobs=self.ctx.jobs,
                                   scheduler=self.ctx.scheduler, label=f"alpha={alpha:g}", quiet=True)
            return evaluation(alpha, runs, t.gamma_w)

        out = self.ctx.run_stage("tune-eval", cfg, write, upstream=syn.keys)
        res = dict(out.summary)
        if res.get("J") is None:
            res["J"] = math.inf
        res["order"] = len(self.cache)
        if self.filter_T is not None:
            res["T_i"] = float(self.filter_T)
        self.cache[alpha] = res
        self._report(res)
        return res

    def _report(self, r: dict) -> None:
        """The per-alpha progress line."""
        J = "inf" if not math.isfinite(r["J"]) else f"{r['J']:.5g}"
        mae = "-" if r.get("mae") is None else f"{r['mae']:.4f} m/s"
        at = f"alpha {r['alpha']:.4g}" + (f", T_i {r['T_i']:.4g} s" if "T_i" in r else "")
        self.ctx.log(f"tune-alpha: {at}: J {J}, MAE {mae} {r.get('note', '')}".rstrip())


def evaluation(alpha: float, runs: list[dict], gamma_w: float) -> dict:
    """The cost of one alpha over its runs (eq. 16; J None when a run diverged) with MAE, effort and a note.

    Parameters
    ----------
    alpha : float
        The evaluated alpha.
    runs : list of dict
        LPV+ULM's run summaries at alpha.
    gamma_w : float
        The weight of the tracking error in J (``tune_alpha.gamma_w``).
    """
    div = [r for r in runs if r["diverged"]]
    osc = [r for r in runs if r["oscillating"]]
    J = math.inf if div else float(np.mean([gamma_w * r["mae"] + r["mean_abs_u"] for r in runs]))
    return {
        "alpha": alpha,
        "J": J if math.isfinite(J) else None,
        "mae": None if div else float(np.mean([r["mae"] for r in runs])),
        "pedal_activity": None if div else float(np.mean([r["pedal_activity"] for r in runs])),
        "diverged": bool(div),
        "oscillating": bool(osc),
        "note": (f"{len(div)} of {len(runs)} runs diverged (first at t = {div[0]['diverged_at']:.2f} s)"
                 if div else (f"{len(osc)} of {len(runs)} runs oscillate" if osc else "")),
    }


#: Largest change of log(alpha) in one step of Algorithm 1 (a factor of 3).
MAX_LOG_STEP = math.log(3.0)
#: Step of log(alpha) where the central difference shows no positive curvature.
DOWNHILL_LOG_STEP = math.log(1.5)


#: A point already evaluated stands in for a finite-difference neighbour when it lies on that
#: side within this many finite-difference steps (in log alpha): the parabola through unequally
#: spaced points is still a difference quotient, and it costs no synthesis.
REUSE_STEPS = 2.5


def algorithm1_step(alpha: float, J: float, a_plus: float, Jp: float, a_minus: float, Jm: float,
                    delta_alpha: float | None) -> float:
    """One step of paper Algorithm 1 with descent, ``alpha - delta * dJ/dalpha``.

    ``dJ/dalpha`` is the difference quotient over the neighbours ``a_minus < alpha < a_plus``
    (eq. 17's central difference when they are ``alpha -+ h``). With ``delta_alpha`` given it
    is the paper's fixed step. With ``None`` ("auto") the step is sized to the problem: the same
    three points give the curvature too, and the step is the Newton step on log(alpha) of the
    parabola through them (J is far flatter in alpha than in log alpha), at most a factor of 3,
    and a factor of 1.5 downhill where the curvature is not positive.

    Parameters
    ----------
    alpha : float
        The current alpha.
    J : float
        J at alpha.
    a_plus, Jp : float
        The neighbour above alpha and J there.
    a_minus, Jm : float
        The neighbour below alpha and J there.
    delta_alpha : float or None
        The paper's fixed step size, or None for the Newton step on log(alpha).
    """
    if delta_alpha is not None:
        return alpha - delta_alpha * (Jp - Jm) / (a_plus - a_minus)
    x, dx = math.log(alpha), math.log(a_plus / alpha)
    dxm = math.log(alpha / a_minus)
    # first and second derivative at x = log(alpha) of the parabola through the three points
    # (unequal spacing in log alpha)
    g = (dxm * dxm * (Jp - J) + dx * dx * (J - Jm)) / (dx * dxm * (dx + dxm))
    c = 2.0 * ((Jp - J) / dx - (J - Jm) / dxm) / (dx + dxm)
    step = -g / c if c > 0 else -math.copysign(DOWNHILL_LOG_STEP, g)
    step = max(-MAX_LOG_STEP, min(MAX_LOG_STEP, step))
    return math.exp(x + step)


def neighbours(evaluated, alpha: float, h: float) -> tuple[float, float]:
    """The finite-difference neighbours of alpha: ``alpha -+ h``, or the nearest point already
    evaluated on that side within :data:`REUSE_STEPS` steps of log(1 -+ h / alpha).

    Parameters
    ----------
    evaluated : iterable of float
        The alphas evaluated so far (with a finite J).
    alpha : float
        The current alpha.
    h : float
        The finite-difference step (alpha units).
    """
    up, down = math.log1p(h / alpha), -math.log1p(-h / alpha)
    above = [a for a in evaluated if 0.0 < math.log(a / alpha) <= REUSE_STEPS * up]
    below = [a for a in evaluated if 0.0 < math.log(alpha / a) <= REUSE_STEPS * down]
    return (min(below, key=lambda a: alpha / a) if below else alpha - h,
            min(above, key=lambda a: a / alpha) if above else alpha + h)


def model_minimum(points: dict[float, float], alpha: float) -> float | None:
    """The minimiser of the least-squares parabola ``J ~ c2 x^2 + c1 x + c0``, x = log(alpha),
    through every evaluation, ``exp(-c1 / (2 c2))``, at most a factor of 3 from alpha.

    Parameters
    ----------
    points : dict
        alpha -> J of the evaluations with a finite J.
    alpha : float
        The current alpha (the step is capped around it).

    Returns
    -------
    float or None
        None with fewer than 4 points or without positive curvature (c2 <= 0).
    """
    if len(points) < 4:
        return None
    x = np.log(np.array(list(points)))
    y = np.array(list(points.values()))
    c2, c1, _ = np.polyfit(x, y, 2)
    if not c2 > 0:
        return None
    step = -c1 / (2 * c2) - math.log(alpha)
    return math.exp(math.log(alpha) + max(-MAX_LOG_STEP, min(MAX_LOG_STEP, step)))


def algorithm1(ev: Evaluator, alpha0: float, delta_alpha: float | None, fd_step: float, max_steps: int,
               log) -> float:
    """Paper Algorithm 1 with descent. Returns the best alpha evaluated.

    Each step evaluates alpha first and stops when J did not decrease; then its
    finite-difference neighbours (:func:`neighbours`: ``alpha -+ fd_step * alpha``, or points
    already evaluated nearby; the missing ones synthesised in parallel, each cached) and
    takes the step of :func:`algorithm1_step`; with the "auto" step and four or more
    evaluations, the step to the minimum of the parabola fitted to all of them instead
    (:func:`model_minimum`: J is smooth in log alpha over the whole range, and the fit averages
    the run-to-run scatter that a three-point curvature amplifies). It also stops when the step
    falls below half the finite-difference step (converged to the resolution of the difference;
    "auto" step only), at a diverged neighbour, or after max_steps.

    Parameters
    ----------
    ev : Evaluator
        J(alpha), cached.
    alpha0 : float
        The start.
    delta_alpha : float or None
        The step size (:func:`algorithm1_step`).
    fd_step : float
        The relative finite-difference step.
    max_steps : int
        At most this many steps.
    log : callable
        ``log(message)`` for the per-step progress.
    """
    alpha = ev.clamp(alpha0)
    J_prev = math.inf
    best = alpha
    for m in range(1, max_steps + 1):
        J = ev(alpha)["J"]
        if J < ev(best)["J"]:
            best = alpha
        if J >= J_prev:
            log(f"tune-alpha: step {m}: J({alpha:.4g}) = {J:.5g} did not decrease; stop")
            break
        J_prev = J
        done = [a for a, r in ev.cache.items() if math.isfinite(r["J"])]
        am, ap = (ev.clamp(a) for a in neighbours(done, alpha, fd_step * alpha))
        if not am < alpha < ap:
            log(f"tune-alpha: step {m}: alpha = {alpha:.4g} is at a bound of tune_alpha.bounds; stop")
            break
        ev.prefetch([am, ap])
        Jp, Jm = ev(ap)["J"], ev(am)["J"]
        for a in (ap, am):
            if ev(a)["J"] < ev(best)["J"]:
                best = ev(a)["alpha"]
        if not (math.isfinite(Jp) and math.isfinite(Jm)):
            log(f"tune-alpha: step {m}: the finite difference at alpha = {alpha:.4g} met a diverged run; stop")
            break
        fit = None if delta_alpha is not None else model_minimum(
            {a: r["J"] for a, r in ev.cache.items() if math.isfinite(r["J"])}, alpha)
        new = ev.clamp(fit if fit is not None else algorithm1_step(alpha, J, ap, Jp, am, Jm, delta_alpha))
        log(f"tune-alpha: step {m}: alpha {alpha:.4g}, J {J:.5g}, dJ/dalpha {(Jp - Jm) / (ap - am):.4g} "
            f"(neighbours {am:.4g}, {ap:.4g}) -> {new:.4g}")
        if delta_alpha is None and abs(math.log(new / alpha)) < 0.5 * fd_step:
            log(f"tune-alpha: step {m}: the step is below half the finite-difference step; converged")
            break
        alpha = new
    return best


#: Tolerance of the bounded minimiser on log(alpha): 5 % in alpha, where J is flat to well
#: under 1 % (measured: J(5) = 0.519, J(8) = 0.529 on scenarios/paper.yaml).
BOUNDED_XATOL = 0.05


def bounded(ev: Evaluator, lo: float, hi: float, max_steps: int) -> float:
    """The bounded scalar minimiser of J over log(alpha); returns the best alpha evaluated.

    Parameters
    ----------
    ev : Evaluator
        J(alpha), cached.
    lo, hi : float
        The alpha bounds.
    max_steps : int
        At most this many minimiser iterations.
    """

    def f(la):
        J = ev(math.exp(la))["J"]
        return J if math.isfinite(J) else DIVERGED_J

    from scipy.optimize import minimize_scalar  # lazy: see tests/architecture/import_graph.py
    r = minimize_scalar(f, bounds=(math.log(lo), math.log(hi)), method="bounded",
                        options={"maxiter": max_steps, "xatol": BOUNDED_XATOL})
    cands = [a for a, v in ev.cache.items() if math.isfinite(v["J"])]
    return min(cands, key=lambda a: ev.cache[a]["J"]) if cands else math.exp(r.x)


def _jsonable_evaluation(r: dict) -> dict:
    """An evaluation for tune.json: an infinite J (failed or diverged) as null."""
    return {**r, "J": r["J"] if math.isfinite(r["J"]) else None}


def _publish(ctx: Context, loaded: LoadedScenario, write) -> StageResult:
    """The tune-alpha stage entry, built on every evaluation this command ran."""
    keys = {f"eval_{i}": o.key for i, o in enumerate(ctx.outcomes) if o.stage == "tune-eval"}
    return StageResult.of(ctx.run_stage("tune-alpha", stage_config(loaded, "tune-alpha"), write, upstream=keys))


def filter_t_field(sc) -> str:
    """The ``ulm.filter`` field that holds T_i for the scenario's filter kind ("tau" or "T").

    Parameters
    ----------
    sc : Scenario
        The validated scenario.

    Raises
    ------
    ConfigError
        The filter is the one-sample delay, which has no T_i.
    """
    kind = sc.ulm.filter.kind
    if kind not in FILTER_T_FIELD:
        raise ConfigError(f"tune_alpha.filter_grid tunes the ULM filter's T_i, but ulm.filter.kind = {kind!r} has none",
                          hint="use ulm.filter.kind: lag (T_i = tau) or paper (T_i = T)")
    return FILTER_T_FIELD[kind]


def alpha_filter_grid(ctx: Context, loaded: LoadedScenario) -> dict[float, Evaluator]:
    """J on every (alpha, T_i) of ``tune_alpha.grid`` x ``tune_alpha.filter_grid``: one evaluator per T_i.

    Every missing design of the grid is synthesised in one parallel batch (:func:`synth_many`,
    ``--jobs``) before the evaluations; a point whose synthesis fails has J = inf.

    Parameters
    ----------
    ctx : Context
        Where to write and how.
    loaded : LoadedScenario
        The scenario.

    Raises
    ------
    ConfigError
        The filter has no T_i (:func:`filter_t_field`), or a T_i is below the controller sample time.
    """
    sc = loaded.scenario
    t = sc.tune_alpha
    field = filter_t_field(sc)
    h = sc.simulation.controller_dt
    low = [T for T in t.filter_grid if T < h]
    if low:
        raise ConfigError(f"tune_alpha.filter_grid: T_i = {low[0]:g} s is below the controller sample time {h:g} s",
                          hint=f"every ulm.filter.{field} of the grid must be >= simulation.controller_dt")
    evs = {float(T): Evaluator(ctx, loaded, filter_T=float(T)) for T in t.filter_grid}
    alphas = sorted({evs[next(iter(evs))].clamp(a) for a in t.grid})
    # scheduled alpha: one design per T_i serves every alpha
    points = [(T, a) for T in evs for a in (alphas[:1] if sc.ulm.schedule_alpha else alphas)]
    todo = [(T, a) for T, a in points if a not in evs[T].cache]
    for (T, a), syn in zip(todo, synth_many(ctx, [evs[T]._loaded_at(a) for T, a in todo], ("lpv_ulm",))):
        if isinstance(syn, DesignFailure):
            for b in (alphas if sc.ulm.schedule_alpha else [a]):
                evs[T].failed[b] = syn.message
    for ev in evs.values():
        for a in alphas:
            ev(a)
    return evs


def tune_alpha(ctx: Context, loaded: LoadedScenario) -> StageResult:
    """``ulmlpv tune-alpha``: the method of ``tune_alpha.method`` (module docstring), the cost curve, the choice.

    Parameters
    ----------
    ctx : Context
        Where to write and how.
    loaded : LoadedScenario
        The scenario.

    Raises
    ------
    NumericalError
        Every evaluated alpha diverged or failed.
    """
    sc = loaded.scenario
    t = sc.tune_alpha
    if t.filter_grid:
        return _tune_alpha_and_filter(ctx, loaded)
    ev = Evaluator(ctx, loaded)
    if t.method == "grid":
        ev.prefetch(t.grid)
        for a in t.grid:
            ev(a)
        finite = [a for a, v in ev.cache.items() if math.isfinite(v["J"])]
        chosen = min(finite, key=lambda a: ev.cache[a]["J"]) if finite else None
    elif t.method == "bounded":
        chosen = bounded(ev, *t.bounds, t.max_steps)
    else:
        delta = None if t.delta_alpha == "auto" else float(t.delta_alpha)
        chosen = algorithm1(ev, t.alpha0, delta, t.fd_step, t.max_steps, ctx.log)
    if chosen is None or not math.isfinite(ev(chosen)["J"]):
        raise NumericalError("tune-alpha: every evaluated alpha diverged or failed",
                             hint="widen tune_alpha.bounds or check the weights")
    reference = ev.cache.get(PAPER_ALPHA)
    evals = sorted(ev.cache.values(), key=lambda r: r["alpha"])

    def write(folder: Path) -> dict:
        finite = [r for r in evals if r["mae"] is not None]
        if finite:
            alpha_curve(folder / "alpha_curve.png", [r["alpha"] for r in evals],
                        [r["mae"] if r["mae"] is not None else np.nan for r in evals],
                        [r["J"] if math.isfinite(r["J"]) else np.nan for r in evals],
                        chosen, [bool(r["diverged"] or r.get("oscillating")) for r in evals])
        summary = {"method": t.method, "chosen_alpha": chosen, "J_chosen": ev(chosen)["J"],
                   "syntheses": ev.syntheses,
                   "evaluations": [_jsonable_evaluation(r) for r in evals],
                   "alpha_5": ({"J": reference["J"] if math.isfinite(reference["J"]) else None}
                               if reference else None),
                   "next": f"ulmlpv compare SCENARIO --set ulm.alpha={chosen:.4g}"}
        write_json(folder / "tune.json", summary)
        return summary

    return _publish(ctx, loaded, write)


def _tune_alpha_and_filter(ctx: Context, loaded: LoadedScenario) -> StageResult:
    """``tune-alpha`` with ``tune_alpha.filter_grid``: the (alpha, T_i) grid, its curves J(alpha) per T_i, the choice.

    Parameters
    ----------
    ctx : Context
        Where to write and how.
    loaded : LoadedScenario
        The scenario.

    Raises
    ------
    NumericalError
        Every point of the grid diverged or failed.
    """
    sc = loaded.scenario
    evs = alpha_filter_grid(ctx, loaded)
    evals = sorted((r for ev in evs.values() for r in ev.cache.values()), key=lambda r: (r["T_i"], r["alpha"]))
    finite = [r for r in evals if math.isfinite(r["J"])]
    if not finite:
        raise NumericalError("tune-alpha: every evaluated (alpha, T_i) diverged or failed",
                             hint="widen tune_alpha.grid / filter_grid or check the weights")
    best = min(finite, key=lambda r: r["J"])
    field = filter_t_field(sc)

    def write(folder: Path) -> dict:
        curves = {T: ([r["alpha"] for r in evals if r["T_i"] == T],
                      [r["J"] if math.isfinite(r["J"]) else np.nan for r in evals if r["T_i"] == T],
                      [r["mae"] if r["mae"] is not None else np.nan for r in evals if r["T_i"] == T])
                  for T in evs}
        alpha_filter_curves(folder / "alpha_filter_curves.png", curves, (best["alpha"], best["T_i"]),
                            f"ulm.filter.{field}")
        summary = {"method": "grid", "chosen_alpha": best["alpha"], "chosen_filter_T": best["T_i"],
                   "filter_parameter": f"ulm.filter.{field}", "filter_kind": sc.ulm.filter.kind,
                   "J_chosen": best["J"], "syntheses": sum(ev.syntheses for ev in evs.values()),
                   "evaluations": [_jsonable_evaluation(r) for r in evals],
                   "next": f"ulmlpv compare SCENARIO --set ulm.alpha={best['alpha']:.4g} "
                           f"--set ulm.filter.{field}={best['T_i']:.4g}"}
        write_json(folder / "tune.json", summary)
        return summary

    return _publish(ctx, loaded, write)
