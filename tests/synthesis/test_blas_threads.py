"""The OpenBLAS cap of the Clarabel solves (ulmlpv.synthesis.blas_threads)."""

import numpy as np
import pytest
import scipy.linalg  # noqa: F401 - loads scipy's OpenBLAS, the one Clarabel calls
from threadpoolctl import threadpool_info

from ulmlpv.synthesis import blas_threads
from ulmlpv.synthesis.formulation import projected_problem
from ulmlpv.synthesis.plant import Plant
from ulmlpv.synthesis.solve import solve


def test_both_wheels_openblas_pools_are_seen():
    paths = [i["filepath"] for i in threadpool_info() if i.get("internal_api") == "openblas"]
    if not paths:
        pytest.skip("no OpenBLAS loaded")
    assert any("numpy" in p for p in paths) and any("scipy" in p for p in paths), paths


def test_pools_are_capped_inside_and_restored_after():
    before = blas_threads.pool_threads()
    if not before:
        pytest.skip("no BLAS loaded")
    with blas_threads.limited_blas_threads(1):
        assert set(blas_threads.pool_threads()) == {1}
    assert blas_threads.pool_threads() == before
    with blas_threads.limited_blas_threads(None):
        assert blas_threads.pool_threads() == before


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
