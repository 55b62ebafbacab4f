"""Run records and the stage runner.

Every invocation writes ``<results>/runs/<id>/run.json``: the resolved
config, overrides, command line, git commit, package versions, seed, per-stage
keys and cache hits, timings and status (``running`` -> ``ok`` | ``failed`` |
``interrupted``, with the reason). The record is rewritten atomically at each
change, so a killed run leaves a readable record that says ``running``.
"""

from __future__ import annotations

import json
import logging
import os
import platform
import subprocess
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any

from ulmlpv import __version__
from ulmlpv.errors import ConfigError
from ulmlpv.experiments.artefacts import STAGE_FILES
from ulmlpv.experiments.cache import Cache, cache_key
from ulmlpv.io import write_json
from ulmlpv.synthesis.blas_threads import openblas_kernels

RESULTS_ENV = "ULMLPV_RESULTS_DIR"

#: The logger of the stages' progress lines and warnings (and of the runs' plain progress lines).
LOGGER = "ulmlpv.experiments"


def default_results_dir() -> Path:
    """The results folder: ``$ULMLPV_RESULTS_DIR``, else ``results/``."""
    return Path(os.environ.get(RESULTS_ENV, "results"))


def _git_commit() -> str | None:
    root = Path(__file__).resolve().parents[2]
    try:
        out = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None if out.returncode == 0 else None


def _versions() -> dict[str, str]:
    out = {"python": platform.python_version(), "ulmlpv": __version__}
    for name in ("numpy", "scipy", "cvxpy", "clarabel", "control", "numba", "pydantic", "pandas"):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            pass
    # the BLAS kernels change the last digits of a solve (ulmlpv.blas_kernel)
    out["openblas_kernel"] = ",".join(openblas_kernels())
    return out


@dataclass
class StageOutcome:
    """What one stage produced: where, under which key, and whether it was reused."""

    stage: str
    key: str
    path: Path
    cache_hit: bool
    seconds: float
    summary: dict = field(default_factory=dict)

    def as_json(self) -> dict:
        """The outcome as JSON-ready data (the run record's and the CLI's ``stages`` entries)."""
        return {
            "stage": self.stage,
            "key": self.key,
            "path": str(self.path),
            "cache_hit": self.cache_hit,
            "seconds": round(self.seconds, 4),
            "summary": self.summary,
        }


@dataclass(frozen=True)
class StageResult:
    """What a command that ends in one stage produced: that stage's summary and its folder.

    Parameters
    ----------
    summary : dict
        The stage's summary (its JSON document).
    artefacts : str
        The stage's folder.
    """

    summary: dict
    artefacts: str

    @classmethod
    def of(cls, outcome: StageOutcome) -> StageResult:
        """The result of a stage's outcome.

        Parameters
        ----------
        outcome : StageOutcome
            The stage's outcome.
        """
        return cls(dict(outcome.summary), str(outcome.path))

    def to_dict(self) -> dict:
        """The result as JSON-ready data (the CLI's ``--format json`` fields)."""
        return {**self.summary, "artefacts": self.artefacts}


class RunRecord:
    """The run record of one invocation, kept on disk as it progresses."""

    def __init__(self, results_dir: Path, command: str, argv: list[str]):
        stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
        self.id = f"{stamp}-{command}-{uuid.uuid4().hex[:6]}"
        self.path = results_dir / "runs" / self.id / "run.json"
        self._t0 = time.perf_counter()
        self.data: dict[str, Any] = {
            "id": self.id,
            "command": command,
            "argv": argv,
            "cwd": os.getcwd(),
            "started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "status": "running",
            "git_commit": _git_commit(),
            "versions": _versions(),
            "host": platform.node(),
            "pid": os.getpid(),
            "stages": [],
        }

    def set(self, **kw) -> None:
        """Update fields of the record and save it.

        Parameters
        ----------
        kw : Any
            Field -> value (keywords).
        """
        self.data.update(kw)
        self.save()

    def add_stage(self, outcome: StageOutcome) -> None:
        """Append a stage's outcome to the record and save it.

        Parameters
        ----------
        outcome : StageOutcome
            The stage's outcome.
        """
        self.data["stages"].append(outcome.as_json())
        self.save()

    def finish(self, status: str, reason: str | None = None, exit_code: int = 0) -> None:
        """Close the record with its status, reason and exit code, and save it.

        Parameters
        ----------
        status : str
            ``ok``, ``failed`` or ``interrupted``.
        reason : str, optional
            Why it failed or was interrupted.
        exit_code : int
            The command's exit code.
        """
        self.data.update(
            status=status,
            reason=reason,
            exit_code=exit_code,
            finished=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            seconds=round(time.perf_counter() - self._t0, 4),
        )
        self.save()

    def save(self) -> None:
        """Write ``run.json`` atomically."""
        write_json(self.path, self.data)


