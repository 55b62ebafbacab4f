"""The library's front door: identify, design, simulate and compare from Python.

Each function runs the stages of the CLI command of its name, with the same defaults, the
same pre-flight checks and the same content-addressed cache (``results/``, or
``$ULMLPV_RESULTS_DIR``, or ``results_dir=``): a second call is a cache hit, and
:func:`synth` returns the controller ``ulmlpv synth`` writes, bit for bit (the same cache
entry). Progress and warnings go to the :mod:`logging` logger ``ulmlpv`` (silent unless you
configure it); failures raise the exceptions of :mod:`ulmlpv.errors`, each with the message
the CLI prints.

A scenario is given as a path to its YAML file (or a :class:`LoadedScenario` from
:func:`load`), with ``overrides`` written as on the command line (``"ulm.alpha=8"``).

Examples
--------
>>> import ulmlpv
>>> d = ulmlpv.synth("scenarios/paper.yaml")
>>> run = ulmlpv.simulate("scenarios/paper.yaml", d, profile="udds")
>>> print(f"gamma {d.gamma:.4f}, MAE {run.mae:.4f} m/s")
gamma 0.4568, MAE 0.0100 m/s

These examples run in the test command (``tests/docs/test_readme.py``, after the README's
headline, whose comparison leaves every design and run they need in the cache).
"""

from __future__ import annotations

import json
import logging
import os
import shutil
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ulmlpv.config.loader import LoadedScenario, load_scenario
from ulmlpv.design.lpv import DesignResult, controller_at, load_controller
from ulmlpv.errors import UsageError
from ulmlpv.experiments.alpha import resolve_alpha
from ulmlpv.experiments.compare import compare as compare_stage
from ulmlpv.experiments.export import check_exportable, export_stage
from ulmlpv.experiments.outputs import check_out_dir
from ulmlpv.experiments.parallel import default_jobs
from ulmlpv.experiments.preflight import preflight
from ulmlpv.experiments.runs import Context, default_results_dir
from ulmlpv.experiments.stages import (
    SERIES_FILE,
    SYNTH_STAGES,
    load_nominal,
    read_series_table,
    simulate_stage,
    synth_stage,
)
from ulmlpv.experiments.stages import identify as identify_stage
from ulmlpv.report.fields import reduction_key
from ulmlpv.vehicle.nominal import NominalModel

__all__ = ["Comparison", "Design", "ExportedController", "LoadedScenario", "Reduction", "Simulation", "compare",
           "export_fmu", "identify", "load", "simulate", "synth"]

#: Where the library's progress lines and warnings go.
LOG = logging.getLogger("ulmlpv")

#: The designs :func:`synth` makes: LPV+ULM, LPV-only (also LPV + feedforward's), the 2-DOF LPV design.
DESIGNS = tuple(SYNTH_STAGES)

ScenarioLike = str | os.PathLike | LoadedScenario


def load(scenario: ScenarioLike, overrides: Sequence[str] = (), seed: int | None = None) -> LoadedScenario:
    """A scenario read, merged and validated, with overrides as on the command line.

    Parameters
    ----------
    scenario : str, path or LoadedScenario
        The YAML file, or a scenario already loaded (its overrides are kept, the new ones
        applied after them).
    overrides : sequence of str
        ``dotted.key=value`` (the value is YAML), as ``--set`` takes them.
    seed : int, optional
        The root seed instead of the scenario's.

    Returns
    -------
    LoadedScenario
        ``.scenario`` is the validated :class:`~ulmlpv.config.schema.Scenario`.

    Raises
    ------
    ConfigError
        A bad file or override, naming file, line and key.

    Examples
    --------
    >>> sc = load("scenarios/paper.yaml", ["ulm.alpha=8"])
    >>> sc.scenario.ulm.alpha
    8.0
    """
    extra = [*overrides, *([f"seed={int(seed)}"] if seed is not None else [])]
    if isinstance(scenario, LoadedScenario):
        return load_scenario(scenario.path, [*scenario.overrides, *extra]) if extra else scenario
    return load_scenario(Path(scenario), extra)


def _context(results_dir: str | os.PathLike | None, jobs: int | None, force: bool) -> Context:
    root = Path(results_dir) if results_dir is not None else default_results_dir()
    return Context(results_dir=root, jobs=default_jobs() if jobs is None else max(1, int(jobs)), force=force,
                   quiet=True, logger=LOG)


