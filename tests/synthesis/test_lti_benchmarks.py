"""LTI benchmark plants: gamma against the Riccati optimum, verified controllers."""

import numpy as np
import pytest
from conftest import bench_dir, load, lti_names, to_ss

from ulmlpv.synthesis import hinfsyn
from ulmlpv.synthesis.norms import hinfnorm

# 0.3 % back-off: inside the 0.5 % acceptance band with room for the LMI error (<1e-3).
BACKOFF = 1.003


def test_benchmark_folder_found():
    assert any(bench_dir().glob("*.json")), f"no benchmark files in {bench_dir()}"
    assert len(lti_names()) == 8


@pytest.mark.parametrize("name", lti_names())
def test_lti_benchmark(name):

    d = load(name)
    P = to_ss(d)
    nmeas, ncon = np.shape(d["C2"])[0], np.shape(d["B2"])[1]
    g_ric = d["gamma_recomputed"]["slycot_sb10ad"]
    K, CL, gamma, info = hinfsyn(P, nmeas, ncon, gamma_backoff=BACKOFF)
    assert info["verified"]
    assert abs(gamma - g_ric) / g_ric < 5e-3, (gamma, g_ric)
    # an LMI optimum noticeably below the Riccati one would be a bug
    assert info["gamma_opt"] >= g_ric * (1 - 1e-6)
    # the closed loop rebuilt by python-control's lft (positive feedback u = K y, D22 included)
    CL2 = P.lft(K)
    assert np.max(np.linalg.eigvals(CL2.A).real) < 0
    nrm, _ = hinfnorm(CL2.A, CL2.B, CL2.C, CL2.D)
    assert nrm <= gamma * (1 + 1e-3)
    assert nrm == pytest.approx(info["closed_loop_norm"], rel=1e-5)
    # same transfer function as the returned CL at a few frequencies
    for w in (0.0, 0.1, 10.0):
        assert np.allclose(CL(1j * w), CL2(1j * w), rtol=1e-6, atol=1e-9)


def test_d22_nonzero_loop_transformation():
    """SB10FD has D22 != 0: the controller must be built for y = C2 x + D21 w + D22 u."""

    d = load("SLICOT_SB10FD_example")
    assert np.any(np.asarray(d["D22"]))
    P = to_ss(d)
    K, CL, gamma, info = hinfsyn(P, 2, 2, gamma_backoff=1.01)
    # ignoring D22 in the loop gives a different closed loop: the test can tell them apart
    d0 = dict(d, D22=np.zeros_like(np.asarray(d["D22"])).tolist())
    CL_wrong = to_ss(d0).lft(K)
    CL_right = P.lft(K)
    n_right = hinfnorm(CL_right.A, CL_right.B, CL_right.C, CL_right.D)[0]
    assert n_right <= gamma * (1 + 1e-3)
    assert not np.allclose(CL_wrong(1j), CL_right(1j), rtol=1e-3)


# Benchmarks on which the controller poles ran off (7.6e6-1.7e10 rad/s at 0.3 % back-off)
# while the coupling margin was a fixed weight in the conditioning objective.
# SP Example 2.11 (mixed sensitivity, D21 = 1) goes by the full-information route by
# default, which has no coupling; ``full_information=False`` keeps the general route's
# coupling margin under test on it.
@pytest.mark.parametrize("name", ["SGC97_Example7_Hinf", "SLICOT_SB10FD_example",
                                  "SP_Example2_11"])
@pytest.mark.parametrize("backoff", [None, BACKOFF])
@pytest.mark.parametrize("full_information", [True, False])
def test_controller_is_well_conditioned_near_the_optimum(name, backoff, full_information):
    d = load(name)
    P = to_ss(d)
    nmeas, ncon = np.shape(d["C2"])[0], np.shape(d["B2"])[1]
    kw = {} if backoff is None else {"gamma_backoff": backoff}
    K, CL, gamma, info = hinfsyn(P, nmeas, ncon, method="lmi", full_information=full_information, **kw)
    assert info["verified"] and info["step"] == "backoff"
    fi_used = info.get("full_information", {}).get("used", False)
    assert fi_used == (full_information and name == "SP_Example2_11")
    if not fi_used:
        assert info["verification"]["margin"]["c_req"] > 1.0
    # measured 23 / 4.6e3 / 1.6e3 rad/s (0.3 %) and 23 / 7.0e3 / 4.5e2 (default 1 %) on the
    # general route; 371 rad/s on the full-information route (SP, 0.3 %)
    assert np.max(np.abs(np.linalg.eigvals(K.A))) < 2e4
    gains = max(np.max(np.abs(K.B)), np.max(np.abs(K.C)), np.max(np.abs(K.D)))
    assert gains < 1e4
