"""The pipeline's stages, as functions of (context, scenario).

identify -> synth -> simulate; compare and tune-alpha build on synth (see
:mod:`.compare` and :mod:`.tuning`). Each stage reads only the scenario sections listed
in :data:`ulmlpv.config.schema.STAGE_SECTIONS`, keys its cache entry on them and on its
upstream keys, writes its artefacts into the folder it is given, and returns a summary.
A stage that fails raises (nothing is published); a stage whose library part has not
landed raises :class:`~ulmlpv.errors.NotAvailableError` (exit 2).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ulmlpv.config.loader import LoadedScenario, section
from ulmlpv.config.schema import STAGE_SECTIONS
from ulmlpv.errors import DivergenceError, NumericalError
from ulmlpv.experiments.runs import Context, StageOutcome
from ulmlpv.io import to_jsonable, write_json


def stage_config(loaded: LoadedScenario, stage: str) -> dict:
    """The part of the scenario a stage depends on (its cache-key input), with every input
    file as its content hash (:func:`ulmlpv.experiments.inputs.keyed`)."""
    from ulmlpv.experiments.inputs import keyed

    return keyed(loaded, {name: section(loaded.scenario, name) for name in STAGE_SECTIONS[stage]})


# ----------------------------------------------------------------------------- identify
def identify(ctx: Context, loaded: LoadedScenario) -> StageOutcome:
    """Steady-state and step tests on the truth plant -> nominal model (paper Fig. 1, eqs. 10-15)."""
    from ulmlpv.experiments import build

    sc = loaded.scenario

    def write(folder: Path) -> dict:
        nm = build.nominal_model(sc, progress=_bench_progress(ctx))
        nm.save(folder / "nominal.json")
        lo, hi = build.gain_box(sc, nm)
        return {"mass_kg": nm.mass, "T_s": nm.T, "b_range": [lo, hi], "meta": to_jsonable(nm.meta)}

    return ctx.run_stage("identify", stage_config(loaded, "identify"), write)


def identify_command(ctx: Context, loaded: LoadedScenario, output: Path | None = None) -> dict:
    """``ulmlpv identify``: the identify stage (cached), its nominal file copied to ``output`` if given."""
    import os
    import shutil

    out = identify(ctx, loaded)
    src = out.path / "nominal.json"
    dest = None
    if output is not None:
        dest = Path(output)
        if dest.is_dir():
            dest = dest / "nominal.json"
        tmp = dest.with_name(f".{dest.name}.{os.getpid()}.tmp")
        shutil.copyfile(src, tmp)
        os.replace(tmp, dest)  # never a half-written nominal file
    s = out.summary
    meta = s.get("meta", {})
    lines = [f"plant      {meta.get('vehicle')}  ({meta.get('bench')})",
             f"mass       {s['mass_kg']:.1f} kg",
             f"lag T      {s['T_s']:.4g} s  (throttle {meta.get('T_throttle')}, brake {meta.get('T_brake')})",
             f"gain box b [{s['b_range'][0]:.4g}, {s['b_range'][1]:.4g}] N/%",
             f"bench      {meta.get('test_points')} points, settle {meta.get('settle_s'):.3g} s, "
             f"average {meta.get('average_s'):.3g} s",
             f"nominal    {dest or src}"]
    return {"identify": s, "nominal_file": str(dest or src), "text": "\n".join(lines),
            "markdown": "\n".join(f"    {x}" for x in lines)}


def _bench_progress(ctx: Context):
    """progress(done, total) of the identification bench: a line on stderr at most every 2 s."""
    import time

    t0 = time.perf_counter()
    last = [t0]

    def progress(done: int, total: int) -> None:
        now = time.perf_counter()
        if now - last[0] >= 2.0 or done == total:
            last[0] = now
            ctx.log(f"identify: {done}/{total} bench points ({now - t0:.1f} s)")

    return progress


def load_nominal(outcome: StageOutcome):
    from ulmlpv.vehicle.nominal import NominalModel

    return NominalModel.load(outcome.path / "nominal.json")


# ----------------------------------------------------------------------------- synth
SYNTH_STAGES = {"lpv_ulm": "synth", "lpv_only": "synth-lpv_only", "lpv_2dof": "synth-lpv_2dof"}


def synth_config(loaded: LoadedScenario, name: str) -> dict:
    """Cache-key input of one design: the LPV-only design does not read the ULM section, and
    with alpha scheduled the value of alpha is a run-time input, not a design input."""
    cfg = stage_config(loaded, SYNTH_STAGES[name])
    if "ulm" in cfg:
        ulm = dict(cfg["ulm"])
        for k in ("ip_kp", "ip_ki", "shift_hold_s"):  # run-time only
            ulm.pop(k, None)
        if ulm.get("schedule_alpha") or ulm.get("alpha_gain_ratio") is not None:
            ulm.pop("alpha", None)
        cfg["ulm"] = ulm
    return cfg


class SynthOutcome:
    """The two synthesis entries (one per controller) of a scenario."""

    def __init__(self, outcomes: dict[str, StageOutcome]):
        self.outcomes = outcomes

    @property
    def summary(self) -> dict:
        return {n: o.summary for n, o in self.outcomes.items()}

    @property
    def keys(self) -> dict:
        return {f"synth_{n}": o.key for n, o in self.outcomes.items()}

    @property
    def paths(self) -> dict:
        return {n: str(o.path) for n, o in self.outcomes.items()}


def _design_task(task):
    """One controller synthesis (module-level: it may run in a worker process).

    A numerical failure comes back as a value, not raised, so that the other designs of a
    parallel batch still finish: ``("failed", error class name, message, hint, details)``.
    """
    from ulmlpv.design.lpv import design

    name, spec, opts, checks = task
    try:
        return design(spec, name, extra_options=opts, checks=checks)
    except NumericalError as exc:
        return _failure(exc)


def _failure(exc) -> tuple:
    return ("failed", type(exc).__name__, exc.message, exc.hint, exc.details)


def _raise_failed(failed: tuple):
    import ulmlpv.errors as errors

    _, cls, message, hint, details = failed
    raise getattr(errors, cls, NumericalError)(message, hint=hint, details=details)


def synth_stage(ctx: Context, loaded: LoadedScenario, names=("lpv_ulm", "lpv_only")):
    """Synthesise and verify the designs (each its own cache entry); returns (identify, SynthOutcome).

    The designs that are not cached yet are synthesised together (in parallel with
    ``--jobs 2``), then each is published under its own key.
    """
    (ident, syn), = synth_many(ctx, [loaded], names)
    if isinstance(syn, tuple):
        _raise_failed(syn)
    return ident, syn


def synth_many(ctx: Context, loadeds: list[LoadedScenario], names=("lpv_ulm", "lpv_only")) -> list[tuple]:
    """:func:`synth_stage` for several scenarios at once (e.g. the alphas of a tuning grid).

    Every missing design of every scenario is synthesised in one parallel batch (``--jobs``),
    then published under its own key. Returns ``(identify outcome, SynthOutcome)`` per
    scenario, in order; where a design failed numerically, the second item is the failure
    ``("failed", error class, message, hint, details)`` instead, and the other scenarios are unaffected.
    """
    from ulmlpv.experiments import build
    from ulmlpv.experiments.cache import cache_key
    from ulmlpv.experiments.parallel import run_tasks

    idents = [identify(ctx, ld) for ld in loadeds]
    plan = [(i, n, synth_config(ld, n), {"identify": idents[i].key})
            for i, ld in enumerate(loadeds) for n in names]
    missing = [(i, n) for i, n, cfg, up in plan
               if ctx.force or not ctx.use_cache
               or ctx.cache.get(cache_key(SYNTH_STAGES[n], cfg, up), warn=ctx.warn) is None]
    specs: dict[int, dict] = {}

    def spec_of(i: int, n: str):
        if i not in specs:
            specs[i] = build.design_specs(loadeds[i].scenario, load_nominal(idents[i]))
        return specs[i][n]

    computed: dict[tuple, object] = {}
    if missing:
        spec0 = spec_of(missing[0][0], "lpv_only")
        ctx.log(f"synth: {len(missing)} design(s) ({', '.join(sorted({n for _, n in missing}))}); box b in "
                f"[{spec0.b_range[0]:.4g}, {spec0.b_range[1]:.4g}] N/%, P_d in {list(spec0.speed_range)} m/s")
        from ulmlpv.design.lpv import precheck

        checks = {}
        for i, n in missing:  # every design refused before any long solve
            try:
                checks[(i, n)] = precheck(spec_of(i, n), n)
            except NumericalError as exc:
                computed[(i, n)] = _failure(exc)
        refused = {i for i, _ in computed}  # a scenario with a refused design stops before any solve
        todo = [m for m in missing if m[0] not in refused]
        tasks = [(n, spec_of(i, n), build.synthesis_options(loadeds[i].scenario), checks[(i, n)]) for i, n in todo]
        results = run_tasks(_design_task, tasks, jobs=max(1, min(ctx.jobs, len(tasks))), label="synth",
                            quiet=ctx.quiet)
        computed.update(zip(todo, results))
    outcomes: dict[int, dict] = {i: {} for i in range(len(loadeds))}
    failed: dict[int, tuple] = {}
    for i, n, cfg, up in plan:
        if isinstance(computed.get((i, n)), tuple):
            failed.setdefault(i, computed[(i, n)])
        if i in failed or (i, n) in missing and (i, n) not in computed:
            continue

        def write(folder: Path, i=i, n=n) -> dict:
            if (i, n) not in computed:  # the entry vanished or was corrupt since the check: compute it now
                computed[(i, n)] = _design_task((n, spec_of(i, n), build.synthesis_options(loadeds[i].scenario),
                                                 None))
                if isinstance(computed[(i, n)], tuple):
                    _raise_failed(computed[(i, n)])
            return _write_design(folder, loadeds[i].scenario, computed[(i, n)], spec_of(i, n))

        prior = float(computed[(i, n)].info.get("seconds", 0.0)) if (i, n) in computed else 0.0
        outcomes[i][n] = ctx.run_stage(SYNTH_STAGES[n], cfg, write, upstream=up, prior_seconds=prior)
    return [(idents[i], failed[i] if i in failed else SynthOutcome(outcomes[i])) for i in range(len(loadeds))]


def _write_design(folder: Path, sc, r, spec) -> dict:
    from ulmlpv.design.lpv import export_mat, save_controller
    from ulmlpv.experiments.figures import design_plot

    save_controller(folder / "controller.npz", r)
    export_mat(folder / "controller.mat", r)
    grid = r.info.get("grid") or {}
    summary = {
        "gamma": r.gamma,
        "vertices": int(r.AK.shape[0]),
        "controller_order": int(r.AK.shape[1]),
        "rho_names": r.rho_names,
        "bounds": r.bounds.tolist(),
        "verified": bool(r.info.get("verified", False)) and bool(grid.get("ok", False)),
        "step": r.info.get("step"),
        "grid_points": grid.get("points"),
        "grid_worst_norm_ratio": (grid.get("worst") or {}).get("norm_ratio"),
        "controller_pole_max_times_h": r.info.get("controller_pole_max_times_h"),
        "seconds": r.info.get("seconds"),
        "z2_weights": "u_LPV (the LPV controller output)",
        "ulm_form": sc.ulm.form if r.name == "lpv_ulm" else None,
        "alpha_scheduled": bool(r.AK.shape[0] == 8),
    }
    write_json(folder / "verification.json", r.info)
    write_json(folder / "summary.json", summary)
    rows = [[b, v] for b in np.linspace(*spec.b_range, 3) for v in np.linspace(*spec.speed_range, 3)]
    if r.AK.shape[0] == 8:  # alpha scheduled: plot at the configured alpha
        rows = [row + [1.0 / sc.ulm.alpha] for row in rows]
    design_plot(folder / "design.png", {r.name: (r, spec.plant_for_analysis, np.array(rows))}, sc.design.weights)
    return summary


def synth(ctx: Context, loaded: LoadedScenario) -> dict:
    ident, syn = synth_stage(ctx, loaded)
    s = syn.summary
    rows = [f"{'controller':<10} {'gamma':>9} {'vertices':>8} {'verified':>8}  step"]
    for name, r in s.items():
        rows.append(f"{name:<10} {r['gamma']:>9.4g} {r['vertices']:>8} {str(r['verified']):>8}  {r.get('step')}")
    md = ["| controller | gamma | vertices | verified | step |", "|---|---|---|---|---|"]
    md += [f"| {n} | {r['gamma']:.4g} | {r['vertices']} | {r['verified']} | {r.get('step')} |" for n, r in s.items()]
    paths = "\n".join(f"artefacts {n}: {p}" for n, p in syn.paths.items())
    return {"synth": s, "text": "\n".join(rows) + "\n" + paths, "markdown": "\n".join(md)}


# ----------------------------------------------------------------------------- simulate
def simulate_task(task) -> dict:
    """One (controller, profile) run; module-level so that it can run in a worker process.

    ``task`` = (scenario JSON, nominal path, synth folders (by design or controller name),
    controller name, profile spec, noise seed, keep_series[, truth]). ``truth`` (robustness
    cases) changes only the truth plant and its sensors: ``grade_step`` {at_s, to_pct},
    ``brake_fade`` (brake torque scale), ``accel_bias`` (m/s^2). Returns metrics and, if
    asked, the logged series.
    """
    from ulmlpv.experiments import build
    from ulmlpv.simulation.closed_loop import simulate

    name, spec, seed, keep = task[3:7]
    truth = task[7] if len(task) > 7 else None
    sc, ctrl, actuation = task_setup(task)
    prof = build.make_profile(sc, spec)
    if not truth:
        veh = build.build_vehicle(sc, seed=seed)
        res = simulate(veh, ctrl, prof, seed=seed, dt=sc.simulation.plant_dt, actuation=actuation)
        return summarise_run(res, prof, name, keep)
    from ulmlpv.experiments.robustness import truth_run

    return summarise_run(truth_run(sc, ctrl, prof, seed, truth, actuation), prof, name, keep)


def task_setup(task):
    """(scenario, run-time controller, actuation parameters) of a simulate task: what every run
    of one controller in a stage shares."""
    from ulmlpv.config.schema import Scenario
    from ulmlpv.experiments import build
    from ulmlpv.simulation.actuation import from_config
    from ulmlpv.vehicle.nominal import NominalModel

    sc_json, nominal_path, synth_dirs, name = task[:4]
    sc = Scenario.model_validate(sc_json)
    nm = NominalModel.load(nominal_path)
    designs = {}
    if name != "ip":
        from ulmlpv.design.lpv import load_controller

        designs = {n: load_controller(Path(p) / "controller.npz") for n, p in synth_dirs.items()}
    ctrl = build.runtime_controllers(sc, designs, nm, [name])[name]
    return sc, ctrl, from_config(sc.simulation.actuation)


#: A closed loop that switches between throttle and brake more than this often (per second, on
#: average) or keeps the pedal saturated more than this fraction of the time is a limit cycle:
#: the "too small alpha" oscillation of paper §2.3. Normal runs here: 0.1-0.25 switches/s.
OSCILLATION_SWITCH_RATE = 1.0
OSCILLATION_SATURATION = 0.3


def summarise_run(res, prof, name: str, keep: bool) -> dict:
    from ulmlpv.experiments.statistics import pedal_activity, pedal_switches
    from ulmlpv.simulation.metrics import mae, max_abs, rms, time_outside_band

    d = res.data
    ok = np.isfinite(d["e"])
    e = d["e"][ok]
    out = {
        "controller": name,
        "profile": prof.name,
        "diverged": bool(res.diverged),
        "diverged_at": res.diverged_at,
        "divergence_signal": res.divergence_signal,
        "mae": mae(e) if e.size else float("nan"),
        "rms": rms(e) if e.size else float("nan"),
        "max": max_abs(e) if e.size else float("nan"),
        "pedal_activity": pedal_activity(d["u"][ok], float(prof.dt)),
        "mean_abs_u": float(np.mean(np.abs(d["u"][ok]))) / 100.0 if ok.any() else float("nan"),
        "switches": pedal_switches(d["u"][ok]),
    }
    duration = max(float(d["t"][ok][-1] - d["t"][0]), 1e-9) if ok.any() else 1e-9
    out["duration_s"] = duration
    out["switch_rate"] = out["switches"] / duration
    out["saturated_fraction"] = float(np.mean(np.abs(d["u"][ok]) >= 99.9)) if ok.any() else 1.0
    out["oscillating"] = bool(out["switch_rate"] > OSCILLATION_SWITCH_RATE
                              or out["saturated_fraction"] > OSCILLATION_SATURATION)
    out["switches_after_shift"], out["time_after_shift"] = _switches_after_shift(d, ok)
    # drivability: brake > 5 % while the reference accelerates within +-1 s of an upshift
    from ulmlpv.simulation.events import brake_near_upshifts

    n_ok = min(len(d["t"]), len(prof.a))
    ev = brake_near_upshifts(d["t"][:n_ok], d["gear"][:n_ok], d["brake"][:n_ok], prof.a[:n_ok])
    out["upshifts"] = ev["upshifts"]
    out["shift_brake_events"] = ev["events"]
    if prof.source is not None and not res.diverged:
        t_src, v_src = prof.source
        out["outside_band"] = time_outside_band(d["t"], d["v"], t_src, v_src)
    else:
        # random profiles: the same +-2 mph / +-1 s band around the reference itself
        out["outside_band"] = time_outside_band(d["t"][ok], d["v"][ok], prof.t, prof.v) if not res.diverged else 1.0
    if keep:
        out["series"] = {k: np.asarray(v) for k, v in d.items()}
    return out


#: a throttle/brake switch this soon after a gear change (s) is counted as following the shift
SHIFT_WINDOW_S = 0.5


def _switches_after_shift(d: dict, ok) -> tuple[float | None, float]:
    """Fractions of the throttle/brake switches, and of the time, within SHIFT_WINDOW_S after a gear change.

    The second is the chance level: with shifts every 0.25 s every switch follows one.
    The first is None when there is no switch.
    """
    from ulmlpv.simulation.metrics import fraction_after_events, switch_times

    t, gear = d["t"][ok], d["gear"][ok]
    shifts = t[1:][np.diff(gear) != 0]
    f = fraction_after_events(switch_times(t, d["u"][ok]), shifts, SHIFT_WINDOW_S)
    chance = fraction_after_events(t, shifts, SHIFT_WINDOW_S) if t.size else 0.0
    return (None if not np.isfinite(f) else f), float(chance)


def _shift_excited(r: dict) -> bool:
    """Most switches follow a gear change, at least twice as often as chance."""
    f, chance = r.get("switches_after_shift"), r.get("time_after_shift") or 0.0
    return f is not None and f >= 0.5 and f >= 2.0 * chance


def describe_failure(r: dict) -> str:
    if r["diverged"]:
        return f"diverged at t = {r['diverged_at']:.3f} s ({r['divergence_signal']})"
    text = (f"oscillates: {r['switch_rate']:.2f} throttle/brake switches per second, pedal saturated "
            f"{100 * r['saturated_fraction']:.0f} % of the time")
    if _shift_excited(r):
        text += (f"; {100 * r['switches_after_shift']:.0f} % of the switches come within {SHIFT_WINDOW_S} s after a "
                 f"gear change (against {100 * r['time_after_shift']:.0f} % of the time): the shifts excite it")
    return text


def unstable_runs(runs: list[dict], controllers=None) -> list[dict]:
    return [r for r in runs if (r["diverged"] or r["oscillating"])
            and (controllers is None or r["controller"] in controllers)]


#: Controllers with a ULM loop (the only ones whose oscillation alpha explains).
ULM_CONTROLLERS = ("lpv_ulm", "ip")


def _failure_hint(bad: list[dict]) -> str | None:
    """The hint that fits the failures: the "too small alpha" one only for an oscillating
    ULM loop (paper §2.3), not for a non-finite signal or a reference the car cannot follow."""
    if any(b["oscillating"] and not b["diverged"] and b["controller"] in ULM_CONTROLLERS
           and b["switch_rate"] > OSCILLATION_SWITCH_RATE for b in bad):
        return "a too small ulm.alpha makes the ULM loop oscillate (paper §2.3); try a larger alpha"
    if any(b["oscillating"] and not b["diverged"] for b in bad):
        return "the pedal stays saturated: the reference asks for more than the vehicle can do"
    if any(b["diverged"] and "finite" in str(b.get("divergence_signal")) for b in bad):
        return "a signal became NaN or infinite: check the plant's measurements and the controller's inputs"
    if any(b["diverged"] for b in bad):
        return "the speed left the physical range: check that the reference is one the vehicle can follow"
    return None


def _divergence(runs: list[dict], controllers=None) -> DivergenceError | None:
    bad = unstable_runs(runs, controllers)
    if not bad:
        return None
    r = bad[0]
    shifty = [b for b in bad if _shift_excited(b)]
    hint = None  # the general hint comes from _failure_hint
    if shifty and len(shifty) * 2 >= len(bad):
        hint = (f"{len(shifty)} of the {len(bad)} failing runs switch mostly right after gear changes: the loop "
                "answers each shift's torque interruption with the pedal (a_m drops during the shift and the ULM "
                "passes it through 1/alpha); a larger ulm.alpha damps that answer")
    return DivergenceError(
        f"{len(bad)} of {len(runs)} runs failed; first: controller {r['controller']!r} on {r['profile']!r} "
        f"{describe_failure(r)}",
        hint=hint or _failure_hint(bad),
        details={"runs": [{"controller": b["controller"], "profile": b["profile"], "failure": describe_failure(b)}
                          for b in bad]},
    )


def designs_needed(controllers) -> tuple[str, ...]:
    """Which syntheses the controllers use (iP needs none)."""
    need = []
    if "lpv_ulm" in controllers:
        need.append("lpv_ulm")
    if {"lpv_only", "lpv_ff", "lpv_only_untuned"} & set(controllers):
        need.append("lpv_only")
    if "lpv_2dof" in controllers:
        need.append("lpv_2dof")
    return tuple(need)


def simulate_stage(ctx: Context, loaded: LoadedScenario):
    from ulmlpv.experiments import build
    from ulmlpv.experiments.batch import run_simulations

    sc = loaded.scenario
    names = list(sc.simulation.controllers)
    ident, syn = synth_stage(ctx, loaded, names=designs_needed(names))

    def write(folder: Path) -> dict:
        from ulmlpv.experiments.batch import Stopwatch
        from ulmlpv.experiments.figures import paper_figures

        clock = Stopwatch()
        specs = build.profile_specs(sc)
        sc_json = sc.model_dump(mode="json")
        tasks = [(sc_json, str(ident.path / "nominal.json"), syn.paths, n, sp, build.noise_seed(sp), True)
                 for sp in specs for n in names]
        runs = run_simulations(tasks, backend=ctx.backend, jobs=ctx.jobs, scheduler=ctx.scheduler,
                               label="simulate", quiet=ctx.quiet)
        clock.lap("runs")
        err = _divergence(runs)
        if err is not None:
            keep_failed_runs(ctx, runs, tasks, err)
            raise err
        series = [(r["controller"], r["profile"], r.pop("series")) for r in runs]
        write_series_table(folder / SERIES_FILE, series)
        clock.lap("write")
        first = runs[0]["profile"]
        paper_figures(folder / f"figures_{first}.png", {c: s for c, p, s in series if p == first},
                      title=f"{sc.name}: {first}")
        clock.lap("figures")
        write_json(folder / "runs.json", runs)
        clock.lap("write")
        return {"runs": runs, "timings": _timings(clock, runs)}

    sim = ctx.run_stage("simulate", stage_config(loaded, "simulate"), write,
                        upstream={"identify": ident.key, **syn.keys})
    return ident, syn, sim


#: The logged series of a simulate stage: one Parquet table, one row per controller sample,
#: ``controller`` and ``profile`` columns then the logged signals (see README).
SERIES_FILE = "timeseries.parquet"


def write_series_table(path: Path, series: list[tuple[str, str, dict]]) -> None:
    """Write ``(controller, profile, {signal: array})`` runs as one long Parquet table.

    Each signal is concatenated once into its column (no per-run frames), and the controller
    and profile columns are dictionary-encoded, so the table costs one copy of the series.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    lengths = [len(next(iter(data.values()))) for _, _, data in series]
    columns = {}
    for key, pos in (("controller", 0), ("profile", 1)):
        labels = list(dict.fromkeys(run[pos] for run in series))
        codes = np.repeat([labels.index(run[pos]) for run in series], lengths).astype(np.int32)
        columns[key] = pa.DictionaryArray.from_arrays(codes, labels)
    for name in series[0][2]:
        columns[name] = np.concatenate([data[name] for _, _, data in series])
    pq.write_table(pa.table(columns), path)


