"""The certified bracket of :func:`ulmlpv.synthesis.hinfsyn`: every returned gamma comes with a
lower bound the synthesis proves itself, and a gap between them is never silent.

The plants are the ones on which a bracket borrowed from SB10AD, or none, hid a gap: mixed
sensitivity with an unstable G and a squared near-integrating W_S (the LMI chain fails on them,
a naive Riccati bisection stops 28x high), strongly scaled realisations of the shared benchmarks
(cond(T) up to 1e5; python-control's robust_siso design 2 up to 8e4), and every route (gamma
iteration, LMI, LMI forced by ``method``).
"""

import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
from conftest import load, lti_names, to_ss

from ulmlpv.synthesis import GammaGapWarning, hinfsyn
from ulmlpv.synthesis.central import existence, schur_balanced
from ulmlpv.synthesis.chain import without_d22
from ulmlpv.synthesis.plant import partition

sys.path.insert(0, str(Path(__file__).parent))
from test_realisation import RIC, robust_examples  # noqa: E402


def unstable_mixsens(k, p, tau1, tau2, wb, eps, w2):
    """``augw(G, W_S, W_KS)``: ``G = k (s + 1) / ((tau1 s + 1) (tau2 s + 1)^2 (s - p))``,
    ``W_S = (s / sqrt(1.5) + wb)^2 / (s + wb eps)^2``, ``W_KS = w2``."""
    import control as ct

    s = ct.tf("s")
    G = k / ((tau1 * s + 1) * (tau2 * s + 1) ** 2) * (s + 1) / (s - p)
    W1 = (s / 1.5 ** 0.5 + wb) ** 2 / (s + wb * eps) ** 2
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)  # augw's connect()
        P = ct.augw(ct.ss(G), ct.ss(W1), ct.ss(ct.tf(w2, 1)))
    return ct.ss(P.A, P.B, P.C, P.D)


#: Two plants of the family on which a naive Riccati bisection stopped 28x high and the LMI
#: chain 5 % high, and the optima SB10AD's central controller verifies at (1.002 x 1.7297, 0.9433).
ONE_LINERS = [((2.4631, 1.521235, 1.682996, 0.010378, 4.607869, 0.00025448, 0.214449), 1.7297),
              ((10.265289, 1.587752, 1.187805, 0.0109466, 7.577167, 0.00459766, 0.140845), 0.9433)]


def _random_mixsens(seed):
    """Seeded draws of :func:`unstable_mixsens`'s family (the one-liners' ranges)."""
    rng = np.random.default_rng(seed)
    return (float(10 ** rng.uniform(0, 1.2)), float(rng.uniform(0.2, 2.0)), float(rng.uniform(0.5, 2.0)),
            float(rng.uniform(0.005, 0.02)), float(rng.uniform(2.0, 10.0)), float(10 ** rng.uniform(-4, -2)),
            float(10 ** rng.uniform(-1, -0.5)))


