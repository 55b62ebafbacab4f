"""Plants the code has not seen: seeded random, some badly scaled, against SLICOT SB10AD.

Seed 7 was a strict xfail (the LMI gamma stage stalls 1.6 % above the Riccati optimum, no
stable controller at 0.3 % back-off); the Riccati fallback of ``hinfsyn``
(:mod:`ulmlpv.synthesis.riccati_fallback`, ``riccati_fallback="failure"``) now certifies
1.003 x SB10AD there.
"""

import numpy as np
import pytest
from conftest import slycot_gamma

from ulmlpv.synthesis import hinfsyn
from ulmlpv.synthesis.norms import hinfnorm


def random_plant(seed, n, nw=2, nz=2, nu=1, ny=1, spread=0.0):
    """Stabilisable/detectable, regular (D12 full column rank, D21 full row rank), with
    the state scaled by 10**U(-spread, spread)."""
    import control

    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n)) + rng.uniform(-0.5, 0.5) * np.eye(n)
    B1 = rng.standard_normal((n, nw))
    B2 = rng.standard_normal((n, nu))
    C1 = rng.standard_normal((nz, n))
    C2 = rng.standard_normal((ny, n))
    D11 = 0.1 * rng.standard_normal((nz, nw))
    D12 = np.vstack([np.zeros((nz - nu, nu)), np.eye(nu)])
    D21 = np.hstack([np.zeros((ny, nw - ny)), np.eye(ny)])
    D22 = np.zeros((ny, nu))
    T = np.diag(10.0 ** rng.uniform(-spread, spread, n))
    Ti = np.linalg.inv(T)
    A, B1, B2, C1, C2 = T @ A @ Ti, T @ B1, T @ B2, C1 @ Ti, C2 @ Ti
    return control.ss(A, np.hstack([B1, B2]), np.vstack([C1, C2]),
                      np.block([[D11, D12], [D21, D22]]))


CASES = [(1, 3, 0.0), (2, 4, 0.0), (3, 5, 0.0), (4, 6, 0.0),
         (5, 3, 3.0), (6, 4, 3.0), (7, 5, 3.0), (8, 6, 2.0),
         (100, 3, 0.0), (101, 4, 3.0), (102, 5, 0.0), (103, 6, 3.0), (105, 3, 3.0),
         (106, 4, 0.0), (107, 5, 3.0),
         (108, 6, 0.0), (110, 3, 0.0), (111, 4, 3.0),
         (112, 5, 0.0), (115, 3, 3.0), (117, 5, 3.0), (120, 3, 0.0)]


@pytest.mark.parametrize("seed,n,spread", CASES)
def test_random_plant_against_riccati(seed, n, spread):
    P = random_plant(seed, n, spread=spread)
    g_ric = slycot_gamma(P, 1, 1)
    assert g_ric is not None, "SB10AD (job=1) failed or timed out on a regular plant"
    K, CL, gamma, info = hinfsyn(P, 1, 1, gamma_backoff=1.003, riccati_fallback="failure")
    assert info["verified"]
    assert np.max(np.linalg.eigvals(CL.A).real) < 0
    nrm, _ = hinfnorm(CL.A, CL.B, CL.C, CL.D)
    assert nrm <= gamma * (1 + 1e-3)
    assert nrm >= g_ric * (1 - 1e-6)  # nothing beats the optimum
    assert gamma <= g_ric * 1.005, (gamma, g_ric, info["gamma_first"])
