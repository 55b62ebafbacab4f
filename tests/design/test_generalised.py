import numpy as np
import pytest

from ulmlpv.config.schema import WeightsConfig
from ulmlpv.design.generalised import UlmSetup, Weights, generalised_plant
from ulmlpv.design.scheduled import vertex_weights
from ulmlpv.synthesis import box_vertices
from ulmlpv.synthesis import multilinear_weights as reference_weights
from ulmlpv.ulm.extended import DesignModel, extended_model

MODEL = DesignModel(1500.0, 0.396, 0.3)
W = Weights.from_config(WeightsConfig())


def _corners(bounds):
    return list(box_vertices(bounds))


def _plant(rho, ulm_alpha=None, scheduled_alpha=False, gain_ratio=None, paper=False, pedal=False):
    b, P_d = rho[0], rho[1]
    if pedal:  # car.yaml's ULM with the pedal model
        return generalised_plant(MODEL, W, 0.05, b, P_d, UlmSetup(alpha=5.0, acceleration="filtered",
                                                                  alpha_gain_ratio=2.0, pedal_tau=0.2))
    if paper:
        return generalised_plant(MODEL, W, 0.05, b, P_d, UlmSetup(alpha=5.0, kind="paper", T=0.05,
                                                                  acceleration="filtered", alpha_gain_ratio=2.0))
    if gain_ratio is not None:
        return generalised_plant(MODEL, W, 0.05, b, P_d, UlmSetup(alpha=5.0, alpha_gain_ratio=gain_ratio))
    if ulm_alpha is None and not scheduled_alpha:
        return generalised_plant(MODEL, W, 0.05, b, P_d, None)
    alpha = 1.0 / rho[2] if scheduled_alpha else ulm_alpha
    return generalised_plant(MODEL, W, 0.05, b, P_d, UlmSetup(alpha=alpha))


@pytest.mark.parametrize("case", ["lpv_only", "ulm", "ulm_scheduled_alpha", "ulm_alpha_following_gain",
                                  "ulm_paper_filtered", "ulm_pedal_model"])
def test_plant_is_multilinear_in_the_box(case):
    """Vertex plants with multilinear coordinates reproduce the plant inside the box exactly."""
    bounds = [(8.0, 150.0), (1.0, 40.0)]
    kw = {}
    if case == "ulm":
        kw = {"ulm_alpha": 5.0}
    if case == "ulm_scheduled_alpha":
        bounds.append((1 / 20.0, 1 / 2.0))
        kw = {"scheduled_alpha": True}
    if case == "ulm_alpha_following_gain":  # alpha_pct = r b / m: b/alpha_pct = m/r, still multilinear in (b, P_d)
        kw = {"gain_ratio": 2.0}
    if case == "ulm_paper_filtered":  # the paper's filter on u, u_nomref and a_m, alpha following the gain
        kw = {"paper": True}
    if case == "ulm_pedal_model":  # the pedal model's lags in force units
        kw = {"pedal": True}
    verts = [_plant(c, **kw) for c in _corners(bounds)]
    rng = np.random.default_rng(1)
    for _ in range(5):
        rho = np.array([rng.uniform(lo, hi) for lo, hi in bounds])
        lam = np.zeros(len(verts))
        vertex_weights(rho, np.array(bounds), lam)
        assert abs(lam.sum() - 1) < 1e-12 and lam.min() >= 0
        np.testing.assert_allclose(lam, reference_weights(rho, bounds), atol=1e-14)
        P = _plant(rho, **kw)
        for name in ("A", "B1", "B2", "C1", "C2", "D11", "D12", "D21"):
            interp = sum(w * getattr(v, name) for w, v in zip(lam, verts))
            np.testing.assert_allclose(interp, getattr(P, name), rtol=1e-10, atol=1e-10, err_msg=name)


def test_parameter_independent_input_and_measurement_matrices():
    bounds = [(8.0, 150.0), (1.0, 40.0)]
    verts = [_plant(c, ulm_alpha=5.0) for c in _corners(bounds)]
    for name in ("B2", "C2", "D12", "D21", "D22"):
        for v in verts[1:]:
            np.testing.assert_array_equal(getattr(v, name), getattr(verts[0], name))


@pytest.mark.parametrize("kind, T, acceleration, pedal_tau",
                         [("lag", 0.05, "raw", None), ("paper", 0.05, "raw", None), ("paper", 0.03, "filtered", None),
                          ("paper", 0.05, "estimated", None), ("lag", 0.05, "raw", 0.21),
                          ("lag", 0.05, "filtered", 0.21)])