def read_series_table(path: Path, controller: str, profile: str) -> dict:
    """One run's logged signals from a :data:`SERIES_FILE` table."""
    import pandas as pd

    df = pd.read_parquet(path, filters=[("controller", "==", controller), ("profile", "==", profile)])
    return {c: df[c].to_numpy() for c in df.columns if c not in ("controller", "profile")}


def _timings(clock, runs: list[dict]) -> dict:
    """Stage phase timings (s) with the cost per run and per simulated second."""
    t = dict(clock.seconds)
    simulated = sum(float(r.get("duration_s", 0.0)) for r in runs)
    t["per_run"] = round(t.get("runs", 0.0) / max(len(runs), 1), 4)
    if simulated > 0:
        t["real_time_factor"] = round(simulated / max(t.get("runs", 0.0), 1e-9), 1)
    return t


def _write_series(stem: Path, series: dict) -> None:
    """One diagnostic run as CSV (diverged runs kept in the run folder)."""
    import pandas as pd

    pd.DataFrame(series).to_csv(stem.with_suffix(".csv"), index=False, float_format="%.6g")


#: at most this many failing runs are re-run to keep their logs (the first ones, in task order)
MAX_FAILED_LOGS = 10


def keep_failed_runs(ctx: Context, runs: list[dict], tasks: list | None = None, err=None) -> Path | None:
    """A failed run stage keeps its evidence in the run folder (never in the cache).

    ``<run>/runs.csv``: the metrics of every completed run; ``<run>/diverged/``: the logged
    series of the diverged or oscillating runs. A run that was not logged (``compare`` logs
    only the first profile) is re-run with logging from its ``task``: runs are bit-for-bit
    reproducible from their seeds, so the log is the failing run's own. At most
    :data:`MAX_FAILED_LOGS` are re-run. ``err`` (the stage's error) gets the folder in its
    message.
    """
    if ctx.record is None:
        return None
    import pandas as pd

    from ulmlpv.experiments.parallel import run_tasks

    folder = ctx.record.path.parent
    cols = ("controller", "profile", "diverged", "diverged_at", "divergence_signal", "oscillating", "switch_rate",
            "saturated_fraction", "switches_after_shift", "time_after_shift", "mae", "rms", "max", "outside_band", "pedal_activity",
            "switches")
    pd.DataFrame([{k: r.get(k) for k in cols} for r in runs]).to_csv(folder / "runs.csv", index=False,
                                                                     float_format="%.6g")
    d = folder / "diverged"
    d.mkdir(parents=True, exist_ok=True)
    bad = [i for i, r in enumerate(runs) if r["diverged"] or r["oscillating"]]
    redo = [i for i in bad if "series" not in runs[i]][:MAX_FAILED_LOGS] if tasks is not None else []
    if redo:
        ctx.log(f"keeping the logs of {len(redo)} failing runs: re-running them with logging")
        again = run_tasks(simulate_task, [(*tasks[i][:6], True) for i in redo], jobs=ctx.jobs, label="logs",
                          quiet=ctx.quiet)
        for i, r in zip(redo, again):
            runs[i]["series"] = r["series"]
    for i in bad:
        if "series" in runs[i]:
            _write_series(d / f"{runs[i]['controller']}__{runs[i]['profile']}", runs[i]["series"])
    if err is not None:
        err.message += f" (logs of the failing runs in {d}, metrics of all {len(runs)} runs in {folder / 'runs.csv'})"
        err.args = (err.message,)
    return d


