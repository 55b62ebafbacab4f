"""The pipeline's stages, as functions of (context, scenario): identify -> synth -> simulate.

``compare`` (:mod:`ulmlpv.experiments.compare`), ``tune-alpha``
(:mod:`ulmlpv.experiments.tuning`) and ``tune-baseline`` (:mod:`ulmlpv.experiments.baselines`)
build on these. Each stage reads only the scenario sections listed in
:data:`ulmlpv.config.schema.STAGE_SECTIONS` (:func:`stage_config`), keys its cache entry on
them and on its upstream keys, writes its artefacts into the folder it is given, and returns
a typed result. A stage that fails raises (nothing is published).
"""

from __future__ import annotations

import contextlib
import os
import shutil
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import ulmlpv.errors as errors
from ulmlpv.config.loader import LoadedScenario, section
from ulmlpv.config.schema import STAGE_SECTIONS, Scenario
from ulmlpv.design.lpv import DesignResult, DesignSpec, design, export_mat, precheck, save_controller
from ulmlpv.design.runtime import INV_ALPHA
from ulmlpv.design.vehicle import design_specs, gain_box, synthesis_options
from ulmlpv.errors import ConfigError, NumericalError
from ulmlpv.experiments.batch import Stopwatch, run_simulations
from ulmlpv.experiments.cache import cache_key
from ulmlpv.experiments.failures import divergence_error, keep_failed_runs
from ulmlpv.experiments.inputs import collect, keyed
from ulmlpv.experiments.live import posting
from ulmlpv.experiments.outputs import check_output_file
from ulmlpv.experiments.parallel import process_pool, run_tasks
from ulmlpv.experiments.profiles import profile_specs
from ulmlpv.experiments.runs import Context, StageOutcome
from ulmlpv.experiments.tasks import tasks_for
from ulmlpv.io import preload_pyarrow, to_jsonable, write_json
from ulmlpv.report.design_plot import design_plot
from ulmlpv.report.figures import paper_figures
from ulmlpv.report.mpl import preload_matplotlib
from ulmlpv.vehicle.nominal import NominalModel
from ulmlpv.vehicle.scenario import BENCH_TASKS_PER_WORKER, bench_points_task, nominal_model

#: How often the identification bench reports its progress on stderr (s).
BENCH_PROGRESS_PERIOD_S = 2.0
#: Grid of the design plot: this many points along each of b and P_d.
DESIGN_PLOT_POINTS = 3


def stage_config(loaded: LoadedScenario, stage: str) -> dict:
    """The part of the scenario a stage depends on (its cache-key input), with every input
    file as its content hash (:func:`ulmlpv.experiments.inputs.keyed`).

    Parameters
    ----------
    loaded : LoadedScenario
        The loaded scenario (its input files hashed once).
    stage : str
        A key of :data:`ulmlpv.config.schema.STAGE_SECTIONS`.
    """
    return keyed(loaded, {name: section(loaded.scenario, name) for name in STAGE_SECTIONS[stage]})


# ----------------------------------------------------------------------------- identify
def identify(ctx: Context, loaded: LoadedScenario) -> StageOutcome:
    """Steady-state and step tests on the truth plant -> nominal model (paper Fig. 1, eqs. 10-15).

    Parameters
    ----------
    ctx : Context
        Where to write and how.
    loaded : LoadedScenario
        The scenario.
    """
    sc = loaded.scenario

    def write(folder: Path) -> dict:
        parallel = ctx.jobs > 1 and sc.vehicle.plant is not None and sc.nominal.source != "config"
        nm = nominal_model(sc, progress=_bench_progress(ctx), threads=ctx.jobs,
                           map_points=_bench_workers(ctx, sc) if parallel else None)
        nm.save(folder / "nominal.json")
        lo, hi = gain_box(sc, nm)
        return {"mass_kg": nm.mass, "T_s": nm.T, "b_range": [lo, hi], "meta": to_jsonable(nm.meta)}

    return ctx.run_stage("identify", stage_config(loaded, "identify"), write)


