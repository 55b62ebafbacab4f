"""One BLAS thread while Clarabel iterates: the OpenBLAS pools of numpy and scipy are capped.

Clarabel calls LAPACK/BLAS (scipy's OpenBLAS) on the small dense blocks of its PSD cones at
every iteration. Between those calls OpenBLAS's worker threads busy-wait, and on 2 cores
they take a core's worth of time from the factorisation (perf: about a quarter of the samples
of an LPV+ULM full-LMI solve in ``blas_thread_server``) and from the other design running
beside it (``ulmlpv synth --jobs 2``). The blocks are too small for OpenBLAS to split, so one
thread gives the same numbers to the last digit (checked on both vehicle designs: gamma and
controller matrices bitwise equal); the sparse factorisation (faer) keeps its own threads.

The pools are found and set by threadpoolctl (every loaded BLAS library, on every platform
it supports: numpy's and scipy's OpenBLAS wheels each load one).
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

from threadpoolctl import threadpool_info, threadpool_limits

__all__ = ["openblas_kernels", "pool_threads", "limited_blas_threads"]


def openblas_kernels() -> tuple[str, ...]:
    """The kernel families of the loaded OpenBLAS libraries, each once, sorted.

    Returns
    -------
    tuple of str
        ``"Haswell"``, ``"SkylakeX"``, ... (:mod:`ulmlpv.blas_kernel` makes numpy's and
        scipy's agree); empty when no OpenBLAS is loaded.

    Examples
    --------
    >>> import numpy  # loads numpy's OpenBLAS
    >>> from ulmlpv.synthesis.blas_threads import openblas_kernels
    >>> all(isinstance(k, str) and k for k in openblas_kernels())
    True
    """
    return tuple(sorted({str(i["architecture"]) for i in threadpool_info()
                         if i.get("internal_api") == "openblas" and i.get("architecture")}))


def pool_threads() -> tuple[int, ...]:
    """The thread counts of the loaded BLAS pools, in threadpoolctl's order.

    Examples
    --------
    >>> import numpy
    >>> from ulmlpv.synthesis.blas_threads import limited_blas_threads, pool_threads
    >>> with limited_blas_threads(1):
    ...     set(pool_threads()) <= {1}
    True
    """
    return tuple(int(i["num_threads"]) for i in threadpool_info() if i.get("user_api") == "blas")


@contextmanager
def limited_blas_threads(threads: int | None) -> Iterator[None]:
    """Set every loaded BLAS pool (OpenBLAS, and MKL or BLIS if loaded) to ``threads`` threads
    inside the block, restore the counts after (a pool with fewer threads is raised to ``threads``).

    Parameters
    ----------
    threads : int or None
        The thread count (None: leave the pools as they are).
    """
    if threads is None:
        yield
        return
    with threadpool_limits(limits=threads, user_api="blas"):
        yield