def simulate(ctx: Context, loaded: LoadedScenario) -> dict:
    ident, syn, sim = simulate_stage(ctx, loaded)
    runs = sim.summary["runs"]
    rows = [f"{'controller':<9} {'profile':<14} {'MAE m/s':>8} {'max m/s':>8} {'outside band':>12}"]
    for r in runs:
        rows.append(f"{r['controller']:<9} {r['profile']:<14} {r['mae']:>8.4f} {r['max']:>8.3f} "
                    f"{100 * r['outside_band']:>11.2f}%")
    md = ["| controller | profile | MAE (m/s) | max (m/s) | outside band |", "|---|---|---|---|---|"]
    md += [f"| {r['controller']} | {r['profile']} | {r['mae']:.4f} | {r['max']:.3f} | {100 * r['outside_band']:.2f} % |"
           for r in runs]
    return {"runs": runs, "text": "\n".join(rows) + f"\nartefacts: {sim.path}", "markdown": "\n".join(md)}


# ----------------------------------------------------------------------------- compare, tune
def compare(ctx: Context, loaded: LoadedScenario, fail_below: float | None = None, robustness: bool = False) -> dict:
    from ulmlpv.experiments.compare import compare as run_compare

    return run_compare(ctx, loaded, fail_below=fail_below, robustness=robustness)


def tune_alpha(ctx: Context, loaded: LoadedScenario) -> dict:
    from ulmlpv.experiments.tuning import tune_alpha as run_tune

    return run_tune(ctx, loaded)
