"""One BLAS thread while Clarabel iterates: the OpenBLAS pools of numpy and scipy are capped.

Clarabel calls LAPACK/BLAS (scipy's OpenBLAS) on the small dense blocks of its PSD cones at
every iteration. Between those calls OpenBLAS's worker threads busy-wait, and on 2 cores
they take a core's worth of time from the factorisation (perf: about a quarter of the samples
of an LPV+ULM full-LMI solve in ``blas_thread_server``) and from the other design running
beside it (``ulmlpv synth --jobs 2``). The blocks are too small for OpenBLAS to split, so one
thread gives the same numbers to the last digit (checked on both vehicle designs: gamma and
controller matrices bitwise equal); the sparse factorisation (faer) keeps its own threads.

The pools are found in the loaded libraries (``/proc/self/maps``, Linux) and set through
OpenBLAS's own ``*_set_num_threads``; on any other platform, or when no OpenBLAS is loaded,
:func:`limited_blas_threads` does nothing.
"""

from __future__ import annotations

import ctypes
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

__all__ = ["BlasPool", "openblas_pools", "openblas_kernels", "limited_blas_threads", "MAPS"]

#: The process's memory map, where the shared libraries loaded so far are listed (Linux).
MAPS = Path("/proc/self/maps")
#: ``dlopen`` flag: only a library already loaded (``RTLD_NOLOAD`` of glibc's dlfcn.h, which
#: ctypes does not export); never loads a second copy.
_RTLD_NOLOAD = 4
#: Symbol prefixes of OpenBLAS builds: plain, and the ``scipy_`` prefix of the wheels'
#: ``scipy_openblas`` (numpy's 64-bit-integer build and scipy's).
_PREFIXES = ("scipy_openblas", "openblas")
#: Symbol suffixes: the 64-bit-integer build's ``64_``, then none.
_SUFFIXES = ("64_", "")


@dataclass(frozen=True)
class BlasPool:
    """The thread pool of one loaded OpenBLAS library.

    Parameters
    ----------
    path : str
        The library file.
    get : ctypes function
        ``get() -> int``: the pool's thread count.
    set : ctypes function
        ``set(int)``: resize the pool.
    kernel : str
        The kernel family OpenBLAS runs (``"Haswell"``, ``"SkylakeX"``, ...; see
        :mod:`ulmlpv.blas_kernel`), ``""`` when the library does not say.
    """

    path: str
    get: Callable[[], Any]
    set: Callable[[int], Any]
    kernel: str = ""


def _loaded_openblas(maps: str) -> list[str]:
    """Paths of the OpenBLAS libraries in a ``/proc/<pid>/maps`` text, each once, sorted.

    Parameters
    ----------
    maps : str
        The text of the memory map (one mapping a line, the path last).
    """
    paths = {line.split()[-1] for line in maps.splitlines()
             if "openblas" in line.rsplit("/", 1)[-1].lower() and ".so" in line}
    return sorted(paths)


@cache
def _pool(path: str) -> BlasPool | None:
    """The get/set pair of the library at ``path``, or None when it has neither.

    Parameters
    ----------
    path : str
        A loaded OpenBLAS library.
    """
    try:
        lib = ctypes.CDLL(path, mode=_RTLD_NOLOAD)
    except OSError:
        return None
    for prefix in _PREFIXES:
        for suffix in _SUFFIXES:
            get = getattr(lib, f"{prefix}_get_num_threads{suffix}", None)
            put = getattr(lib, f"{prefix}_set_num_threads{suffix}", None)
            if get is not None and put is not None:
                get.restype = ctypes.c_int
                put.argtypes = [ctypes.c_int]
                put.restype = None
                core = getattr(lib, f"{prefix}_get_corename{suffix}", None)
                if core is not None:
                    core.restype = ctypes.c_char_p
                kernel = (core() or b"").decode() if core is not None else ""
                return BlasPool(path, get, put, kernel)
    return None


def openblas_pools() -> tuple[BlasPool, ...]:
    """The OpenBLAS pools of this process (the map is read each time, a library once).

    Returns
    -------
    tuple of BlasPool
        Empty off Linux or when no OpenBLAS is loaded.
    """
    if not sys.platform.startswith("linux"):
        return ()
    try:
        maps = MAPS.read_text()
    except OSError:
        return ()
    return tuple(p for p in map(_pool, _loaded_openblas(maps)) if p is not None)


def openblas_kernels() -> tuple[str, ...]:
    """The kernel families of the loaded OpenBLAS libraries, each once, sorted.

    Returns
    -------
    tuple of str
        Empty off Linux or when no OpenBLAS is loaded (numpy's and scipy's wheels each load
        one; :mod:`ulmlpv.blas_kernel` makes them agree).
    """
    return tuple(sorted({p.kernel for p in openblas_pools() if p.kernel}))


@contextmanager
def limited_blas_threads(threads: int | None) -> Iterator[None]:
    """Cap every OpenBLAS pool at ``threads`` inside the block, restore the counts after.

    Parameters
    ----------
    threads : int or None
        The cap (None: leave the pools as they are).
    """
    pools = openblas_pools() if threads is not None else ()
    before = [p.get() for p in pools]
    for p, n in zip(pools, before):
        if threads is not None and n > threads:
            p.set(threads)
    try:
        yield
    finally:
        for p, n in zip(pools, before):
            p.set(n)
