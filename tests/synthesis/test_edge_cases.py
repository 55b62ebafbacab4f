"""Edge cases of the input and the Riccati cross-check."""

import warnings

import numpy as np
import pytest
from conftest import load, to_ss

from ulmlpv.errors import UsageError
from ulmlpv.synthesis import SynthesisOptions, hinfsyn
from ulmlpv.synthesis.norms import hinfnorm
from ulmlpv.synthesis.solve import SolverStatus

ATOL = SynthesisOptions().gamma_atol


def _pc_plant():
    """python-control's TestHinf::testHinfsyn plant: the closed loop can be made exactly 0
    (SB10AD's K = -1/(s + 3) cancels w -> z), so the optimum is 0."""
    import control

    return control.ss(-1, [[1, 1]], [[1], [1]], [[0, 1], [1, 0]])


def test_optimum_zero_returns_a_verified_controller():
    K, CL, g, info = hinfsyn(_pc_plant(), 1, 1)
    assert info["verified"]
    # the absolute floor, not a relative rule on a solver's 1e-8 "optimum"
    assert g <= 1.05 * ATOL
    nrm, _ = hinfnorm(CL.A, CL.B, CL.C, CL.D)
    assert np.max(np.linalg.eigvals(CL.A).real) < 0 and nrm <= g * (1 + 1e-3)


def test_order_zero_plant_is_a_static_problem():
    import control

    # z = w + u, y = 0.5 w: u = -2 y cancels w exactly (optimum 0); z = w + u, y = w + ...
    P = control.ss(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((2, 0)), [[1.0, 1.0], [0.5, 0.0]])
    K, CL, g, info = hinfsyn(P, 1, 1)
    assert info["verified"] and g <= 1.05 * ATOL
    assert float(np.asarray(K.D)[0, 0]) == pytest.approx(-2.0, rel=1e-3)
    # not cancellable: z = [w; u], y = w -> gamma = 1 (u = 0 is optimal)
    P = control.ss(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((3, 0)),
                   [[1.0, 0.0], [0.0, 1.0], [1.0, 0.0]])
    K, CL, g, info = hinfsyn(P, 1, 1)
    assert info["verified"] and info["gamma_opt"] == pytest.approx(1.0, rel=1e-4)
    assert g <= info["gamma_opt"] * 1.005


@pytest.mark.parametrize("value", [np.nan, np.inf])
def test_non_finite_plant_is_refused_before_any_solve(value, monkeypatch):
    import control

    import ulmlpv.synthesis.chain as chain

    def no_solve(*a, **k):
        raise AssertionError("a solver was called")

    monkeypatch.setattr(chain, "timed_solve", no_solve)
    P = _pc_plant()
    B = np.asarray(P.B, dtype=float).copy()
    B[0, 1] = value
    with pytest.raises(UsageError, match=r"B2 has a non-finite entry .* at \(0, 0\)"):
        hinfsyn(control.ss(P.A, B, P.C, P.D), 1, 1)


def test_empty_performance_channels_are_refused():
    import control

    # nz = 0: the only output is the measurement
    with pytest.raises(UsageError, match="no performance output"):
        hinfsyn(control.ss(-1, [[1, 1]], [[1]], [[1, 0]]), 1, 1)
    # nw = 0: the only input is the control
    with pytest.raises(UsageError, match="no disturbance input"):
        hinfsyn(control.ss(-1, [[1]], [[1], [1]], [[1], [0]]), 1, 1)


def test_certified_bound_agrees_with_sb10ad_on_a_benchmark():
    d = load("SP_Example2_11")
    K, CL, g, info = hinfsyn(to_ss(d), 1, 1)
    lb = info["gamma_lower_bound"]
    g_ric = d["gamma_recomputed"]["slycot_sb10ad"]
    assert g_ric * (1 - 2e-4) <= lb <= g_ric * (1 + 1e-6)
    assert info["gamma_bracket"]["certified_by"] == "riccati"
    assert g == pytest.approx(1.003 * g_ric, rel=1e-4) and "gamma_gap" not in info


def test_sb10ad_is_a_diagnosis_that_decides_nothing():
    """With ``cross_check=True`` SB10AD's figure is reported; a wrong one changes nothing."""
    pytest.importorskip("slycot")

    d = load("SP_Example2_11")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        K, CL, g, info = hinfsyn(to_ss(d), 1, 1, method="lmi", cross_check=True)
    assert info["riccati"]["lower_bound"] == pytest.approx(d["gamma_recomputed"]["slycot_sb10ad"], rel=1e-5)
    assert info["gamma_lower_bound"] != info["riccati"]["lower_bound"]  # the certificate is ours


def test_a_stalled_result_is_flagged_against_the_certified_bound(monkeypatch):
    """Pretend the LMI route stopped 5 % high: the certified bracket must say so, loudly."""
    import ulmlpv.synthesis.hinf as hinf

    orig = hinf.synthesise

    def high(plants, opts):
        out = orig(plants, opts)
        out["gamma"] *= 1.05
        out["info"]["gamma"] = out["gamma"]
        return out

    monkeypatch.setattr(hinf, "synthesise", high)
    from ulmlpv.synthesis import GammaGapWarning

    with pytest.warns(GammaGapWarning, match="certified lower bound"):
        K, CL, g, info = hinfsyn(to_ss(load("SP_Example2_11")), 1, 1, method="lmi")
    assert info["gamma_vs_lower_bound"] == pytest.approx(1.05 * 1.003, rel=3e-3)
    assert "gamma_gap" in info