def _bench_workers(ctx: Context, sc: Scenario):
    """``map_points`` for a user or FMU plant's bench: the points in chunks over ``ctx.jobs`` worker
    processes, each with its own instance of the plant (:func:`ulmlpv.vehicle.scenario.bench_points_task`)."""
    sc_json = sc.model_dump(mode="json")

    def map_points(points, n_steps, n_avg, mass, dt):
        n_tasks = min(len(points), ctx.jobs * BENCH_TASKS_PER_WORKER)
        bounds = np.linspace(0, len(points), n_tasks + 1).round().astype(int)
        tasks = [(sc_json, dt, mass, points[a:b], n_steps, n_avg) for a, b in zip(bounds[:-1], bounds[1:])]
        chunks = run_tasks(bench_points_task, tasks, backend=ctx.backend, jobs=ctx.jobs, scheduler=ctx.scheduler,
                           label="identify bench", quiet=ctx.quiet)
        return [p for chunk in chunks for p in chunk]

    return map_points


@dataclass(frozen=True)
class IdentifyResult:
    """What ``ulmlpv identify`` produced: the identify stage's summary and where the nominal file is.

    Parameters
    ----------
    summary : dict
        The identify stage's summary (mass, lag, gain box, bench metadata).
    nominal_file : str
        The nominal model file (the copy at ``--output`` if one was asked for).
    """

    summary: dict
    nominal_file: str

    def to_dict(self) -> dict:
        """The result as JSON-ready data (the CLI's ``--format json`` fields)."""
        return {"identify": self.summary, "nominal_file": self.nominal_file}


def identify_command(ctx: Context, loaded: LoadedScenario, output: Path | None = None) -> IdentifyResult:
    """``ulmlpv identify``: the identify stage (cached), its nominal file copied to ``output`` if given.

    Parameters
    ----------
    ctx : Context
        Where to write and how.
    loaded : LoadedScenario
        The scenario.
    output : Path, optional
        A file or folder to copy ``nominal.json`` to (atomically: never a half-written file).
    """
    dest = None if output is None else check_output_file(Path(output), loaded.inputs or collect(loaded))
    out = identify(ctx, loaded)
    src = out.path / "nominal.json"
    if dest is not None:
        tmp = dest.with_name(f".{dest.name}.{os.getpid()}.tmp")
        try:
            shutil.copyfile(src, tmp)
            os.replace(tmp, dest)
        except OSError as exc:  # the target's folder, not the results folder
            with contextlib.suppress(OSError):
                tmp.unlink()
            raise ConfigError(f"-o {dest}: cannot write it ({exc.strerror or exc})") from None
    return IdentifyResult(out.summary, str(dest or src))


def _bench_progress(ctx: Context):
    """progress(done, total) of the identification bench: a line on stderr at most every 2 s."""
    t0 = time.perf_counter()
    last = [t0]

    def progress(done: int, total: int) -> None:
        now = time.perf_counter()
        if now - last[0] >= BENCH_PROGRESS_PERIOD_S or done == total:
            last[0] = now
            ctx.log(f"identify: {done}/{total} bench points ({now - t0:.1f} s)")

    return progress


def load_nominal(outcome: StageOutcome) -> NominalModel:
    """The nominal model an identify stage wrote.

    Parameters
    ----------
    outcome : StageOutcome
        The identify stage's outcome.
    """
    return NominalModel.load(outcome.path / "nominal.json")


# ----------------------------------------------------------------------------- synth
#: The cache stage of each design structure.
SYNTH_STAGES = {"lpv_ulm": "synth", "lpv_only": "synth-lpv_only", "lpv_2dof": "synth-lpv_2dof"}
#: ULM keys that only the run time reads (not part of a design's key).
RUNTIME_ULM_KEYS = ("ip_kp", "ip_ki", "shift_hold_s", "shift_release_s")
#: Design-section keys that only the run time reads.
RUNTIME_DESIGN_KEYS = ("gain_schedule_tau_s",)


