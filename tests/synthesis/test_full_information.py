"""The full-information route (ulmlpv.synthesis.full_information): when it applies, that its
controller gives exactly the full-information closed loop, that it reaches the optimum on
python-control's robust_siso design 2 (the case the projected LMIs cannot certify), and the
measured reason they cannot."""

import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sla
from conftest import bench_random_plant, load, slycot_gamma, to_ss

from ulmlpv.synthesis import hinfsyn
from ulmlpv.synthesis.full_information import applicable, law, observer_controller
from ulmlpv.synthesis.plant import Plant, partition
from ulmlpv.synthesis.verify import closed_loop_matrices

sys.path.insert(0, str(Path(__file__).parent))
from test_realisation import RIC, robust_examples, transform  # noqa: E402


def _siso2():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        P, nmeas, ncon = robust_examples()["robust_siso_2"]
    return P, nmeas, ncon


def test_applicable_says_why_not():
    P, nmeas, ncon = _siso2()
    assert applicable(partition(P, nmeas, ncon)) == (True, "")
    d = load("BenMX07_Ex6_2")  # two disturbances, one measurement
    ok, why = applicable(partition(to_ss(d), 1, 1))
    assert not ok and "not square" in why
    d = load("RCT_hinfopt_Problem2")  # A - B1 D21^-1 C2 has an unstable pole
    ok, why = applicable(partition(to_ss(d), 1, 1))
    assert not ok and "not Hurwitz" in why


def test_observer_controller_gives_the_full_information_loop():
    """w -> z of the estimator-based controller equals that of u = F x + L w."""
    rng = np.random.default_rng(3)
    n, nw, nu, nz = 4, 2, 1, 2
    A = rng.standard_normal((n, n)) - 3.0 * np.eye(n)
    P = Plant(A, rng.standard_normal((n, nw)), rng.standard_normal((n, nu)),
              rng.standard_normal((nz, n)), rng.standard_normal((nw, n)),
              rng.standard_normal((nz, nw)), rng.standard_normal((nz, nu)),
              np.eye(nw) + 0.3 * rng.standard_normal((nw, nw)), np.zeros((nw, nu)))
    assert applicable(P)[0]
    X = np.eye(n) + 0.1 * np.ones((n, n))
    W = rng.standard_normal((nu, n))
    L = rng.standard_normal((nu, nw))
    F = W @ np.linalg.inv(X)
    K = observer_controller(P, law(X, W), L)
    Acl, Bcl, Ccl, Dcl = closed_loop_matrices(P, K)
    Afi, Bfi = P.A + P.B2 @ F, P.B1 + P.B2 @ L
    Cfi, Dfi = P.C1 + P.D12 @ F, P.D11 + P.D12 @ L
    for w in (0.0, 0.3, 2.0, 40.0):
        s = 1j * w
        G = Ccl @ np.linalg.solve(s * np.eye(Acl.shape[0]) - Acl, Bcl) + Dcl
        Gfi = Cfi @ np.linalg.solve(s * np.eye(n) - Afi, Bfi) + Dfi
        assert np.allclose(G, Gfi, rtol=1e-9, atol=1e-12)


def test_robust_siso_design_2_at_the_optimum():
    P, nmeas, ncon = _siso2()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a GammaGapWarning would fail
        K, CL, gamma, info = hinfsyn(P, nmeas, ncon, method="lmi")
    assert info["verified"] and info["full_information"]["used"]
    g_ric = RIC["robust_siso_2"]
    assert gamma <= 1.005 * g_ric
    assert g_ric * (1 - 1e-6) <= info["closed_loop_norm"] <= gamma * (1 + 1e-3)
    # measured 169 rad/s with the disk of FI_DISK_FACTORS (3.2e4 without)
    assert np.max(np.abs(np.linalg.eigvals(CL.A))) < 2e4


def test_general_route_still_runs_when_asked():
    """``full_information=False`` takes the projected LMIs (the polytopic default). Their chain
    may fail on this plant; the result is then the Riccati fallback's, which keeps the LMI
    route's figures under ``info["lmi"]``."""
    P, nmeas, ncon = _siso2()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            K, CL, gamma, info = hinfsyn(P, nmeas, ncon, method="lmi", full_information=False)
        except Exception as exc:  # noqa: BLE001 - the general route may fail here
            info = exc.details["info"]
    assert "full_information" not in info
    lmi = info["lmi"] if info.get("step") == "riccati_central" else info
    assert lmi["first_gamma_solve"] == "projected"


@pytest.mark.parametrize("factor", [1.003, 2.0, 1000.0])
def test_why_the_projected_lmis_fail_on_design_2(factor):
    """Every certificate pair of the projected LMIs has eig(X Y) >= 1e16 at any gamma.

    With D21 invertible the Y side reduces to ``Aw' Y + Y Aw + Q < 0`` (``Aw = A - B1
    D21^-1 C2``, ``Q = Ct' Ct / g - g C2' C2``, ``Ct = C1 - D11 D21^-1 C2``), so
    ``Y >= Y_min`` (Lyapunov equation); the X side needs ``X >= g X_inf^-1`` (X_inf: the
    stabilising solution of the state-feedback H-inf Riccati equation). Then
    ``lambda_max(X Y) >= lambda_max(X_min^1/2 Y_min X_min^1/2)``.
    """
    P, nmeas, ncon = _siso2()
    p = partition(P, nmeas, ncon)
    g = factor * RIC["robust_siso_2"]
    nw, nu = p.B1.shape[1], p.B2.shape[1]
    Aw = p.A - p.B1 @ np.linalg.solve(p.D21, p.C2)
    Ct = p.C1 - p.D11 @ np.linalg.solve(p.D21, p.C2)
    Q = Ct.T @ Ct / g - g * p.C2.T @ p.C2
    Ymin = sla.solve_continuous_lyapunov(Aw.T, -Q)
    D1 = np.hstack([p.D11, p.D12])
    R = D1.T @ D1 - np.diag([g * g] * nw + [0.0] * nu)
    Xinf = sla.solve_continuous_are(p.A, np.hstack([p.B1, p.B2]), p.C1.T @ p.C1, R,
                                    s=p.C1.T @ D1)
    assert np.all(np.linalg.eigvalsh(Xinf) > 0)
    Xmin_half = np.real(sla.sqrtm(g * np.linalg.inv(Xinf)))
    lam = np.max(np.linalg.eigvalsh(Xmin_half @ Ymin @ Xmin_half))
    assert lam > 1e16  # measured 2.5e16-2.7e16; double precision resolves ~4.5e15


def _mixsens(seed):
    """``augw(G, W_S, 1)`` with a random stable G and a squared near-integrating W_S: the bench's plant."""
    return bench_random_plant(seed, "mixsens")


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 25])
def test_random_mixed_sensitivity_is_realisation_independent(seed):
    """Measured on the 8 mixed-sensitivity seeds of the benchmark, 3 transforms each:
    1.0030-1.0031 x SB10AD on all 24 (seed 1 was 1.01 x before the estimator was built from
    the diagonally scaled plant)."""
    P0 = _mixsens(seed)
    g_ric = slycot_gamma(P0, 1, 1)
    assert g_ric is not None
    for t in range(3):
        K, CL, gamma, info = hinfsyn(transform(P0, 1, 1, t), 1, 1, method="lmi")
        assert info["verified"] and info["full_information"]["used"]
        assert gamma <= 1.005 * g_ric, (t, gamma, g_ric)
        assert info["closed_loop_norm"] >= g_ric * (1 - 1e-6)
