"""The ``ulmlpv`` command line: a thin, typed shell over :mod:`ulmlpv.experiments` and :mod:`ulmlpv.report`.

Only the standard library, typer and :mod:`ulmlpv.errors` are imported at start-up; each
command imports its stage (:mod:`ulmlpv.experiments`) and its renderers (:mod:`ulmlpv.report`)
inside its function, the one place in the package where imports are lazy. A command's body
returns the stage's typed result as JSON fields plus its renderings (text, markdown, rich
table); stdout carries the requested output alone (table, JSON or markdown); logs and
progress go to stderr.
"""

from __future__ import annotations

import contextlib
import functools
import inspect
import json
import logging
import signal
import sys
import traceback
import typing
from collections.abc import Callable
from enum import StrEnum
from pathlib import Path
from typing import Annotated

import typer

from ulmlpv import __version__
from ulmlpv.errors import (
    EXIT_INTERNAL,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_USAGE,
    ConfigError,
    UlmlpvError,
    exit_code_for,
)


class Format(StrEnum):
    table = "table"
    json = "json"
    md = "md"


class Backend(StrEnum):
    process = "process"
    dask = "dask"


class TuneMethod(StrEnum):
    algorithm1 = "algorithm1"
    bounded = "bounded"
    grid = "grid"


app = typer.Typer(
    name="ulmlpv",
    help="LPV H-infinity control with an error-based ultra-local model. The stage commands (identify, synth, "
         "simulate, tune-alpha, tune-baseline, compare) read a YAML scenario, run the stages they need, cache every "
         "artefact under results/cache/<key>/ and link the latest under results/latest/<command>. Start with: "
         "ulmlpv compare scenarios/paper.yaml",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
)
config_app = typer.Typer(help="Inspect the resolved scenario.", no_args_is_help=True)
cache_app = typer.Typer(help="List, verify or clear the artefact cache.", no_args_is_help=True)
app.add_typer(config_app, name="config")
runs_app = typer.Typer(help="List the run records (results/runs/<id>/run.json) or show one.", no_args_is_help=True)
app.add_typer(cache_app, name="cache")
app.add_typer(runs_app, name="runs")

# ----------------------------------------------------------------------------- options
ScenarioArg = Annotated[Path, typer.Argument(metavar="SCENARIO", help="scenario YAML file, e.g. scenarios/paper.yaml")]
SetOpt = Annotated[
    list[str] | None,
    typer.Option("--set", metavar="KEY=VALUE", help="override a scenario value, e.g. ulm.alpha=8 (parsed as YAML); "
                                                 "repeatable"),
]
SeedOpt = Annotated[int | None, typer.Option("--seed", metavar="N", help="root seed (overrides the scenario's)")]
JobsOpt = Annotated[int | None, typer.Option("--jobs", "-j", metavar="N", min=1, max=256,
                                             help="parallel workers (default: $ULMLPV_JOBS, else the usable cores, "
                                                  "at most 4)")]
ForceOpt = Annotated[bool, typer.Option("--force", help="recompute, ignore cached artefacts")]
NoCacheOpt = Annotated[bool, typer.Option("--no-cache", help="neither read nor write the cache")]
ResultsOpt = Annotated[
    Path | None,
    typer.Option("--results-dir", metavar="DIR", help="results folder (default results/, or $ULMLPV_RESULTS_DIR)"),
]
FormatOpt = Annotated[Format, typer.Option("--format", help="output on stdout")]
QuietOpt = Annotated[bool, typer.Option("--quiet", "-q", help="no progress on stderr")]
ProfileOpt = Annotated[
    list[Path] | None,
    typer.Option("--profile", metavar="FILE",
                 help="t_s,v_kmh CSV to run on instead of the scenario's profiles; repeatable"),
]
BackendOpt = Annotated[Backend, typer.Option("--backend", help="parallel engine")]
SchedulerOpt = Annotated[
    str | None, typer.Option("--scheduler", metavar="ADDR",
                             help="Dask scheduler address tcp://host:port (default: local cluster)")
]
OutOpt = Annotated[
    Path | None,
    typer.Option("--out", metavar="DIR", help="also copy the report, figures and tables into DIR (created if missing)"),
]


#: The options every stage command takes, declared once: (parameter, annotation, default). The
#: commands' own options come first in ``--help``; these follow. Documented in :class:`_Common`.
_STAGE_OPTIONS: tuple[tuple[str, object, object], ...] = (
    ("set_", SetOpt, None), ("seed", SeedOpt, None), ("jobs", JobsOpt, None), ("force", ForceOpt, False),
    ("no_cache", NoCacheOpt, False), ("results_dir", ResultsOpt, None), ("out", OutOpt, None),
    ("fmt", FormatOpt, Format.table), ("quiet", QuietOpt, False))
#: The parallel engine's options, for the commands that fan out over many syntheses and runs.
_PARALLEL_OPTIONS: tuple[tuple[str, object, object], ...] = (
    ("backend", BackendOpt, Backend.process), ("scheduler", SchedulerOpt, None))


