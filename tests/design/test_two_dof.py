"""The 2-DOF baseline's generalised plant and its run-time kernel."""

import numpy as np

from ulmlpv.boundary import M_AM, M_AREF, M_EXTRA, M_GEAR, M_UPREV, M_VM, M_VREF
from ulmlpv.config.schema import WeightsConfig
from ulmlpv.design.generalised import W_NAMES, Weights, generalised_plant
from ulmlpv.design.lpv import with_input_filter, with_measurement_filter
from ulmlpv.design.scheduled import (
    N_CSTATE_EXTRA,
    OUT_NAMES,
    GainTables,
    VertexControllers,
    controller_kernel,
    pack_params,
)
from ulmlpv.ulm.extended import DesignModel

MODEL = DesignModel(1500.0, 0.396, 0.3)
W = Weights.from_config(WeightsConfig())
CORNERS = [(8.0, 1.0), (8.0, 40.0), (150.0, 1.0), (150.0, 40.0)]


def test_filtered_acceleration_measurement_keeps_c2_d21_constant():
    """a_m depends on P_d; behind the measurement filter C2 and D21 are the same at every vertex."""
    verts = [generalised_plant(MODEL, W, 0.05, b, v, None, True, 0.05) for b, v in CORNERS]
    for name in ("B2", "C2", "D12", "D21", "D22"):
        for P in verts[1:]:
            np.testing.assert_array_equal(getattr(P, name), getattr(verts[0], name), err_msg=name)
    assert verts[0].C2.shape[0] == 2 and np.linalg.matrix_rank(verts[0].D21) == 2


def test_raw_second_measurement_is_acceleration_error_without_grade():
    """y_2 = a_ref - a_m; the grade moves dv/dt, the accelerometer does not see it; noise through W_na."""
    w = Weights.from_config(WeightsConfig(W_grade={"num": [0.4], "den": [1.0]}))
    P = generalised_plant(MODEL, w, 0.05, 60.0, 20.0, None, True, None)
    one = generalised_plant(MODEL, w, 0.05, 60.0, 20.0, None)
    np.testing.assert_array_equal(P.C2[0], one.C2[0])
    iv, iF = P.state_names.index("v"), P.state_names.index("F")
    assert np.isclose(P.C2[1, iF], -1.0 / (MODEL.mass * 1e-3))
    assert np.isclose(P.C2[1, iv], MODEL.k_drag * 20.0 / MODEL.mass)
    g, na, d = W_NAMES.index("w_g"), W_NAMES.index("w_na"), W_NAMES.index("w_d")
    assert P.B1[iv, g] == -0.4 and P.D21[1, g] == 0.0  # grade: in dv/dt, not in a_m
    assert P.D21[1, na] == -W.W_na and P.D21[1, d] == -W.W_d
    assert one.D21[0, na] == 0.0  # the one-measurement designs never see accelerometer noise


def test_measurement_filter_realises_the_plant_filter():
    """K on [y_1, x_af] with the filter in front equals the augmented controller on [y_1, y_2]."""
    rng = np.random.default_rng(0)
    A, B, C, D = -np.eye(3) + 0.1 * rng.standard_normal((3, 3)), rng.standard_normal((3, 2)), \
        rng.standard_normal((1, 3)), rng.standard_normal((1, 2))
    Aa, Ba, Ca, Da = with_measurement_filter(A, B, C, D, 0.05)
    s = 2.0j
    K = C @ np.linalg.solve(s * np.eye(3) - A, B) + D
    Ka = Ca @ np.linalg.solve(s * np.eye(4) - Aa, Ba) + Da
    np.testing.assert_allclose(Ka[:, 0], K[:, 0])
    np.testing.assert_allclose(Ka[:, 1], K[:, 1] / (0.05 * s + 1))


def _tables():
    g = np.array([0.0, 100.0])
    return GainTables(pedal=g, speed=np.array([0.0, 50.0]), throttle=np.full((2, 2), 60.0), brake_pedal=g,
                      brake=np.full(2, 60.0))


def _meas(v_ref, a_ref, v_m, a_m, gear=1.0, u_prev=10.0, u_nomref=0.0):
    """A measurement vector in the kernel's layout (the names, not positions: the layout grows)."""
    m = np.zeros(M_EXTRA + 1)
    m[M_VREF], m[M_AREF], m[M_VM], m[M_AM], m[M_GEAR], m[M_UPREV] = v_ref, a_ref, v_m, a_m, gear, u_prev
    m[M_EXTRA] = u_nomref
    return m


def _buffers(nx):
    cs = np.zeros(nx + N_CSTATE_EXTRA)
    cs[nx + 3] = 1.0
    return cs, np.zeros(1 + len(OUT_NAMES))


def _step(p, nx, meas):
    cs, out = _buffers(nx)
    controller_kernel(cs, p, meas, out)
    return out[1], cs[:nx]


def test_kernel_uses_both_measurements():
    """u_LPV = C x + D [v_ref - v_m, a_ref - a_m] and the state update sees both (ny = 2)."""
    nv, nx = 4, 2
    A = np.tile(-np.eye(nx), (nv, 1, 1))
    B = np.tile(np.array([[1.0, 0.0], [0.0, 2.0]]), (nv, 1, 1))
    C = np.tile(np.array([[0.0, 0.0]]), (nv, 1, 1))
    D = np.tile(np.array([[3.0, 5.0]]), (nv, 1, 1))
    bounds = np.array([[10.0, 100.0], [1.0, 40.0]])
    p = pack_params(VertexControllers(A, B, C, D, bounds), _tables(), h=0.01)
    meas = _meas(v_ref=10.0, a_ref=0.5, v_m=9.9, a_m=0.2)  # y1 = 0.1, y2 = 0.3
    u, x = _step(p, nx, meas)
    assert np.isclose(u, 3 * 0.1 + 5 * 0.3)
    assert x[0] > 0 and np.isclose(x[1] / x[0], 2 * 0.3 / 0.1, rtol=1e-6)
    p1 = pack_params(VertexControllers(A, B[:, :, :1], C, D[:, :, :1], bounds), _tables(), h=0.01)
    u1, _ = _step(p1, nx, meas)
    assert np.isclose(u1, 3 * 0.1)  # one measurement: a_m ignored, as before


def test_accelerometer_offset_reaches_only_the_controller():
    from ulmlpv.design.scheduled import KernelController
    from ulmlpv.simulation.faults import with_accel_bias

    nv, nx = 4, 1
    A, B = np.tile(-np.eye(nx), (nv, 1, 1)), np.zeros((nv, nx, 2))
    C, D = np.zeros((nv, 1, nx)), np.tile(np.array([[0.0, 1.0]]), (nv, 1, 1))
    Aa, Ba, Ca, Da = with_input_filter(A[0], B[0], C[0], D[0], 0.05)
    assert Ba.shape == (2, 2) and Da.shape == (1, 2)
    p = pack_params(VertexControllers(A, B, C, D, np.array([[10.0, 100.0], [1.0, 40.0]])), _tables(), h=0.01)
    c = with_accel_bias(KernelController("x", 0.01, p), 0.25)
    meas = _meas(v_ref=10.0, a_ref=0.5, v_m=10.0, a_m=0.5)
    cs, out = _buffers(nx)
    c.kernel(cs, c.params, meas, out)
    assert np.isclose(out[1], -0.25) and np.isclose(meas[M_AM], 0.75)