def test_no_sb10ad_subprocess_by_default(monkeypatch):
    import ulmlpv.synthesis.riccati as ric

    def refuse(*a, **k):
        raise AssertionError("SB10AD started without cross_check=True")

    monkeypatch.setattr(ric, "start", refuse)
    d = load("RCT_hinfopt_Problem2")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for method in ("auto", "lmi"):
            K, CL, g, info = hinfsyn(to_ss(d), 1, 1, method=method)
            assert "riccati" not in info and info["verified"]


def test_failure_carries_the_riccati_optimum_and_leaves_no_subprocess(monkeypatch):
    pytest.importorskip("slycot")
    import ulmlpv.synthesis.chain as chain
    import ulmlpv.synthesis.riccati as ric
    from ulmlpv.errors import UndecidedError
    from ulmlpv.synthesis.solve import SolveResult

    jobs = []
    orig = ric.start

    def start(*a, **k):
        jobs.append(orig(*a, **k))
        return jobs[-1]

    monkeypatch.setattr(ric, "start", start)
    monkeypatch.setattr(chain, "timed_solve", lambda *a, **k: SolveResult(
        None, SolverStatus.NUMERICAL_ERROR, 0, 0.0, 0.0, np.nan, "test"))
    d = load("SP_Example2_11")
    with pytest.raises(UndecidedError) as err:  # the fallback would rescue it
        hinfsyn(to_ss(d), 1, 1, method="lmi", riccati_fallback=False, cross_check=True)
    assert err.value.details["riccati"]["lower_bound"] == pytest.approx(
        d["gamma_recomputed"]["slycot_sb10ad"], rel=1e-5)
    assert jobs and jobs[0].proc.poll() is not None


def test_a_hung_sb10ad_is_killed_at_its_timeout(monkeypatch):
    import time

    import ulmlpv.synthesis.riccati as ric
    from ulmlpv.synthesis.plant import partition

    if not ric.slycot_available():
        pytest.skip("slycot not installed")
    monkeypatch.setattr(ric, "_SCRIPT", "import sys, time; sys.stdin.read(); time.sleep(60)")
    job = ric.start([partition(to_ss(load("SP_Example2_11")), 1, 1)], timeout=0.5)
    time.sleep(1.5)
    assert job.proc.poll() is not None  # killed by its timer, before anyone collected it
    out = ric.collect(job)
    assert "timed out" in out["reason"] and out["lower_bound"] is None


def test_polytopes_skip_the_cross_check_by_default():
    from ulmlpv.synthesis import hinfsyn_polytopic

    V = [to_ss(load("BenMX07_Ex6_2"))] * 2
    r = hinfsyn_polytopic(V, 1, 1, grid_points=0)
    assert "riccati" not in r.info


def test_riccati_collected_after_its_timeout_reads_the_answer():
    """Collected after the timeout, a job that had finished: communicate() with no time left
    timed out on the unread pipes, and the answer was lost to an UnboundLocalError (seen under
    load on a random plant). Either the answer or 'timed out' comes back, never an error."""
    import time

    import ulmlpv.synthesis.riccati as ric
    from ulmlpv.synthesis.plant import partition

    P = partition(to_ss(load("SP_Example2_11")), 1, 1)
    job = ric.start([P], timeout=8.0)
    time.sleep(9.0)
    out = ric.collect(job)
    assert out["lower_bound"] is not None or "timed out" in out.get("reason", "")
    assert ric.collect(job) is out  # cached: a second candidate reads the same result


#: Mixed-sensitivity plants with an unstable G and a squared near-integrating W1 whose returned gamma
#: stays far above SB10AD's optimum (the fallback's own Riccati bisection, and a larger back-off):
#: (G gain, G lags T1 and T2 (squared), unstable pole, W1 crossover, W1 corner, W1 integrator
#: factor, W3 gain).
STOPPED_SHORT = [(2.4631, 1.682996, 0.010378, 1.521235, 1.5, 4.607869, 0.00025448, 0.214449),
                 (10.265289, 1.187805, 0.0109466, 1.587752, 1.5, 7.577167, 0.00459766, 0.140845)]


@pytest.mark.parametrize("case", STOPPED_SHORT)
def test_a_returned_gamma_far_above_the_lower_bound_is_never_silent(case):
    import control as ct

    from ulmlpv.synthesis import GammaGapWarning

    k, T1, T2, p, w0, a, e, w3 = case
    s = ct.tf("s")
    G = k / ((T1 * s + 1) * (T2 * s + 1) ** 2) * (s + 1) / (s - p)
    W1 = (s / w0**0.5 + a) ** 2 / (s + a * e) ** 2
    P = ct.augw(ct.ss(G), ct.ss(W1), ct.ss(ct.tf(w3, 1)))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        K, CL, g, info = hinfsyn(ct.ss(P.A, P.B, P.C, P.D), 1, 1)
    lb = info.get("gamma_lower_bound")
    if lb is None:
        pytest.skip("no SB10AD lower bound (slycot not installed)")
    if g > 1.005 * lb:  # stopped short: a gap warning with both numbers
        gaps = [str(m.message) for m in caught if issubclass(m.category, GammaGapWarning)]
        assert gaps and f"{g:.6g}" in gaps[-1] and f"{lb:.6g}" in gaps[-1], gaps
        assert info["gamma_gap"] == gaps[-1]