class _Common:
    """The shared options of a stage command, as :func:`_stage_command` collects them.

    ``set_``: ``--set dotted.key=value`` overrides (values parsed as YAML); ``seed``: ``--seed``,
    the root seed instead of the scenario's (applied after every other override); ``jobs``:
    ``--jobs``, parallel workers; ``force``: ``--force``, recompute, ignore cached artefacts;
    ``no_cache``: ``--no-cache``, neither read nor write the cache (artefacts go to the run
    folder); ``results_dir``: ``--results-dir`` (default ``results/`` or
    ``$ULMLPV_RESULTS_DIR``); ``out``: ``--out``, also copy the report, figures and tables into
    this folder; ``fmt``: ``--format``, table, json or md on stdout; ``quiet``: ``--quiet``, no
    progress on stderr; ``backend``, ``scheduler``: ``--backend`` (process pool or Dask) and a
    Dask scheduler address (default: a local cluster).
    """

    def __init__(self, set_=None, seed=None, jobs=None, force=False, no_cache=False, results_dir=None, out=None,
                 fmt=Format.table, quiet=False, backend="process", scheduler=None):
        self._overrides = list(set_ or [])
        #: how the options that become overrides were typed (error messages name them so)
        self.labels: dict[str, str] = {}
        self.seed = seed
        #: ``--jobs``; None: :func:`ulmlpv.experiments.parallel.default_jobs`, resolved with the pre-flight
        self.jobs = jobs
        self.force = force
        self.no_cache = no_cache
        self.results_dir = results_dir
        self.fmt = fmt
        self.quiet = quiet
        self.backend = getattr(backend, "value", backend)
        self.scheduler = scheduler
        self.out = out
        #: ``identify -o``: checked with the pre-flight, then written by the stage
        self.output: Path | None = None
        #: ``compare --robustness``: its cases are checked with the pre-flight
        self.robustness = False

    def add(self, override: str, label: str | None = None) -> None:
        """A scenario override made from a command's own option (``label``: how it was typed)."""
        self._overrides.append(override)
        if label:
            self.labels[override] = label

    @property
    def overrides(self) -> list[str]:
        """Every override, ``--seed`` last."""
        return self._overrides + ([f"seed={self.seed}"] if self.seed is not None else [])

    def labelled(self) -> dict[str, str]:
        """The labels of :meth:`add`, and ``--seed``'s."""
        return {**self.labels, **({f"seed={self.seed}": f"--seed {self.seed}"} if self.seed is not None else {})}


def _stage_command(parallel: bool = False, out: bool = True) -> Callable[[Callable], Callable]:
    """Give a stage command the shared options (:data:`_STAGE_OPTIONS`, and with ``parallel``
    :data:`_PARALLEL_OPTIONS`; ``out=False`` leaves ``--out`` out): they are added to its
    signature for typer, and it receives them as one ``common`` (:class:`_Common`)."""
    shared = [o for o in _STAGE_OPTIONS if out or o[0] != "out"] + (list(_PARALLEL_OPTIONS) if parallel else [])

    def decorate(fn: Callable) -> Callable:
        sig = inspect.signature(fn)
        own = [q for q in sig.parameters.values() if q.name != "common"]
        extra = [inspect.Parameter(name, inspect.Parameter.KEYWORD_ONLY, default=default, annotation=ann)
                 for name, ann, default in shared]

        @functools.wraps(fn)
        def command(**kwargs):
            return fn(common=_Common(**{name: kwargs.pop(name) for name, _, _ in shared}), **kwargs)

        hints = typing.get_type_hints(fn, include_extras=True)
        command.__signature__ = sig.replace(parameters=own + extra)  # type: ignore[attr-defined]
        command.__annotations__ = {**{q.name: hints[q.name] for q in own}, **{n: a for n, a, _ in shared}}
        del command.__wrapped__  # typer reads the signature above, not the function's own
        return command

    return decorate


# ----------------------------------------------------------------------------- runner
def _interrupt_handler(state: dict, fmt: Format):
    """SIGINT/SIGTERM: record the interruption, stop the workers, exit 130/143.

    The handler exits from wherever the main thread is (also from inside a compiled
    library's callback, where a raised exception would be swallowed). Nothing is lost:
    the cache publishes by atomic rename, so an entry being written is simply not there.
    """

    def handler(signum, frame):
        import multiprocessing
        import os

        code = 130 if signum == signal.SIGINT else 143
        record = state.get("record")
        try:
            if record is not None:
                record.finish("interrupted", f"interrupted by {signal.Signals(signum).name}", exit_code=code)
        except Exception:
            pass
        for child in multiprocessing.active_children():
            child.terminate()
        if state.get("live") is not None:
            import shutil

            shutil.rmtree(state["live"], ignore_errors=True)
        _emit_error(fmt, code, "interrupted; completed stages are cached, rerun to continue")
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)

    return handler


def _hang_handler(state: dict, fmt: Format):
    """A user plant's call that overran ``vehicle.plant_timeout_s`` and did not stop: record the
    run as failed, say so, stop the workers and exit 3 (from the watchdog thread)."""

    def handler(message: str) -> None:
        import multiprocessing
        import os

        from ulmlpv.errors import EXIT_NUMERICAL

        record = state.get("record")
        try:
            if record is not None:
                record.finish("failed", message, exit_code=EXIT_NUMERICAL)
        except Exception:
            pass
        for child in multiprocessing.active_children():
            child.terminate()
        _emit_error(fmt, EXIT_NUMERICAL, message, str(record.path) if record is not None else None)
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(EXIT_NUMERICAL)

    return handler


def _emit_error(fmt: Format, code: int, message: str, record_path: str | None = None) -> None:
    print(f"error: {message}", file=sys.stderr)
    if fmt is Format.json:
        out = {"status": "error", "exit_code": code, "error": message}
        if record_path:
            out["run_record"] = record_path
        print(json.dumps(out))


#: errno values of a results folder that cannot take the run's files (exit 2, naming path and cause).
_WRITE_ERRNOS = {"ENOSPC", "EDQUOT", "EROFS", "EACCES", "EPERM", "EFBIG", "ENOTDIR", "EISDIR", "EEXIST", "ENAMETOOLONG"}


def _write_failure(exc: OSError, results_dir: Path) -> str | None:
    """The message for an OSError that is the results folder's (full, read-only, ...), else None."""
    import errno

    name = errno.errorcode.get(exc.errno or -1, "")
    if name not in _WRITE_ERRNOS:
        return None
    target = exc.filename or results_dir
    return f"cannot write {target} (results folder {results_dir}): {exc.strerror or name}"


def _save_traceback(record, text: str) -> Path | None:
    """Write a traceback into the run folder; None if even that fails (full disk)."""
    if record is None:
        return None
    try:
        path = record.path.parent / "traceback.txt"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
        return path
    except OSError:
        return None


def _finish(record, status: str, reason: str, code: int) -> None:
    if record is None:
        return
    try:
        record.finish(status, reason, exit_code=code)
    except OSError:  # the results folder itself is failing: the message on stderr is what remains
        pass