def _check(P, nmeas=1, ncon=1, **kw):
    """hinfsyn with its warnings recorded; asserts the bracket's invariants, returns (gamma, info, gap warned)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        K, CL, gamma, info = hinfsyn(P, nmeas, ncon, **kw)
    warned = any(issubclass(w.category, GammaGapWarning) for w in caught)
    assert info["verified"] and info["closed_loop_norm"] <= gamma * (1 + 1e-3)
    lb = info.get("gamma_lower_bound")
    if lb is not None:
        # the bound is a proof: nothing verifies below it, and a wide bracket is said
        assert info["closed_loop_norm"] >= lb * (1 - 1e-6)
        assert warned == (gamma > 1.005 * lb), (gamma, lb, warned)
        if info["gamma_bracket"]["certified_by"] == "riccati":  # a failure of the existence test below it
            p = without_d22(partition(P, nmeas, ncon))
            assert existence(p, lb * (1 - 1e-9))[3]["verdict"] != "feasible"
    return gamma, info, warned


@pytest.mark.parametrize("case", range(len(ONE_LINERS)))
def test_two_hard_mixed_sensitivity_plants_come_within_half_a_percent(case):
    params, opt = ONE_LINERS[case]
    gamma, info, warned = _check(unstable_mixsens(*params))
    assert not warned and info["step"] == "riccati_central"
    assert opt * (1 - 5e-4) <= info["gamma_lower_bound"] <= gamma <= 1.005 * opt


@pytest.mark.parametrize("seed", range(12))
def test_random_unstable_mixed_sensitivity_is_bracketed(seed):
    """Seeds 0-11 (nobody tuned to them): measured 1.0030-1.0031 x the certified bound on all 12."""
    gamma, info, warned = _check(unstable_mixsens(*_random_mixsens(20261225 + seed)))
    assert not warned and gamma <= 1.005 * info["gamma_lower_bound"]


def scaled_transform(P, nmeas, ncon, seed, spread):
    """``x = T x'`` with T = Q diag(10**U(-spread, spread)) (Q orthogonal on even seeds, I on odd
    ones: a pure diagonal scaling), ``u = Su u'``, ``y' = y / Sy``; returns (plant, cond(T))."""
    import control

    rng = np.random.default_rng(seed)
    n = P.nstates
    Q = np.linalg.qr(rng.standard_normal((n, n)))[0] if seed % 2 == 0 else np.eye(n)
    T = Q @ np.diag(10.0 ** rng.uniform(-spread, spread, n))
    Ti = np.linalg.inv(T)
    A, B, C, D = (np.asarray(M, dtype=float) for M in (P.A, P.B, P.C, P.D))
    Bi = np.diag(np.concatenate([np.ones(B.shape[1] - ncon), 10.0 ** rng.uniform(-1, 1, ncon)]))
    Co = np.diag(np.concatenate([np.ones(C.shape[0] - nmeas), 10.0 ** -rng.uniform(-1, 1, nmeas)]))
    return control.ss(Ti @ A @ T, Ti @ B @ Bi, Co @ C @ T, Co @ D @ Bi), float(np.linalg.cond(T))


@pytest.mark.parametrize("name", lti_names())
def test_strongly_scaled_benchmarks_keep_their_gamma(name):
    """Every shared LTI benchmark under 4 transforms with cond(T) from 4 to 4e5 (spread 10**+-3):
    the returned gamma within 0.5 % of SB10AD's optimum, never below it, and bracketed."""
    d = load(name)
    P0, nmeas, ncon = to_ss(d), np.shape(d["C2"])[0], np.shape(d["B2"])[1]
    g_ric = d["gamma_recomputed"]["slycot_sb10ad"]
    for seed in range(4):
        P, cond = scaled_transform(P0, nmeas, ncon, seed, 3.0)
        gamma, info, warned = _check(P, nmeas, ncon)
        assert g_ric * (1 - 1e-6) <= info["closed_loop_norm"] and gamma <= 1.005 * g_ric, (seed, cond, gamma)


def test_every_route_carries_the_certified_bound():
    """The LMI route (asked for, or a pole region) is bracketed by the same certificate; with a
    region the bound is only reported (the region raises the optimum legitimately)."""
    d = load("SGC97_Example7_Hinf")
    P = to_ss(d)
    g_auto, info_auto, _ = _check(P)
    g_lmi, info_lmi, _ = _check(P, method="lmi")
    assert info_lmi["step"] != "riccati_central"
    assert info_lmi["gamma_lower_bound"] == pytest.approx(info_auto["gamma_lower_bound"], rel=1e-6)
    with warnings.catch_warnings():
        warnings.simplefilter("error", GammaGapWarning)
        K, CL, g_reg, info = hinfsyn(P, 1, 1, alpha_min=0.5, r_max=20.0)
    assert info["gamma_lower_bound"] <= g_reg and "gamma_gap" not in info


def test_method_riccati_refuses_what_it_cannot_do():
    from ulmlpv.errors import UsageError

    P = to_ss(load("SGC97_Example7_Hinf"))
    with pytest.raises(UsageError, match="pole region"):
        hinfsyn(P, 1, 1, method="riccati", alpha_min=0.5)
    with pytest.raises(UsageError, match="method must be"):
        hinfsyn(P, 1, 1, method="slicot")