@dataclass(frozen=True)
class RunInfo:
    """One run record as listed by ``ulmlpv runs list``.

    Parameters
    ----------
    id : str
        The run's id (``<UTC stamp>-<command>-<6 hex>``).
    command : str
        The command that ran (``compare``, ``synth``, ...).
    status : str
        ``running``, ``ok``, ``failed`` or ``interrupted``.
    started : str
        Start time, UTC ISO 8601.
    seconds : float or None
        Wall time (s); None while running or when the run was killed.
    exit_code : int or None
        The command's exit code; None while running.
    stages : int
        Stages recorded.
    cache_hits : int
        Of which served from the cache.
    path : Path
        The record's ``run.json``.
    """

    id: str
    command: str
    status: str
    started: str
    seconds: float | None
    exit_code: int | None
    stages: int
    cache_hits: int
    path: Path

    @classmethod
    def of(cls, data: dict, path: Path) -> RunInfo:
        """The listing of a record's data (missing fields read as unknown).

        Parameters
        ----------
        data : dict
            The record (``run.json``).
        path : Path
            Where it was read from.
        """
        stages = data.get("stages") if isinstance(data.get("stages"), list) else []
        return cls(
            id=str(data.get("id", path.parent.name)),
            command=str(data.get("command", "?")),
            status=str(data.get("status", "?")),
            started=str(data.get("started", "?")),
            seconds=data.get("seconds"),
            exit_code=data.get("exit_code"),
            stages=len(stages),
            cache_hits=sum(1 for s in stages if isinstance(s, dict) and s.get("cache_hit")),
            path=path,
        )


def _read_record(path: Path) -> dict | None:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def list_runs(results_dir: Path) -> list[RunInfo]:
    """The run records of a results folder, oldest first.

    Records that cannot be read (a folder without ``run.json``, a file that is not
    JSON) are skipped; a missing ``runs/`` folder lists nothing.

    Parameters
    ----------
    results_dir : Path
        The results folder.

    Returns
    -------
    list of RunInfo
        Sorted by start time, then id.

    Examples
    --------
    >>> from pathlib import Path
    >>> list_runs(Path("no-such-results-folder"))
    []
    """
    root = results_dir / "runs"
    if not root.is_dir():
        return []
    out = []
    for d in root.iterdir():
        rec = d / "run.json"
        data = _read_record(rec) if rec.is_file() else None
        if data is not None:
            out.append(RunInfo.of(data, rec))
    return sorted(out, key=lambda r: (r.started, r.id))


def load_run(results_dir: Path, run_id: str) -> dict:
    """The full record of one run, by id or by a prefix unique among the runs (``latest``: the newest).

    Parameters
    ----------
    results_dir : Path
        The results folder.
    run_id : str
        The id, a unique prefix of it, or ``latest``.

    Returns
    -------
    dict
        The record (``run.json``) as written.

    Raises
    ------
    ConfigError
        When no run, or more than one, matches (exit 2).
    """
    runs = list_runs(results_dir)
    if run_id == "latest":
        matches = runs[-1:]
    else:
        exact = [r for r in runs if r.id == run_id]
        matches = exact or [r for r in runs if r.id.startswith(run_id)]
    if not matches:
        known = f"; the newest is {runs[-1].id}" if runs else ""
        raise ConfigError(f"no run {run_id!r} in {results_dir / 'runs'} ({len(runs)} runs{known})")
    if len(matches) > 1:
        raise ConfigError(f"run id {run_id!r} matches {len(matches)} runs ({', '.join(r.id for r in matches[:3])}, "
                          "...); give more of the id")
    data = _read_record(matches[0].path)
    assert data is not None
    return data


def _clock(seconds: float) -> str:
    """``m:ss`` (or ``h:mm:ss``) of a duration."""
    m, sec = divmod(int(round(seconds)), 60)
    h, m = divmod(m, 60)
    return f"{h}:{m:02d}:{sec:02d}" if h else f"{m}:{sec:02d}"


