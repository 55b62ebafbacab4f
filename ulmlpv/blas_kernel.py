"""One OpenBLAS kernel on every x86-64 machine, so that a design's last digits do not depend on the CPU.

numpy's and scipy's wheels ship OpenBLAS built for many CPUs (``DYNAMIC_ARCH``): at load it
picks the kernels of the CPU it finds (``Haswell`` on AVX2 CPUs, AMD's included;
``SkylakeX`` on Intel CPUs with AVX-512). Clarabel calls that library (through
``scipy.linalg.cython_lapack`` / ``cython_blas``) at every iteration of an LMI solve, and
kernels that sum in another order round differently: the same problem then takes other
iterates, and on ill-conditioned LMIs another path through the controller chain (measured:
the LMI Control Toolbox missile autopilot certifies gamma 0.2097 with the SkylakeX kernels
and 0.2156 with the Haswell ones).

:func:`pin` sets ``OPENBLAS_CORETYPE`` to :data:`KERNEL` before numpy loads OpenBLAS, so
every x86-64 machine with AVX2 and FMA computes with the same kernels. It runs when
:mod:`ulmlpv` is imported; a process that loaded numpy before ulmlpv keeps the kernel
OpenBLAS chose (set ``OPENBLAS_CORETYPE`` yourself, or import ulmlpv first). A value
already in the environment is left as it is. Other architectures (arm64: Apple silicon,
Graviton) have their own kernels; the suite's tolerances, not bitwise equality, hold there.
"""

from __future__ import annotations

import os
import platform
import sys
from collections.abc import MutableMapping
from pathlib import Path

__all__ = ["KERNEL", "ENV", "pin", "cpu_supports_kernel"]

#: The OpenBLAS kernel family every x86-64 machine is pinned to (AVX2 + FMA).
KERNEL = "Haswell"
#: The environment variable OpenBLAS reads at load (``DYNAMIC_ARCH`` builds).
ENV = "OPENBLAS_CORETYPE"
#: CPU flags the kernel needs (``/proc/cpuinfo`` names).
_NEEDED_FLAGS = frozenset({"avx2", "fma"})


def cpu_supports_kernel(cpuinfo: str | None = None) -> bool:
    """Whether this CPU runs :data:`KERNEL` (x86-64 Linux with AVX2 and FMA).

    Parameters
    ----------
    cpuinfo : str, optional
        Text of ``/proc/cpuinfo`` (read when None).

    Returns
    -------
    bool
        False on any other platform, or when the flags cannot be read.
    """
    if cpuinfo is None:
        if not sys.platform.startswith("linux") or platform.machine() not in ("x86_64", "AMD64"):
            return False
        try:
            cpuinfo = Path("/proc/cpuinfo").read_text()
        except OSError:
            return False
    for line in cpuinfo.splitlines():
        if line.startswith("flags"):
            return _NEEDED_FLAGS <= set(line.partition(":")[2].split())
    return False


def pin(environ: MutableMapping[str, str] | None = None, cpuinfo: str | None = None) -> str | None:
    """Set ``OPENBLAS_CORETYPE`` to :data:`KERNEL` unless it is set or cannot apply.

    Parameters
    ----------
    environ : mapping, optional
        The environment to set it in (``os.environ`` when None; child processes inherit it).
    cpuinfo : str, optional
        As :func:`cpu_supports_kernel`.

    Returns
    -------
    str or None
        The kernel now asked for (the user's own value when one was set), or None when none
        is (another architecture, or a CPU without AVX2/FMA).
    """
    env = os.environ if environ is None else environ
    if env.get(ENV):
        return env[ENV]
    if not cpu_supports_kernel(cpuinfo):
        return None
    env[ENV] = KERNEL
    return KERNEL