def test_infeasible_only_with_a_certificate():
    """An unstable mode the control input cannot reach: no controller exists, and the error
    names the mode (a PBH test, not the solver's status)."""
    import control

    from ulmlpv.errors import InfeasibleError

    A = np.diag([1.0, -1.0])
    B = np.array([[1.0, 0.0], [1.0, 1.0]])            # [B1, B2]: u does not reach x1
    C = np.array([[1.0, 1.0], [0.0, 0.0], [1.0, 1.0]])  # [C1; C2]
    D = np.array([[0.0, 0.0], [0.0, 1.0], [1.0, 0.0]])
    with pytest.raises(InfeasibleError) as exc:
        hinfsyn(control.ss(A, B, C, D), 1, 1)
    assert exc.value.details["certificate"] and "uncontrollable" in str(exc.value)


@pytest.mark.parametrize("name", lti_names())
def test_the_frequency_wise_parrott_bound_is_below_every_optimum(name):
    """The solver-free bound of singular problems, checked where the optimum is known."""
    from ulmlpv.synthesis.lower_bound import frequency_parrott_bound

    d = load(name)
    p = partition(to_ss(d), np.shape(d["C2"])[0], np.shape(d["B2"])[1])
    lb, _ = frequency_parrott_bound(p)
    assert 0.0 <= lb <= d["gamma_recomputed"]["slycot_sb10ad"] * (1 + 1e-9)


def test_a_singular_problem_states_its_weaker_certificate():
    """Mixed sensitivity on S and T without a weight on the control (D12 = 0): no Riccati
    certificate; the frequency-wise bound is stated, and a gap to it warns, saying why it is
    weaker."""
    import control as ct

    s = ct.tf("s")
    G = ct.ss(200 / ((10 * s + 1) * (0.05 * s + 1) ** 2))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        P = ct.ss(ct.augw(G, ct.ss((s / 1.5 + 10) / (s + 1e-3)), None, ct.ss(ct.tf(0.5, 1))))
    gamma, info, warned = _check(P)
    br = info["gamma_bracket"]
    assert br["certified_by"] == "frequency-wise Parrott bound" and "singular" in br["why_not_riccati"]
    assert 0 < br["lower"] <= gamma
    assert warned == (gamma > 1.005 * br["lower"]) and ("singular problem" in info["gamma_gap"] if warned else True)


def test_the_schur_balanced_realisation_is_the_same_system():
    """Same frequency response to rounding, A quasi-triangular up to the power-of-two scaling."""
    rng = np.random.default_rng(5)
    n = 6
    T = np.linalg.qr(rng.standard_normal((n, n)))[0] @ np.diag(10.0 ** rng.uniform(-3, 3, n))
    A0 = np.diag(-np.logspace(-3, 1, n)) + np.triu(rng.standard_normal((n, n)), 1)
    A = np.linalg.solve(T, A0 @ T)
    p = partition(_ss(A, np.linalg.solve(T, rng.standard_normal((n, 3))), rng.standard_normal((3, n)) @ T), 1, 1)
    b = schur_balanced(p)
    assert np.allclose(np.tril(b.A, -2), 0.0)
    for w in (1e-3, 0.1, 10.0):
        Gp = _freq(p, w)
        assert np.allclose(_freq(b, w), Gp, rtol=1e-7, atol=1e-9 * np.abs(Gp).max())


def _ss(A, B, C):
    import control

    return control.ss(A, B, C, np.zeros((C.shape[0], B.shape[1])) + np.eye(C.shape[0], B.shape[1]))


def _freq(p, w):
    n = p.A.shape[0]
    B, C = np.hstack([p.B1, p.B2]), np.vstack([p.C1, p.C2])
    return C @ np.linalg.solve(1j * w * np.eye(n) - p.A, B)