class _StderrLines(logging.Formatter):
    """The stages' messages as the CLI prints them: a progress line as it is, a warning after ``warning:``."""

    def format(self, record: logging.LogRecord) -> str:
        msg = record.getMessage()
        return f"warning: {msg}" if record.levelno >= logging.WARNING else msg


@contextlib.contextmanager
def _stage_messages(quiet: bool):
    """The stages' logger (``ulmlpv.experiments``) on stderr for one command: INFO, or WARNING when quiet."""
    from ulmlpv.experiments.runs import LOGGER

    log = logging.getLogger(LOGGER)
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(_StderrLines())
    handler.setLevel(logging.WARNING if quiet else logging.INFO)
    before = log.level
    log.setLevel(logging.INFO)
    log.addHandler(handler)
    try:
        yield
    finally:
        log.removeHandler(handler)
        log.setLevel(before)


def _run_stage_command(command: str, scenario: Path, common: _Common, body: Callable) -> None:
    """Load the scenario, pre-flight it, run ``body(ctx, loaded) -> result dict``, print, record, exit."""
    with _stage_messages(common.quiet):
        _run_stage_command_logged(command, scenario, common, body)


def _run_stage_command_logged(command: str, scenario: Path, common: _Common, body: Callable) -> None:
    from ulmlpv.experiments.runs import RunRecord, default_results_dir

    results_dir = common.results_dir or default_results_dir()
    record = None
    state: dict = {}
    handler = _interrupt_handler(state, common.fmt)  # from the start: the pre-flight imports and probes
    old = {sig: signal.signal(sig, handler) for sig in (signal.SIGINT, signal.SIGTERM)}
    from ulmlpv.vehicle.interface import set_hang_handler

    set_hang_handler(_hang_handler(state, common.fmt))
    try:
        if common.jobs is None:
            from ulmlpv.experiments.parallel import default_jobs

            common.jobs = default_jobs()
        loaded = _load_checked(command, scenario, common, results_dir)
        if common.out is not None:
            from ulmlpv.experiments.outputs import check_out_dir

            common.out = check_out_dir(common.out)
        if common.scheduler is not None:
            from ulmlpv.experiments.parallel import check_scheduler

            check_scheduler(common.scheduler, common.backend)
        if common.output is not None:
            from ulmlpv.experiments.outputs import check_output_file

            common.output = check_output_file(common.output, loaded.inputs)
    except UlmlpvError as exc:
        for sig, h in old.items():
            signal.signal(sig, h)
        _emit_error(common.fmt, exc.exit_code, exc.render())
        raise typer.Exit(exc.exit_code) from None

    try:
        record = RunRecord(results_dir, command, sys.argv[1:])
        state["record"] = record
        _fill_record(record, scenario, loaded)
        ctx = _context(common, loaded, results_dir, record)
        from ulmlpv.experiments.live import board

        with board(enabled=not common.quiet and sys.stderr.isatty()) as live_folder:
            state["live"] = live_folder  # removed by the interrupt handler, which exits at once
            if command not in ("identify", "tune-alpha"):  # tune-alpha searches alpha itself
                from ulmlpv.experiments.alpha import resolve_alpha

                loaded, choice = resolve_alpha(ctx, loaded)
                if choice is not None:  # the record's config is what the command ran with
                    _fill_record(record, scenario, loaded)
                    record.set(alpha_auto=choice.record())
            result = body(ctx, loaded) or {}
        report = _publish(command, ctx, results_dir, common.out)
        record.finish("ok", exit_code=result.get("exit_code", EXIT_OK))
        _print_result(command, common.fmt, ctx, record, result, report)
        code = result.get("exit_code", EXIT_OK)
    except KeyboardInterrupt:  # raised by a library that installs its own SIGINT handling
        code = EXIT_INTERRUPTED
        _finish(record, "interrupted", "interrupted by SIGINT", code)
        _emit_error(common.fmt, code, "interrupted; completed stages are cached, rerun to continue")
    except UlmlpvError as exc:
        code = _report_error(exc, record, common.fmt)
    except MemoryError:  # like a full disk: the machine's limit, named, not a bug
        code = EXIT_USAGE
        why = ("out of memory: the run needs more than this machine (or its ulimit) gives it; use shorter "
               "profiles (simulation.max_profile_s), fewer runs or fewer --jobs")
        _finish(record, "failed", why, code)
        _emit_error(common.fmt, code, why, str(record.path) if record else None)
    except Exception as exc:  # a full or read-only results folder, or a bug (traceback to the run folder)
        why = _write_failure(exc, results_dir) if isinstance(exc, OSError) else None
        if why is not None:
            code = EXIT_USAGE
            _finish(record, "failed", why, code)
            _emit_error(common.fmt, code, why, str(record.path) if record else None)
            raise typer.Exit(code) from None
        code = _report_bug(exc, record, common.fmt)
    finally:
        for sig, h in old.items():
            signal.signal(sig, h)
    if code != EXIT_OK:
        raise typer.Exit(code)


def _publish(command: str, ctx, results_dir: Path, out: Path | None) -> Path | None:
    """``results/latest/<command>``, the ``--out`` copies; returns the report path (stdout's last line)."""
    from ulmlpv.experiments.outputs import copy_outputs, link_latest, report_path

    report = report_path(command, ctx.outcomes)
    link_latest(command, ctx.outcomes, results_dir)
    if out is not None:
        copy_outputs(command, ctx.outcomes, out)
        if report is not None and (out / report.name).is_file():
            report = out / report.name
    return report


def _load_checked(command: str, scenario: Path, common: _Common, results_dir: Path):
    """The loaded scenario, pre-flighted: every cheap check passes before anything is written."""
    from ulmlpv.config.loader import load_scenario
    from ulmlpv.experiments.preflight import preflight

    loaded = load_scenario(scenario, common.overrides, labels=common.labelled())
    preflight(loaded, command, results_dir, robustness=common.robustness)
    return loaded


