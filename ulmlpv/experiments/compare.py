"""``ulmlpv compare``: LPV+ULM against its baselines on the same profiles and noise (docs/design.md §7).

Baselines: LPV-only (the paper's 38 % is measured against it), LPV + nominal feedforward
(the honest measure of what the ULM itself adds), the 2-DOF LPV design that measures the
acceleration error as the ULM does, the Fliess-Join iPI, and LPV-only with LPV+ULM's own
weights (``lpv_only_untuned``, the earlier baseline). With ``compare.tuned_baselines`` each
LPV baseline runs with the weights :mod:`.baselines` chose for it on its tuning runs.
Every controller runs on the same seeded random profiles and drive cycles with the same noise
realisation per run; each drive cycle is repeated ``compare.runs`` times over noise seeds.
Reductions are ``1 - mean(metric_ULM)/mean(metric_base)`` in percent with a paired bootstrap
CI over the runs (:mod:`.statistics`), reported for the random profiles (the headline) and
per drive cycle, each beside its run count and the effort ratio (pedal activity and
throttle/brake switches of LPV+ULM over the baseline's).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ulmlpv.errors import EXIT_GATE, EXIT_OK
from ulmlpv.experiments.runs import Context
from ulmlpv.io import to_jsonable, write_json

METRICS = ("mae", "rms", "max", "outside_band", "pedal_activity", "switches")
#: Earlier names of three reduction blocks, kept beside ``reduction_vs_<name>``.
LEGACY_KEYS = {"lpv_only": "reduction", "lpv_ff": "reduction_vs_feedforward", "ip": "reduction_vs_ip"}
LABELS = {"mae": "MAE (m/s)", "rms": "RMS (m/s)", "max": "max |e| (m/s)", "outside_band": "outside band (%)",
          "pedal_activity": "pedal activity (%/s)", "switches": "throttle/brake switches"}
TUNED = ("lpv_only", "lpv_ff", "lpv_2dof")


def reduction_key(base: str) -> str:
    return f"reduction_vs_{base}"


def _scenario_for_compare(sc):
    """The compare runs use compare.runs random profiles plus simulation.files."""
    return sc.model_copy(update={"simulation": sc.simulation.model_copy(
        update={"random": sc.simulation.random.model_copy(update={"count": sc.compare.runs})})})


def compare_designs(ctx: Context, loaded, names: list[str]):
    """Synthesise (or reuse) every design the compared controllers run on.

    Returns (identify outcome, {controller: synth folder}, upstream keys, tune summary or None).
    LPV+ULM and ``lpv_only_untuned`` use the scenario's weights; with ``compare.tuned_baselines``
    the LPV baselines use the weights tune-baseline chose for each.
    """
    from ulmlpv.experiments.build import DESIGN_OF
    from ulmlpv.experiments.stages import synth_stage

    sc = loaded.scenario
    tuned = None
    upstream = {}
    lpv = [n for n in names if n in DESIGN_OF]
    plain = [n for n in lpv if not (sc.compare.tuned_baselines and n in TUNED)]
    ident, syn = synth_stage(ctx, loaded, names=tuple(dict.fromkeys(DESIGN_OF[n] for n in plain)))
    upstream.update({"identify": ident.key, **syn.keys})
    paths = {n: syn.paths[DESIGN_OF[n]] for n in plain}
    wanted = [n for n in lpv if n not in plain]
    if wanted:
        from ulmlpv.experiments.baselines import tune_baseline_stage, tuned_loaded

        missing = [n for n in wanted if n not in sc.tune_baseline.controllers]
        if missing:
            from ulmlpv.errors import ConfigError

            raise ConfigError(f"compare.tuned_baselines: {', '.join(missing)} not in tune_baseline.controllers",
                              hint="add them to tune_baseline.controllers or set compare.tuned_baselines: false")
        _, tout = tune_baseline_stage(ctx, loaded)
        tuned = dict(tout.summary)
        upstream["tune-baseline"] = tout.key
        for n in wanted:
            _, s = synth_stage(ctx, tuned_loaded(loaded, tuned, n), names=(DESIGN_OF[n],))
            paths[n] = s.paths[DESIGN_OF[n]]
            upstream[f"synth_{n}"] = s.outcomes[DESIGN_OF[n]].key
    return ident, paths, upstream, tuned


def compare(ctx: Context, loaded, fail_below: float | None = None, robustness: bool = False) -> dict:
    from ulmlpv.experiments import build
    from ulmlpv.experiments.batch import run_simulations
    from ulmlpv.experiments.stages import _divergence, keep_failed_runs, stage_config

    sc = _scenario_for_compare(loaded.scenario)
    names = ["lpv_ulm", *[b for b in sc.compare.baselines if b != "lpv_ulm"]]
    ident, paths, upstream, tuned = compare_designs(ctx, loaded, names)
    syn_summary = {n: _synth_summary(p) for n, p in paths.items()}

    def write(folder: Path) -> dict:
        from ulmlpv.experiments.batch import Stopwatch
        from ulmlpv.experiments.stages import _timings

        clock = Stopwatch()
        specs = build.profile_specs(sc, cycle_repeats=max(sc.compare.runs, 1))
        sc_json = sc.model_dump(mode="json")
        tasks = [(sc_json, str(ident.path / "nominal.json"), paths, n, sp, build.noise_seed(sp), k == 0)
                 for k, sp in enumerate(specs) for n in names]
        ctx.log(f"compare: {len(specs)} profiles x {len(names)} controllers = {len(tasks)} runs")
        runs = run_simulations(tasks, backend=ctx.backend, jobs=ctx.jobs, scheduler=ctx.scheduler,
                               label="compare", quiet=ctx.quiet)
        clock.lap("runs")
        series = {r["controller"]: r.pop("series") for r in runs if "series" in r}
        err = _divergence(runs, ("lpv_ulm", "lpv_only"))
        if err is not None:
            keep_failed_runs(ctx, runs, tasks, err)
            raise err
        result = summarise(runs, names, sc.compare.bootstrap.resamples, sc.compare.bootstrap.confidence, sc.seed)
        if tuned is not None:
            result["tuning"] = tuning_digest(tuned)
        clock.lap("statistics")
        _write_runs_table(folder, runs)
        clock.lap("write")
        from ulmlpv.experiments.figures import paper_figures

        first = runs[0]["profile"]
        paper_figures(folder / f"figures_{first}.png", series, title=f"{sc.name}: {first} (representative run)")
        from ulmlpv.experiments.figures import event_figures

        event_figures(folder, series, f"{sc.name}: {first}")
        clock.lap("figures")
        result["timings"] = _timings(clock, runs)
        (folder / "report.md").write_text(report_markdown(sc, result, syn_summary, first))
        write_json(folder / "compare.json", result)
        return result

    out = ctx.run_stage("compare", stage_config(loaded, "compare"), write, upstream=upstream)
    result = dict(out.summary)
    if robustness:
        from ulmlpv.experiments.robustness import robustness_stage

        rob = robustness_stage(ctx, loaded, ident, paths, names, upstream)
        result["robustness"] = dict(rob.summary)
        result["robustness_artefacts"] = str(rob.path)
    code = EXIT_OK
    red = result.get("reduction", {}).get("mae")
    if fail_below is not None and (red is None or red < fail_below):
        ctx.warn(f"gate: MAE reduction vs LPV-only {red if red is not None else 'n/a'} % is below {fail_below} %")
        code = EXIT_GATE
    result["exit_code"] = code
    result["artefacts"] = str(out.path)
    result["text"] = table_text(result)
    result["table"] = rich_table(result)
    result["markdown"] = (out.path / "report.md").read_text()
    if robustness:
        from ulmlpv.experiments.robustness import robustness_markdown

        result["text"] += "\n\n" + robustness_markdown(result["robustness"])
        result["markdown"] += "\n\n" + robustness_markdown(result["robustness"])
    return result


def _synth_summary(path: str) -> dict:
    import json

    f = Path(path) / "summary.json"
    return json.loads(f.read_text()) if f.is_file() else {}


def tuning_digest(tuned: dict) -> dict:
    """What compare reports of the tuning: the choice per baseline and the effort-matched reductions
    (LPV+ULM at the scenario's alpha against each baseline's frontier, on the tuning runs)."""
    from ulmlpv.experiments.effort import matched_at_baseline, matched_reduction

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
            "pedal_cap_source": tuned["pedal_cap_source"], "chosen": tuned["chosen"],
            "lpv_ulm": {"mae": ref.get("mae"), "pedal_activity": ref.get("pedal_activity")},
            "effort_matched": matched, "effort_matched_at_baseline": at_base}


def summarise(runs: list[dict], names: list[str], resamples: int, confidence: float, seed: int) -> dict:
    """Per-controller metric means, per-run rows and the reductions against each baseline.

    The top-level figures are over the random profiles (over every run when there are none);
    ``cycles`` holds the same per drive cycle (its repeats over noise seeds).
    """
    random = [r for r in runs if str(r["profile"]).startswith("random-")]
    head = random or runs
    out = _group(head, names, resamples, confidence, seed)
    out.update({"profiles": [r["profile"] for r in head if r["controller"] == "lpv_ulm"], "controllers": names,
                "confidence": confidence, "resamples": resamples})
    cycles = {p: _group([r for r in runs if r["profile"] == p], names, resamples, confidence, seed)
              for p in dict.fromkeys(r["profile"] for r in runs if not str(r["profile"]).startswith("random-"))}
    if cycles and (random or len(cycles) > 1):
        out["cycles"] = cycles
    out["runs"] = [{k: r[k] for k in ("controller", "profile", "diverged", "oscillating", *METRICS)} for r in runs]
    return to_jsonable(out)


def _group(runs: list[dict], names: list[str], resamples: int, confidence: float, seed: int) -> dict:
    """Metrics and reductions over one group of runs (paired by position within each controller)."""
    from ulmlpv.experiments.statistics import reduction

    by = {n: [r for r in runs if r["controller"] == n] for n in names}
    per_controller = {}
    for n, rs in by.items():
        ok = [r for r in rs if not r["diverged"]]
        per_controller[n] = {m: (float(np.mean([r[m] for r in ok])) if ok else None) for m in METRICS}
        per_controller[n]["diverged_runs"] = len(rs) - len(ok)
        per_controller[n]["oscillating_runs"] = sum(r["oscillating"] for r in rs)
    out = {"metrics": per_controller, "n_runs": len(by["lpv_ulm"])}
    ours = by["lpv_ulm"]
    ours_bad = sum(r["diverged"] for r in ours)
    for base in names[1:]:
        theirs = by[base]
        if ours_bad:
            red = {"note": f"lpv_ulm diverged in {ours_bad} of {len(ours)} runs; no reduction computed"}
        elif any(r["diverged"] for r in theirs):
            red = {"note": f"{base} diverged in {sum(r['diverged'] for r in theirs)} of {len(theirs)} runs; "
                           "no reduction computed"}
        else:
            red = _reductions(ours, theirs, resamples, confidence, seed)
            n_osc = sum(r["oscillating"] for r in theirs)
            if n_osc:
                red["note"] = f"{base} oscillated in {n_osc} of {len(theirs)} runs"
        out[reduction_key(base)] = red
        if base in LEGACY_KEYS:
            out[LEGACY_KEYS[base]] = red
    return out


def _reductions(ours: list[dict], theirs: list[dict], resamples: int, confidence: float, seed: int) -> dict:
    from ulmlpv.experiments.statistics import reduction

    red = {"n_runs": len(ours)}
    for m in ("mae", "rms", "max", "outside_band"):
        a = np.array([r[m] for r in ours], float)
        b = np.array([r[m] for r in theirs], float)
        if not np.all(np.isfinite(a)) or not np.all(np.isfinite(b)) or b.mean() <= 0:
            red[m] = None
            continue
        red.update(reduction(a, b, resamples=resamples, confidence=confidence, seed=seed).as_json(m))
    for m in ("pedal_activity", "switches"):  # effort of LPV+ULM relative to the baseline's
        a = float(np.mean([r[m] for r in ours]))
        b = float(np.mean([r[m] for r in theirs]))
        red[f"{m}_ratio"] = a / b if b > 0 else None
    return red


def _write_runs_table(folder: Path, runs: list[dict]) -> None:
    import pandas as pd

    df = pd.DataFrame([{k: r[k] for k in ("controller", "profile", "diverged", "diverged_at", "oscillating",
                                          "switch_rate", "saturated_fraction", *METRICS)}
                       for r in runs])
    df.to_csv(folder / "runs.csv", index=False, float_format="%.6g")
    df.to_parquet(folder / "runs.parquet", index=False)


def _fmt_red(red: dict | None, m: str) -> str:
    from ulmlpv.experiments.statistics import ci_text

    if not red or red.get(m) is None:
        return (red or {}).get("note", "n/a") if m == "mae" else "n/a"
    ci = ci_text(red.get(m + "_ci_low"), red.get(m + "_ci_high"), red.get(m + "_n", red.get("n_runs")))
    return f"{red[m]:+.1f} % {ci}"


def _fmt_effort(red: dict | None) -> str:
    r = (red or {}).get("pedal_activity_ratio")
    s = (red or {}).get("switches_ratio")
    return ("pedal x" + (f"{r:.2f}" if r is not None else "n/a") + ", switches x"
            + (f"{s:.2f}" if s is not None else "n/a"))


def _bases(res: dict) -> list[str]:
    return [b for b in res["controllers"][1:] if reduction_key(b) in res]


def rich_table(res: dict) -> dict:
    """The metrics table as data for a rich table on a terminal (the CLI renders it)."""
    names = res["controllers"]
    rows = []
    for m in METRICS:
        row = [LABELS[m]]
        for n in names:
            v = res["metrics"][n][m]
            row.append("diverged" if v is None else f"{(100 * v if m == 'outside_band' else v):.4g}")
        rows.append(row)
    footer = [f"vs {b}: MAE {_fmt_red(res[reduction_key(b)], 'mae')} ({_fmt_effort(res[reduction_key(b)])})"
              for b in _bases(res)]
    return {"title": f"{res['n_runs']} runs, {100 * res['confidence']:.0f} % paired bootstrap CI",
            "columns": ["metric", *names], "rows": rows, "footer": footer}


def table_text(res: dict) -> str:
    names = res["controllers"]
    lines = [f"{res['n_runs']} random-profile runs; reductions of LPV+ULM with {100 * res['confidence']:.0f} % "
             "bootstrap CI", ""]
    head = f"{'metric':<26}" + "".join(f"{n:>17}" for n in names)
    lines.append(head)
    for m in METRICS:
        row = f"{LABELS[m]:<26}"
        for n in names:
            v = res["metrics"][n][m]
            if v is None:
                row += f"{'diverged':>17}"
            else:
                row += f"{(100 * v if m == 'outside_band' else v):>17.4g}"
        lines.append(row)
    lines.append("")
    for b in _bases(res):
        r = res[reduction_key(b)]
        lines.append(f"vs {b:<9} MAE {_fmt_red(r, 'mae')}   RMS {_fmt_red(r, 'rms')}   max {_fmt_red(r, 'max')}   "
                     f"{_fmt_effort(r)}")
    for cyc, g in (res.get("cycles") or {}).items():
        lines.append(f"{cyc} ({g['n_runs']} runs): " + "; ".join(
            f"vs {b} MAE {_fmt_red(g.get(reduction_key(b)), 'mae')}" for b in _bases(res)))
    em = (res.get("tuning") or {}).get("effort_matched") or {}
    ab = (res.get("tuning") or {}).get("effort_matched_at_baseline") or {}
    for b, v in em.items():
        lines.append(f"effort-matched vs {b} (tuning runs): at LPV+ULM's activity {_fmt_matched(v)}; "
                     f"at {b}'s activity (LPV+ULM over alpha) {_fmt_matched(ab.get(b), 'mae_ulm_at_effort')}")
    return "\n".join(lines)


def _fmt_matched(v: dict | None, key: str = "mae_baseline_at_effort") -> str:
    if not v:
        return "n/a"
    if v["reduction"] is None:
        rng = v.get("pedal_range")
        return (f"n/a (outside the swept pedal-activity range {rng[0]:.0f}-{rng[1]:.0f} %/s)" if rng else "n/a")
    who = "baseline" if key == "mae_baseline_at_effort" else "LPV+ULM"
    return f"{v['reduction']:+.1f} % ({who} MAE {v[key]:.4f} m/s at equal pedal activity)"


def report_markdown(sc, res: dict, synth_summary: dict, representative: str) -> str:
    from ulmlpv.experiments.build import DESCRIPTIONS, plant_description

    names = res["controllers"]
    out = [f"# ulmlpv compare: {sc.name}", "", sc.description or "", ""]
    out += [
        "## Setting",
        "",
        f"- {plant_description(sc)}",
        f"- alpha = {sc.ulm.alpha} m/s^2 per full pedal ({sc.ulm.form} form, G_u {sc.ulm.filter.kind} "
        f"tau {sc.ulm.filter.tau} s), controller sample time {sc.simulation.controller_dt} s",
        f"- {res['n_runs']} runs: {sc.compare.runs} seeded random profiles (root seed {sc.seed}) "
        f"+ {len(sc.simulation.files)} drive-cycle files, each repeated over {max(sc.compare.runs, 1)} noise seeds; "
        "same profile and noise for every controller",
        "",
        "| controller | what | gamma |",
        "|---|---|---|",
    ]
    for n in names:
        g = synth_summary.get(n, {}).get("gamma")
        out.append(f"| {n} | {DESCRIPTIONS.get(n, n)} | {g:.4g} |" if g is not None else f"| {n} | {DESCRIPTIONS.get(n, n)} | - |")
    out += ["", "## Metrics (mean over runs)", "", "| metric | " + " | ".join(names) + " |",
            "|---|" + "---|" * len(names)]
    for m in METRICS:
        vals = []
        for n in names:
            v = res["metrics"][n][m]
            vals.append("diverged" if v is None else f"{(100 * v if m == 'outside_band' else v):.4g}")
        out.append(f"| {LABELS[m]} | " + " | ".join(vals) + " |")
    out += ["", f"## Reductions of LPV+ULM ({100 * res['confidence']:.0f} % paired bootstrap CI, "
            f"{res['n_runs']} random-profile runs)", "",
            "| against | MAE | RMS | max | effort of LPV+ULM / baseline |", "|---|---|---|---|---|"]
    for b in _bases(res):
        r = res[reduction_key(b)]
        out.append(f"| {b} | {_fmt_red(r, 'mae')} | {_fmt_red(r, 'rms')} | {_fmt_red(r, 'max')} | {_fmt_effort(r)} |")
    if res.get("cycles"):
        out += ["", "## Drive cycles (each repeated over noise seeds)", "",
                "| cycle | runs | " + " | ".join(f"MAE vs {b}" for b in _bases(res)) + " |",
                "|---|---|" + "---|" * len(_bases(res))]
        for cyc, g in res["cycles"].items():
            out.append(f"| {cyc} | {g['n_runs']} | " + " | ".join(_fmt_red(g.get(reduction_key(b)), "mae")
                                                              for b in _bases(res)) + " |")
    tun = res.get("tuning")
    if tun:
        out += ["", f"## Tuned baselines (tune-baseline: {tun['tuning_runs']} tuning runs, seed {tun['tuning_seed']}, "
                f"pedal cap {tun['pedal_cap']:.1f} %/s = {tun['pedal_cap_source']})", "",
                "| baseline | W_z1 corner k | W_z2 | tuning MAE (m/s) | tuning pedal activity (%/s) | "
                "reduction at LPV+ULM's activity | reduction at the baseline's activity (LPV+ULM over alpha) |",
                "|---|---|---|---|---|---|---|"]
        ab = tun.get("effort_matched_at_baseline") or {}
        for b, c in tun["chosen"].items():
            out.append(f"| {b} | {c['z1_corner']:g} | {c['z2_level']:g} | {c['mae']:.4f} | {c['pedal_activity']:.0f}"
                       f"{'' if c['cap_met'] else ' (cap not met)'} | {_fmt_matched(tun['effort_matched'].get(b))} | "
                       f"{_fmt_matched(ab.get(b), 'mae_ulm_at_effort')} |")
    out += ["", "The paper reports a 38 % reduction of the mean tracking error against LPV-only. The reduction "
            "against LPV + nominal feedforward is what the ultra-local model adds beyond plain feedforward.", "",
            f"Figures for a representative run: `figures_{representative}.png`; per-run metrics: `runs.csv`.", ""]
    return "\n".join(out)