def synth_config(loaded: LoadedScenario, name: str) -> dict:
    """Cache-key input of one design: the LPV-only design does not read the ULM section, and
    with alpha scheduled the value of alpha is a run-time input, not a design input.

    Parameters
    ----------
    loaded : LoadedScenario
        The scenario.
    name : str
        The design structure (a key of :data:`SYNTH_STAGES`).
    """
    cfg = stage_config(loaded, SYNTH_STAGES[name])
    if "ulm" in cfg:
        ulm = dict(cfg["ulm"])
        for k in RUNTIME_ULM_KEYS:
            ulm.pop(k, None)
        if ulm.get("schedule_alpha") or ulm.get("alpha_gain_ratio") is not None:
            ulm.pop("alpha", None)
        cfg["ulm"] = ulm
    if "design" in cfg:
        cfg["design"] = {k: v for k, v in cfg["design"].items() if k not in RUNTIME_DESIGN_KEYS}
    return cfg


@dataclass(frozen=True)
class SynthOutcome:
    """The synthesis entries of a scenario: one cached stage per design, and the identify stage they build on.

    Parameters
    ----------
    identify : StageOutcome
        The identify stage.
    outcomes : dict
        Design name -> its synthesis stage outcome.
    """

    identify: StageOutcome
    outcomes: dict[str, StageOutcome]

    @property
    def summary(self) -> dict:
        """Design name -> its synthesis summary (gamma, vertices, verification)."""
        return {n: o.summary for n, o in self.outcomes.items()}

    @property
    def keys(self) -> dict:
        """The upstream keys a later stage records: ``identify`` and ``synth_<design>``."""
        return {"identify": self.identify.key, **{f"synth_{n}": o.key for n, o in self.outcomes.items()}}

    @property
    def paths(self) -> dict:
        """Design name -> its synthesis folder."""
        return {n: str(o.path) for n, o in self.outcomes.items()}

    @property
    def nominal_file(self) -> Path:
        """The identified nominal model file."""
        return self.identify.path / "nominal.json"

    def to_dict(self) -> dict:
        """The result as JSON-ready data (the CLI's ``--format json`` fields)."""
        return {"synth": self.summary}


@dataclass(frozen=True)
class DesignFailure:
    """A design that failed numerically, as a value (so that the other designs of a batch still finish).

    Parameters
    ----------
    error : str
        The :mod:`ulmlpv.errors` class name.
    message : str
        The error's message.
    hint : str or None
        The error's hint.
    details : dict
        The error's details.
    """

    error: str
    message: str
    hint: str | None
    details: dict

    @classmethod
    def of(cls, exc: NumericalError) -> DesignFailure:
        """The failure of a raised error.

        Parameters
        ----------
        exc : NumericalError
            The error a design or its pre-check raised.
        """
        return cls(type(exc).__name__, exc.message, exc.hint, exc.details)

    def raise_error(self) -> None:
        """Raise the error again, as its own class."""
        raise getattr(errors, self.error, NumericalError)(self.message, hint=self.hint, details=self.details)


def design_task(task: tuple) -> DesignResult | DesignFailure:
    """One controller synthesis (module-level: it may run in a worker process).

    Parameters
    ----------
    task : tuple
        ``(design name, DesignSpec, synthesis options, pre-check result or None)``.
    """
    name, spec, opts, checks = task
    try:
        with posting(name):  # the live line of a terminal (ulmlpv.experiments.live)
            return design(spec, name, options=opts, checks=checks)
    except NumericalError as exc:
        return DesignFailure.of(exc)


