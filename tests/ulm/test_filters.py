"""The paper's filter G_f (eqs. 18-19): its transfers, and a realisation that is scaled like the lag."""

import numpy as np
import pytest

from ulmlpv.ulm.filters import UlmFilter, paper_filter


def _transfer(A, B, C, s):
    return C @ np.linalg.solve(s * np.eye(A.shape[0]) - A, B[:, 0])


@pytest.mark.parametrize("T", [0.02, 0.05, 0.2])
def test_paper_filter_realises_eq_18_and_its_low_pass(T):
    """C_der gives G_f(s) = s / (T^2 s^2 + 2 T s + 1) (eq. 18), C_lp the low-pass 1 / (T s + 1)^2."""
    A, B, Clp, Cder = paper_filter(T)
    for s in [0.0, 0.3j, 2j, 1.0 + 7j, 40j]:
        den = T * T * s * s + 2 * T * s + 1
        assert abs(_transfer(A, B, Cder, s) - s / den) < 1e-12 * max(1.0, abs(s / den))
        assert abs(_transfer(A, B, Clp, s) - 1.0 / den) < 1e-12


@pytest.mark.parametrize("T", [0.02, 0.05, 0.2])
def test_paper_filter_entries_are_of_order_one_over_t(T):
    """Every entry is O(1/T), as the lag's 1/tau: the eq. 19 realisation as printed (B = 1/T^2, the
    low-pass -T^2 x_2) spread them by 1/T^2 and made the ULM's integral mode look uncontrollable to the
    synthesis pre-check (tests/design/test_generalised.py)."""
    A, B, Clp, Cder = paper_filter(T)
    assert T * np.max(np.abs(A)) <= 2.0 and T * np.max(np.abs(B)) <= 1.0
    assert np.max(np.abs(Clp)) <= 1.0 and T * np.max(np.abs(Cder)) <= 1.0


def test_discrete_paper_filter_has_unit_dc_gain_and_a_zero_dc_derivative():
    Ad, Bd, Clp, Cder = UlmFilter("paper", T=0.05, h=0.01).discrete()
    z = np.linalg.solve(np.eye(2) - Ad, Bd)  # steady state for a unit input
    assert abs(Clp @ z - 1.0) < 1e-12 and abs(Cder @ z) < 1e-10