def _fill_record(record, scenario: Path, loaded) -> None:
    """Write the scenario, its inputs, overrides, seed and resolved config into the run record."""
    from ulmlpv.experiments.inputs import records

    record.set(
        scenario=str(scenario),
        inputs=records(loaded),
        overrides=loaded.overrides,
        seed=loaded.scenario.seed,
        config=loaded.scenario.model_dump(mode="json"),
    )


def _context(common: _Common, loaded, results_dir: Path, record):
    """The stages' context from the command's options."""
    from ulmlpv.experiments.runs import Context

    return Context(
        results_dir=results_dir,
        force=common.force,
        use_cache=not common.no_cache,
        jobs=common.jobs,
        seed=loaded.scenario.seed,
        quiet=common.quiet,
        backend=common.backend,
        scheduler=common.scheduler,
        record=record,
    )


def _report_error(exc: UlmlpvError, record, fmt: Format) -> int:
    """Record and print an error ulmlpv raised on purpose; returns its exit code."""
    code = exc.exit_code
    message = exc.render()
    if exc.details.get("traceback"):  # a user plant's fault: its traceback goes to the run folder
        tb_path = _save_traceback(record, exc.details["traceback"])
        if tb_path is not None:
            message += f"\n  the plant's traceback: {tb_path}"
    _finish(record, "failed", message, code)
    _emit_error(fmt, code, message, str(record.path) if record else None)
    return code


def _report_bug(exc: Exception, record, fmt: Format) -> int:
    """Record and print an unexpected error (its traceback to the run folder); returns its exit code."""
    code = exit_code_for(exc)
    tb_path = _save_traceback(record, traceback.format_exc())
    _finish(record, "failed", f"internal error: {type(exc).__name__}: {exc}", code)
    _emit_error(fmt, code, f"internal error ({type(exc).__name__}: {exc}); traceback in {tb_path}; please report it",
                str(record.path) if record else None)
    return code


def _rendered(data: dict, text: str, markdown: str, table: dict | None = None) -> dict:
    """A command's result for :func:`_print_result`: its JSON fields plus its renderings."""
    out = {**data, "text": text, "markdown": markdown}
    if table is not None:
        out["table"] = table
    return out


def _print_result(command: str, fmt: Format, ctx, record, result: dict, report: Path | None = None) -> None:
    """Print a command's result on stdout in the requested format; in table and md formats the
    report path is the last line."""
    from ulmlpv.io import to_jsonable
    from ulmlpv.report.rich import print_rich
    from ulmlpv.report.stages import stages_markdown, stages_text

    stages = [o.as_json() for o in ctx.outcomes]
    if fmt is Format.json:
        out = {
            "status": "ok" if result.get("exit_code", 0) == 0 else "gate_failed",
            "command": command,
            "run_record": str(record.path),
            "report": str(report) if report is not None else None,
            "stages": stages,
        }
        out.update({k: v for k, v in result.items() if k not in ("text", "markdown", "exit_code", "table")})
        print(json.dumps(to_jsonable(out), allow_nan=False))  # the one rule: non-finite -> null
        return
    if fmt is Format.md:
        print(result.get("markdown") or stages_markdown(stages))
    elif result.get("table") and sys.stdout.isatty():
        print_rich(result["table"])
    else:
        print(result.get("text") or stages_text(stages))
    if report is not None:
        print(report)


# ----------------------------------------------------------------------------- commands
@app.command(help="Synthesise and verify the LPV+ULM and LPV-only controllers of a scenario: identifies the nominal "
                  "model first, then one polytopic H-infinity design each, verified at every vertex and inside the "
                  "box. Writes controller.npz/.mat, verification.json, summary.json and design.png per design into "
                  "results/cache/<key>/ (results/latest/synth links the LPV+ULM one). Cold on scenarios/paper.yaml: "
                  "about 30 s on 2 cores.",
             epilog="\b\nExample:\n  ulmlpv synth scenarios/paper.yaml -j 2 --out designs/")
@_stage_command()
def synth(
    scenario: ScenarioArg,
    *,
    common: _Common,
):
    """``ulmlpv synth``: the identify and synth stages of a scenario.

    Parameters
    ----------
    scenario : Path
        The scenario YAML file.
    common : _Common
        The options every stage command shares (:class:`_Common`).
    """
    from ulmlpv.experiments.stages import synth_stage
    from ulmlpv.report.stages import synth_markdown, synth_text

    def body(ctx, loaded):
        syn = synth_stage(ctx, loaded)
        return _rendered(syn.to_dict(), synth_text(syn.summary, syn.paths), synth_markdown(syn.summary))

    _run_stage_command("synth", scenario, common, body)


@app.command("export-fmu", help="Export a controller of the scenario as an FMI 2.0 co-simulation source FMU in C, "
                               "with no Python at run time: the design, its run-time settings, the actuation layer and "
                               "the nominal feedforward as static data, compiled for linux64 when a C compiler is "
                               "present (sources always included), then checked bit for bit against the in-process "
                               "controller on a recorded closed-loop run. Writes <controller>.fmu and export.json into "
                               "results/cache/<key>/ (and --out DIR). Needs pip install 'ulmlpv[fmi]'; about 1 s "
                               "after synth.",
             epilog="\b\nExample:\n  ulmlpv export-fmu scenarios/paper.yaml --controller lpv_ulm --out fmus/")
@_stage_command()
def export_fmu(
    scenario: ScenarioArg,
    controller: Annotated[str, typer.Option("--controller", "--design", metavar="NAME",
                                            help="lpv_ulm, lpv_only, lpv_ff, lpv_2dof or ip")] = "lpv_ulm",
    *,
    common: _Common,
):
    """``ulmlpv export-fmu``: the identify, synth and export-fmu stages of a scenario.

    Parameters
    ----------
    scenario : Path
        The scenario YAML file.
    controller : str
        ``--controller`` (``--design``): which controller.
    common : _Common
        The options every stage command shares (:class:`_Common`).
    """
    from ulmlpv.experiments.export import check_exportable, export_stage
    from ulmlpv.report.stages import export_markdown, export_text

    try:
        check_exportable(controller)
    except UlmlpvError as exc:
        _emit_error(common.fmt, exc.exit_code, exc.render())
        raise typer.Exit(exc.exit_code) from None

    def body(ctx, loaded):
        o = export_stage(ctx, loaded, controller)
        return _rendered(dict(o.summary), export_text(o.summary, o.path), export_markdown(o.summary, o.path))

    _run_stage_command("export-fmu", scenario, common, body)


