"""Frequency scaling (ulmlpv.synthesis.frequency): the map is exact, the automatic choice
leaves every LTI benchmark alone, and it is what lets the LPVTools spinning disk solve."""

import json
import warnings

import control
import numpy as np
import pytest
from conftest import bench_dir, load, lti_names

from ulmlpv.synthesis import GammaExcessWarning, hinfsyn, hinfsyn_polytopic
from ulmlpv.synthesis.frequency import auto_frequency, time_scale, unscale_controller
from ulmlpv.synthesis.plant import ControllerMatrices, from_matrices
from ulmlpv.synthesis.verify import closed_loop_matrices

BLOCKS = ("A", "B1", "B2", "C1", "C2", "D11", "D12", "D21", "D22")


def _disk():
    d = json.loads((bench_dir() / "LPV_LPVTools_spinning_disk.json").read_text())
    plants = [from_matrices(*[p[k] for k in BLOCKS]) for p in d["points"]]
    return d, plants


def _tf(A, B, C, D, s):
    return C @ np.linalg.solve(s * np.eye(A.shape[0]) - A, B) + D


def test_time_scaling_maps_the_closed_loop_exactly():
    """Closed loop of (P(w0 s), K_s) at s/w0 equals that of (P, K_s(s/w0)) at s."""
    d, plants = _disk()
    P = plants[0]
    rng = np.random.default_rng(0)
    nk = 3
    Ks = ControllerMatrices(-np.eye(nk) + 0.1 * rng.standard_normal((nk, nk)),
                            rng.standard_normal((nk, 2)), rng.standard_normal((1, nk)),
                            0.01 * rng.standard_normal((1, 2)))
    w0 = 256.0
    cl_s = closed_loop_matrices(time_scale(P, w0), Ks)
    cl = closed_loop_matrices(P, unscale_controller(Ks, w0))
    for w in (0.0, 1.0, 300.0, 3e4):
        assert np.allclose(_tf(*cl, 1j * w), _tf(*cl_s, 1j * w / w0), rtol=1e-9, atol=1e-12)


def test_auto_frequency_leaves_the_lti_benchmarks_alone():
    for name in lti_names():
        d = load(name)
        assert auto_frequency([from_matrices(*[d[k] for k in BLOCKS])]) == 1.0, name
    assert auto_frequency(_disk()[1]) == 256.0  # fastest pole 4e4 rad/s


@pytest.mark.slow
def test_spinning_disk_solves_with_frequency_scaling():
    """Polytopic (4 vertices), opt-in: in the given time unit the gamma stage stopped with
    NumericalError (InfeasibleError); at w0 = 256 the chain verifies at 1.166 (measured;
    LPVTools' LFT design publishes 1.3361, a different synthesis)."""
    d, _ = _disk()
    vs = [control.ss(np.array(p["A"]), np.hstack([p["B1"], p["B2"]]),
                     np.vstack([p["C1"], p["C2"]]),
                     np.block([[np.array(p["D11"]), np.array(p["D12"])],
                               [np.array(p["D21"]), np.array(p["D22"])]])) for p in d["points"]]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = hinfsyn_polytopic(vs, d["nmeas"], d["ncon"], bounds=[(0, 9), (0, 25)],
                              frequency_scaling="auto")
    assert r.info["verified"] and r.info["grid"]["ok"]
    assert r.info["frequency_scaling"]["w0"] == 256.0
    assert r.gamma < 1.2
    # verified again on the original vertices, with the controllers of K(s) = K_s(s / w0)
    assert all(c["ok"] and c["norm"] <= r.gamma * (1 + 1e-3)
               for c in r.info["verification"]["vertices"])


@pytest.mark.slow
def test_lti_spinning_disk_vertex_takes_the_lower_of_both_time_units():
    """hinfsyn (auto) tries the given unit and w0 = 256 and keeps the lower verified gamma;
    SB10AD's 134 on this plant is flagged as not the optimum."""
    d, _ = _disk()
    p = d["points"][0]
    P = control.ss(np.array(p["A"]), np.hstack([p["B1"], p["B2"]]),
                   np.vstack([p["C1"], p["C2"]]),
                   np.block([[np.array(p["D11"]), np.array(p["D12"])],
                             [np.array(p["D21"]), np.array(p["D22"])]]))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GammaExcessWarning)  # the given unit wins at 1.01 x its optimum
        K, CL, gamma, info = hinfsyn(P, d["nmeas"], d["ncon"], method="lmi", riccati_fallback=False)
    cands = info["frequency_scaling"]["candidates"]
    assert set(cands) == {"1", "256"}
    verified = [g for g in cands.values() if isinstance(g, float)]
    assert gamma == pytest.approx(min(verified))
    assert info["verified"] and info["closed_loop_norm"] <= gamma * (1 + 1e-3)
    if info.get("gamma_lower_bound") is not None and info["gamma_lower_bound"] > gamma:
        assert "not the optimum" in info["riccati"]["inconsistent"]
