"""The ULM loop's integral mode: u_LPV -> e is the ultra-local model e' = -alpha u_LPV at low frequency."""

import numpy as np
import pytest

from ulmlpv.ulm.extended import DesignModel, extended_model
from ulmlpv.ulm.filters import UlmFilter

MODEL = DesignModel(mass=1500.0, k_drag=0.396, T=0.3)
H = 0.01


@pytest.mark.parametrize("kind, kw", [("lag", {}), ("paper", {}), ("paper", {"acceleration": "estimated"}),
                                      ("paper", {"filter_acceleration": True})])
def test_lpv_increment_to_error_is_the_ultra_local_integrator(kind, kw):
    """u_LPV -> e = v_ref - v has a pole at s = 0 and no zero there, for the lag and the paper's filter:
    at low frequency e' = -alpha_pct u_LPV (the ultra-local model), exactly
    s H(s) -> -alpha_pct P0 / (alpha_pct D + P0) with P0 = b / (k_d P_d) (m/s per %) the plant's DC gain
    and D = 2 T_eq or tau_eq the filter's mean delay (s). This mode is what the synthesis must move."""
    b, P_d, alpha = 30.0, 12.0, 5.0
    ext = extended_model(MODEL, b, P_d, alpha, "feedforward", H, kind, 0.1, T=0.05, **kw, discrete=False)
    n = ext.A.shape[0]

    def e_of_ulpv(s):
        return -(ext.C[0] @ np.linalg.solve(s * np.eye(n) - ext.A, ext.Bu[:, 0]))

    a = alpha / 100.0
    P0 = b / (MODEL.k_drag * P_d)
    D = UlmFilter(kind, 0.1, 0.05, H).mean_delay()
    residue = -a * P0 / (a * D + P0)
    for s in (1e-8j, 1e-6j):
        assert abs(s * e_of_ulpv(s) - residue) < 1e-4 * a