def _prepared(scenario: ScenarioLike, overrides: Sequence[str], seed: int | None, command: str,
              results_dir, jobs: int | None, force: bool) -> tuple[LoadedScenario, Context]:
    loaded = load(scenario, overrides, seed)
    ctx = _context(results_dir, jobs, force)
    preflight(loaded, command, ctx.results_dir)
    if command != "identify":
        loaded = resolve_alpha(ctx, loaded)[0]
    return loaded, ctx


# ----------------------------------------------------------------------------- identify
def identify(scenario: ScenarioLike, *, overrides: Sequence[str] = (), seed: int | None = None,
             results_dir: str | os.PathLike | None = None, jobs: int | None = None,
             force: bool = False) -> NominalModel:
    """The nominal model of the scenario's plant (``ulmlpv identify``; cached).

    Parameters
    ----------
    scenario : str, path or LoadedScenario
        The scenario.
    overrides : sequence of str
        ``dotted.key=value`` overrides.
    seed : int, optional
        The root seed instead of the scenario's.
    results_dir : path, optional
        The results folder (default ``results/`` or ``$ULMLPV_RESULTS_DIR``).
    jobs : int, optional
        The bench points on this many threads or worker processes (the same model on any number).
    force : bool
        Recompute, ignoring the cache.

    Returns
    -------
    NominalModel
        Mass (kg), actuator lags (s), the gain maps and how they were obtained (``.meta``).

    Examples
    --------
    >>> import ulmlpv
    >>> nm = ulmlpv.identify("scenarios/paper.yaml")
    >>> round(nm.mass), round(nm.T, 3)          # kg, s
    (1545, 0.126)
    """
    loaded, ctx = _prepared(scenario, overrides, seed, "identify", results_dir, jobs, force)
    return load_nominal(identify_stage(ctx, loaded))


# ----------------------------------------------------------------------------- design
@dataclass(frozen=True)
class Design:
    """A synthesised, verified LPV controller, as cached by ``ulmlpv synth``.

    Parameters
    ----------
    name : str
        ``lpv_ulm``, ``lpv_only`` or ``lpv_2dof``.
    gamma : float
        The certified H-infinity level of the design (the generalised plant's scaled units).
    verified : bool
        Every vertex (or grid point) verified and the interior grid check passed.
    controller : DesignResult
        The run-time vertex controllers (input filter included): ``AK`` (nv, nx, nx), ``BK``,
        ``CK``, ``DK``, ``rho_vertices`` (nv, p), ``rho_names``, ``bounds`` (p, 2), ``h`` (s).
    summary : Mapping
        The design's ``summary.json`` (vertices, method, step of the fallback chain, timings).
    path : Path
        Its cache folder: ``controller.npz``, ``controller.mat``, ``verification.json``, ``design.png``.
    key : str
        Its cache key.
    cache_hit : bool
        Whether it was served from the cache.

    Examples
    --------
    >>> import ulmlpv
    >>> d = ulmlpv.synth("scenarios/paper.yaml")
    >>> d.name, round(d.gamma, 4), d.verified, d.rho_names, d.bounds.shape
    ('lpv_ulm', 0.4568, True, ['b', 'P_d'], (2, 2))
    """

    name: str
    gamma: float
    verified: bool
    controller: DesignResult
    summary: Mapping[str, Any]
    path: Path
    key: str
    cache_hit: bool

    @property
    def rho_names(self) -> list[str]:
        """The scheduling parameters, in the order of ``rho`` (``b`` in N/%, ``P_d`` in m/s, ...)."""
        return list(self.controller.rho_names)

    @property
    def bounds(self) -> np.ndarray:
        """The scheduling box, shape (p, 2): a row of (low, high) per parameter."""
        return np.asarray(self.controller.bounds, float)

    def to_control(self, rho: Sequence[float], discrete: bool = False):
        """The controller frozen at a scheduling point, as a python-control ``StateSpace``.

        Parameters
        ----------
        rho : sequence of float
            The point, in the order of :attr:`rho_names`, inside :attr:`bounds`.
        discrete : bool
            The zero-order-hold discretisation at the controller sample time ``h`` instead.

        Returns
        -------
        control.StateSpace
            Inputs: the tracking error (m/s), and the acceleration error for a 2-DOF design;
            output: the pedal (%).

        Examples
        --------
        >>> import ulmlpv
        >>> d = ulmlpv.synth("scenarios/paper.yaml")
        >>> K = d.to_control(d.bounds.mean(axis=1))    # at the box's centre
        >>> K.ninputs, K.noutputs, K.nstates
        (1, 1, 11)
        """
        return controller_at(self.controller, np.asarray(rho, float), discrete=discrete)

    def save(self, path: str | os.PathLike) -> Path:
        """Copy the controller file: ``.npz`` (numpy, no pickle) or ``.mat`` (MATLAB/Simulink).

        Parameters
        ----------
        path : path
            The target file; its suffix chooses the format.

        Returns
        -------
        Path
            The file written.
        """
        target = Path(path)
        suffix = target.suffix.lower()
        if suffix not in (".npz", ".mat"):
            raise UsageError(f"Design.save({str(path)!r}): the file must end in .npz or .mat")
        shutil.copyfile(self.path / f"controller{suffix}", target)
        return target