@pytest.mark.parametrize("seed", range(6))
def test_robust_siso_design_2_in_strongly_scaled_realisations(seed):
    """python-control's robust_siso design 2 (squared near-integrating weight, DC gain 1e8) under
    cond(T) 2e2-8e4: within 0.5 % of SB10AD's optimum, and a certified bound never above it (the
    given coordinates leave most levels undecided there; the Schur-balanced ones decide them)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        P0, nmeas, ncon = robust_examples()["robust_siso_2"]
    P, cond = scaled_transform(P0, nmeas, ncon, seed, 3.0)
    gamma, info, warned = _check(P, nmeas, ncon)
    opt = RIC["robust_siso_2"]
    assert gamma <= 1.005 * opt, (cond, gamma)
    assert info["gamma_lower_bound"] <= opt * (1 + 1e-6), (cond, info["gamma_lower_bound"])


def test_every_result_has_its_typed_summary():
    """``.summary`` reads the same figures on every route: LTI (gamma iteration and LMI),
    polytopic and gridded."""
    import control as ct

    from ulmlpv.synthesis import SynthesisSummary, hinfsyn_grid, hinfsyn_polytopic

    def vertex(a):
        return ct.ss([[a]], [[1.0, 1.0]], [[1.0], [0.0], [1.0]], [[0.0, 0.0], [0.0, 1.0], [1.0, 0.0]])

    P = unstable_mixsens(*ONE_LINERS[0][0])
    for method in ("auto", "lmi"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            _, _, gamma, info = hinfsyn(P, 1, 1, method=method)
        sm = info.summary
        assert isinstance(sm, SynthesisSummary) and sm.gamma == gamma and sm.verified
        assert sm.step == info["step"] and sm.gamma_lower_bound == info["gamma_lower_bound"]
        assert sm.certified_by == info["gamma_bracket"]["certified_by"]
        assert sm.closed_loop_norm == info["closed_loop_norm"] <= gamma * (1 + 1e-3)
        assert sm.warnings == tuple(info[k] for k in ("gamma_gap", "gamma_excess") if k in info)
        assert sm.solves == len(info.get("solves") or ())
    res = hinfsyn_polytopic([vertex(-1.0), vertex(1.0)], 1, 1, bounds=[(-1.0, 1.0)],
                            plant_at=lambda rho: vertex(float(rho[0])))
    grid = hinfsyn_grid(lambda rho: vertex(float(rho)), np.linspace(-1.0, 1.0, 5), [lambda r: 1.0, lambda r: float(r)],
                        [lambda r: 0.0, lambda r: 1.0], [(-0.5, 0.5)], 1, 1)
    for r in (res, grid):
        sm = r.summary
        assert sm.gamma == r.gamma and sm.verified and sm.step == r.info["step"]
        assert sm.gamma_opt == r.info["gamma_opt"] and sm.seconds == r.info["timings"]["total"] > 0


def test_the_full_information_bound_certifies_a_problem_with_an_axis_zero():
    """``x' = x + w + u``, ``z = [x; u]``, ``y = x + w``: A - B1 D21^-1 C2 = 0 puts a zero on the
    axis (no two-Riccati certificate); the full-information optimum proves the bracket to 0.3 %."""
    import control as ct

    from ulmlpv.synthesis.hinf import FULL_INFORMATION

    P = ct.ss([[1.0]], [[1.0, 1.0]], [[1.0], [0.0], [1.0]], [[0.0, 0.0], [0.0, 1.0], [1.0, 0.0]])
    gamma, info, warned = _check(P)
    assert info["gamma_bracket"]["certified_by"] == FULL_INFORMATION and not warned
    assert 0.9999 < info["gamma_lower_bound"] <= 1.0 < gamma <= 1.0031


@pytest.mark.parametrize("name", lti_names())
def test_the_full_information_bound_is_below_every_optimum(name):
    """On every shared benchmark and two strongly scaled realisations of it (measured on all 13
    plants x 25 realisations of benchmarks/bench_realisation.py: at most 0.99999 x the optimum)."""
    from ulmlpv.synthesis.lower_bound import full_information_bound

    d = load(name)
    P0, nmeas, ncon = to_ss(d), np.shape(d["C2"])[0], np.shape(d["B2"])[1]
    opt = d["gamma_recomputed"]["slycot_sb10ad"]
    for P in (P0, scaled_transform(P0, nmeas, ncon, 0, 3.0)[0], scaled_transform(P0, nmeas, ncon, 1, 3.0)[0]):
        assert full_information_bound(partition(P, nmeas, ncon), 1.003 * opt) <= opt * (1 + 1e-6)
