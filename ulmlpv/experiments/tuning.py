"""``ulmlpv tune-alpha``: the paper's Algorithm 1, a bounded scalar minimiser, and a sweep (Fig. 2).

Cost (paper eq. 16, docs/design.md §8), per run i and over its samples k::

    J_i = mean_k( gamma_w |v_ref - v| + |u| / 100 )       (pedal normalised to 1, as the paper)
    J   = mean_i J_i

Algorithm 1 with the descent sign (eq. 17 as printed climbs the gradient)::

    alpha_m = alpha_{m-1} - delta_alpha * dJ/dalpha,   central finite difference of relative step fd_step

stopping when J stops decreasing or after max_steps. Every evaluated alpha is a cached
synthesis (unless alpha is scheduled: then one synthesis serves the whole range) plus a
cached set of simulations. A diverged or failed evaluation has J = inf and is marked.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ulmlpv.errors import NumericalError
from ulmlpv.experiments.runs import Context


class _Evaluator:
    """J(alpha) with every alpha's synthesis and runs cached; :meth:`prefetch` synthesises the
    designs of several alphas in one parallel batch before they are evaluated."""

    def __init__(self, ctx: Context, loaded):
        self.ctx = ctx
        self.loaded = loaded
        self.sc = loaded.scenario
        self.cache: dict[float, dict] = {}
        self.failed: dict[float, str] = {}

    def clamp(self, alpha: float) -> float:
        t = self.sc.tune_alpha
        lo, hi = t.bounds
        if self.sc.ulm.schedule_alpha:
            lo, hi = max(lo, self.sc.ulm.alpha_range[0]), min(hi, self.sc.ulm.alpha_range[1])
        return min(max(float(round(alpha, 6)), lo), hi)

    def _loaded_at(self, alpha: float):
        import dataclasses

        sc = self.sc.model_copy(update={"ulm": self.sc.ulm.model_copy(update={"alpha": float(alpha)})})
        return dataclasses.replace(self.loaded, scenario=sc)  # keeps the input files' hashes

    def prefetch(self, alphas) -> None:
        """Synthesise every design the alphas need that is not cached, in parallel (``--jobs``)."""
        from ulmlpv.experiments.stages import synth_many

        todo = sorted({self.clamp(a) for a in alphas} - set(self.cache) - set(self.failed))
        if len(todo) < 2 or self.sc.ulm.schedule_alpha:  # scheduled: one design serves every alpha
            return
        for a, (_, syn) in zip(todo, synth_many(self.ctx, [self._loaded_at(a) for a in todo], ("lpv_ulm",))):
            if isinstance(syn, tuple):
                self.failed[a] = syn[2]

    @property
    def syntheses(self) -> int:
        """Distinct designs this tuning asked for (cached or computed): its cost in syntheses."""
        return 1 if self.sc.ulm.schedule_alpha else len(self.cache)

    def __call__(self, alpha: float) -> dict:
        alpha = self.clamp(alpha)
        if alpha in self.cache:
            return self.cache[alpha]
        from ulmlpv.experiments import build
        from ulmlpv.experiments.batch import run_simulations
        from ulmlpv.experiments.stages import synth_stage

        t = self.sc.tune_alpha
        loaded = self._loaded_at(alpha)
        sc = loaded.scenario
        try:
            if alpha in self.failed:
                raise NumericalError(self.failed[alpha])
            ident, syn = synth_stage(self.ctx, loaded, names=("lpv_ulm",))
        except NumericalError as exc:
            res = {"alpha": alpha, "J": math.inf, "mae": None, "diverged": True, "note": f"synthesis: {exc.message}",
                   "order": len(self.cache)}
            self.cache[alpha] = res
            self._report(res)
            return res
        cfg = {"alpha": alpha, "runs": t.runs, "gamma_w": t.gamma_w, "seed": sc.seed,
               "simulation": sc.simulation.model_dump(mode="json")}

        def write(folder: Path) -> dict:
            sim_sc = sc.model_copy(update={"simulation": sc.simulation.model_copy(update={
                "random": sc.simulation.random.model_copy(update={"count": t.runs}), "files": []})})
            specs = build.profile_specs(sim_sc)
            sc_json = sim_sc.model_dump(mode="json")
            tasks = [(sc_json, str(ident.path / "nominal.json"), syn.paths, "lpv_ulm", sp, build.noise_seed(sp), False)
                     for sp in specs]
            runs = run_simulations(tasks, backend=self.ctx.backend, jobs=self.ctx.jobs,
                                   scheduler=self.ctx.scheduler, label=f"alpha={alpha:g}", quiet=True)
            div = [r for r in runs if r["diverged"]]
            osc = [r for r in runs if r["oscillating"]]
            J = math.inf if div else float(np.mean([t.gamma_w * r["mae"] + r["mean_abs_u"] for r in runs]))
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

        out = self.ctx.run_stage("tune-eval", cfg, write, upstream={"identify": ident.key, **syn.keys})
        res = dict(out.summary)
        if res.get("J") is None:
            res["J"] = math.inf
        res["order"] = len(self.cache)
        self.cache[alpha] = res
        self._report(res)
        return res

    def _report(self, r: dict) -> None:
        """The per-alpha progress line."""
        J = "inf" if not math.isfinite(r["J"]) else f"{r['J']:.5g}"
        mae = "-" if r.get("mae") is None else f"{r['mae']:.4f} m/s"
        self.ctx.log(f"tune-alpha: alpha {r['alpha']:.4g}: J {J}, MAE {mae} {r.get('note', '')}".rstrip())


#: Largest change of log(alpha) in one step of Algorithm 1 (a factor of 3).
MAX_LOG_STEP = math.log(3.0)
#: Step of log(alpha) where the central difference shows no positive curvature.
DOWNHILL_LOG_STEP = math.log(1.5)


def algorithm1_step(alpha: float, h: float, J: float, Jp: float, Jm: float, delta_alpha: float | None) -> float:
    """One step of paper Algorithm 1 with descent, ``alpha - delta * dJ/dalpha``.

    ``Jp, Jm`` are J at ``alpha + h`` and ``alpha - h``. With ``delta_alpha`` given it is the
    paper's fixed step (eq. 17). With ``None`` ("auto") the step is sized to the problem: the
    same three points give the curvature too, and the step is the Newton step on log(alpha)
    (J is far flatter in alpha than in log alpha), at most a factor of 3, and a factor of 1.5
    downhill where the curvature is not positive.
    """
    grad = (Jp - Jm) / (2.0 * h)
    if delta_alpha is not None:
        return alpha - delta_alpha * grad
    x, dx = math.log(alpha), math.log((alpha + h) / alpha)
    dxm = math.log(alpha / (alpha - h))
    # first and second derivative at x = log(alpha) of the parabola through the three points
    # (unequal spacing in log alpha)
    g = (dxm * dxm * (Jp - J) + dx * dx * (J - Jm)) / (dx * dxm * (dx + dxm))
    c = 2.0 * ((Jp - J) / dx - (J - Jm) / dxm) / (dx + dxm)
    step = -g / c if c > 0 else -math.copysign(DOWNHILL_LOG_STEP, g)
    step = max(-MAX_LOG_STEP, min(MAX_LOG_STEP, step))
    return math.exp(x + step)


def algorithm1(ev: _Evaluator, alpha0: float, delta_alpha: float | None, fd_step: float, max_steps: int,
               log) -> float:
    """Paper Algorithm 1 with descent. Returns the best alpha evaluated.

    Each step evaluates alpha and alpha +- fd_step * alpha (their three syntheses in parallel,
    each cached) and stops when J stops decreasing, when the step falls below half the
    finite-difference step (converged to the resolution of the difference; "auto" step only),
    or after max_steps.
    """
    alpha = ev.clamp(alpha0)
    J_prev = math.inf
    best = alpha
    for m in range(1, max_steps + 1):
        h = fd_step * alpha
        ev.prefetch([alpha, alpha - h, alpha + h])
        J = ev(alpha)["J"]
        if J < ev(best)["J"]:
            best = alpha
        if J >= J_prev:
            log(f"tune-alpha: step {m}: J({alpha:.4g}) = {J:.5g} did not decrease; stop")
            break
        J_prev = J
        Jp, Jm = ev(alpha + h)["J"], ev(alpha - h)["J"]
        for a in (alpha + h, alpha - h):
            if ev(a)["J"] < ev(best)["J"]:
                best = ev(a)["alpha"]
        if not (math.isfinite(Jp) and math.isfinite(Jm)):
            log(f"tune-alpha: step {m}: the finite difference at alpha = {alpha:.4g} met a diverged run; stop")
            break
        new = ev.clamp(algorithm1_step(alpha, h, J, Jp, Jm, delta_alpha))
        log(f"tune-alpha: step {m}: alpha {alpha:.4g}, J {J:.5g}, dJ/dalpha {(Jp - Jm) / (2 * h):.4g} -> {new:.4g}")
        if delta_alpha is None and abs(math.log(new / alpha)) < 0.5 * fd_step:
            log(f"tune-alpha: step {m}: the step is below half the finite-difference step; converged")
            break
        alpha = new
    return best


#: Tolerance of the bounded minimiser on log(alpha): 5 % in alpha, where J is flat to well
#: under 1 % (measured: J(5) = 0.519, J(8) = 0.529 on scenarios/paper.yaml).
BOUNDED_XATOL = 0.05


def bounded(ev: _Evaluator, lo: float, hi: float, max_steps: int) -> float:
    from scipy.optimize import minimize_scalar

    def f(la):
        J = ev(math.exp(la))["J"]
        return J if math.isfinite(J) else 1e6

    r = minimize_scalar(f, bounds=(math.log(lo), math.log(hi)), method="bounded",
                        options={"maxiter": max_steps, "xatol": BOUNDED_XATOL})
    cands = [a for a, v in ev.cache.items() if math.isfinite(v["J"])]
    return min(cands, key=lambda a: ev.cache[a]["J"]) if cands else math.exp(r.x)


def tune_alpha(ctx: Context, loaded) -> dict:
    from ulmlpv.experiments.stages import stage_config
    from ulmlpv.io import write_json

    sc = loaded.scenario
    t = sc.tune_alpha
    ev = _Evaluator(ctx, loaded)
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
    ref_alpha = 5.0
    reference = ev.cache.get(ref_alpha)
    evals = sorted(ev.cache.values(), key=lambda r: r["alpha"])

    def write(folder: Path) -> dict:
        from ulmlpv.experiments.figures import alpha_curve

        finite = [r for r in evals if r["mae"] is not None]
        if finite:
            alpha_curve(folder / "alpha_curve.png", [r["alpha"] for r in evals],
                        [r["mae"] if r["mae"] is not None else np.nan for r in evals],
                        [r["J"] if math.isfinite(r["J"]) else np.nan for r in evals],
                        chosen, [bool(r["diverged"] or r.get("oscillating")) for r in evals])
        summary = {"method": t.method, "chosen_alpha": chosen, "J_chosen": ev(chosen)["J"],
                   "syntheses": ev.syntheses,
                   "evaluations": [{**r, "J": r["J"] if math.isfinite(r["J"]) else None} for r in evals],
                   "alpha_5": ({"J": reference["J"] if math.isfinite(reference["J"]) else None}
                               if reference else None),
                   "next": f"ulmlpv compare SCENARIO --set ulm.alpha={chosen:.4g}"}
        write_json(folder / "tune.json", summary)
        return summary

    keys = {f"eval_{i}": o.key for i, o in enumerate(ctx.outcomes) if o.stage == "tune-eval"}
    out = ctx.run_stage("tune-alpha", stage_config(loaded, "tune-alpha"), write, upstream=keys)
    s = dict(out.summary)
    rows = [f"{'alpha':>8} {'J':>10} {'MAE m/s':>9}  note"]
    for r in s["evaluations"]:
        J = "inf" if r["J"] is None else f"{r['J']:.5g}"
        mae = "-" if r["mae"] is None else f"{r['mae']:.4f}"
        rows.append(f"{r['alpha']:>8.4g} {J:>10} {mae:>9}  {r.get('note', '')}")
    rows.append(f"chosen alpha: {s['chosen_alpha']:.4g} (J = {s['J_chosen']:.5g}); next: {s['next']}")
    s["text"] = "\n".join(rows)
    md = ["| alpha | J | MAE (m/s) | note |", "|---|---|---|---|"]
    md += [f"| {r['alpha']:.4g} | {'inf' if r['J'] is None else format(r['J'], '.5g')} | "
           f"{'-' if r['mae'] is None else format(r['mae'], '.4f')} | {r.get('note', '')} |" for r in s["evaluations"]]
    s["markdown"] = "\n".join(md) + f"\n\nchosen alpha: **{s['chosen_alpha']:.4g}**"
    s["artefacts"] = str(out.path)
    return s