def synth(scenario: ScenarioLike, name: str = "lpv_ulm", *, overrides: Sequence[str] = (),
           seed: int | None = None, results_dir: str | os.PathLike | None = None, jobs: int | None = None,
           force: bool = False) -> Design:
    """Synthesise and verify one controller of a scenario (``ulmlpv synth``; cached).

    The nominal model is identified first (cached too); the synthesis options are the
    scenario's, exactly as the CLI uses them.

    Parameters
    ----------
    scenario : str, path or LoadedScenario
        The scenario.
    name : {"lpv_ulm", "lpv_only", "lpv_2dof"}
        Which design.
    overrides : sequence of str
        ``dotted.key=value`` overrides.
    seed : int, optional
        The root seed instead of the scenario's.
    results_dir : path, optional
        The results folder (default ``results/`` or ``$ULMLPV_RESULTS_DIR``).
    jobs : int, optional
        Workers (default :func:`~ulmlpv.experiments.parallel.default_jobs`: the usable cores, at most 4).
    force : bool
        Recompute, ignoring the cache.

    Returns
    -------
    Design

    Raises
    ------
    ConfigError
        A bad scenario (before any work).
    NumericalError
        An infeasible synthesis or a failed verification, naming the design.

    Examples
    --------
    >>> import ulmlpv
    >>> d = ulmlpv.synth("scenarios/paper.yaml", "lpv_only")
    >>> round(d.gamma, 4), d.verified
    (0.9516, True)
    """
    if name not in DESIGNS:
        raise UsageError(f"synth: unknown design {name!r}; one of {', '.join(DESIGNS)}")
    loaded, ctx = _prepared(scenario, overrides, seed, "synth", results_dir, jobs, force)
    o = synth_stage(ctx, loaded, names=(name,)).outcomes[name]
    summary = dict(o.summary)
    return Design(name=name, gamma=float(summary["gamma"]), verified=bool(summary["verified"]),
                  controller=load_controller(o.path / "controller.npz"), summary=summary, path=o.path, key=o.key,
                  cache_hit=o.cache_hit)


# ----------------------------------------------------------------------------- simulate
@dataclass(frozen=True)
class Simulation:
    """One closed-loop run on the truth plant.

    Parameters
    ----------
    controller : str
        The controller (``lpv_ulm``, ``lpv_only``, ``lpv_ff``, ``lpv_2dof``, ``ip``).
    profile : str
        The reference profile (``random-0``, a drive cycle's name).
    metrics : Mapping
        The run's metrics: ``mae``, ``rms``, ``max`` (m/s), ``outside_band`` (fraction of the
        time), ``pedal_activity`` (%/s), ``switches`` (throttle/brake), ``duration_s`` ...
    series : Mapping
        Every logged signal, one array each on the controller's sample grid (``t`` in s,
        ``v_ref`` and ``v`` in m/s, ``u`` in %, ...).
    path : Path
        The simulate stage's cache folder (``runs.json``, ``timeseries.parquet``, figures).
    cache_hit : bool
        Whether it was served from the cache.

    Examples
    --------
    >>> import ulmlpv
    >>> run = ulmlpv.simulate("scenarios/paper.yaml", "lpv_ulm", profile="udds")
    >>> f = run.to_frame()
    >>> list(f.columns[:4]), len(f)                 # one row per 10 ms sample
    (['t', 'v_ref', 'v', 'v_m'], 136901)
    """

    controller: str
    profile: str
    metrics: Mapping[str, Any]
    series: Mapping[str, np.ndarray]
    path: Path
    cache_hit: bool

    @property
    def mae(self) -> float:
        """Mean absolute speed-tracking error, m/s."""
        return float(self.metrics["mae"])

    def to_frame(self):
        """The logged signals as a pandas DataFrame, one row per controller sample."""
        import pandas as pd  # lazy: see tests/architecture/import_graph.py

        return pd.DataFrame(dict(self.series))


