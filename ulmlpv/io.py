"""Files on disk: JSON (plain, canonical, atomic) and numeric archives (npz).

The ground floor of the package: every layer that writes or reads an artefact uses these,
so that one rule holds everywhere:

* **non-finite floats become ``null``** in every JSON file ulmlpv writes (:func:`to_jsonable`);
  a reader gets ``None`` where a value does not exist (an infinite gamma, an empty metric),
  never a string that looks like a number. Canonical JSON (cache keys) refuses them instead:
  a key must not depend on a value that has no exact spelling.
* writes are **atomic**: a temporary file in the same folder, fsync, rename; a reader never
  sees half a file.
* an input file is opened only if it is a **regular file** (:func:`open_regular`): a FIFO, a
  device or a socket is refused before a read can block on it or never end.
* npz archives hold numeric and string arrays only (no pickle, in either direction).
* tables of run metrics (one row per run) are CSV with floats to 6 significant digits and
  empty cells for missing or NaN values, and Parquet at full precision (:func:`write_rows`),
  without pandas (its import alone was most of a comparison's write time).
"""

from __future__ import annotations

import contextlib
import csv
import errno
import json
import math
import os
import stat
import threading
import uuid
from pathlib import Path
from typing import Any

import numpy as np

from ulmlpv.errors import CacheError

__all__ = ["open_regular", "NotARegularFile", "to_jsonable", "canonical_json", "write_json", "save_npz", "load_npz"]


#: What a file that is not a regular file is, by its stat type (the message of :class:`NotARegularFile`).
_KINDS = ((stat.S_ISFIFO, "a named pipe (FIFO)"), (stat.S_ISCHR, "a character device"),
          (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"), (stat.S_ISDIR, "a directory"))


class NotARegularFile(OSError):
    """An input path names a FIFO, a device, a socket or a directory, not a regular file."""


def open_regular(path: str | os.PathLike):
    """Open a file for binary reading, only if it is a regular file.

    The open does not block (``O_NONBLOCK``: a FIFO without a writer would wait forever) and
    the type is read from the open descriptor, so nothing can swap the file in between.

    Parameters
    ----------
    path : path-like
        The file.

    Returns
    -------
    file object
        Open for ``rb``, blocking reads.

    Raises
    ------
    NotARegularFile
        (an ``OSError``) naming what the path is instead.
    OSError
        As ``open`` raises it (missing, permission, ...).
    """
    fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    try:
        mode = os.fstat(fd).st_mode
        if not stat.S_ISREG(mode):
            kind = next((k for test, k in _KINDS if test(mode)), "not a regular file")
            err = errno.EISDIR if stat.S_ISDIR(mode) else errno.EINVAL
            raise NotARegularFile(err, f"{kind}, not a regular file", str(path))
        os.set_blocking(fd, True)
        return os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise


def to_jsonable(obj: Any) -> Any:
    """``obj`` as plain JSON data: numpy arrays and scalars as lists and numbers, tuples as
    lists, keys as strings, non-finite floats as ``None``, anything else as its ``str``.

    Parameters
    ----------
    obj : Any
        Nested dicts, lists, tuples, numpy arrays and scalars, strings, numbers, None.

    Returns
    -------
    Any
        The same structure built from dict, list, str, int, float (finite), bool and None.
    """
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (np.integer, int)):
        return int(obj)
    if isinstance(obj, (np.floating, float)):
        f = float(obj)
        return f if math.isfinite(f) else None
    if isinstance(obj, str) or obj is None:
        return obj
    return str(obj)


def _strict_default(o: Any) -> Any:
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"{type(o).__name__} is not JSON serialisable")


def canonical_json(obj: Any) -> str:
    """JSON with sorted keys and no whitespace, floats in repr form (round-trip exact).

    Parameters
    ----------
    obj : Any
        JSON data; numpy arrays and scalars and paths are converted.

    Raises
    ------
    ValueError
        If ``obj`` holds a NaN or an infinity (a cache key must have one exact spelling).
    """
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False, default=_strict_default)


def write_json(path: Path, obj: Any) -> None:
    """Write ``obj`` as JSON to ``path`` atomically (temporary file, fsync, rename).

    Parameters
    ----------
    path : Path
        Destination; its folder is created if missing.
    obj : Any
        Anything :func:`to_jsonable` accepts; non-finite floats are written as ``null``.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex[:8]}.tmp")
    try:
        with open(tmp, "w") as f:
            f.write(json.dumps(to_jsonable(obj), indent=1, sort_keys=True, allow_nan=False))
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def _csv_cell(v: Any) -> str:
    """One CSV cell: '' for None and NaN, floats as %.6g, bools as True/False."""
    if v is None:
        return ""
    if isinstance(v, (bool, np.bool_)):
        return str(bool(v))
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        return "" if math.isnan(v) else f"{v:.6g}"
    return str(v)


def preload_pyarrow() -> threading.Thread:
    """Import pyarrow on a background thread, with the pandas it loads on its first array, and return it (started).

    A stage that will write a table starts this before its runs: the compiled runs release the
    GIL, so the imports (0.2-0.3 s, pandas most of it: ``pa.array`` imports it when installed)
    overlap them instead of following them.
    """
    th = threading.Thread(target=_pyarrow_first_array, name="ulmlpv-pyarrow-import", daemon=True)
    th.start()
    return th


def _pyarrow_first_array() -> None:
    import pyarrow as pa
    import pyarrow.parquet  # noqa: F401

    pa.array([0.0])


def write_rows(path: Path, rows: list[dict], columns: tuple[str, ...] | list[str], *, parquet: bool = False) -> None:
    """``rows`` as ``path`` (CSV) and, if asked, as ``path`` with suffix ``.parquet``; missing keys are empty.

    Parameters
    ----------
    path : Path
        The CSV file.
    rows : list of dict
        One dict per row.
    columns : sequence of str
        The columns, in order.
    parquet : bool
        Also write the Parquet table (full precision; missing values are nulls).
    """
    path = Path(path)
    with open(path, "w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(columns)
        for r in rows:
            w.writerow([_csv_cell(r.get(c)) for c in columns])
    if parquet:
        import pyarrow as pa
        import pyarrow.parquet as pq

        def column(c):
            vals = [r.get(c) for r in rows]
            return [None if isinstance(v, float) and math.isnan(v) else v for v in vals]

        # Python opens the path: pyarrow cannot encode a file name that is not valid UTF-8
        with open(path.with_suffix(".parquet"), "wb") as fh:
            pq.write_table(pa.table({c: column(c) for c in columns}), fh)


def save_npz(path: Path, **arrays: Any) -> None:
    """``np.savez`` of numeric and string arrays (object arrays refused: no pickle).

    Parameters
    ----------
    path : Path
        Destination file.
    **arrays : array_like
        Named arrays; each must convert to a non-object numpy array.

    Raises
    ------
    CacheError
        If an array has dtype object.
    """
    clean = {}
    for k, v in arrays.items():
        a = np.asarray(v)
        if a.dtype == object:
            raise CacheError(f"array {k!r} has dtype object; only numeric/string arrays are stored")
        clean[k] = a
    with open(path, "wb") as f:
        np.savez(f, **clean)


def load_npz(path: Path) -> dict[str, np.ndarray]:
    """The arrays of an npz archive, by name (pickled objects refused).

    Parameters
    ----------
    path : Path
        An archive written by :func:`save_npz`.
    """
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}
