"""ulmlpv.blas_kernel: the OpenBLAS kernel every x86-64 machine computes with."""

import os
import subprocess
import sys

import pytest

from ulmlpv import blas_kernel

AVX2 = "processor\t: 0\nflags\t\t: fpu sse sse2 avx fma avx2 avx512f\n"
NO_AVX2 = "processor\t: 0\nflags\t\t: fpu sse sse2 avx\n"


def test_pin_sets_the_kernel_only_where_it_applies():
    env: dict[str, str] = {}
    assert blas_kernel.pin(env, AVX2) == blas_kernel.KERNEL
    assert env == {blas_kernel.ENV: blas_kernel.KERNEL}
    env = {}
    assert blas_kernel.pin(env, NO_AVX2) is None and env == {}
    assert blas_kernel.pin(env, "no flags line\n") is None and env == {}


def test_a_kernel_the_user_chose_is_kept():
    env = {blas_kernel.ENV: "SkylakeX"}
    assert blas_kernel.pin(env, AVX2) == "SkylakeX"
    assert env == {blas_kernel.ENV: "SkylakeX"}


def test_importing_ulmlpv_first_gives_numpy_and_scipy_the_pinned_kernel():
    """In a fresh process without OPENBLAS_CORETYPE: on an AVX-512 Intel CPU OpenBLAS would
    choose SkylakeX; after ``import ulmlpv`` both libraries run the pinned kernel."""
    if not blas_kernel.cpu_supports_kernel():
        pytest.skip("no pinned kernel on this platform (not x86-64 Linux with AVX2 and FMA)")
    env = {k: v for k, v in os.environ.items() if k != blas_kernel.ENV}
    code = ("import ulmlpv, numpy, scipy.linalg; from ulmlpv.synthesis.blas_threads import "
            "openblas_kernels; print(','.join(openblas_kernels()))")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         timeout=60, check=True).stdout.strip()
    assert out == blas_kernel.KERNEL