def simulate(scenario: ScenarioLike, controller: str | Design = "lpv_ulm", profile: str | os.PathLike | None = None,
             *, overrides: Sequence[str] = (), seed: int | None = None,
             results_dir: str | os.PathLike | None = None, jobs: int | None = None, force: bool = False) -> Simulation:
    """Run one controller on one reference profile (``ulmlpv simulate``; cached).

    Parameters
    ----------
    scenario : str, path or LoadedScenario
        The scenario (truth plant, sensors, controllers' settings).
    controller : str or Design
        A controller name, or a :class:`Design` of this scenario (its design is used: a design
        of another scenario is refused).
    profile : str or path, optional
        A shipped drive cycle's name (``udds``, ``hwfet``, ``wltc_class3b``) or a ``t_s,v_kmh``
        CSV file; by default the scenario's first seeded random profile.
    overrides : sequence of str
        ``dotted.key=value`` overrides.
    seed : int, optional
        The root seed instead of the scenario's (the noise and the random profile).
    results_dir : path, optional
        The results folder (default ``results/`` or ``$ULMLPV_RESULTS_DIR``).
    jobs : int, optional
        Workers (default :func:`~ulmlpv.experiments.parallel.default_jobs`: the usable cores, at most 4).
    force : bool
        Recompute, ignoring the cache.

    Returns
    -------
    Simulation

    Raises
    ------
    DivergenceError
        The closed loop diverged or oscillated (its evidence kept in the results folder).

    Examples
    --------
    >>> import ulmlpv
    >>> run = ulmlpv.simulate("scenarios/paper.yaml", "lpv_ulm", profile="udds")
    >>> run.controller, run.profile, f"{run.mae:.4f}", run.cache_hit
    ('lpv_ulm', 'udds', '0.0100', True)
    """
    name = controller.name if isinstance(controller, Design) else str(controller)
    chosen = [f"simulation.controllers=[{name}]"]
    if profile is None:
        chosen += ["simulation.files=[]", "simulation.random.count=1"]
    else:
        entry = str(profile)
        if entry.lower().endswith(".csv"):
            entry = str(Path(entry).absolute())
        chosen += ["simulation.files=" + json.dumps([entry]), "simulation.random.count=0"]
    loaded, ctx = _prepared(scenario, [*overrides, *chosen], seed, "simulate", results_dir, jobs, force)
    sim = simulate_stage(ctx, loaded)
    if isinstance(controller, Design):
        used = sim.designs.outcomes.get(controller.name)
        if used is None or used.key != controller.key:
            raise UsageError(f"simulate: the {controller.name} design given was made for another scenario "
                             "(its cache key differs); pass the controller's name to use this scenario's design")
    run = sim.runs[0]
    series = read_series_table(sim.simulate.path / SERIES_FILE, run["controller"], run["profile"])
    return Simulation(controller=run["controller"], profile=run["profile"], metrics=dict(run), series=series,
                      path=sim.simulate.path, cache_hit=sim.simulate.cache_hit)


# ----------------------------------------------------------------------------- compare
@dataclass(frozen=True)
class Reduction:
    """LPV+ULM's reduction of one metric against one baseline over the runs.

    Parameters
    ----------
    percent : float or None
        100 (1 - LPV+ULM's mean / the baseline's mean), %.
    ci_low, ci_high : float or None
        The paired-bootstrap 95 % interval, % (None below 5 runs).
    n : int
        Runs.

    Examples
    --------
    >>> import ulmlpv
    >>> r = ulmlpv.compare("scenarios/paper.yaml").reduction("lpv_only")
    >>> print(f"{r.percent:.1f} % [{r.ci_low:.1f}, {r.ci_high:.1f}] over {r.n} runs")
    60.6 % [58.1, 63.1] over 20 runs
    """

    percent: float | None
    ci_low: float | None
    ci_high: float | None
    n: int


