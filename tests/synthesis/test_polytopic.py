"""Polytopic LPV synthesis: box helpers, refusals, input filter, synthetic and published."""

import numpy as np
import pytest
from conftest import load, to_ss

from ulmlpv.errors import UsageError
from ulmlpv.synthesis import add_input_filter, box_vertices, hinfsyn, hinfsyn_polytopic, multilinear_weights
from ulmlpv.synthesis.norms import hinfnorm


def test_box_vertices_order_first_parameter_slowest():
    V = box_vertices([(0, 1), (10, 20), (-1, 1)])
    assert V.shape == (8, 3)
    assert V[0].tolist() == [0, 10, -1] and V[1].tolist() == [0, 10, 1]
    assert V[2].tolist() == [0, 20, -1] and V[4].tolist() == [1, 10, -1]


def test_multilinear_weights():
    b = [(0, 1), (10, 20), (-1, 1)]
    V = box_vertices(b)
    for k, v in enumerate(V):
        w = multilinear_weights(v, b)
        assert np.allclose(w, np.eye(8)[k])
    rng = np.random.default_rng(0)
    for _ in range(20):
        rho = [rng.uniform(lo, hi) for lo, hi in b]
        w = multilinear_weights(rho, b)
        assert w.min() >= 0 and w.sum() == pytest.approx(1.0)
        assert np.allclose(w @ V, rho)  # multilinear coordinates reproduce the point
    # clipped to the box
    assert np.allclose(multilinear_weights([5, 0, 0], b), multilinear_weights([1, 10, 0], b))


def _vehicle_like(n_extra, rho, seed=0):
    """A 3-parameter plant of order 3 + n_extra, affine in rho, with common B2, C2, D12,
    D21 (an input-filtered vehicle-style plant: speed, two lags, weights)."""
    import control

    rng = np.random.default_rng(seed)
    n = 3 + n_extra
    A0 = -np.diag(np.concatenate([[0.05, 2.0, 5.0], rng.uniform(0.3, 3.0, n_extra)]))
    A0 += 0.3 * np.triu(rng.standard_normal((n, n)), 1)
    A1 = np.zeros((n, n))
    A1[0, 0] = -0.1
    A1[0, 1] = 1.0
    A2 = np.zeros((n, n))
    A2[1, 2] = 1.5
    A3 = np.zeros((n, n))
    A3[0, 2] = 0.5
    A = A0 + rho[0] * A1 + rho[1] * A2 + rho[2] * A3
    B1 = np.zeros((n, 2))
    B1[0, 0] = 1.0
    B1[3:, 0] = 0.2
    B2 = np.zeros((n, 1))
    B2[2, 0] = 5.0
    C1 = np.zeros((2, n))
    C1[0, 0] = 1.0
    C1[0, 3:] = 0.1
    D12 = np.array([[0.0], [0.3]])
    C2 = np.zeros((1, n))
    C2[0, 0] = 1.0
    D21 = np.array([[0.0, 0.05]])
    return control.ss(A, np.hstack([B1, B2]), np.vstack([C1, C2]),
                      np.block([[np.zeros((2, 2)), D12], [D21, np.zeros((1, 1))]]))


BOX = [(0.5, 1.5), (0.8, 1.2), (-0.5, 0.5)]


def test_synthetic_eight_vertices_order_eight():
    verts = [_vehicle_like(5, v) for v in box_vertices(BOX)]
    res = hinfsyn_polytopic(verts, 1, 1, bounds=BOX,
                            plant_at=lambda rho: _vehicle_like(5, rho), grid_points=4)
    assert res.info["verified"]
    assert len(res.controllers) == 8
    g = res.info["grid"]
    assert g["ok"] and g["points"] == 64 and g["source"] == "plant_at"
    # the vertex LTI optima bound the polytopic level from below
    g_lti = max(hinfsyn(v, 1, 1)[3]["gamma_opt"] for v in verts[::7])
    assert res.gamma >= g_lti * (1 - 1e-4)
    # an interior frozen loop, rebuilt here from controller_at_rho
    rho = [0.9, 1.1, 0.2]
    K = res.controller_at_rho(rho)
    CL = _vehicle_like(5, rho).lft(K)
    assert np.max(np.linalg.eigvals(CL.A).real) < 0
    assert hinfnorm(CL.A, CL.B, CL.C, CL.D)[0] <= res.gamma * (1 + 1e-3)


def test_differing_b2_is_refused_and_the_input_filter_fixes_it():
    import control

    verts = [_vehicle_like(1, v) for v in box_vertices(BOX[:2] + [(0, 0.1)])[:4]]
    bad = []
    for i, V in enumerate(verts):
        B = np.array(V.B)
        B[2, 2] *= 1.0 + 0.2 * i  # input gain varies with the parameters
        bad.append(control.ss(V.A, B, V.C, V.D))
    with pytest.raises(UsageError, match="B2") as exc:
        hinfsyn_polytopic(bad, 1, 1)
    assert "input filter" in exc.value.hint
    filt = add_input_filter(bad, tau=0.05, ncon=1, nmeas=1, u_weight=[[0.1]])
    assert filt[0].nstates == verts[0].nstates + 1
    assert np.allclose(filt[0].B[:, -1], filt[3].B[:, -1])
    res = hinfsyn_polytopic(filt, 1, 1, grid_points=3)
    assert res.info["verified"] and res.info["grid"]["ok"]
    with pytest.raises(UsageError):
        res.controller_at([0.5, 0.5, 0.5, 0.5])


def test_missile_hinfgs():
    d = load("LPV_LMICTB_missile_hinfgs")
    verts = [to_ss(p) for p in d["points"]]
    bounds = [(0.5, 4.0), (0.0, 106.0)]
    res = hinfsyn_polytopic(verts, d["nmeas"], d["ncon"], bounds=bounds)
    assert res.info["verified"] and res.info["grid"]["ok"]
    # every vertex closed loop independently
    for V, K in zip(verts, res.controllers):
        CL = V.lft(K)
        assert hinfnorm(CL.A, CL.B, CL.C, CL.D)[0] <= res.gamma * (1 + 1e-3)
    g_vertices = [hinfsyn(V, 2, 1, raise_on_failure=False)[3]["gamma_opt"] for V in verts]
    assert res.info["gamma_opt"] >= max(g_vertices) * (1 - 1e-2)
