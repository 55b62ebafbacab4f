"""Realisation independence at default options: every LTI benchmark
and python-control's robust examples, under random similarity transforms of the state and
scalings of u and y (neither changes the optimum), give a verified gamma within 0.5 % of
the Riccati optimum."""

import numpy as np
import pytest
from conftest import load, lti_names, to_ss

from ulmlpv.synthesis import hinfsyn

TRANSFORMS = 5
#: SB10AD optimum (slycot.sb10ad job=1, gtol=1e-10, slycot 0.7.1) of the example plants below,
#: stored rather than recomputed per test. Skogestad & Postlethwaite print 1.37 (Ex. 2.11),
#: 2.80, 2.92, 6.73 (Ex. 3.8).
RIC = {"robust_siso_1": 1.365925291141378, "robust_siso_2": 2.208265996762611,
       "robust_mimo_1": 2.7954835099746385, "robust_mimo_2": 2.9161764552528684,
       "robust_mimo_3": 6.722848752152869}


def transform(P, nmeas, ncon, seed):
    """``x = T x'`` with T = (orthogonal) x diag(10**U(-1, 1)), ``u = Su u'``, ``y' = y / Sy``."""
    import control

    rng = np.random.default_rng(seed)
    n = P.nstates
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    T = Q @ np.diag(10.0 ** rng.uniform(-1, 1, n))
    Ti = np.linalg.inv(T)
    A, B, C, D = (np.asarray(M, dtype=float) for M in (P.A, P.B, P.C, P.D))
    su = 10.0 ** rng.uniform(-1, 1, ncon)
    sy = 10.0 ** rng.uniform(-1, 1, nmeas)
    Bi = np.diag(np.concatenate([np.ones(B.shape[1] - ncon), su]))
    Co = np.diag(np.concatenate([np.ones(C.shape[0] - nmeas), 1.0 / sy]))
    return control.ss(Ti @ A @ T, Ti @ B @ Bi, Co @ C @ T, Co @ D @ Bi)


def robust_examples():
    """python-control's examples/robust_siso.py and robust_mimo.py (Skogestad &
    Postlethwaite Examples 2.11 and 3.8), re-typed: ``augw(g, w_S, w_KS)`` plants."""
    import control
    from control import augw, ss, tf

    s = tf([1, 0], 1)
    g = 200 / (10 * s + 1) / (0.05 * s + 1) ** 2
    out = {"robust_siso_1": (augw(ss(g), ss((s / 1.5 + 10) / (s + 1e-3)), ss(tf(1, 1))), 1, 1)}
    # design 2: squared, near-integrating w_S (DC gain 1e8)
    out["robust_siso_2"] = (augw(ss(g), ss((s / 1.5 ** 0.5 + 10) ** 2 / (s + 1e-3) ** 2),
                                 ss(tf(1, 1))), 1, 1)
    den = [0.2, 1.2, 1]
    gm = ss(tf([[[1], [1]], [[2, 1], [2]]], [[den, den], [den, den]]))
    for k, (wb1, wb2) in enumerate(((0.25, 0.25), (0.25, 25), (25, 0.25)), start=1):
        wp = ss((s / 1.5 + wb1) / (s + wb1 * 1e-4)).append(ss((s / 1.5 + wb2) / (s + wb2 * 1e-4)))
        out[f"robust_mimo_{k}"] = (augw(gm, wp, control.ss([], [], [], np.eye(2))), 2, 2)
    return out


#: Cases expected to fail (strict xfail), with why; none at present. robust_siso_2 (squared
#: near-integrating weight) was one until the full-information route
#: (ulmlpv.synthesis.full_information): its projected LMIs need eig(X Y) >= 2.5e16.
KNOWN: dict[str, str] = {}


def _plant(name):
    import warnings

    if name.startswith("robust_"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", FutureWarning)  # augw's connect()
            P, nmeas, ncon = robust_examples()[name]
        return P, nmeas, ncon, RIC[name]
    d = load(name)
    return (to_ss(d), np.shape(d["C2"])[0], np.shape(d["B2"])[1],
            d["gamma_recomputed"]["slycot_sb10ad"])


NAMES = lti_names() + ["robust_siso_1", "robust_siso_2", "robust_mimo_1", "robust_mimo_2",
                       "robust_mimo_3"]


def _params():
    out = []
    for name in NAMES:
        marks = [pytest.mark.slow]
        if name in KNOWN:
            marks.append(pytest.mark.xfail(strict=True, reason=KNOWN[name]))
        out.append(pytest.param(name, marks=marks, id=name))
    return out


@pytest.mark.parametrize("name", _params())
def test_default_gamma_is_realisation_independent(name):
    import warnings

    P0, nmeas, ncon, g_ric = _plant(name)
    assert g_ric is not None
    for seed in range(TRANSFORMS):
        P = transform(P0, nmeas, ncon, seed)
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # a GammaGapWarning is a failure here
            K, CL, gamma, info = hinfsyn(P, nmeas, ncon)
        assert info["verified"]
        assert gamma <= g_ric * 1.005, (seed, gamma, g_ric)
        assert info["closed_loop_norm"] <= gamma * (1 + 1e-3)
        assert info["closed_loop_norm"] >= g_ric * (1 - 1e-6)
