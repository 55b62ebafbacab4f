"""The OpenBLAS cap of the Clarabel solves (ulmlpv.synthesis.blas_threads)."""

import sys

import numpy as np
import pytest
import scipy.linalg  # noqa: F401 - loads scipy's OpenBLAS, the one Clarabel calls

from ulmlpv.synthesis import blas_threads
from ulmlpv.synthesis.formulation import projected_problem
from ulmlpv.synthesis.plant import Plant
from ulmlpv.synthesis.solve import solve

MAPS_TEXT = """\
7f00-7f01 r-xp 00000000 08:01 1 /venv/numpy.libs/libscipy_openblas64_-32a4b2a6.so
7f01-7f02 r--p 00001000 08:01 1 /venv/numpy.libs/libscipy_openblas64_-32a4b2a6.so
7f02-7f03 r-xp 00000000 08:01 2 /venv/scipy.libs/libscipy_openblas-6cdc3b4a.so
7f03-7f04 r-xp 00000000 08:01 3 /usr/lib/libopenblas_helper.txt
7f04-7f05 r-xp 00000000 08:01 4 /usr/lib/libm.so.6
7f05-7f06 rw-p 00000000 00:00 0 [heap]
"""


def test_loaded_openblas_reads_each_library_once():
    assert blas_threads._loaded_openblas(MAPS_TEXT) == [
        "/venv/numpy.libs/libscipy_openblas64_-32a4b2a6.so",
        "/venv/scipy.libs/libscipy_openblas-6cdc3b4a.so"]


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc/self/maps")
def test_pools_are_capped_inside_and_restored_after():
    pools = blas_threads.openblas_pools()
    if not pools:
        pytest.skip("no OpenBLAS loaded")
    before = [p.get() for p in pools]
    with blas_threads.limited_blas_threads(1):
        assert all(p.get() == 1 for p in pools)
    assert [p.get() for p in pools] == before
    with blas_threads.limited_blas_threads(None):
        assert [p.get() for p in pools] == before


def _small_plant() -> Plant:
    rng = np.random.default_rng(3)
    n = 4
    A = rng.standard_normal((n, n)) - 2.0 * np.eye(n)
    return Plant(A=A, B1=rng.standard_normal((n, 2)), B2=rng.standard_normal((n, 1)),
                 C1=rng.standard_normal((2, n)), C2=rng.standard_normal((1, n)),
                 D11=np.zeros((2, 2)), D12=np.array([[0.0], [1.0]]),
                 D21=np.array([[0.0, 1.0]]), D22=np.zeros((1, 1)))


def test_one_blas_thread_gives_the_same_solution():
    prob = projected_problem([_small_plant()])
    capped = solve(prob, blas_threads=1)
    free = solve(prob, blas_threads=None)
    assert capped.x is not None and capped.iterations == free.iterations
    np.testing.assert_array_equal(capped.x, free.x)