def test_ulm_plant_matches_extended_model_at_frozen_parameters(kind, T, acceleration, pedal_tau):
    """The generalised plant's ULM loop (force coordinates) has the extended model's dynamics:
    same transfer from the LPV increment to v at frozen (b, P_d), for every filter of the family,
    with and without the pedal model."""
    b, P_d, alpha = 30.0, 12.0, 5.0
    P = generalised_plant(MODEL, W, 0.05, b, P_d, UlmSetup(alpha=alpha, h=0.01, tau=0.1, kind=kind, T=T,
                                                          acceleration=acceleration, pedal_tau=pedal_tau))
    ext = extended_model(MODEL, b, P_d, alpha, "feedforward", 0.01, kind, 0.1, T=T, discrete=False,
                         acceleration="estimated" if acceleration == "estimated" else "measured",
                         filter_acceleration=acceleration == "filtered", pedal_tau=pedal_tau)
    names = P.state_names
    idx = [names.index(n) for n in ("v", "F")] + [i for i, n in enumerate(names)
                                                  if n.rstrip("0123456789") in ("gamma", "psi", "chi", "xi")]
    idx += [names.index(n) for n in ("pi_u", "pi_n") if n in names]
    assert len(idx) == ext.A.shape[0]
    iu = names.index("u_f")
    A = P.A[np.ix_(idx, idx)]
    b_uf = P.A[idx, iu]  # how the input-filter output u_LPV drives the ULM loop
    for s in [0.1j, 1j, 5j, 0.3 + 2j]:
        g_plant = np.linalg.solve(s * np.eye(len(idx)) - A, b_uf)[0]
        g_ext = ext.C[0] @ np.linalg.solve(s * np.eye(len(idx)) - ext.A, ext.Bu[:, 0])
        assert abs(g_plant - g_ext) < 1e-9 * max(1, abs(g_ext))


def test_ulm_loop_is_an_integrator():
    P = generalised_plant(MODEL, W, 0.05, 30.0, 12.0, UlmSetup(alpha=5.0))
    assert np.min(np.abs(np.linalg.eigvals(P.A))) < 1e-9


@pytest.mark.parametrize("kind, acceleration, gain_ratio", [
    ("lag", "raw", None), ("paper", "raw", None), ("paper", "filtered", None), ("paper", "estimated", None),
    ("paper", "filtered", 2.0), ("paper", "estimated", 2.0)])
def test_ulm_integral_mode_is_controllable_and_observable(kind, acceleration, gain_ratio):
    """The ULM loop's mode at s = 0 (e' = -alpha u_LPV at low frequency, tests/ulm/test_extended.py)
    is controllable from u_c and observable from y for every filter, with a PBH margin well above the
    pre-check's tolerance, at the corners of a car's box: no fixed mode, so the pre-check passes.
    With eq. 19 as printed the paper filter's margins were 1e-8..1e-7 here and every synthesis was refused."""
    from ulmlpv.synthesis.precheck import PBH_TOL, fixed_modes, pbh_margin

    for b, P_d in _corners([(10.8, 216.0), (1.0, 40.0)]):
        P = generalised_plant(MODEL, W, 0.05, b, P_d, UlmSetup(alpha=5.0, kind=kind, T=0.05, acceleration=acceleration,
                                                              alpha_gain_ratio=gain_ratio))
        lam = np.linalg.eigvals(P.A)
        l0 = lam[np.argmin(np.abs(lam))]
        assert abs(l0) < 1e-9
        assert pbh_margin(P.A, P.B2, l0, True) > 10 * PBH_TOL
        assert pbh_margin(P.A, P.C2, l0, False) > 10 * PBH_TOL
        assert fixed_modes(P.A, P.B2, P.C2, max_modulus=50.0) == []


def test_w_ref_relative_degree_is_enforced():
    from ulmlpv.errors import ConfigError

    cfg = WeightsConfig(W_ref={"num": [1.0], "den": [0.5, 1.0]})
    with pytest.raises(ConfigError, match="relative degree"):
        Weights.from_config(cfg)


def test_alpha_following_gain_makes_the_ulm_loop_gain_constant():
    """With alpha_pct = r b / m the ULM terms carry b/alpha_pct = m/r: the plant at frozen b equals the
    fixed-alpha plant at alpha_pct = r b / m, and its ULM feedback of a_m does not depend on b."""
    r, P_d = 2.0, 12.0
    for b in (10.0, 40.0, 150.0):
        P = generalised_plant(MODEL, W, 0.05, b, P_d, UlmSetup(alpha=5.0, alpha_gain_ratio=r))
        Q = generalised_plant(MODEL, W, 0.05, b, P_d, UlmSetup(alpha=100.0 * r * b / MODEL.mass))
        np.testing.assert_allclose(P.A, Q.A, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(P.B1, Q.B1, rtol=1e-12, atol=1e-12)
    rows = [generalised_plant(MODEL, W, 0.05, b, P_d, UlmSetup(alpha=5.0, alpha_gain_ratio=r)).B1[:, 2]
            for b in (10.0, 150.0)]
    np.testing.assert_allclose(rows[0], rows[1], rtol=1e-12, atol=1e-12)  # the W_d channel (b-free)