@app.command(help="Identify the nominal model on the scenario's plant: throttle and brake step tests, then the "
                  "settled force map on a chassis-dyno bench (cached; writes nominal.json into results/cache/<key>/, "
                  "and to -o FILE). About 10 s for the built-in vehicle.",
             epilog="\b\nExample:\n  ulmlpv identify scenarios/paper.yaml -o nominal.json")
@_stage_command(out=False)
def identify(
    scenario: ScenarioArg,
    output: Annotated[Path | None, typer.Option("--output", "-o", help="also write the nominal JSON here")] = None,
    *,
    common: _Common,
):
    """``ulmlpv identify``: the identify stage, its nominal file copied to ``--output``.

    Parameters
    ----------
    scenario : Path
        The scenario YAML file.
    output : Path, optional
        ``--output``: a file or folder to copy ``nominal.json`` to.
    common : _Common
        The options every stage command shares (:class:`_Common`).
    """
    from ulmlpv.experiments.stages import identify_command
    from ulmlpv.report.stages import identify_markdown, identify_text

    def body(ctx, loaded):
        r = identify_command(ctx, loaded, common.output)
        return _rendered(r.to_dict(), identify_text(r.summary, r.nominal_file),
                         identify_markdown(r.summary, r.nominal_file))

    common.output = output
    _run_stage_command("identify", scenario, common, body)


@app.command(help="Run the scenario's controllers on its reference profiles (or on --profile files), after the "
                  "syntheses they need. Writes runs.json, timeseries.parquet (every logged signal) and figures into "
                  "results/cache/<key>/ (results/latest/simulate). Cold on scenarios/paper.yaml: about 40 s with "
                  "-j 2 on 2 cores.",
             epilog="\b\nExample:\n  ulmlpv simulate scenarios/paper.yaml --profile ulmlpv/data/drive-cycles/udds.csv")
@_stage_command()
def simulate(
    scenario: ScenarioArg,
    profile: ProfileOpt = None,
    *,
    common: _Common,
):
    """``ulmlpv simulate``: the simulate stage (and the stages it builds on).

    Parameters
    ----------
    scenario : Path
        The scenario YAML file.
    profile : list of Path, optional
        ``--profile``: ``t_s,v_kmh`` CSV files to run on instead of the scenario's profiles.
    common : _Common
        The options every stage command shares (:class:`_Common`).
    """
    from ulmlpv.experiments.stages import simulate_stage
    from ulmlpv.report.stages import simulate_markdown, simulate_text

    def body(ctx, loaded):
        sim = simulate_stage(ctx, loaded)
        return _rendered(sim.to_dict(), simulate_text(sim.runs, str(sim.simulate.path)), simulate_markdown(sim.runs))

    _add_profiles(common, profile)
    _run_stage_command("simulate", scenario, common, body)


@app.command("tune-alpha", help="Tune alpha: paper Algorithm 1 (descent), a bounded minimiser, or a sweep that draws "
                                "Fig. 2 (--grid; --filter-grid adds the ULM filter's T_i). One cached synthesis per "
                                "alpha. Writes tune.json (a sweep also its J(alpha) figure) into results/cache/<key>/ "
                                "(results/latest/tune-alpha). Cold on scenarios/paper.yaml, --grid -j 2: about 55 s "
                                "on 2 cores.",
             epilog="\b\nExample:\n  ulmlpv tune-alpha scenarios/paper.yaml --grid -j 2")
@_stage_command(parallel=True)
def tune_alpha(
    scenario: ScenarioArg,
    method: Annotated[
        TuneMethod | None, typer.Option("--method", help="the tuning method (default: the scenario's)")
    ] = None,
    grid: Annotated[bool, typer.Option("--grid", help="plain sweep over tune_alpha.grid (paper Fig. 2)")] = False,
    filter_grid: Annotated[
        str | None, typer.Option("--filter-grid", metavar="T1,T2,...",
                                 help="comma-separated T_i values (s) of the ULM filter: the sweep over alpha x T_i "
                                      "(implies --grid)")
    ] = None,
    *,
    common: _Common,
):
    """``ulmlpv tune-alpha``: :func:`ulmlpv.experiments.tuning.tune_alpha`.

    Parameters
    ----------
    scenario : Path
        The scenario YAML file.
    method : TuneMethod, optional
        ``--method``: algorithm1, bounded or grid instead of ``tune_alpha.method``.
    grid : bool
        ``--grid``: the plain sweep over ``tune_alpha.grid`` (wins over ``--method``).
    filter_grid : str, optional
        ``--filter-grid``: T_i values (s) of the ULM filter, comma-separated; sets
        ``tune_alpha.filter_grid`` and the grid method.
    common : _Common
        The options every stage command shares (:class:`_Common`).
    """
    from ulmlpv.experiments.tuning import tune_alpha as run_tune_alpha
    from ulmlpv.report.tuning import tune_alpha_markdown, tune_alpha_text

    def body(ctx, loaded):
        r = run_tune_alpha(ctx, loaded)
        return _rendered(r.to_dict(), tune_alpha_text(r.summary), tune_alpha_markdown(r.summary))

    if filter_grid:
        common.add(f"tune_alpha.filter_grid=[{filter_grid}]")
    if grid or filter_grid:
        common.add("tune_alpha.method=grid")
    elif method:
        common.add(f"tune_alpha.method={getattr(method, 'value', method)}")
    _run_stage_command("tune-alpha", scenario, common, body)


