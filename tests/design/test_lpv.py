"""design.lpv: the frozen closed loop and controller of a design at a scheduling point."""

import numpy as np

from ulmlpv.config.schema import WeightsConfig
from ulmlpv.design.generalised import Weights, generalised_plant
from ulmlpv.design.lpv import DesignResult, closed_loop_at, controller_at, synthesised_matrices, with_input_filter
from ulmlpv.synthesis.plant import ControllerMatrices
from ulmlpv.synthesis.verify import closed_loop_matrices
from ulmlpv.ulm.extended import DesignModel

BOUNDS = np.array([[20.0, 80.0], [1.0, 40.0]])
TAU_IN = 0.2


def _design(n=3, seed=0):
    rng = np.random.default_rng(seed)
    raw = [(-np.eye(n) + 0.1 * rng.standard_normal((n, n)), rng.standard_normal((n, 1)), rng.standard_normal((1, n)),
            rng.standard_normal((1, 1))) for _ in range(4)]
    mats = [with_input_filter(*k, TAU_IN) for k in raw]
    AK, BK, CK, DK = (np.stack([m[i] for m in mats]) for i in range(4))
    verts = np.array([[b, v] for b in BOUNDS[0] for v in BOUNDS[1]])
    return raw, DesignResult("lpv_only", AK, BK, CK, DK, verts, ["b", "P_d"], BOUNDS, 1.0, float("nan"), 0.01, TAU_IN)


def test_synthesised_matrices_undo_the_input_filter():
    raw, d = _design()
    for M, i in zip(synthesised_matrices(d), range(4)):
        np.testing.assert_allclose(M, np.stack([k[i] for k in raw]), rtol=1e-12, atol=1e-12)


def test_closed_loop_at_a_vertex_is_that_vertex_loop():
    raw, d = _design()
    plant = generalised_plant(DesignModel(1500.0, 0.4, 0.3), Weights.from_config(WeightsConfig()), TAU_IN,
                              *d.rho_vertices[2], None)
    loop = closed_loop_at(d, plant, d.rho_vertices[2])
    A, B, C, D = closed_loop_matrices(plant, ControllerMatrices(*raw[2]))
    for got, ref in zip((loop.A, loop.B, loop.C, loop.D), (A, B, C, D)):
        np.testing.assert_allclose(got, ref, rtol=1e-10, atol=1e-10)
    assert loop.e_row.shape == loop.u_row.shape == (A.shape[0],)
    np.testing.assert_allclose(controller_at(d, d.rho_vertices[2]).A, d.AK[2])
