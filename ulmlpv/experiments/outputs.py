"""Where a command's outputs land for its user: ``--out DIR``, ``results/latest/<command>`` and the report path.

Every stage writes into its content-addressed cache entry (``results/cache/<key>/``). A command's
*report stages* are the entries a user opens (the comparison's ``report.md`` and figures, a
design's verification report and plot, ...). After a successful command:

* ``results/latest/<command>`` is a symbolic link to the entry of the command's own stage
  (replaced atomically, so a reader never sees it missing);
* with ``--out DIR`` the files of the report stages are copied into DIR: the command's own stage
  at the top, every other report stage in ``DIR/<stage>/``; ``meta.json`` and the stage's
  internal files stay in the cache;
* :func:`report_path` is the file the CLI prints as stdout's last line.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Sequence
from pathlib import Path

from ulmlpv.errors import ConfigError
from ulmlpv.experiments.preflight import check_writable_folder
from ulmlpv.experiments.runs import StageOutcome

__all__ = ["REPORT_STAGES", "MAIN_FILES", "check_out_dir", "report_path", "link_latest", "copy_outputs"]

#: command -> its own stage, then the other stages whose entries hold something to read.
REPORT_STAGES: dict[str, tuple[str, ...]] = {
    "synth": ("synth", "synth-lpv_only", "synth-lpv_2dof"),
    "simulate": ("simulate",),
    "compare": ("compare", "robustness", "tune-baseline"),
    "tune-alpha": ("tune-alpha",),
    "tune-baseline": ("tune-baseline",),
    "identify": ("identify",),
    "export-fmu": ("export-fmu",),
}
#: stage -> the file a user opens first (the report path), in order of preference.
MAIN_FILES: dict[str, tuple[str, ...]] = {
    "synth": ("verification.json", "summary.json"),
    "simulate": ("runs.json",),
    "compare": ("report.md", "compare.json"),
    "tune-alpha": ("tune.json",),
    "tune-baseline": ("pareto.png", "tune_baseline.json"),
    "identify": ("nominal.json",),
    "export-fmu": tuple(f"{c}.fmu" for c in ("lpv_ulm", "lpv_only", "lpv_ff", "lpv_2dof", "ip")) + ("export.json",),
}
#: Files of an entry that are the cache's own, not outputs.
_INTERNAL = {"meta.json"}


def check_out_dir(out: Path) -> Path:
    """``--out DIR`` checked before any work: absolute, not a file, creatable and writable.

    Parameters
    ----------
    out : Path
        The folder asked for (created if missing).

    Raises
    ------
    UsageError
        A file of that name, or a folder that cannot be created or written (exit 2).
    """
    return check_writable_folder(out.expanduser().resolve(), "--out folder")


def check_output_file(output: Path, inputs: dict[str, list[dict]], name: str = "nominal.json",
                      option: str = "-o") -> Path:
    """An output file (``identify -o``) checked before any work: the file it will be, never an input.

    Parameters
    ----------
    output : Path
        The file asked for, or a folder to write ``name`` into.
    inputs : dict
        The scenario's input files (``LoadedScenario.inputs``: role -> records with ``path``).
    name : str
        The file's name inside a folder.
    option : str
        The option as typed, for the messages.

    Returns
    -------
    Path
        The absolute file that will be written.

    Raises
    ------
    ConfigError
        An input of the run (the scenario, a profile, the nominal file, the plant's code), a
        folder that does not exist or cannot be written, or a path that is not a regular file
        (exit 2; the message names the path).
    """
    dest = output.expanduser().absolute()
    if dest.is_dir():
        dest = dest / name
    if dest.exists() and not dest.is_file():
        raise ConfigError(f"{option} {dest}: exists and is not a regular file")
    real = os.path.realpath(dest)
    for role, recs in inputs.items():
        for rec in recs:
            if os.path.realpath(rec["path"]) == real:
                raise ConfigError(f"{option} {dest}: is an input of this run (its {role} file); it would be "
                                  "overwritten", hint="write the nominal model to another file")
    parent = dest.parent
    if not parent.is_dir():
        raise ConfigError(f"{option} {dest}: the folder {parent} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK) or (dest.exists() and not os.access(dest, os.W_OK)):
        raise ConfigError(f"{option} {dest}: not writable (permission denied or a read-only file system)")
    return dest


def _own(command: str, outcomes: Sequence[StageOutcome]) -> StageOutcome | None:
    """The outcome of the command's own stage (the last one of that stage)."""
    own = REPORT_STAGES.get(command, (command,))[0]
    hits = [o for o in outcomes if o.stage == own]
    return hits[-1] if hits else None


def report_path(command: str, outcomes: Sequence[StageOutcome]) -> Path | None:
    """The file a user opens first after ``command`` (:data:`MAIN_FILES` of its own stage).

    Parameters
    ----------
    command : str
        The CLI command.
    outcomes : sequence of StageOutcome
        The stages the command ran or reused.
    """
    own = _own(command, outcomes)
    if own is None:
        return None
    for name in MAIN_FILES.get(own.stage, ()):
        if (own.path / name).is_file():
            return own.path / name
    return own.path


def link_latest(command: str, outcomes: Sequence[StageOutcome], results_dir: Path) -> Path | None:
    """Point ``results_dir/latest/<command>`` at the entry of the command's own stage.

    Parameters
    ----------
    command : str
        The CLI command.
    outcomes : sequence of StageOutcome
        The stages the command ran or reused.
    results_dir : Path
        The results folder.

    Returns
    -------
    Path or None
        The link; None when the command has no stage entry or the filesystem has no symbolic
        links (nothing else depends on it).
    """
    own = _own(command, outcomes)
    if own is None or not own.path.is_dir():
        return None
    latest = results_dir / "latest"
    link = latest / command
    tmp = latest / f".{command}.{os.getpid()}"
    try:
        latest.mkdir(parents=True, exist_ok=True)
        if tmp.is_symlink() or tmp.exists():
            tmp.unlink()
        tmp.symlink_to(os.path.relpath(own.path, latest), target_is_directory=True)
        os.replace(tmp, link)
    except OSError:
        return None
    return link


def copy_outputs(command: str, outcomes: Sequence[StageOutcome], out: Path) -> list[Path]:
    """Copy the files of the command's report stages into ``out`` (see the module docstring).

    Parameters
    ----------
    command : str
        The CLI command.
    outcomes : sequence of StageOutcome
        The stages the command ran or reused.
    out : Path
        A folder :func:`check_out_dir` accepted.

    Returns
    -------
    list of Path
        The files written.
    """
    stages = REPORT_STAGES.get(command, (command,))
    written: list[Path] = []
    seen: set[str] = set()
    for o in reversed(list(outcomes)):  # the last outcome of a stage is the one the command used
        if o.stage not in stages or o.stage in seen or not o.path.is_dir():
            continue
        seen.add(o.stage)
        dest = out if o.stage == stages[0] else out / o.stage
        dest.mkdir(parents=True, exist_ok=True)
        for f in sorted(o.path.iterdir()):
            if f.is_file() and f.name not in _INTERNAL:
                shutil.copy2(f, dest / f.name)
                written.append(dest / f.name)
    return written