@app.command(help="Compare LPV+ULM with its baselines on the same profiles and noise: first tunes each LPV "
                  "baseline's weights (compare.tuned_baselines) and synthesises every controller it needs (11 on "
                  "scenarios/paper.yaml), then runs them all; --runs N random profiles, and each drive cycle N times "
                  "over noise seeds. Writes report.md, compare.json, runs.csv/.parquet and figures into "
                  "results/cache/<key>/ (results/latest/compare); the report path is the last line on stdout. Cold "
                  "on scenarios/paper.yaml: about 1.5 min on 2 cores, about a second from the cache.",
             epilog="\b\nExamples:\n  ulmlpv compare scenarios/paper.yaml --out report/\n"
                    "  ulmlpv compare scenarios/paper.yaml --seed 1 --robustness -j 2")
@_stage_command(parallel=True)
def compare(
    scenario: ScenarioArg,
    runs: Annotated[int | None, typer.Option("--runs", metavar="N", min=1,
                                             help="number of seeded random profiles")] = None,
    profile: ProfileOpt = None,
    fail_below: Annotated[
        float | None, typer.Option("--fail-below", metavar="PCT",
                                   help="exit 1 if the MAE reduction vs LPV-only is below PCT")
    ] = None,
    robustness: Annotated[
        bool, typer.Option("--robustness", help="also run the robustness cases (truth plant changed, models fixed)")
    ] = False,
    *,
    common: _Common,
):
    """``ulmlpv compare``: :func:`ulmlpv.experiments.compare.compare`.

    Parameters
    ----------
    scenario : Path
        The scenario YAML file.
    runs : int, optional
        ``--runs``: seeded random profiles (``compare.runs``), and repeats of each drive cycle.
    profile : list of Path, optional
        ``--profile``: ``t_s,v_kmh`` CSV files to run on instead of the scenario's profiles.
    fail_below : float, optional
        ``--fail-below``: exit 1 when the MAE reduction against LPV-only (%) is below it.
    robustness : bool
        ``--robustness``: also run the robustness cases.
    common : _Common
        The options every stage command shares (:class:`_Common`).
    """
    from ulmlpv.experiments.compare import compare as run_compare
    from ulmlpv.report.compare import rich_table, table_text
    from ulmlpv.report.robustness import robustness_markdown

    def body(ctx, loaded):
        r = run_compare(ctx, loaded, fail_below=fail_below, robustness=robustness)
        data = r.to_dict()
        text, markdown = table_text(data), r.report
        if r.robustness is not None:
            text += "\n\n" + robustness_markdown(r.robustness)
            markdown += "\n\n" + robustness_markdown(r.robustness)
        return _rendered(data, text, markdown, rich_table(data))

    _add_profiles(common, profile)
    if profile and runs is None:
        common.add("compare.runs=0", _profile_label(profile))  # --profile alone: only the given files
    if runs is not None:
        common.add(f"compare.runs={runs}", f"--runs {runs}")
    common.robustness = robustness
    _run_stage_command("compare", scenario, common, body)


def _profile_label(profile: list[Path]) -> str:
    """How ``--profile`` was typed (error messages about its overrides name it)."""
    return " ".join(f"--profile {p}" for p in profile)


def _add_profiles(common: _Common, profile: list[Path] | None) -> None:
    """The overrides of ``--profile``: the files as ``simulation.files``, no random profiles."""
    if profile:
        common.add("simulation.files=" + json.dumps([str(p) for p in profile]), _profile_label(profile))
        common.add("simulation.random.count=0", _profile_label(profile))


@app.command("tune-baseline", help="Tune each LPV baseline's weights (W_z1 corner, W_z2 level, pole-region radius) "
                                   "for its own MAE under a pedal-activity cap, on the tuning profiles (tune_baseline "
                                   "section), searching every axis given more than one value until each choice is "
                                   "interior; every point a cached synthesis (10 on scenarios/paper.yaml). A cap no "
                                   "point meets is exit 3 unless tune_baseline.cap_unmet says otherwise. Writes "
                                   "tune_baseline.json and pareto.png (MAE against pedal activity) into "
                                   "results/cache/<key>/ (results/latest/tune-baseline). Cold on scenarios/paper.yaml, "
                                   "-j 2: about 1.5 min on 2 cores.",
             epilog="\b\nExample:\n  ulmlpv tune-baseline scenarios/paper.yaml -j 2")
@_stage_command(parallel=True)
def tune_baseline(
    scenario: ScenarioArg,
    *,
    common: _Common,
):
    """``ulmlpv tune-baseline``: :func:`ulmlpv.experiments.baselines.tune_baseline`.

    Parameters
    ----------
    scenario : Path
        The scenario YAML file.
    common : _Common
        The options every stage command shares (:class:`_Common`).
    """
    from ulmlpv.experiments.baselines import tune_baseline as run_tune_baseline
    from ulmlpv.report.tuning import tune_baseline_markdown, tune_baseline_text

    def body(ctx, loaded):
        r = run_tune_baseline(ctx, loaded)
        return _rendered(r.to_dict(), tune_baseline_text(r.summary), tune_baseline_markdown(r.summary))

    _run_stage_command("tune-baseline", scenario, common, body)


# ----------------------------------------------------------------------------- config
@config_app.command("show", help="Print the fully resolved scenario (defaults, extends and overrides applied).")
def config_show(
    scenario: ScenarioArg,
    set_: SetOpt = None,
    seed: SeedOpt = None,
    fmt: Annotated[str, typer.Option("--format", help="yaml | json")] = "yaml",
):
    """``ulmlpv config show``.

    Parameters
    ----------
    scenario : Path
        The scenario YAML file.
    set_ : list of str, optional
        ``--set dotted.key=value`` overrides.
    seed : int, optional
        ``--seed``: the root seed instead of the scenario's.
    fmt : str
        ``--format``: yaml or json.
    """
    from ulmlpv.config.loader import load_scenario

    overrides = list(set_ or []) + ([f"seed={seed}"] if seed is not None else [])
    labels = {f"seed={seed}": f"--seed {seed}"} if seed is not None else {}
    try:
        loaded = load_scenario(scenario, overrides, labels=labels)
    except ConfigError as exc:
        _emit_error(Format.json if fmt == "json" else Format.table, exc.exit_code, exc.render())
        raise typer.Exit(exc.exit_code) from None
    data = loaded.scenario.model_dump(mode="json")
    if fmt == "json":
        print(json.dumps(data, indent=1))
    else:
        import yaml

        print(yaml.safe_dump(data, sort_keys=False), end="")


