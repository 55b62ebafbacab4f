"""Options: pole regions, fallback reporting, refusals, exported names."""


from dataclasses import replace

import numpy as np
import pytest
from conftest import load, to_ss

from ulmlpv.errors import UsageError
from ulmlpv.synthesis import hinfsyn
from ulmlpv.synthesis.solve import SolverStatus


def test_pole_region_is_respected():
    P = to_ss(load("SGC97_Example7_Hinf"))
    K0, CL0, g0, info0 = hinfsyn(P, 1, 1)
    poles0 = np.linalg.eigvals(CL0.A)
    r_max = 0.5 * np.max(np.abs(poles0))
    alpha = 0.5
    K, CL, g, info = hinfsyn(P, 1, 1, r_max=r_max, alpha_min=alpha, zeta_min=0.3)
    p = np.linalg.eigvals(CL.A)
    assert np.max(np.abs(p)) < r_max
    assert np.max(p.real) < -alpha
    assert np.min(-p.real / np.abs(p)) > 0.3
    assert info["verification"]["vertices"][0]["region"]["ok"]
    assert g >= g0 / 1.01 * (1 - 1e-6)  # a region can only cost performance


def test_info_reports_the_chain_and_margins():
    P = to_ss(load("RCT_hinfopt_Problem2"))
    K, CL, g, info = hinfsyn(P, 1, 1, method="lmi")
    assert info["step"] == "backoff" and info["verified"]
    assert g == pytest.approx(info["gamma_opt"] * 1.003, rel=1e-12)
    v = info["verification"]
    assert v["lmi"]["worst_rel_margin"] > -1e-7
    assert v["vertices"][0]["stable"] and v["vertices"][0]["norm"] <= g
    assert set(info["timings"]) >= {"build", "solver_total", "verify", "total"}
    assert all("status" in s for s in info["solves"])


def test_unknown_option_and_bad_partition():
    P = to_ss(load("RCT_hinfopt_Problem2"))
    with pytest.raises(UsageError, match="gamma_bakcoff"):
        hinfsyn(P, 1, 1, gamma_bakcoff=1.1)
    with pytest.raises(UsageError):
        hinfsyn(P, 3, 1)


def test_cvxpy_backend_gives_the_same_gamma():
    P = to_ss(load("BenMX07_Ex6_3"))
    g1 = hinfsyn(P, 1, 1, method="lmi")[3]["gamma_opt"]
    g2 = hinfsyn(P, 1, 1, method="lmi", backend="cvxpy")[3]["gamma_opt"]
    assert g1 == pytest.approx(g2, rel=1e-5)


def test_public_names_are_exported():
    # the package imports eagerly (the one lazy boundary is the CLI: tests/cli/test_cli.py)
    import ulmlpv.synthesis as s

    assert all(hasattr(s, name) for name in s.__all__) and callable(s.hinfsyn)


def _fail_conditioning_solves(monkeypatch):
    """Make every back-off (conditioning) solve fail, so the chain reaches its fallbacks."""
    import ulmlpv.synthesis.chain as chain
    from ulmlpv.synthesis.solve import SolveResult

    orig = chain.timed_solve

    def fake(prob, opts, timings, key, *rest):
        if key == "controller" and "tX" in prob.variables:
            return SolveResult(None, SolverStatus.NUMERICAL_ERROR, 0, 0.0, 0.0, np.nan, "test")
        return orig(prob, opts, timings, key, *rest)

    monkeypatch.setattr(chain, "timed_solve", fake)