@dataclass
class Progress:
    """A command's overall progress over its designs: "design k of n", elapsed time and ETA.

    The command (or its outermost stage) says how many designs it will go through
    (:meth:`plan`, cache hits included); every synthesis stage that finishes is one
    :meth:`step`. The estimate of the time left is the mean time of the designs computed so
    far times the designs left (an upper estimate when some of them are cache hits).
    """

    total: int | None = None
    done: int = 0
    computed: int = 0
    computed_seconds: float = 0.0
    started: float = field(default_factory=time.perf_counter)

    def plan(self, total: int) -> None:
        """Set the number of designs, unless an outer stage already has.

        Parameters
        ----------
        total : int
            Designs the command will go through, cache hits included.
        """
        if self.total is None and total > 0:
            self.total = int(total)

    def extend(self, more: int) -> None:
        """Add designs found along the way (a search's new points) to a planned total.

        Parameters
        ----------
        more : int
            Designs added, cache hits included.
        """
        if self.total is not None and more > 0:
            self.total += int(more)

    def step(self, what: str, hit: bool, seconds: float) -> str:
        """Count one finished design; the progress line to show.

        Parameters
        ----------
        what : str
            The stage (``synth``, ``synth-lpv_only``, ...).
        hit : bool
            Served from the cache.
        seconds : float
            Its own seconds.
        """
        self.done += 1
        if not hit:
            self.computed += 1
            self.computed_seconds += seconds
        total = self.total if self.total is not None and self.total >= self.done else None
        head = f"design {self.done} of {total}" if total else f"design {self.done}"
        line = (f"[{head}] {what} {'from the cache' if hit else f'computed in {seconds:.1f} s'}; "
                f"{_clock(time.perf_counter() - self.started)} elapsed")
        if total and self.computed and total > self.done:
            left = (total - self.done) * self.computed_seconds / self.computed
            line += f", at most about {_clock(left)} left"
        return line


@dataclass
class Context:
    """Everything a stage needs besides its config: where to write and how."""

    results_dir: Path
    force: bool = False
    use_cache: bool = True
    jobs: int = 1
    seed: int | None = None
    quiet: bool = False
    backend: str = "process"
    scheduler: str | None = None
    record: RunRecord | None = None
    outcomes: list[StageOutcome] = field(default_factory=list)
    progress: Progress = field(default_factory=Progress)
    #: Where progress lines and warnings go (:data:`LOGGER`; the library passes ``ulmlpv``'s); the
    #: CLI puts a handler on it that writes them to stderr (INFO, or WARNING with ``--quiet``).
    logger: logging.Logger = field(default_factory=lambda: logging.getLogger(LOGGER))

    @property
    def cache(self) -> Cache:
        return Cache(self.results_dir / "cache", required=STAGE_FILES)

    def log(self, msg: str) -> None:
        """A progress line: ``logger.info``.

        Parameters
        ----------
        msg : str
            The line.
        """
        self.logger.info(msg)

    def warn(self, msg: str) -> None:
        """A warning: ``logger.warning``.

        Parameters
        ----------
        msg : str
            The warning.
        """
        self.logger.warning(msg)

    def run_stage(
        self,
        stage: str,
        config: Any,
        write: Callable[[Path], dict | None],
        *,
        upstream: dict[str, str] | None = None,
        prior_seconds: float = 0.0,
    ) -> StageOutcome:
        """Run (or reuse) one stage. ``write(folder)`` fills the folder and returns a summary.

        With ``use_cache=False`` nothing is read from or written to the cache;
        the artefacts go to the run folder instead. ``prior_seconds`` is work done for
        this stage before the call (the syntheses run together, then publish one by one).

        Parameters
        ----------
        stage : str
            The stage name.
        config : JSON-able
            The stage's cache-key input.
        write : callable
            ``write(folder) -> summary``: fills the folder.
        upstream : dict, optional
            Name -> key of the entries the stage builds on.
        prior_seconds : float
            Work done for this stage before the call (s).
        """
        key = cache_key(stage, config, upstream)
        t0 = time.perf_counter()
        summary_box: dict = {}

        def _write(folder: Path) -> dict:
            summary = write(folder) or {}
            summary_box.update(summary)
            return {"summary": summary, "config": config, "upstream": upstream or {}}

        if self.use_cache:
            entry, hit = self.cache.get_or_compute(key, stage, _write, force=self.force, warn=self.warn)
            path = entry.path
            summary = entry.meta.get("summary", {})
        else:
            assert self.record is not None
            path = self.record.path.parent / stage
            path.mkdir(parents=True, exist_ok=True)
            _write(path)
            hit, summary = False, summary_box
        out = StageOutcome(stage, key, path, hit, time.perf_counter() - t0 + (0.0 if hit else prior_seconds), summary)
        self.log(f"{stage}: {'cache hit' if hit else 'computed'} {key[:12]} ({out.seconds:.2f} s) -> {path}")
        if stage.startswith("synth"):
            self.log(self.progress.step(stage, hit, out.seconds))
        self.outcomes.append(out)
        if self.record is not None:
            self.record.add_stage(out)
        return out