@dataclass(frozen=True)
class Comparison:
    """LPV+ULM against its baselines on the same profiles and noise (``ulmlpv compare``).

    Parameters
    ----------
    summary : Mapping
        The ``compare.json`` document: ``metrics`` (controller -> metric -> mean over the
        runs), ``reduction_vs_<baseline>`` blocks, ``runs``, ``tuning``, ``timings``.
    report : str
        The Markdown report (``report.md``).
    path : Path
        The compare stage's cache folder (report, tables, figures).
    cache_hit : bool
        Whether it was served from the cache.

    Examples
    --------
    >>> import ulmlpv
    >>> c = ulmlpv.compare("scenarios/paper.yaml")
    >>> c.controllers
    ['lpv_ulm', 'lpv_only', 'lpv_ff', 'lpv_2dof', 'ip', 'lpv_only_untuned']
    >>> round(c.metrics["lpv_ulm"]["mae"], 4), round(c.metrics["lpv_only"]["mae"], 4)   # m/s
    (0.0309, 0.0785)
    """

    summary: Mapping[str, Any]
    report: str
    path: Path
    cache_hit: bool

    @property
    def controllers(self) -> list[str]:
        """The compared controllers, LPV+ULM first."""
        return list(self.summary["controllers"])

    @property
    def metrics(self) -> Mapping[str, Mapping[str, float]]:
        """Controller -> metric -> mean over the runs (``mae`` in m/s, ``pedal_activity`` in %/s, ...)."""
        return self.summary["metrics"]

    def reduction(self, baseline: str = "lpv_only", metric: str = "mae") -> Reduction:
        """LPV+ULM's reduction of ``metric`` against ``baseline``, with its interval.

        Parameters
        ----------
        baseline : str
            A compared controller other than ``lpv_ulm``.
        metric : str
            ``mae``, ``rms``, ``max`` or ``outside_band``.
        """
        block = self.summary.get(reduction_key(baseline))
        if block is None:
            raise UsageError(f"Comparison.reduction: {baseline!r} was not compared; baselines: "
                             + ", ".join(c for c in self.controllers if c != "lpv_ulm"))
        return Reduction(block.get(metric), block.get(f"{metric}_ci_low"), block.get(f"{metric}_ci_high"),
                         int(block.get(f"{metric}_n") or block.get("n_runs") or 0))


def compare(scenario: ScenarioLike, *, runs: int | None = None, overrides: Sequence[str] = (),
            seed: int | None = None, results_dir: str | os.PathLike | None = None, jobs: int | None = None,
            force: bool = False) -> Comparison:
    """Compare LPV+ULM with its baselines (``ulmlpv compare``; tuning, designs and runs cached).

    Parameters
    ----------
    scenario : str, path or LoadedScenario
        The scenario.
    runs : int, optional
        Random profiles (and repeats of each drive cycle) instead of ``compare.runs``.
    overrides : sequence of str
        ``dotted.key=value`` overrides.
    seed : int, optional
        The root seed instead of the scenario's.
    results_dir : path, optional
        The results folder (default ``results/`` or ``$ULMLPV_RESULTS_DIR``).
    jobs : int, optional
        Workers (default :func:`~ulmlpv.experiments.parallel.default_jobs`: the usable cores, at most 4).
    force : bool
        Recompute, ignoring the cache.

    Returns
    -------
    Comparison

    Examples
    --------
    >>> import ulmlpv
    >>> c = ulmlpv.compare("scenarios/paper.yaml")     # the README's headline
    >>> c.cache_hit, round(c.reduction("lpv_ff").percent, 1)
    (True, 10.1)
    """
    extra = [*overrides, *([f"compare.runs={int(runs)}"] if runs is not None else [])]
    loaded, ctx = _prepared(scenario, extra, seed, "compare", results_dir, jobs, force)
    r = compare_stage(ctx, loaded)
    own = [o for o in ctx.outcomes if o.stage == "compare"]
    return Comparison(summary=r.summary, report=r.report, path=Path(r.artefacts),
                      cache_hit=bool(own and own[-1].cache_hit))