def test_a_fallback_far_above_the_optimum_is_not_silent(monkeypatch):
    from ulmlpv.synthesis import GammaExcessWarning

    _fail_conditioning_solves(monkeypatch)
    P = to_ss(load("SP_Example2_11"))
    # the general route's chain (SP 2.11 would go by the full-information route), without
    # the Riccati fallback (which runs on a gamma excess and would replace the result)
    # measured: the bounded Lyapunov step certifies 1.20 x gamma_opt on this plant
    with pytest.warns(GammaExcessWarning, match="bounded_lyapunov"):
        K, CL, g, info = hinfsyn(P, 1, 1, method="lmi", full_information=False, riccati_fallback=False)
    assert info["step"] == "bounded_lyapunov" and info["verified"]
    assert info["gamma_ratio"] == pytest.approx(g / info["gamma_opt"])
    assert info["gamma_ratio"] > 1.1 and "gamma_excess" in info
    # with the Riccati fallback (the default) the central controller replaces that excess
    K, CL, g_fb, info = hinfsyn(P, 1, 1, method="lmi", full_information=False)
    assert info["step"] == "riccati_central" and info["verified"] and g_fb < g
    assert "gamma_excess" in info["riccati_fallback"]["reason"]
    # beyond max_gamma_ratio the step is refused, and the refusal says why
    K, CL, g, info = hinfsyn(P, 1, 1, method="lmi", max_gamma_ratio=1.1, raise_on_failure=False,
                             full_information=False, riccati_fallback=False)
    bounded = next(a for a in info["attempts"] if a["step"] == "bounded_lyapunov")
    assert "max_gamma_ratio" in bounded["failed"]
    assert info["step"] != "bounded_lyapunov"


def test_a_pole_region_costs_one_full_gamma_solve():
    """With a region, gamma is refined on the projected LMIs (no controller variables) and
    minimised once on the full LMIs; the result is the region-constrained optimum of the
    full LMIs solved directly (to the solver's accuracy), never below the region-free one."""
    from ulmlpv.synthesis.core import SynthesisOptions
    from ulmlpv.synthesis.formulation import PoleRegion, full_problem
    from ulmlpv.synthesis.plant import partition
    from ulmlpv.synthesis.scaling import compute_scaling
    from ulmlpv.synthesis.solve import solve

    P = to_ss(load("SGC97_Example7_Hinf"))
    K, CL, g, info = hinfsyn(P, 1, 1, r_max=20.0, alpha_min=0.5)
    stages = [s["stage"] for s in info["solves"]]
    assert stages.count("gamma_region") == 1 and info["first_gamma_solve"] == "full"
    full = [s["stage"] for s in info["solves"] if s["form"] == "full"]
    assert full[0] == "gamma_region" and all(s.startswith("controller:") for s in full[1:])
    assert all(s["form"] == "projected" for s in info["solves"] if s["stage"].startswith("refine"))
    assert info["gamma_opt"] >= info["gamma_projected"] * (1 - 1e-6)
    # the same LMIs minimised directly in the scaled coordinates, one solve
    p = partition(P, 1, 1)
    sc = compute_scaling([p])
    region = SynthesisOptions(r_max=20.0, alpha_min=0.5).region
    assert region == PoleRegion(0.5, 20.0, None)
    prob = full_problem([sc.apply(p)], region=region)
    r = solve(prob)
    g_direct = prob.values(r.x)["g"]
    assert info["gamma_opt"] == pytest.approx(g_direct, rel=2e-3)
    assert info["verified"] and info["verification"]["vertices"][0]["region"]["ok"]


def test_a_result_at_the_larger_backoff_is_not_silent(monkeypatch):
    """The first two back-offs rejected (their vertex loops made to fail the gate): the chain
    returns 1.05 x its own optimum, which is more than 0.5 % and says so, on the polytopic
    entry point too (the grid chain ends in the same function)."""
    import ulmlpv.synthesis.core as core
    from ulmlpv.synthesis import GammaExcessWarning, hinfsyn_polytopic

    orig, calls = core.check_closed_loop, []

    def gate(P, K, gamma, **kw):
        out = orig(P, K, gamma, **kw)
        calls.append(gamma)
        return replace(out, ok=False, stable=False, max_real_pole=1.0) if len(calls) <= 6 else out

    monkeypatch.setattr(core, "check_closed_loop", gate)
    P = to_ss(load("SGC97_Example7_Hinf"))
    with pytest.warns(GammaExcessWarning, match="larger_backoff"):
        res = hinfsyn_polytopic([P, P], 1, 1, bounds=[(0.0, 1.0)], plant_at=lambda rho: P)
    assert res.info["step"] == "larger_backoff" and res.info["gamma_ratio"] == pytest.approx(1.05)
    assert "gamma_excess" in res.info and "the optimum lies in [" in res.info["gamma_excess"]
    assert res.info["gamma_lower_bound"] <= res.info["gamma_opt"] * (1 + 1e-6)
