"""The extended plant against the run-time code (DESIGN §4)."""

import numpy as np
import pytest

from ulmlpv.design.scheduled import GainTables, KernelController, UlmRuntime, VertexControllers, pack_params
from ulmlpv.ulm.extended import DesignModel, extended_model, zoh
from ulmlpv.ulm.filters import UlmFilter, lag_pole

MODEL = DesignModel(mass=1500.0, k_drag=0.396, T=0.3)
H = 0.01


def _const_tables(b):
    return GainTables(np.array([0.0, 100.0]), np.array([0.0, 100.0]), np.full((2, 2), b),
                      np.array([0.0, 100.0]), np.full(2, b))


def _kernel(b, alpha, form, kind, tau, lpv=(-1.0, 2.0, 0.5), T=0.05, acceleration="raw", pedal_taus=None):
    a, bb, c = lpv
    nv = 4
    A = np.full((nv, 1, 1), a)
    B = np.full((nv, 1), bb)
    C = np.full((nv, 1), c)
    D = np.zeros(nv)
    filt = UlmFilter(kind, tau, T, H).discrete() if kind == "paper" or acceleration != "raw" else None
    ulm = UlmRuntime(form=form, phi=lag_pole(H, kind, tau) if kind != "paper" else 0.0, filter=filt,
                     acceleration=acceleration, pedal_taus=pedal_taus)
    p = pack_params(VertexControllers(A, B, C, D, [[b - 1, b + 1], [0, 50]]), _const_tables(b), h=H, ulm=ulm,
                    alpha=alpha, band=0.5)
    return KernelController("t", H, p)