# ----------------------------------------------------------------------------- export-fmu
@dataclass(frozen=True)
class ExportedController:
    """A controller exported as an FMI 2.0 co-simulation source FMU (``ulmlpv export-fmu``).

    Parameters
    ----------
    controller : str
        ``lpv_ulm``, ``lpv_only``, ``lpv_ff``, ``lpv_2dof`` or ``ip``.
    fmu : Path
        The ``.fmu`` file (in the cache folder, or where ``out`` put it).
    h : float
        Its one communication step, the controller's sample time, s.
    compiled : bool
        It carries a linux64 binary (else sources only).
    bit_identical : bool or None
        Its outputs equal the in-process controller's on a recorded closed-loop run, bit for bit
        (None: not checked, no binary).
    summary : Mapping
        ``export.json``: model identifier, GUID, compiler and flags, the check's figures.
    path : Path
        The export stage's cache folder.
    cache_hit : bool
        Whether it was served from the cache.

    Examples
    --------
    >>> import ulmlpv
    >>> e = ulmlpv.export_fmu("scenarios/paper.yaml", "lpv_ulm")     # the FMU stays in the cache folder
    >>> e.controller, e.compiled, e.fmu.suffix, e.fmu.parent == e.path
    ('lpv_ulm', True, '.fmu', True)
    """

    controller: str
    fmu: Path
    h: float
    compiled: bool
    bit_identical: bool | None
    summary: Mapping[str, Any]
    path: Path
    cache_hit: bool


def export_fmu(scenario: ScenarioLike, controller: str = "lpv_ulm", out: str | os.PathLike | None = None, *,
               overrides: Sequence[str] = (), seed: int | None = None, results_dir: str | os.PathLike | None = None,
               jobs: int | None = None, force: bool = False) -> ExportedController:
    """Export a controller of the scenario as an FMI 2.0 source FMU in C, checked bit for bit (cached).

    Parameters
    ----------
    scenario : str, path or LoadedScenario
        The scenario.
    controller : str
        ``lpv_ulm``, ``lpv_only``, ``lpv_ff``, ``lpv_2dof`` or ``ip``.
    out : path, optional
        A folder to copy the FMU into (created if missing); by default it stays in the cache.
    overrides : sequence of str
        ``dotted.key=value`` overrides.
    seed : int, optional
        The root seed instead of the scenario's.
    results_dir : path, optional
        The results folder (default ``results/`` or ``$ULMLPV_RESULTS_DIR``).
    jobs : int, optional
        Workers, the syntheses' (default :func:`~ulmlpv.experiments.parallel.default_jobs`).
    force : bool
        Recompute, ignoring the cache.

    Returns
    -------
    ExportedController

    Raises
    ------
    ConfigError
        An unknown controller, or fmpy missing (``pip install 'ulmlpv[fmi]'``), before any work.
    NumericalError
        The FMU does not reproduce the in-process controller (nothing is published).

    Examples
    --------
    >>> import tempfile
    >>> import ulmlpv
    >>> e = ulmlpv.export_fmu("scenarios/paper.yaml", "lpv_ulm", out=tempfile.mkdtemp())
    >>> e.fmu.name, e.h, e.bit_identical
    ('lpv_ulm.fmu', 0.01, True)
    """
    check_exportable(controller)
    target = check_out_dir(Path(out)) if out is not None else None
    loaded, ctx = _prepared(scenario, overrides, seed, "export-fmu", results_dir, jobs, force)
    o = export_stage(ctx, loaded, controller)
    s = dict(o.summary)
    fmu = o.path / str(s["fmu"])
    if target is not None:
        part = target / f".{fmu.name}.part"
        shutil.copyfile(fmu, part)
        fmu = part.replace(target / fmu.name)
    check = s.get("check") or {}
    return ExportedController(controller=controller, fmu=Path(fmu), h=float(s["h"]), compiled=bool(s["compiled"]),
                              bit_identical=check.get("bit_identical"), summary=s, path=o.path,
                              cache_hit=o.cache_hit)
