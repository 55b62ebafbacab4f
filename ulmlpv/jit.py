"""numba's ``njit`` for the package, with a disk cache that any change to the package invalidates.

numba stamps a cached function with its own source file only, but a compiled function carries
the code of the compiled functions it calls from other files: after an edit of the vehicle
kernel or of the controller kernel, the closed loop's cached machine code would still be the
old one, and a run would silently use it (seen once the loop was cached across processes: a
changed parameter layout read through stale code made LPV-only oscillate on the WLTC). Every
cached function of the package is therefore stamped with :func:`package_source_hash` (all of
the package's ``.py`` files) instead: one edit anywhere recompiles them all, once.

Modules of the package take ``njit`` from here, never from numba (a test checks it).
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numba.core.caching as _caching
from numba import njit as _numba_njit

#: The package's root folder: the functions whose cache gets the package stamp live under it.
PACKAGE_ROOT = Path(__file__).resolve().parent
_SOURCE_HASH: str | None = None


def package_source_hash() -> str:
    """sha256 over the package's .py files (relative path + content), computed once per process."""
    global _SOURCE_HASH
    if _SOURCE_HASH is None:
        h = hashlib.sha256()
        for f in sorted(PACKAGE_ROOT.rglob("*.py")):
            h.update(str(f.relative_to(PACKAGE_ROOT)).encode())
            h.update(f.read_bytes())
        _SOURCE_HASH = h.hexdigest()
    return _SOURCE_HASH


def _in_package(py_file: str) -> bool:
    try:
        Path(py_file).resolve().relative_to(PACKAGE_ROOT)
    except (ValueError, OSError):
        return False
    return True


def _locator(name: str):
    """numba's caching class ``name`` (public in recent numba, underscored in older releases)."""
    return getattr(_caching, name, None) or getattr(_caching, "_" + name)


class _PackageStamp:
    """Locator mixin: the package's source hash as every cached function's source stamp."""

    def get_source_stamp(self):
        """The stamp numba compares with the one stored in a cache index (any change: recompile)."""
        return package_source_hash()

    @classmethod
    def from_function(cls, py_func, py_file):
        """A locator for a function of this package (None for any other: numba's own then).

        Parameters
        ----------
        py_func : function
            The Python function being compiled.
        py_file : str
            Its source file.
        """
        if not _in_package(py_file):
            return None
        return super().from_function(py_func, py_file)  # type: ignore[misc]


class PackageInTreeLocator(_PackageStamp, _locator("InTreeCacheLocator")):  # type: ignore[misc]
    """numba's ``__pycache__`` locator, stamped with the package hash."""


class PackageUserWideLocator(_PackageStamp, _locator("UserWideCacheLocator")):  # type: ignore[misc]
    """numba's per-user cache-folder locator (a read-only install), stamped with the package hash."""


_LOCATORS = _locator("CacheImpl")._locator_classes
for _cls in (PackageUserWideLocator, PackageInTreeLocator):
    if _cls not in _LOCATORS:
        _LOCATORS.insert(0, _cls)


#: ``numba.njit`` itself: taking it from here guarantees the locators above are registered
#: before a module of the package decorates its first cached function.
njit = _numba_njit
