"""Content-addressed artefact cache.

Layout under the results folder::

    cache/<key>/meta.json      written last; an entry without it does not exist
    cache/<key>/<files>        npz (allow_pickle=False), JSON, CSV, PNG, ...
    cache/.tmp/<key>.<rand>/   entries being written
    cache/.locks/<key>.lock    advisory lock: one process computes a key at a time
    cache/.locks/<key>.use     shared by every process using the entry, exclusive for ``clear``
    cache/.corrupt/<key>.<t>/  entries that failed their hash check, kept for inspection

A key is the sha256 of the canonical JSON of (stage, schema version, the
config values the stage reads, the sha256 of every input file it reads, upstream
keys, package version, the hash of the code that makes the stage's files: :data:`STAGE_CODE`). An entry is written to a
temporary folder and published by one atomic ``rename``; ``--force`` publishes by an
atomic exchange (``renameat2(RENAME_EXCHANGE)``), so the old entry stays in place until
its replacement is complete. Readers re-hash every file against ``meta.json`` and
against the files their stage must write (``required``), and ``meta.json`` against its own
``meta_sha256`` (the summary a hit serves is hashed content too); a mismatch is reported and
recomputed, never loaded. A process that has loaded an entry holds a shared lock
on it until it exits, and ``clear`` skips entries in use. No pickle anywhere.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import fcntl
import hashlib
import json
import os
import shutil
import time
import uuid
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ulmlpv import __version__
from ulmlpv.codehash import code_hash
from ulmlpv.config.schema import SCHEMA_VERSION
from ulmlpv.errors import CacheError
from ulmlpv.io import canonical_json, to_jsonable, write_json

META = "meta.json"
#: The field of ``meta.json`` that holds the sha256 of the rest of it.
META_HASH = "meta_sha256"
#: Open ``.use`` lock files of this process, by path: a shared lock stays held until exit.
_IN_USE: dict[str, Any] = {}
_RENAME_EXCHANGE = 2  # linux/fs.h


#: The report layer: left out of the code of the stages whose entries hold numbers only.
_REPORT = ("ulmlpv.report",)
#: stage -> (root modules, subpackages left out, other files): the code whose hash is part of
#: the stage's key (:func:`ulmlpv.codehash.code_hash`; the roots' import closure). The numbers of
#: identify, the syntheses and the alpha evaluations do not depend on the report layer, so a
#: change to a table or a figure re-renders the comparison from cached designs; a synthesis
#: entry's plot is drawn by ``ulmlpv.report.design_plot``, which is therefore a root of its own.
#: The FMU export builds from its C sources. A stage missing here is an error (KeyError).
STAGE_CODE: dict[str, tuple[tuple[str, ...], tuple[str, ...], tuple[str, ...]]] = {
    "identify": (("ulmlpv.experiments.stages",), _REPORT, ()),
    **{s: (("ulmlpv.experiments.stages", "ulmlpv.report.design_plot", "ulmlpv.report.mpl"), _REPORT, ())
       for s in ("synth", "synth-lpv_only", "synth-lpv_2dof")},
    "simulate": (("ulmlpv.experiments.stages",), (), ()),
    "compare": (("ulmlpv.experiments.compare",), (), ()),
    "robustness": (("ulmlpv.experiments.robustness",), (), ()),
    "tune-eval": (("ulmlpv.experiments.tuning",), _REPORT, ()),
    "tune-alpha": (("ulmlpv.experiments.tuning",), (), ()),
    "tune-baseline": (("ulmlpv.experiments.baselines",), (), ()),
    "export-fmu": (("ulmlpv.experiments.export",), _REPORT,
                   ("export/c/ulmlpv_kernel.c", "export/c/ulmlpv_kernel.h", "export/c/ulmlpv_fmi2.c")),
}


def stage_code_hash(stage: str) -> str:
    """The hash of the code that makes a stage's files (:data:`STAGE_CODE`).

    Parameters
    ----------
    stage : str
        A stage name.
    """
    roots, exclude, files = STAGE_CODE[stage]
    return code_hash(roots, exclude, files)


def cache_key(stage: str, config: Any, upstream: dict[str, str] | None = None) -> str:
    """The content hash of everything a stage's output depends on.

    Parameters
    ----------
    stage : str
        The stage name.
    config : JSON-able
        The scenario values the stage reads (:func:`ulmlpv.experiments.stages.stage_config`).
    upstream : dict, optional
        Name -> key of the entries the stage builds on.
    """
    payload = {
        "stage": stage,
        "schema": SCHEMA_VERSION,
        "config": config,
        "upstream": dict(sorted((upstream or {}).items())),
        "version": __version__,
        "code": stage_code_hash(stage),
    }
    return hashlib.sha256(canonical_json(payload).encode()).hexdigest()


def file_sha256(path: Path) -> str:
    """The sha256 (hex) of a file's content.

    Parameters
    ----------
    path : Path
        The file.
    """
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def meta_sha256(meta: dict) -> str:
    """The sha256 of an entry's metadata without its own hash field: what a hit serves
    (the stage's summary, its config, the file list) is covered like the files are.

    Parameters
    ----------
    meta : dict
        The metadata as JSON data (``meta.json`` as read, or about to be written).
    """
    body = {k: v for k, v in meta.items() if k != META_HASH}
    return hashlib.sha256(canonical_json(body).encode()).hexdigest()


@dataclass
class Entry:
    """A published cache entry."""

    key: str
    path: Path
    meta: dict

    @property
    def stage(self) -> str:
        return self.meta.get("stage", "?")

    def file(self, name: str) -> Path:
        """The path of one of the entry's files.

        Parameters
        ----------
        name : str
            The file's name inside the entry.
        """
        return self.path / name


@dataclass
class VerifyReport:
    ok: list[str]
    corrupt: list[tuple[str, str]]  # (key, reason)
    incomplete: list[str]
    leftovers: int = 0  # folders in .tmp/ left by killed writers (never loaded; `cache clear` removes them)


class Cache:
    """The artefact store of one results folder.

    Parameters
    ----------
    root : Path
        The cache folder (normally ``<results>/cache``).
    required : dict of str to tuple of str, optional
        The files each stage writes (:data:`ulmlpv.experiments.artefacts.STAGE_FILES`);
        an entry of a listed stage that lacks one of them is corrupt, whatever its
        ``meta.json`` says.
    """

    def __init__(self, root: str | os.PathLike, required: dict[str, tuple[str, ...]] | None = None):
        self.root = Path(root)
        self.required = required or {}

    # ------------------------------------------------------------------ paths
    def _dir(self, key: str) -> Path:
        return self.root / key

    def _ensure(self) -> None:
        for sub in ("", ".tmp", ".locks", ".corrupt"):
            (self.root / sub).mkdir(parents=True, exist_ok=True)

    # ------------------------------------------------------------------ read
    def get(self, key: str, *, warn: Callable[[str], None] | None = None) -> Entry | None:
        """The entry for ``key`` if it is complete and intact, else None.

        A corrupt entry is moved to ``.corrupt/`` (and reported through
        ``warn``) so that the caller recomputes it.
        """
        d = self._dir(key)
        meta_path = d / META
        if not meta_path.is_file():
            return None
        self.hold(key)
        stamp = self._stamp(key)
        reason = self._check(d)
        if reason is not None and self._stamp(key) != stamp:
            # another process's --force exchanged the entry while we read it: what we saw was
            # half old, half new, not corrupt; read the new one
            return self.get(key, warn=warn)
        if reason is not None:
            self._quarantine(key)
            if warn:
                warn(f"cache entry {key[:12]} is corrupt ({reason}); recomputing")
            return None
        try:
            meta = json.loads(meta_path.read_text())
            if meta.get(META_HASH) != meta_sha256(meta):
                raise ValueError("meta.json changed since its check")
            return Entry(key, d, meta)
        except (OSError, ValueError, AttributeError):  # replaced between the check and here: read it again
            return self.get(key, warn=warn)

    def hold(self, key: str) -> None:
        """Take a shared lock on ``key``'s ``.use`` file, kept until the process exits.

        ``clear`` (exclusive, non-blocking) then leaves the entry alone, so the files a
        running command loaded, or will hand to its workers, are not removed under it.
        """
        self._ensure()
        path = str(self.root / ".locks" / f"{key}.use")
        if path in _IN_USE:
            return
        fh = open(path, "a+")
        fcntl.flock(fh, fcntl.LOCK_SH)
        _IN_USE[path] = fh

    @staticmethod
    def release_all() -> None:
        """Drop every hold of this process (a library user done with its entries)."""
        for fh in _IN_USE.values():
            fh.close()
        _IN_USE.clear()

    def _check(self, d: Path) -> str | None:
        try:
            meta = json.loads((d / META).read_text())
        except (OSError, ValueError) as exc:
            return f"meta.json unreadable: {exc}"
        if not isinstance(meta, dict):
            return "meta.json is not a JSON object"
        try:
            edited = meta.get(META_HASH) != meta_sha256(meta)
        except ValueError:  # a NaN or an infinity: never written by publish
            edited = True
        if edited:
            return "meta.json was changed after it was written (its sha256 does not match)"
        files = meta.get("files")
        if not isinstance(files, dict):
            return "meta.json has no file list"
        if meta.get("key") != d.name:
            return f"meta.json names key {str(meta.get('key'))[:12]}, not the folder's"
        for name in self.required.get(meta.get("stage"), ()):
            if name not in files:
                return f"{name} (written by every {meta.get('stage')} entry) is not listed in meta.json"
        for f in d.rglob("*"):
            rel = str(f.relative_to(d))
            if f.is_symlink():  # even to identical bytes: what it points at can change under the entry
                return f"{rel} is a symbolic link (an entry holds its own files)"
            if f.is_file() and rel != META and rel not in files:
                return f"{rel} is not listed in meta.json"
        for name, rec in files.items():
            f = d / name
            if not f.is_file():
                return f"{name} missing"
            if f.stat().st_size != rec.get("size"):
                return f"{name} has {f.stat().st_size} bytes, expected {rec.get('size')}"
            if file_sha256(f) != rec.get("sha256"):
                return f"{name} hash mismatch"
        return None

    def _quarantine(self, key: str) -> None:
        self._ensure()
        dest = self.root / ".corrupt" / f"{key}.{int(time.time() * 1e6)}"
        with contextlib.suppress(OSError):
            os.rename(self._dir(key), dest)

    # ------------------------------------------------------------------ write
    @contextlib.contextmanager
    def lock(self, key: str) -> Iterator[None]:
        """Advisory exclusive lock on ``key`` (flock; released if the process dies)."""
        self._ensure()
        with open(self.root / ".locks" / f"{key}.lock", "a+") as fh:
            fcntl.flock(fh, fcntl.LOCK_EX)
            try:
                yield
            finally:
                fcntl.flock(fh, fcntl.LOCK_UN)

    def publish(self, key: str, stage: str, write: Callable[[Path], dict | None], *, replace: bool = False) -> Entry:
        """Write an entry through ``write(tmpdir) -> extra meta`` and publish it atomically.

        If another process published the same key meanwhile, its entry is kept
        and ours discarded: identical work is stored once. With ``replace`` (``--force``)
        ours replaces it by one atomic exchange; the old entry is removed only then, so a
        failed or interrupted recompute leaves it intact.

        Parameters
        ----------
        key : str
            The entry's key.
        stage : str
            The stage that writes it (recorded in ``meta.json``).
        write : callable
            ``write(folder) -> extra meta``: fills the temporary folder.
        replace : bool
            Replace an existing entry (``--force``).
        """
        self._ensure()
        tmp = self.root / ".tmp" / f"{key}.{uuid.uuid4().hex[:12]}"
        tmp.mkdir()
        try:
            extra = write(tmp) or {}
            files = {}
            for f in sorted(tmp.rglob("*")):
                if f.is_file():
                    rel = str(f.relative_to(tmp))
                    files[rel] = {"size": f.stat().st_size, "sha256": file_sha256(f)}
            meta = to_jsonable({
                "key": key,
                "stage": stage,
                "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                "version": __version__,
                "files": files,
                **extra,
            })
            meta[META_HASH] = meta_sha256(meta)
            write_json(tmp / META, meta)
            _fsync_dir(tmp)
            dest = self._dir(key)
            if replace and dest.exists():
                _exchange(tmp, dest)  # tmp now holds the old entry; removed below
                shutil.rmtree(tmp, ignore_errors=True)
                _fsync_dir(self.root)
                entry = self.get(key)
                if entry is None:
                    raise CacheError(f"cache entry {key[:12]} vanished right after publishing")
                return entry
            try:
                os.rename(tmp, dest)
            except OSError:
                if (dest / META).is_file() and self._check(dest) is None:
                    shutil.rmtree(tmp, ignore_errors=True)
                else:
                    # a stale incomplete folder (should not happen: rename is atomic); replace it
                    self._quarantine(key)
                    os.rename(tmp, dest)
            _fsync_dir(self.root)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        entry = self.get(key)
        if entry is None:
            raise CacheError(f"cache entry {key[:12]} vanished right after publishing")
        return entry

    def get_or_compute(
        self,
        key: str,
        stage: str,
        write: Callable[[Path], dict | None],
        *,
        force: bool = False,
        warn: Callable[[str], None] | None = None,
    ) -> tuple[Entry, bool]:
        """Return (entry, cache_hit). Concurrent callers of one key compute it once.

        Parameters
        ----------
        key : str
            The entry's key.
        stage : str
            The stage that writes it.
        write : callable
            ``write(folder) -> extra meta``, called only on a miss.
        force : bool
            Recompute even if the entry exists (published by atomic exchange).
        warn : callable, optional
            ``warn(message)`` for a corrupt entry found on the way.
        """
        if not force:
            e = self.get(key, warn=warn)
            if e is not None:
                return e, True
        before = self._stamp(key)
        with self.lock(key):
            if not force:
                e = self.get(key, warn=warn)
                if e is not None:
                    return e, True
            elif before != self._stamp(key) and self._stamp(key) is not None:
                # another process force-published this key while we waited for the lock:
                # its entry is as fresh as ours would be (computed once)
                e = self.get(key, warn=warn)
                if e is not None:
                    return e, False
            return self.publish(key, stage, write, replace=force), False

    def _stamp(self, key: str) -> tuple | None:
        """(inode, mtime) of an entry's meta.json: changes whenever the entry is (re)published."""
        try:
            st = (self._dir(key) / META).stat()
        except OSError:
            return None
        return (st.st_ino, st.st_mtime_ns)

    def _quarantine_replace(self, key: str) -> None:
        trash = self.root / ".tmp" / f"{key}.old.{uuid.uuid4().hex[:8]}"
        with contextlib.suppress(OSError):
            os.rename(self._dir(key), trash)
            shutil.rmtree(trash, ignore_errors=True)

    # ------------------------------------------------------------------ maintenance
    def entries(self) -> list[Entry]:
        """Every published entry, sorted by key."""
        out = []
        if not self.root.is_dir():
            return out
        for d in sorted(self.root.iterdir()):
            if d.name.startswith(".") or not (d / META).is_file():
                continue
            try:
                meta = json.loads((d / META).read_text())
            except (OSError, ValueError):
                meta = {"stage": "?", "files": {}}
            out.append(Entry(d.name, d, meta))
        return out

    def verify(self) -> VerifyReport:
        """Re-hash every entry against its ``meta.json`` and its stage's required files."""
        rep = VerifyReport([], [], [])
        if not self.root.is_dir():
            return rep
        tmp = self.root / ".tmp"
        rep.leftovers = sum(1 for _ in tmp.iterdir()) if tmp.is_dir() else 0
        for d in sorted(self.root.iterdir()):
            if d.name.startswith("."):
                continue
            if not (d / META).is_file():
                rep.incomplete.append(d.name)
                continue
            reason = self._check(d)
            if reason is None:
                rep.ok.append(d.name)
            else:
                rep.corrupt.append((d.name, reason))
        return rep

    def remove(self, key: str) -> bool:
        """Remove an entry unless another running process uses it (then False, entry kept).

        Parameters
        ----------
        key : str
            The entry's key.
        """
        self._ensure()
        own = _IN_USE.pop(str(self.root / ".locks" / f"{key}.use"), None)
        if own is not None:  # this process's own hold does not protect the entry from itself
            own.close()
        with open(self.root / ".locks" / f"{key}.use", "a+") as fh:
            try:
                fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                return False
            try:
                self._quarantine_replace(key)
            finally:
                fcntl.flock(fh, fcntl.LOCK_UN)
        return True

    def clear(self, stages: str | tuple[str, ...] | None = None) -> tuple[int, int]:
        """Remove the entries of ``stages`` (all when None). Returns (removed, kept in use)."""
        if isinstance(stages, str):
            stages = (stages,)
        n = kept = 0
        for e in self.entries():
            if stages is None or e.stage in stages:
                if self.remove(e.key):
                    n += 1
                else:
                    kept += 1
        if stages is None:
            shutil.rmtree(self.root / ".corrupt", ignore_errors=True)
            _clear_stale_tmp(self.root / ".tmp")
        return n, kept


def _clear_stale_tmp(tmp: Path) -> None:
    """Remove the temporary folders of writers that no longer run (a folder whose key is
    locked belongs to a live writer and is left alone)."""
    if not tmp.is_dir():
        return
    locks = tmp.parent / ".locks"
    for d in tmp.iterdir():
        key = d.name.split(".", 1)[0]
        lock = locks / f"{key}.lock"
        if lock.exists():
            with open(lock, "a+") as fh:
                try:
                    fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
                except OSError:
                    continue  # being written right now
                try:
                    shutil.rmtree(d, ignore_errors=True)
                finally:
                    fcntl.flock(fh, fcntl.LOCK_UN)
        else:
            shutil.rmtree(d, ignore_errors=True)


def _exchange(a: Path, b: Path) -> None:
    """Swap two paths atomically (Linux ``renameat2(RENAME_EXCHANGE)``).

    Where the call is missing (another OS, an old kernel, a file system without it) the
    fallback is two renames: ``b`` moves aside, then ``a`` takes its place; between the
    two a reader finds no entry and recomputes, but nothing is lost (the old entry is
    still complete at ``a``'s name afterwards).
    """
    libc = ctypes.CDLL(None, use_errno=True)
    fn = getattr(libc, "renameat2", None)
    if fn is not None:
        at_fdcwd = -100
        if fn(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), _RENAME_EXCHANGE) == 0:
            return
        err = ctypes.get_errno()
        if err not in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP):
            raise OSError(err, os.strerror(err), str(b))
    aside = a.with_name(a.name + ".swap")
    os.rename(b, aside)
    os.rename(a, b)
    os.rename(aside, a)


def _fsync_dir(path: Path) -> None:
    with contextlib.suppress(OSError):
        fd = os.open(path, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
