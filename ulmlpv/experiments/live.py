"""A live line inside long syntheses: the newest message of the synthesis log, on a terminal.

The synthesis pipelines log each LMI solve (stage, status, iterations) and each controller
step (gamma, verified or rejected) to the ``ulmlpv.synthesis`` logger
(:mod:`ulmlpv.synthesis.chain`). While a command runs on a terminal, :func:`board` opens a
folder where every process running a design, the command's own or a pool worker, posts its
newest such message as ``<pid>.txt`` (:func:`posting`); the progress line of the syntheses
shows the newest post (:func:`newest`). Files, not a queue: a post survives neither a crash nor
a stop, and no extra process is started. Nothing is posted with ``--quiet`` or off a terminal,
and the folder goes when the command ends.

Examples
--------
>>> import logging
>>> with board(True) as folder, posting("lpv_ulm"):
...     logging.getLogger(SYNTHESIS_LOGGER).info("gamma solve 1: Solved, 31 it, 0.4 s")
...     print(newest(folder))
lpv_ulm: gamma solve 1: Solved, 31 it, 0.4 s
"""

from __future__ import annotations

import logging
import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

#: The logger the synthesis pipelines report their solves and steps to.
SYNTHESIS_LOGGER = "ulmlpv.synthesis"

#: The folder this process posts to (set by :func:`board` in the command, by :func:`attach` in a worker).
_BOARD: Path | None = None


@contextmanager
def board(enabled: bool) -> Iterator[Path | None]:
    """Open the folder of live posts for the duration of a command (None when not enabled).

    Parameters
    ----------
    enabled : bool
        Whether to show a live line (a terminal, and not ``--quiet``).
    """
    global _BOARD
    if not enabled:
        yield None
        return
    folder = Path(tempfile.mkdtemp(prefix="ulmlpv-live-"))
    previous, _BOARD = _BOARD, folder
    try:
        yield folder
    finally:
        _BOARD = previous
        shutil.rmtree(folder, ignore_errors=True)


def current() -> Path | None:
    """The folder this process posts to, if any (what a pool passes to its workers)."""
    return _BOARD


def attach(folder: str | Path | None) -> None:
    """Post to ``folder`` from this process (a pool worker's initializer).

    Parameters
    ----------
    folder : str or Path or None
        The command's board (:func:`current` in the parent); None: post nothing.
    """
    global _BOARD
    _BOARD = None if folder is None else Path(folder)


class _Poster(logging.Handler):
    """Writes each message, prefixed with the design's name, over this process's post."""

    def __init__(self, folder: Path, name: str):
        super().__init__(logging.INFO)
        self.path = folder / f"{os.getpid()}.txt"
        self.name_ = name

    def emit(self, record: logging.LogRecord) -> None:
        tmp = self.path.with_name(f".{self.path.name}.tmp")
        try:
            tmp.write_text(f"{self.name_}: {record.getMessage()}")
            os.replace(tmp, self.path)  # the reader sees the old post or the new one, never half of one
        except OSError:  # the command ended and took the board with it
            pass


@contextmanager
def posting(name: str) -> Iterator[None]:
    """Post the synthesis log of one design to the board, if there is one.

    Parameters
    ----------
    name : str
        The design's name, first on its posts.
    """
    folder = _BOARD
    if folder is None:
        yield
        return
    log = logging.getLogger(SYNTHESIS_LOGGER)
    handler = _Poster(folder, name)
    level = log.level
    log.addHandler(handler)
    if level == logging.NOTSET or level > logging.INFO:
        log.setLevel(logging.INFO)
    try:
        yield
    finally:
        log.removeHandler(handler)
        log.setLevel(level)
        handler.path.unlink(missing_ok=True)


def newest(folder: Path) -> str | None:
    """The newest post on the board (None when no design is running).

    Parameters
    ----------
    folder : Path
        The board (:func:`board`).
    """
    best: tuple[int, Path] | None = None
    for p in folder.glob("*.txt"):
        try:
            t = p.stat().st_mtime_ns
        except FileNotFoundError:  # its design just ended
            continue
        if best is None or t > best[0]:
            best = (t, p)
    if best is None:
        return None
    try:
        return best[1].read_text()
    except FileNotFoundError:
        return None
