"""numba's ``njit`` for the package, with a disk cache that any change to the code it runs invalidates.

numba stamps a cached function with its own source file only, but a compiled function carries
the code of the compiled functions it calls from other files: after an edit of the vehicle
kernel or of the controller kernel, the closed loop's cached machine code would still be the
old one, and a run would silently use it (seen once the loop was cached across processes: a
changed parameter layout read through stale code made LPV-only oscillate on the WLTC). Every
cached function of the package is therefore stamped with :func:`source_stamp` of its module:
the hash of that module and of every package module it imports, directly or not
(:func:`ulmlpv.codehash.code_hash`), which holds every function it can call. An edit of the
kernels recompiles the loops; an edit of a report or of the command line recompiles nothing.

Modules of the package take ``njit`` from here, never from numba (a test checks it).
"""

from __future__ import annotations

import functools
from pathlib import Path

import numba.core.caching as _caching
from numba import njit as _numba_njit

from ulmlpv.codehash import PACKAGE_ROOT, code_hash, module_of_file


@functools.cache
def source_stamp(py_file: str) -> str:
    """The stamp of the cached functions of a source file: :func:`ulmlpv.codehash.code_hash` of its module.

    Parameters
    ----------
    py_file : str
        A source file of the package.
    """
    module = module_of_file(py_file)
    if module is None:
        raise ValueError(f"{py_file} is not a source file of the package")
    return code_hash([module])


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
    """Locator mixin: the hash of the code a cached function can run as its source stamp."""

    _py_file: str  # set by numba's locators

    def get_source_stamp(self):
        """The stamp numba compares with the one stored in a cache index (a change: recompile)."""
        return source_stamp(str(Path(self._py_file).resolve()))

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
