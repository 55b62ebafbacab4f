"""The independent H-inf norm against python-control/slycot and a dense sweep."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ulmlpv.synthesis.norms import hinfnorm, sigma_max


def _random_stable(rng, n, m, p, spread):
    A = rng.standard_normal((n, n))
    A -= (np.max(np.linalg.eigvals(A).real) + rng.uniform(0.01, 1.0)) * np.eye(n)
    T = np.diag(10.0 ** rng.uniform(-spread, spread, n))
    Ti = np.linalg.inv(T)
    return T @ A @ Ti, T @ rng.standard_normal((n, m)), rng.standard_normal((p, n)) @ Ti, \
        rng.standard_normal((p, m))


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(1, 10), m=st.integers(1, 3),
       p=st.integers(1, 3), spread=st.sampled_from([0.0, 2.0]), with_d=st.booleans())
def test_hinfnorm_brackets_dense_sweep(seed, n, m, p, spread, with_d):
    rng = np.random.default_rng(seed)
    A, B, C, D = _random_stable(rng, n, m, p, spread)
    D = D if with_d else 0 * D
    g, info = hinfnorm(A, B, C, D)
    w = np.concatenate([[0.0], np.geomspace(1e-4, 1e5, 3000)])
    sweep = sigma_max(A, B, C, D, w).max()
    # the norm is an upper bound of every sampled value and close to the best one
    assert sweep <= g * (1 + 1e-7)
    assert info.lower <= g <= info.lower * (1 + 3e-7)
    # the reported peak really attains the lower end of the bracket
    wp = info.peak_frequency
    at_peak = np.linalg.norm(D, 2) if not np.isfinite(wp) else sigma_max(A, B, C, D, [wp])[0]
    assert at_peak == pytest.approx(info.lower, rel=1e-9)


def test_hinfnorm_matches_control_norm():
    control = pytest.importorskip("control")
    rng = np.random.default_rng(1)
    for _ in range(30):
        A, B, C, D = _random_stable(rng, 6, 2, 2, 1.0)
        ref = control.norm(control.ss(A, B, C, D), p="inf")
        g, _ = hinfnorm(A, B, C, D)
        assert g == pytest.approx(ref, rel=1e-5)


def test_lightly_damped_peak_is_found():
    # zeta = 1e-4 resonance at 100 rad/s: peak 1/(2 zeta) = 5000 at w ~ 100
    wn, z = 100.0, 1e-4
    A = np.array([[0.0, 1.0], [-wn**2, -2 * z * wn]])
    B = np.array([[0.0], [wn**2]])
    C = np.array([[1.0, 0.0]])
    g, info = hinfnorm(A, B, C, np.zeros((1, 1)))
    assert g == pytest.approx(1 / (2 * z * np.sqrt(1 - z**2)), rel=1e-6)
    assert info.peak_frequency == pytest.approx(wn * np.sqrt(1 - 2 * z**2), rel=1e-4)


def test_unstable_and_static_cases():
    assert hinfnorm(np.array([[1.0]]), np.ones((1, 1)), np.ones((1, 1)), np.zeros((1, 1)))[0] \
        == np.inf
    D = np.array([[3.0, 0.0], [0.0, -4.0]])
    g, info = hinfnorm(np.array([[-1.0]]), np.zeros((1, 2)), np.ones((2, 1)), D)
    assert g == pytest.approx(4.0)
    assert info.peak_frequency == np.inf
