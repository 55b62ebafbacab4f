"""The central Riccati controller (ulmlpv.synthesis.central) and hinfsyn's fallback to it
(ulmlpv.synthesis.riccati_fallback), against SLICOT SB10AD."""

import warnings

import numpy as np
import pytest
from conftest import bench_dir, bench_random_plant, slycot_gamma
from test_random_plants import random_plant

from ulmlpv.errors import InfeasibleError, UndecidedError, VerificationError
from ulmlpv.synthesis import GammaGapWarning, hinfsyn
from ulmlpv.synthesis.central import controller_at, normalise, riccati_optimum
from ulmlpv.synthesis.chain import without_d22
from ulmlpv.synthesis.plant import partition
from ulmlpv.synthesis.reconstruct import d22_transform
from ulmlpv.synthesis.verify import check_closed_loop


def _general_d(P, seed):
    """``P`` with D12, D21 neither [0; I] nor [0, I] (random invertible mixes of u, y and
    orthogonal ones of w, z) and a non-zero D22: the same problem, up to the controller's
    I/O, with every block of the normalisation exercised."""
    import control

    rng = np.random.default_rng(seed)
    p = partition(P, 1, 1)
    Qw, _ = np.linalg.qr(rng.standard_normal((2, 2)))
    Qz, _ = np.linalg.qr(rng.standard_normal((2, 2)))
    su, sy = 3.7, 0.21
    B = np.hstack([p.B1 @ Qw, p.B2 * su])
    C = np.vstack([Qz @ p.C1, p.C2 * sy])
    D = np.block([[Qz @ p.D11 @ Qw, Qz @ p.D12 * su], [sy * p.D21 @ Qw, np.full((1, 1), 0.4)]])
    return control.ss(p.A, B, C, D)


def _bench_plant(seed):
    """The "regular" (seed % 4 == 0) and "unstable" (seed % 4 == 3) plants of the bench."""
    return bench_random_plant(seed, ("regular", "", "", "unstable")[seed % 4])


@pytest.mark.parametrize("seed,n,spread", [(1, 3, 0.0), (5, 3, 3.0), (101, 4, 3.0)])
def test_riccati_optimum_and_central_controller_match_sb10ad(seed, n, spread):
    P = random_plant(seed, n, spread=spread)
    g_ric = slycot_gamma(P, 1, 1)
    assert g_ric is not None
    p = without_d22(partition(P, 1, 1))
    g, rep = riccati_optimum(p, 1.0, rtol=1e-8)
    assert g == pytest.approx(g_ric, rel=1e-6), rep
    K, erep = controller_at(p, 1.003 * g)
    assert K is not None, erep
    c = check_closed_loop(p, K, 1.003 * g, rtol=0.0)
    assert c.ok, c
    assert g_ric * (1 - 1e-6) <= c.norm <= 1.003 * g
    # just below the optimum the existence test fails
    assert controller_at(p, g_ric * (1 - 1e-4))[0] is None


def test_normalisation_and_d22():
    P = _general_d(random_plant(2, 4), 3)
    g_ric = slycot_gamma(P, 1, 1)
    assert g_ric is not None
    p = partition(P, 1, 1)
    Pn, _ = normalise(without_d22(p))
    np.testing.assert_allclose(Pn.D12, [[0.0], [1.0]], atol=1e-12)
    np.testing.assert_allclose(Pn.D21, [[0.0, 1.0]], atol=1e-12)
    g, _ = riccati_optimum(without_d22(p), 1.0, rtol=1e-8)
    assert g == pytest.approx(g_ric, rel=1e-6)
    K0, _ = controller_at(without_d22(p), 1.003 * g)
    c = check_closed_loop(p, d22_transform(K0, p.D22), 1.003 * g, rtol=0.0)
    assert c.ok and c.norm >= g_ric * (1 - 1e-6), c


#: SB10AD's optimum (job=1, gamma0 1e8, gtol 1e-9, as benchmarks/bench_random_plants.py
#: calls it; conftest's reference starts its bisection at 1e6, below seeds 20 and 27).
SB10AD_BENCH = {20: 1777008.7258925259, 24: 1812.3929836829518, 27: 1250483.1417775783,
                28: 7929.938346485354, 31: 369137.656129781}


@pytest.mark.parametrize("seed", sorted(SB10AD_BENCH))
def test_bench_plants_the_lmi_chain_cannot_solve(seed):
    """Badly scaled (24, 28) and unstable (27, 31) plants with optima 1.8e3-1.8e6: the LMI
    chain raises (no solution on 20; unstable closed loops from the LMI certificates on the
    others; on 31 the LMI optimum was 3 % below the Riccati one); the central controller
    at 1.003 x the Riccati optimum verifies."""
    P = _bench_plant(seed)
    g_ric = SB10AD_BENCH[seed]
    from ulmlpv.synthesis import GammaExcessWarning

    with warnings.catch_warnings():
        warnings.simplefilter("error", GammaExcessWarning)  # none about a replaced result
        warnings.simplefilter("ignore", GammaGapWarning)  # a wide certificate may be stated (31: 0.65 %)
        K, CL, gamma, info = hinfsyn(P, 1, 1, method="lmi", riccati_fallback="failure")
    assert info["verified"] and info["step"] == "riccati_central"
    assert info["gamma_lower_bound"] <= g_ric * (1 + 1e-6)  # the certificate never claims too much
    assert ("gamma_gap" in info) == (gamma > 1.005 * info["gamma_lower_bound"])  # at the default back-off
    assert np.max(np.linalg.eigvals(CL.A).real) < 0
    assert info["closed_loop_norm"] <= gamma * (1 + 1e-3)
    assert info["closed_loop_norm"] >= g_ric * (1 - 1e-6)
    assert gamma <= 1.005 * g_ric
    assert info["riccati_fallback"]["reason"].startswith("LMI ")