def _inputs(N, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(N) * H
    v_ref = 10 + 2 * np.sin(0.5 * t)
    a_ref = np.cos(0.5 * t)
    u_nom = 5 + 3 * np.sin(0.3 * t)
    d = 0.1 * np.sign(np.sin(0.7 * t)) + 0.05 * rng.standard_normal(N)
    return t, v_ref, a_ref, u_nom, d


_CASES = [("lag", 0.1, 0.05, "raw"), ("lag", 0.01, 0.05, "raw"), ("delay", 0.01, 0.05, "raw"),
          ("paper", 0.1, 0.05, "raw"), ("paper", 0.1, 0.02, "filtered"), ("paper", 0.1, 0.05, "estimated"),
          ("lag", 0.1, 0.05, "filtered")]


@pytest.mark.parametrize("form", ["feedforward", "disturbance"])
@pytest.mark.parametrize("kind, tau, T, acceleration", _CASES)
def test_runtime_code_equals_discrete_extended_model(form, kind, tau, T, acceleration):
    """The kernel's ULM (every filter of the family, the acceleration raw, filtered or estimated from the
    speed by G_f) is the discrete extended model to numerical precision."""
    b, P_d, alpha = 30.0, 12.0, 20.0  # a mild ULM: the check is about exactness, not performance
    N = 600
    t, v_ref, a_ref, u_nom, d = _inputs(N)
    ctrl = _kernel(b, alpha, form, kind, tau, T=T, acceleration=acceleration)
    A, Bu, Bd, Ca, Da = MODEL.matrices(b, P_d)
    Ad, Bud_d = zoh(A, np.hstack([Bu, Bd]), H)
    x = np.array([10.0, 60.0])
    cs = ctrl.initial_state(10.0)
    out = np.zeros(1 + len(ctrl.out_names))
    u_prev = 0.0
    V, U, ULPV = [], [], []
    for k in range(N):
        a_m = (Ca @ x)[0] + d[k]
        meas = np.array([t[k], v_ref[k], a_ref[k], x[0], a_m, 3, 200.0, u_prev, 0.0, u_nom[k]])
        ctrl.kernel(cs, ctrl.params, meas, out)
        u = out[0]
        V.append(x[0])
        U.append(u)
        ULPV.append(out[1])
        x = Ad @ x + Bud_d[:, 0] * u + Bud_d[:, 1] * d[k]
        u_prev = u
    assert np.max(np.abs(U)) < 100  # no saturation in this check
    ext = extended_model(MODEL, b, P_d, alpha, form, H, kind, tau, T=T,
                         acceleration="estimated" if acceleration == "estimated" else "measured",
                         filter_acceleration=acceleration == "filtered", discrete=True)
    w = np.column_stack([a_ref, u_nom, d])
    # kernel state before step 0: every filter at rest at zero input, except G_f's speed filter,
    # which starts at rest at v0 = 10 m/s (so its derivative estimate starts at 0)
    from ulmlpv.ulm.extended import simulate_linear

    x0 = np.zeros(ext.A.shape[0])
    x0[:2] = [10.0, 60.0]
    if acceleration == "estimated":
        Ad, Bd, _, _ = UlmFilter(kind, tau, T, H).discrete()
        q = Ad.shape[0]
        x0[2 + 2 * q:2 + 3 * q] = np.linalg.solve(np.eye(q) - Ad, Bd * 10.0)
    sim = simulate_linear(ext, w, np.array(ULPV), x0=x0)
    np.testing.assert_allclose(sim["y"][:, 0], V, rtol=0, atol=1e-9)
    np.testing.assert_allclose(sim["y"][:, 1], U, rtol=0, atol=1e-8)


def test_nominal_feedforward_does_not_cancel():
    """Feeding u_nomref changes u in the feedforward form: the law is not the plain iP law."""
    ext = extended_model(MODEL, 30.0, 12.0, 5.0, "feedforward", H, "lag", 0.1, discrete=True)
    # u's direct feedthrough from u_nomref is 1 (the feedforward) and the g_nom filter is driven by it
    assert ext.D[1, 1] == 1.0 and ext.B[3, 1] > 0
    # at steady state (constant u_nomref, no error), g_nom = u_nomref so u_nomref - G[u_nomref] -> 0:
    # the feedforward acts through its high-pass part, and the loop integrates only the mismatch.
    dist = extended_model(MODEL, 30.0, 12.0, 5.0, "disturbance", H, "lag", 0.1, discrete=True)
    assert dist.D[1, 1] == 0.0


def _response(sysd, w, ulpv, x0):
    from ulmlpv.ulm.extended import simulate_linear

    return simulate_linear(sysd, w, ulpv, x0)["y"]


def _continuous_vs_discrete(alpha, kind, tau, **kw):
    """Largest speed difference, relative to the peak, between the continuous synthesis model
    (ZOH-discretised exactly for stepwise-constant inputs) and the discrete run-time model,
    for a disturbance step and for an LPV increment step (b = 30 N/%, P_d = 12 m/s, 8 s)."""
    from ulmlpv.ulm.extended import LinearModel

    b, P_d, N = 30.0, 12.0, 800
    cont = extended_model(MODEL, b, P_d, alpha, "feedforward", H, kind, tau, **kw, discrete=False)
    disc = extended_model(MODEL, b, P_d, alpha, "feedforward", H, kind, tau, **kw, discrete=True)
    Ad, Bd = zoh(cont.A, np.hstack([cont.B, cont.Bu]), H)
    cz = LinearModel(Ad, Bd[:, :3], Bd[:, 3:], cont.C, cont.D, cont.Du, H)
    n = cont.A.shape[0]
    errs = []
    for w, ul in [
        (np.column_stack([np.zeros(N), np.zeros(N), np.full(N, 0.3)]), np.zeros(N)),
        (np.zeros((N, 3)), np.full(N, 1.0)),
    ]:
        yc = _response(cz, w, ul, np.zeros(n))[:, 0]
        yd = _response(disc, w, ul, np.zeros(n))[:, 0]
        errs.append(np.max(np.abs(yc - yd)) / np.max(np.abs(yd)))
    return errs


@pytest.mark.parametrize("alpha", [2.0, 5.0, 10.0])
@pytest.mark.parametrize("tau", [0.05, 0.1, 0.2, 0.5])
def test_continuous_synthesis_model_matches_runtime_within_tolerance(alpha, tau):
    """Continuous model (tau_eq) vs the discrete run-time model, h = 10 ms.

    Stated tolerance: the speed responses to a disturbance step and to an LPV increment step
    differ by at most 0.011 / (alpha * tau) of their peak (alpha in m/s^2 per full pedal, tau in s);
    that is 2.2 % at the paper's alpha = 5 with tau = 0.1 s. The remaining error is the one-sample
    lag of sampling a_m, which no continuous lag captures; measured 1.97 % there.
    """
    errs = _continuous_vs_discrete(alpha, "lag", tau)
    assert max(errs) < 0.011 / (alpha * tau), errs


@pytest.mark.parametrize("T, acceleration", [(0.05, "measured"), (0.03, "filtered"), (0.05, "estimated")])
def test_paper_filter_continuous_model_matches_runtime_within_tolerance(T, acceleration):
    """The paper's filter (eq. 18) in the continuous synthesis model (mean delay of the discrete
    filter matched, T_eq = T + h/4) against the run-time discrete model, alpha = 5, h = 10 ms.

    Stated tolerance: speed responses to a disturbance step and to an LPV increment step within
    6 % of their peak (measured 1.9 / 3.5 / 1.6 % for the three cases: the remaining error is the
    sampling of a_m and of the filter's inner dynamics, which no continuous filter of the same
    order captures)."""
    errs = _continuous_vs_discrete(5.0, "paper", 0.1, T=T, filter_acceleration=acceleration == "filtered",
                                   acceleration="estimated" if acceleration == "estimated" else "measured")
    assert max(errs) < 0.06, errs



def _run_kernel(ctrl, b, P_d, t, v_ref, a_ref, u_nom, d, x0):
    """The kernel in closed loop with the ZOH design model: v, u, u_LPV per sample."""
    A, Bu, Bd, Ca, Da = MODEL.matrices(b, P_d)
    Ad, Bud_d = zoh(A, np.hstack([Bu, Bd]), H)
    x = np.array(x0, float)
    cs = ctrl.initial_state(x[0])
    out = np.zeros(1 + len(ctrl.out_names))
    u_prev = 0.0
    V, U, ULPV = [], [], []
    for k in range(len(t)):
        a_m = (Ca @ x)[0] + d[k]
        meas = np.array([t[k], v_ref[k], a_ref[k], x[0], a_m, 3, 200.0, u_prev, 0.0, u_nom[k]])
        ctrl.kernel(cs, ctrl.params, meas, out)
        V.append(x[0])
        U.append(out[0])
        ULPV.append(out[1])
        x = Ad @ x + Bud_d[:, 0] * out[0] + Bud_d[:, 1] * d[k]
        u_prev = out[0]
    return np.array(V), np.array(U), np.array(ULPV)


@pytest.mark.parametrize("side", [+1.0, -1.0])
@pytest.mark.parametrize("acceleration", ["raw", "filtered"])
def test_pedal_model_runtime_code_equals_discrete_extended_model(side, acceleration):
    """With the pedal model (throttle lag 0.21 s, brake lag 0.12 s) the kernel is the discrete extended
    model with the lag of the side in use (the pedal and u_nomref stay on one side here)."""
    b, P_d, alpha, N = 30.0, 12.0, 20.0, 600
    taus = (0.21, 0.12)
    t = np.arange(N) * H
    rng = np.random.default_rng(0)
    # a gentle reference and a road load that needs the pedal on one side: -0.5 m/s^2 throttle, +0.5 brake
    v_ref = 10 + 0.3 * np.sin(0.5 * t)
    a_ref = 0.15 * np.cos(0.5 * t)
    d = -side * 0.5 + 0.05 * rng.standard_normal(N)
    u_nom = side * (25 + 3 * np.sin(0.3 * t))
    ctrl = _kernel(b, alpha, "feedforward", "lag", 0.1, acceleration=acceleration, pedal_taus=taus)
    x0 = [10.0, side * 750.0]
    V, U, ULPV = _run_kernel(ctrl, b, P_d, t, v_ref, a_ref, u_nom, d, x0)
    assert np.all(side * U[1:] > 0) and np.max(np.abs(U)) < 100  # one side, no saturation
    own, wrong = (taus[0], taus[1]) if side > 0 else (taus[1], taus[0])
    ext = extended_model(MODEL, b, P_d, alpha, "feedforward", H, "lag", 0.1,
                         filter_acceleration=acceleration == "filtered", pedal_tau=own, discrete=True)
    from ulmlpv.ulm.extended import simulate_linear

    xe = np.zeros(ext.A.shape[0])
    xe[:2] = x0
    sim = simulate_linear(ext, np.column_stack([a_ref, u_nom, d]), ULPV, x0=xe)
    np.testing.assert_allclose(sim["y"][:, 0], V, rtol=0, atol=1e-9)
    np.testing.assert_allclose(sim["y"][:, 1], U, rtol=0, atol=1e-8)
    # and the pedal model matters: the wrong side's lag is not the kernel
    other = extended_model(MODEL, b, P_d, alpha, "feedforward", H, "lag", 0.1,
                           filter_acceleration=acceleration == "filtered", pedal_tau=wrong, discrete=True)
    xo = np.zeros(other.A.shape[0])
    xo[:2] = x0
    assert np.max(np.abs(simulate_linear(other, np.column_stack([a_ref, u_nom, d]), ULPV, x0=xo)["y"][:, 1] - U)) > 1e-3


def test_pedal_model_continuous_synthesis_model_matches_runtime_within_tolerance():
    """The continuous pedal lag (mean delay of the discrete one, h / (1 - exp(-h/T_p))) in the synthesis
    model against the run-time discrete model, alpha = 5, G a 0.1 s lag, T_p = 0.21 s: speed responses
    to a disturbance step and an LPV increment step within 2.2 % of their peak, the tolerance of G alone
    (measured 0.63 %; without the pedal model 1.97 %)."""
    errs = _continuous_vs_discrete(5.0, "lag", 0.1, pedal_tau=0.21)
    assert max(errs) < 0.022, errs


def test_pedal_model_slows_the_ulm_integrator():
    """The ULM loop u = G[P[u]] + ... keeps its pole at s = 0 (P has unit DC gain) and its integral
    gain is 1 / (mean delay of G and P together): the pedal model adds its lag to the loop."""
    ext = extended_model(MODEL, 30.0, 12.0, 5.0, "feedforward", H, "lag", 0.1, pedal_tau=0.21, discrete=False)
    assert np.min(np.abs(np.linalg.eigvals(ext.A))) < 1e-9
    assert ext.state_names[-2:] == ("p_u", "p_n")