def synth_stage(ctx: Context, loaded: LoadedScenario, names=("lpv_ulm", "lpv_only")) -> SynthOutcome:
    """Synthesise and verify the designs (each its own cache entry).

    The designs that are not cached yet are synthesised together (in parallel with
    ``--jobs 2``), then each is published under its own key.

    Parameters
    ----------
    ctx : Context
        Where to write and how.
    loaded : LoadedScenario
        The scenario.
    names : sequence of str
        Design structures (keys of :data:`SYNTH_STAGES`).

    Raises
    ------
    NumericalError
        A design failed (its own subclass).
    """
    (syn,) = synth_many(ctx, [loaded], names)
    if isinstance(syn, DesignFailure):
        syn.raise_error()
    assert isinstance(syn, SynthOutcome)
    return syn


def synth_many(ctx: Context, loadeds: list[LoadedScenario], names=("lpv_ulm", "lpv_only")) -> list:
    """:func:`synth_stage` for several scenarios at once (e.g. the alphas of a tuning grid).

    Every missing design of every scenario is synthesised in one parallel batch (``--jobs``),
    each published under its own key as soon as it is verified; a scenario with a design
    refused by its pre-check stops before any solve.

    Parameters
    ----------
    ctx : Context
        Where to write and how.
    loadeds : list of LoadedScenario
        The scenarios.
    names : sequence of str
        Design structures of every scenario.

    Returns
    -------
    list of SynthOutcome or DesignFailure
        Per scenario, in order; a :class:`DesignFailure` where one of its designs failed
        numerically (the other scenarios are unaffected).
    """
    ctx.progress.plan(len(loadeds) * len(names))
    # the synthesis keys need only the identify keys, so the missing designs are known before
    # identification runs, and their workers start (importing the design modules) meanwhile
    id_keys = [cache_key("identify", stage_config(ld, "identify")) for ld in loadeds]
    plan = [(i, n, synth_config(ld, n), {"identify": id_keys[i]})
            for i, ld in enumerate(loadeds) for n in names]
    missing = [(i, n) for i, n, cfg, up in plan
               if ctx.force or not ctx.use_cache
               or ctx.cache.get(cache_key(SYNTH_STAGES[n], cfg, up), warn=ctx.warn) is None]
    specs: dict[int, dict] = {}
    computed: dict[tuple, DesignResult | DesignFailure] = {}
    outcomes: dict[int, dict] = {i: {} for i in range(len(loadeds))}
    failed: dict[int, DesignFailure] = {}
    configs = {(i, n): (cfg, up) for i, n, cfg, up in plan}

    def spec_of(i: int, n: str) -> DesignSpec:
        if i not in specs:
            specs[i] = design_specs(loadeds[i].scenario, load_nominal(idents[i]))
        return specs[i][n]

    def publish(i: int, n: str) -> None:
        cfg, up = configs[(i, n)]

        def write(folder: Path) -> dict:
            if (i, n) not in computed:  # the entry vanished or was corrupt since the check: compute it now
                computed[(i, n)] = design_task((n, spec_of(i, n), synthesis_options(loadeds[i].scenario), None))
            r = computed[(i, n)]
            if isinstance(r, DesignFailure):
                r.raise_error()
            return _write_design(folder, loadeds[i].scenario, r, spec_of(i, n))

        done = computed.get((i, n))
        prior = float(done.info.get("seconds", 0.0)) if isinstance(done, DesignResult) else 0.0
        outcomes[i][n] = ctx.run_stage(SYNTH_STAGES[n], cfg, write, upstream=up, prior_seconds=prior)

    def arrived(i: int, n: str, r: DesignResult | DesignFailure) -> None:
        # a verified design is published as soon as it arrives, while the others still solve (its
        # artefacts and design plot then cost the critical path nothing); a valid entry even if a
        # sibling design of its scenario fails
        if isinstance(r, DesignResult):
            computed[(i, n)] = r
            publish(i, n)

    # design_task lives here; with Dask the syntheses go to its workers instead of a pool of our own
    workers = min(ctx.jobs, len(missing)) if ctx.backend == "process" else 1
    with process_pool(workers, preload=(__name__,)) as pool:
        idents = [identify(ctx, ld) for ld in loadeds]
        assert [o.key for o in idents] == id_keys
        if missing:
            computed.update(_solve_missing(ctx, loadeds, missing, spec_of, pool, arrived))
    for i, n, _, _ in plan:
        if isinstance(computed.get((i, n)), DesignFailure):
            failed.setdefault(i, computed[(i, n)])
        if n in outcomes[i] or i in failed or (i, n) in missing and (i, n) not in computed:
            continue
        publish(i, n)
    return [failed[i] if i in failed else SynthOutcome(idents[i], outcomes[i]) for i in range(len(loadeds))]