# ----------------------------------------------------------------------------- cache and runs
def _results_root(results_dir: Path | None, fmt: Format, sub: str) -> Path:
    """The results folder; it, or its ``sub`` folder, not being a folder is an error (exit 2)."""
    from ulmlpv.experiments.runs import default_results_dir

    root = results_dir or default_results_dir()
    for p in (root, root / sub):
        if p.exists() and not p.is_dir():
            _emit_error(fmt, EXIT_USAGE, f"results folder {root}: {p} is not a folder")
            raise typer.Exit(EXIT_USAGE)
    return root


def _cache(results_dir: Path | None, fmt: Format = Format.table):
    """The cache of a results folder; a results path that is not a folder is an error (exit 2)."""
    from ulmlpv.experiments.artefacts import STAGE_FILES
    from ulmlpv.experiments.cache import Cache

    return Cache(_results_root(results_dir, fmt, "cache") / "cache", required=STAGE_FILES)


@cache_app.command("ls", help="List cache entries: stage, key, created, size.")
def cache_ls(results_dir: ResultsOpt = None, fmt: FormatOpt = Format.table):
    """``ulmlpv cache ls``.

    Parameters
    ----------
    results_dir : Path, optional
        ``--results-dir``: the results folder whose cache to list.
    fmt : Format
        ``--format``: a table, or JSON.
    """
    from ulmlpv.report.stages import columns

    entries = _cache(results_dir, fmt).entries()
    rows = []
    for e in entries:
        files = e.meta.get("files")
        size = sum(f.get("size", 0) for f in files.values() if isinstance(f, dict)) if isinstance(files, dict) else 0
        rows.append({"stage": str(e.stage), "key": e.key, "created": e.meta.get("created"), "bytes": size})
    if fmt is Format.json:
        print(json.dumps({"status": "ok", "entries": rows}))
    else:
        print(columns(["stage", "key", "created", "bytes"],
                       [[r["stage"], r["key"][:12], r["created"] or "?", r["bytes"]] for r in rows]))
        print(f"{len(rows)} entries", file=sys.stderr)


@cache_app.command("verify", help="Re-hash every entry against its meta.json and the files its stage writes "
                                   "(exit 1 if any are corrupt).")
def cache_verify(
    results_dir: ResultsOpt = None,
    fmt: FormatOpt = Format.table,
    remove: Annotated[bool, typer.Option("--remove", help="move corrupt entries aside")] = False,
):
    """``ulmlpv cache verify``.

    Parameters
    ----------
    results_dir : Path, optional
        ``--results-dir``: the results folder whose cache to verify.
    fmt : Format
        ``--format``: a summary, or JSON.
    remove : bool
        ``--remove``: move the corrupt entries aside (``cache/.corrupt``).
    """
    cache = _cache(results_dir, fmt)
    rep = cache.verify()
    if remove:
        for key, _ in rep.corrupt:
            cache._quarantine(key)
    if fmt is Format.json:
        print(
            json.dumps(
                {
                    "status": "ok" if not rep.corrupt else "corrupt",
                    "ok": len(rep.ok),
                    "corrupt": [{"key": k, "reason": r} for k, r in rep.corrupt],
                    "incomplete": rep.incomplete,
                    "leftovers": rep.leftovers,
                }
            )
        )
    else:
        print(f"{len(rep.ok)} ok, {len(rep.corrupt)} corrupt, {len(rep.incomplete)} incomplete, "
              f"{rep.leftovers} leftover temporary folders of interrupted writers (never loaded)")
        for k, r in rep.corrupt:
            print(f"corrupt {k[:12]}: {r}")
        for k in rep.incomplete:
            print(f"incomplete {k[:12]} (no meta.json; never loaded)")
    if rep.corrupt:
        raise typer.Exit(1)


@cache_app.command("clear", help="Remove cache entries (all, or one stage's); entries a running command uses are kept.")
def cache_clear(
    results_dir: ResultsOpt = None,
    stage: Annotated[
        str | None, typer.Option("--stage", help="only this stage's entries (synth: every synthesis)")
    ] = None,
    fmt: FormatOpt = Format.table,
):
    """``ulmlpv cache clear``.

    Parameters
    ----------
    results_dir : Path, optional
        ``--results-dir``: the results folder whose cache to clear.
    stage : str, optional
        ``--stage``: only this stage's entries (:func:`ulmlpv.experiments.artefacts.stages_matching`).
    fmt : Format
        ``--format``: a line, or JSON.
    """
    from ulmlpv.experiments.artefacts import STAGE_FILES, stages_matching

    stages = None
    if stage is not None:
        stages = stages_matching(stage)
        if not stages:
            known = ", ".join(dict.fromkeys(["synth", "tune", *STAGE_FILES]))
            _emit_error(fmt, EXIT_USAGE, f"cache clear --stage {stage!r}: unknown stage; known: {known}")
            raise typer.Exit(EXIT_USAGE)
    n, kept = _cache(results_dir, fmt).clear(stages)
    if fmt is Format.json:
        print(json.dumps({"status": "ok", "removed": n, "kept_in_use": kept}))
    else:
        print(f"removed {n} entries" + (f"; kept {kept} in use by a running command" if kept else ""))


@runs_app.command("list", help="List the runs of a results folder, oldest first: id, command, status, start, "
                                "wall time, stages (cache hits). Example: ulmlpv runs list --last 5")