def test_without_the_fallback_the_lmi_error_stands():
    with pytest.raises(VerificationError):
        hinfsyn(_bench_plant(31), 1, 1, method="lmi", riccati_fallback=False)


def test_the_default_falls_back_to_riccati():
    K, CL, gamma, info = hinfsyn(_bench_plant(31), 1, 1)
    assert info["verified"] and info["step"] == "riccati_central"


def test_strongly_unstable_plant_still_raises():
    """Bench seed 3 (five poles up to Re = +20, state spread 1e4): no level up to 1e12
    passes the existence test (rho(X Y) = 16.6 gamma^2 at 1e12), SB10AD fails too: an
    error, never a certificate."""
    P = _bench_plant(3)
    with pytest.raises((InfeasibleError, UndecidedError, VerificationError)) as exc:
        hinfsyn(P, 1, 1, riccati_fallback=True)
    fb = exc.value.details["riccati_fallback"]
    assert not fb["verified"] and fb["gamma_riccati"] is None


def _order16(k):
    """``order16(k)`` of benchmarks/bench_random_plants.py (same draws)."""
    import control

    rng = np.random.default_rng(20261214 + 1000 + k)
    n = 16
    A = rng.standard_normal((n, n)) + rng.uniform(-1.0, 0.5) * np.eye(n)
    B = np.hstack([rng.standard_normal((n, 2)), rng.standard_normal((n, 1))])
    C = np.vstack([rng.standard_normal((2, n)), rng.standard_normal((1, n))])
    D = np.block([[0.1 * rng.standard_normal((2, 2)), np.array([[0.0], [1.0]])],
                  [np.array([[0.0, 1.0]]), np.zeros((1, 1))]])
    T = np.diag(10.0 ** rng.uniform(0.0, 0.0, n))
    Ti = np.linalg.inv(T)
    A, B, C = Ti @ A @ T, Ti @ B, C @ T
    A = (A - np.trace(A) / n * np.eye(n)) / np.sqrt(n) + rng.uniform(-1.0, 0.5) * np.eye(n)
    return control.ss(A, B, C, D)


def test_order16_plant_certified_beyond_larger_backoff_with_a_warning():
    """Order-16 case 0 of the benchmark (11 unstable poles): LMIs infeasible, SB10AD fails
    (its bisection starts at 1e8), the Riccati optimum is 2.41e9; the central controller
    misses the smaller back-offs in double precision (cond X ~5e14; at 1.003 x the
    closed-loop norm is 1.6e10, 6.4 x the level) and verifies at one of the excess
    back-offs (measured: 1.75 x), with a GammaExcessWarning."""
    from ulmlpv.synthesis import GammaExcessWarning
    from ulmlpv.synthesis.chain import backoff_ladder
    from ulmlpv.synthesis.core import SynthesisOptions

    with pytest.warns(GammaExcessWarning, match="riccati_central"):
        K, CL, gamma, info = hinfsyn(_order16(0), 1, 1, method="lmi", riccati_fallback="failure")
    assert info["verified"] and info["step"] == "riccati_central"
    excess = [b for name, b in backoff_ladder(SynthesisOptions()) if name == "excess_backoff"]
    b = info["verification"]["backoff"]
    assert b in excess and gamma == pytest.approx(b * info["gamma_opt"])
    assert info["gamma_opt"] == pytest.approx(2.407e9, rel=1e-3)
    assert info["closed_loop_norm"] <= gamma * (1 + 1e-3)
    assert np.max(np.linalg.eigvals(CL.A).real) < 0


def test_stalled_mode_replaces_a_verified_lmi_controller_only_by_a_lower_gamma():
    """Spinning-disk vertex 0 (SB10AD reports 134, not the optimum): the LMI chain verifies
    0.7433 at its widened back-off (1.01 x its optimum 0.7360); the Riccati bisection gives
    0.7356 and its central controller verifies at 1.003 x that, 0.7379."""
    import json

    import control

    d = json.loads((bench_dir() / "LPV_LPVTools_spinning_disk.json").read_text())
    p = d["points"][0]
    P = control.ss(np.array(p["A"]), np.hstack([p["B1"], p["B2"]]),
                   np.vstack([p["C1"], p["C2"]]),
                   np.block([[np.array(p["D11"]), np.array(p["D12"])],
                             [np.array(p["D21"]), np.array(p["D22"])]]))
    K, CL, gamma, info = hinfsyn(P, d["nmeas"], d["ncon"], method="lmi", riccati_fallback="stalled")
    assert info["verified"] and info["step"] == "riccati_central"
    assert gamma < info["lmi"]["gamma"] and info["lmi"]["verified"]
    assert gamma == pytest.approx(1.003 * info["gamma_opt"])
    assert info["closed_loop_norm"] <= gamma * (1 + 1e-3)
    assert np.max(np.linalg.eigvals(CL.A).real) < 0