def _solve_missing(ctx: Context, loadeds: list[LoadedScenario], missing: list[tuple], spec_of, pool,
                   arrived=None) -> dict:
    """Pre-check every missing design, then solve those of the scenarios with none refused, in one
    batch (on ``pool``'s workers when there are several); ``arrived(i, name, result)`` as each ends."""
    spec0 = spec_of(missing[0][0], "lpv_only")
    ctx.log(f"synth: {len(missing)} design(s) ({', '.join(sorted({n for _, n in missing}))}); box b in "
            f"[{spec0.b_range[0]:.4g}, {spec0.b_range[1]:.4g}] N/%, P_d in {list(spec0.speed_range)} m/s")
    computed: dict[tuple, DesignResult | DesignFailure] = {}
    checks = {}
    for i, n in missing:  # every design refused before any long solve
        try:
            checks[(i, n)] = precheck(spec_of(i, n), n)
        except NumericalError as exc:
            computed[(i, n)] = DesignFailure.of(exc)
    refused = {i for i, _ in computed}  # a scenario with a refused design stops before any solve
    todo = [m for m in missing if m[0] not in refused]
    tasks = [(n, spec_of(i, n), synthesis_options(loadeds[i].scenario), checks[(i, n)]) for i, n in todo]
    backend = ctx.backend if len(tasks) > 1 else "process"  # one design: here, not on a cluster
    results = run_tasks(design_task, tasks, backend=backend, jobs=max(1, min(ctx.jobs, len(tasks))),
                        scheduler=ctx.scheduler, label="synth", quiet=ctx.quiet, pool=pool,
                        on_result=None if arrived is None else lambda k, r: arrived(*todo[k], r))
    computed.update(zip(todo, results))
    return computed


def _write_design(folder: Path, sc: Scenario, r: DesignResult, spec: DesignSpec) -> dict:
    """A design's artefacts: the controller (npz, mat), its verification, summary and design plot."""
    save_controller(folder / "controller.npz", r)
    export_mat(folder / "controller.mat", r)
    grid = r.info.get("grid") or {}
    alpha_scheduled = INV_ALPHA in r.rho_names  # 1/alpha scheduled besides (b, P_d)
    summary = {
        "gamma": r.gamma,
        "vertices": int(r.AK.shape[0]),
        "method": "polytopic" if r.axes is None else "grid",
        "table_shape": None if r.axes is None else [len(a) for a in r.axes],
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
        "alpha_scheduled": alpha_scheduled,
    }
    write_json(folder / "verification.json", r.info)
    write_json(folder / "summary.json", summary)
    rows = [[b, v] for b in np.linspace(*spec.b_range, DESIGN_PLOT_POINTS)
            for v in np.linspace(*spec.speed_range, DESIGN_PLOT_POINTS)]
    if alpha_scheduled:  # plot at the configured alpha
        rows = [row + [1.0 / sc.ulm.alpha] for row in rows]
    design_plot(folder / "design.png", {r.name: (r, spec.plant_for_analysis, np.array(rows))}, sc.design.weights)
    return summary