def runs_list(
    results_dir: ResultsOpt = None,
    fmt: FormatOpt = Format.table,
    last: Annotated[int | None, typer.Option("--last", metavar="N", min=1, help="only the N newest runs")] = None,
):
    """``ulmlpv runs list``.

    Parameters
    ----------
    results_dir : Path, optional
        ``--results-dir``: the results folder whose runs to list.
    fmt : Format
        ``--format``: a table, or JSON.
    last : int, optional
        ``--last``: only the newest ``last`` runs.
    """
    from ulmlpv.experiments.runs import list_runs
    from ulmlpv.report.stages import columns

    runs = list_runs(_results_root(results_dir, fmt, "runs"))
    if last is not None:
        runs = runs[-last:]
    if fmt is Format.json:
        rows = [{"id": r.id, "command": r.command, "status": r.status, "started": r.started, "seconds": r.seconds,
                 "exit_code": r.exit_code, "stages": r.stages, "cache_hits": r.cache_hits, "record": str(r.path)}
                for r in runs]
        print(json.dumps({"status": "ok", "runs": rows}))
        return
    print(columns(["id", "command", "status", "started", "seconds", "stages", "hits"],
                  [[r.id, r.command, r.status, r.started, "-" if r.seconds is None else round(float(r.seconds), 1),
                    r.stages, r.cache_hits] for r in runs]))
    print(f"{len(runs)} runs", file=sys.stderr)


@runs_app.command("show", help="Show one run: its command line, status, versions and stages with their keys, "
                                "cache hits and folders. RUN_ID is an id, a unique prefix of one, or 'latest'. "
                                "Example: ulmlpv runs show latest")
def runs_show(
    run_id: Annotated[str, typer.Argument(metavar="RUN_ID", help="a run id, a unique prefix of one, or latest")],
    results_dir: ResultsOpt = None,
    fmt: FormatOpt = Format.table,
):
    """``ulmlpv runs show``.

    Parameters
    ----------
    run_id : str
        The run's id, a unique prefix of it, or ``latest``.
    results_dir : Path, optional
        ``--results-dir``: the results folder.
    fmt : Format
        ``--format``: a summary, or the record as JSON.
    """
    from ulmlpv.experiments.runs import load_run
    from ulmlpv.report.stages import columns

    try:
        data = load_run(_results_root(results_dir, fmt, "runs"), run_id)
    except ConfigError as exc:
        _emit_error(fmt, EXIT_USAGE, str(exc))
        raise typer.Exit(EXIT_USAGE) from None
    if fmt is Format.json:
        print(json.dumps({"status": "ok", "run": data}))
        return
    versions = data.get("versions") or {}
    lines = [
        f"run       {data.get('id')}",
        f"command   ulmlpv {' '.join(str(a) for a in data.get('argv') or [data.get('command', '?')])}",
        f"status    {data.get('status')}" + (f" ({data['reason']})" if data.get("reason") else "")
        + (f", exit {data['exit_code']}" if data.get("exit_code") is not None else ""),
        f"started   {data.get('started')}" + (f", finished {data['finished']}" if data.get("finished") else "")
        + (f", {data['seconds']:.1f} s" if isinstance(data.get("seconds"), (int, float)) else ""),
        f"commit    {data.get('git_commit') or 'unknown'}",
        "versions  " + ", ".join(f"{k} {v}" for k, v in versions.items()),
    ]
    print("\n".join(lines))
    stages = [s for s in data.get("stages") or [] if isinstance(s, dict)]
    if stages:
        print()
        print(columns(["stage", "key", "cache", "seconds", "folder"],
                      [[s.get("stage", "?"), str(s.get("key", ""))[:12], "hit" if s.get("cache_hit") else "computed",
                        round(float(s.get("seconds") or 0.0), 2), s.get("path", "")] for s in stages]))


def version_callback(value: bool):
    """``--version``: print the version and exit.

    Parameters
    ----------
    value : bool
        Whether ``--version`` was given.
    """
    if value:
        print(f"ulmlpv {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: Annotated[
        bool, typer.Option("--version", callback=version_callback, is_eager=True, help="print the version")
    ] = False,
):
    """LPV H-infinity control with an error-based ultra-local model."""


def _is_click_error(exc: BaseException) -> bool:
    """A click/typer usage error (typer ships its own copy of click, so test by shape)."""
    return hasattr(exc, "format_message") and hasattr(exc, "show") and isinstance(getattr(exc, "exit_code", None), int)


def _wants_json(argv: list[str]) -> bool:
    """Whether the command line asks for ``--format json`` (read before typer parses it)."""
    for i, a in enumerate(argv):
        if a == "--format" and i + 1 < len(argv) and argv[i + 1] == "json":
            return True
        if a == "--format=json":
            return True
    return False


def main() -> None:
    """The console entry point: exit codes as documented; with ``--format json`` one JSON
    object on stdout on every exit, usage errors included."""
    as_json = _wants_json(sys.argv[1:])
    try:
        code = app(standalone_mode=False)
    except typer.Abort:
        print("error: interrupted", file=sys.stderr)
        if as_json:
            print(json.dumps({"status": "error", "exit_code": EXIT_INTERRUPTED, "error": "interrupted"}))
        sys.exit(EXIT_INTERRUPTED)
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        if as_json:
            print(json.dumps({"status": "error", "exit_code": EXIT_INTERRUPTED, "error": "interrupted"}))
        sys.exit(EXIT_INTERRUPTED)
    except Exception as exc:
        if _is_click_error(exc):
            exc.show()  # --runs 0, --jobs 0, an unknown option, ...: usage on stderr as click prints it
            if as_json:
                print(json.dumps({"status": "error", "exit_code": exc.exit_code, "error": exc.format_message()}))
            sys.exit(exc.exit_code)
        # last resort: never a traceback on the terminal
        print(f"error: internal error ({type(exc).__name__}: {exc})", file=sys.stderr)
        if as_json:
            print(json.dumps({"status": "error", "exit_code": EXIT_INTERNAL, "error": f"internal error: {exc}"}))
        sys.exit(EXIT_INTERNAL)
    sys.exit(code if isinstance(code, int) else EXIT_OK)
