"""Run records and the stage runner.

Every invocation writes ``<results>/runs/<id>/run.json``: the resolved
config, overrides, command line, git commit, package versions, seed, per-stage
keys and cache hits, timings and status (``running`` -> ``ok`` | ``failed`` |
``interrupted``, with the reason). The record is rewritten atomically at each
change, so a killed run leaves a readable record that says ``running``.
"""

from __future__ import annotations

import os
import platform
import subprocess
import sys
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any

from ulmlpv import __version__
from ulmlpv.experiments.artefacts import STAGE_FILES
from ulmlpv.experiments.cache import Cache, cache_key
from ulmlpv.io import write_json
from ulmlpv.synthesis.blas_threads import openblas_kernels

RESULTS_ENV = "ULMLPV_RESULTS_DIR"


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

    @property
    def cache(self) -> Cache:
        return Cache(self.results_dir / "cache", required=STAGE_FILES)

    def log(self, msg: str) -> None:
        """A progress line on stderr (nothing when quiet).

        Parameters
        ----------
        msg : str
            The line.
        """
        if not self.quiet:
            print(msg, file=sys.stderr, flush=True)

    def warn(self, msg: str) -> None:
        """A warning on stderr (also when quiet).

        Parameters
        ----------
        msg : str
            The warning.
        """
        print(f"warning: {msg}", file=sys.stderr, flush=True)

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
        self.outcomes.append(out)
        if self.record is not None:
            self.record.add_stage(out)
        return out