# ----------------------------------------------------------------------------- simulate
def designs_needed(controllers) -> tuple[str, ...]:
    """Which syntheses the controllers use (iP needs none).

    Parameters
    ----------
    controllers : collection of str
        Controller names.
    """
    need = []
    if "lpv_ulm" in controllers:
        need.append("lpv_ulm")
    if {"lpv_only", "lpv_ff", "lpv_only_untuned"} & set(controllers):
        need.append("lpv_only")
    if "lpv_2dof" in controllers:
        need.append("lpv_2dof")
    return tuple(need)


@dataclass(frozen=True)
class Simulated:
    """What ``ulmlpv simulate`` produced: the designs it ran on and its simulate stage.

    Parameters
    ----------
    designs : SynthOutcome
        The syntheses (and the identify stage).
    simulate : StageOutcome
        The simulate stage (its summary holds ``runs`` and ``timings``).
    """

    designs: SynthOutcome
    simulate: StageOutcome

    @property
    def runs(self) -> list[dict]:
        """The run summaries, in task order."""
        return self.simulate.summary["runs"]

    def to_dict(self) -> dict:
        """The result as JSON-ready data (the CLI's ``--format json`` fields)."""
        return {"runs": self.runs}


def simulate_stage(ctx: Context, loaded: LoadedScenario) -> Simulated:
    """Every controller of ``simulation.controllers`` on every profile, logged.

    Parameters
    ----------
    ctx : Context
        Where to write and how.
    loaded : LoadedScenario
        The scenario.

    Raises
    ------
    DivergenceError
        A run diverged or oscillated (its evidence kept in the run folder).
    """
    sc = loaded.scenario
    names = list(sc.simulation.controllers)
    syn = synth_stage(ctx, loaded, names=designs_needed(names))

    def write(folder: Path) -> dict:
        clock = Stopwatch()
        preload_matplotlib()
        preload_pyarrow()
        tasks = tasks_for(sc, syn.nominal_file, syn.paths, names, profile_specs(sc), keep=True)
        runs = run_simulations(tasks, backend=ctx.backend, jobs=ctx.jobs, scheduler=ctx.scheduler,
                               label="simulate", quiet=ctx.quiet)
        clock.lap("runs")
        err = divergence_error(runs)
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
        return {"runs": runs, "timings": clock.timings(runs)}

    sim = ctx.run_stage("simulate", stage_config(loaded, "simulate"), write, upstream=syn.keys)
    return Simulated(syn, sim)


#: The logged series of a simulate stage: one Parquet table, one row per controller sample,
#: ``controller`` and ``profile`` columns then the logged signals (see README).
SERIES_FILE = "timeseries.parquet"


def write_series_table(path: Path, series: list[tuple[str, str, dict]]) -> None:
    """Write ``(controller, profile, {signal: array})`` runs as one long Parquet table.

    Each signal is concatenated once into its column (no per-run frames), and the controller
    and profile columns are dictionary-encoded, so the table costs one copy of the series.

    Parameters
    ----------
    path : Path
        The Parquet file.
    series : list of (str, str, dict)
        Controller, profile and logged columns (arrays of one length) of every run.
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
    # dictionary encoding only where it pays: tried on the float columns too it cost 6x the write
    with open(path, "wb") as fh:  # Python opens the path: pyarrow cannot encode an undecodable file name
        pq.write_table(pa.table(columns), fh, use_dictionary=["controller", "profile"])


def read_series_table(path: Path, controller: str, profile: str) -> dict:
    """One run's logged signals from a :data:`SERIES_FILE` table.

    Parameters
    ----------
    path : Path
        The Parquet file.
    controller : str
        The run's controller.
    profile : str
        The run's profile name.
    """
    import pandas as pd

    with open(path, "rb") as fh:
        df = pd.read_parquet(fh, filters=[("controller", "==", controller), ("profile", "==", profile)])
    return {c: df[c].to_numpy() for c in df.columns if c not in ("controller", "profile")}
