"""design.grid_design and the kernel's table: a grid design's controller at run time."""

from pathlib import Path

import control
import numpy as np
import pytest

from ulmlpv.config import load_scenario
from ulmlpv.design.grid_design import (
    GridSettings,
    check_table,
    grid_synthesis,
    interpolate_table,
    lyapunov_basis,
    refine_axes,
    tensor_points,
)
from ulmlpv.design.lpv import DesignResult, controller_at, design, load_controller, save_controller, weights_at
from ulmlpv.design.runtime import runtime_controller
from ulmlpv.design.scheduled import (
    H_NP,
    H_NV,
    GainTables,
    VertexControllers,
    _frozen_controller,
    box_axes,
    pack_params,
    table_block,
    table_weights,
    vertex_weights,
)
from ulmlpv.design.vehicle import design_specs, synthesis_options
from ulmlpv.errors import ConfigError
from ulmlpv.synthesis import SynthesisOptions
from ulmlpv.synthesis.formulation import PoleRegion
from ulmlpv.synthesis.plant import ControllerMatrices, partition
from ulmlpv.vehicle.scenario import nominal_model

ROOT = Path(__file__).resolve().parents[2]
TABLES = GainTables(np.array([0.0, 100.0]), np.array([0.0, 50.0]), np.ones((2, 2)), np.array([0.0, 100.0]),
                    np.ones(2))


@pytest.mark.parametrize("npar", [1, 2, 3])
def test_two_point_table_is_the_box_to_the_last_bit(npar):
    rng = np.random.default_rng(npar)
    for _ in range(20):
        lo = rng.uniform(-5, 5, npar)
        bounds = np.stack([lo, lo + rng.uniform(0.1, 10, npar)], axis=1)
        rho = rng.uniform(bounds[:, 0] - 1, bounds[:, 1] + 1)  # outside too: both clip
        a, b = np.zeros(2**npar), np.zeros(2**npar)
        vertex_weights(rho, bounds, a)
        table_weights(rho, table_block(box_axes(bounds)), b)
        assert np.array_equal(a, b)


def test_table_weights_reproduce_multilinear_functions_and_table_points():
    axes = [np.array([0.0, 1.0, 3.0, 4.0]), np.array([-1.0, 2.0, 2.5])]
    pts = tensor_points(axes)
    f = lambda p: 2.0 + p[0] - 3.0 * p[1] + 0.5 * p[0] * p[1]  # noqa: E731  multilinear in each cell
    vals = np.array([f(p) for p in pts])
    lam = np.zeros(len(pts))
    for i, p in enumerate(pts):  # at a table point all the weight is on it
        table_weights(p, table_block(axes), lam)
        assert lam[i] == pytest.approx(1.0, abs=1e-15) and np.sum(np.abs(lam)) == pytest.approx(1.0)
    rng = np.random.default_rng(1)
    for rho in rng.uniform([0, -1], [4, 2.5], (30, 2)):
        table_weights(rho, table_block(axes), lam)
        assert np.all(lam >= 0) and lam.sum() == pytest.approx(1.0)
        assert np.count_nonzero(lam) <= 4
        assert lam @ vals == pytest.approx(f(rho))
    table_weights(np.array([10.0, -10.0]), table_block(axes), lam)  # clipped to the corner (4, -1)
    assert lam[np.flatnonzero((pts == [4.0, -1.0]).all(axis=1))[0]] == pytest.approx(1.0)


def _table_design(axes, nx=3, seed=0):
    rng = np.random.default_rng(seed)
    n = int(np.prod([len(a) for a in axes]))
    AK, BK = rng.standard_normal((n, nx, nx)), rng.standard_normal((n, nx, 1))
    CK, DK = rng.standard_normal((n, 1, nx)), np.zeros((n, 1, 1))
    bounds = np.array([[a[0], a[-1]] for a in axes])
    return DesignResult("lpv_only", AK, BK, CK, DK, tensor_points(axes), ["b", "P_d"], bounds, 1.0, float("nan"),
                        0.01, 0.05, axes=[np.asarray(a, float) for a in axes])


def test_kernel_interpolates_the_table_as_numpy_does(tmp_path):
    axes = [np.array([10.0, 100.0, 200.0]), np.array([1.0, 10.0, 25.0, 40.0])]
    d = _table_design(axes)
    p = pack_params(d.vertex_controllers, TABLES, h=0.01)
    assert p[H_NV] == 12 and p[H_NP] == 2
    table = [ControllerMatrices(*m) for m in zip(d.AK, d.BK, d.CK, d.DK)]
    rng = np.random.default_rng(2)
    for rho in [*tensor_points(axes), *rng.uniform([10, 1], [200, 40], (20, 2))]:
        A, B, C, D = _frozen_controller(p, np.asarray(rho, float))
        K = interpolate_table(table, axes, rho)
        np.testing.assert_allclose(A, K.A, rtol=0, atol=1e-13)
        np.testing.assert_allclose(B, K.B, rtol=0, atol=1e-13)
        np.testing.assert_allclose(C, K.C[0], rtol=0, atol=1e-13)
        np.testing.assert_allclose(weights_at(d, rho) @ d.AK.reshape(12, -1), K.A.ravel(), atol=1e-13)
    save_controller(tmp_path / "c.npz", d)
    back = load_controller(tmp_path / "c.npz")
    assert [a.tolist() for a in back.axes] == [a.tolist() for a in axes]
    np.testing.assert_array_equal(weights_at(back, [55.0, 33.0]), weights_at(d, [55.0, 33.0]))


def test_a_table_of_the_wrong_size_is_refused():
    axes = [np.array([10.0, 100.0, 200.0]), np.array([1.0, 40.0])]
    d = _table_design(axes)
    with pytest.raises(ValueError, match="table"):
        pack_params(VertexControllers(d.AK[:5], d.BK[:5], d.CK[:5], d.DK[:5], d.bounds, axes), TABLES, h=0.01)


def test_basis_and_rate_box_leave_the_unbounded_parameter_out():
    st = GridSettings(basis=("P_d",), rate_bounds=(("P_d", 3.0),))
    bounds = np.array([[10.0, 200.0], [1.0, 40.0]])
    basis, grads, rb = lyapunov_basis(["b", "P_d"], bounds, st)
    assert len(basis) == 2 and basis[1]([50.0, 20.0]) == pytest.approx(0.5)
    np.testing.assert_allclose(grads[1]([50.0, 20.0]), [0.0, 1.0 / 40.0])
    np.testing.assert_allclose(rb, [[0.0, 0.0], [-3.0, 3.0]])  # b's rate never enters the LMIs
    with pytest.raises(ConfigError, match="inv_alpha"):
        GridSettings(basis=("inv_alpha",), rate_bounds=(("inv_alpha", 0.0),)).check(["b", "P_d"], "lpv_ulm")


def test_a_basis_on_one_over_alpha_leaves_the_fixed_alpha_designs_on_their_own_parameters():
    st = GridSettings(basis=("P_d", "inv_alpha"), rate_bounds=(("P_d", 4.0), ("inv_alpha", 0.0)))
    fixed = st.for_design(["b", "P_d"])  # the LPV-only design beside a scheduled-alpha LPV+ULM
    assert fixed.basis == ("P_d",) and fixed.rate_bounds == (("P_d", 4.0),)
    fixed.check(["b", "P_d"], "lpv_only")
    assert st.for_design(["b", "P_d", "inv_alpha"]) is st
    with pytest.raises(ConfigError, match="P_d"):  # only 1/alpha is dropped, never b or P_d
        GridSettings(basis=("P_d",), rate_bounds=(("P_d", 4.0),)).for_design(["b"]).check(["b"], "x")


def small_plant(rho):
    """x' = (-1 + P_d) x + b f + w, f' = (u - f)/0.2 (the input filter: B2 constant), z = [x; 0.1 u],
    y = x + 0.1 w2. Two parameters, n = 2, b in A as in the vehicle plant."""
    b, pd = float(rho[0]), float(rho[1])
    A = np.array([[-1.0 + pd, b], [0.0, -5.0]])
    B = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 5.0]])
    C = np.array([[1.0, 0.0], [0.0, 0.0], [1.0, 0.0]])
    D = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.1], [0.0, 0.1, 0.0]])
    return partition(control.ss(A, B, C, D), 1, 1)


def test_grid_synthesis_table_equals_the_grid_controller_at_table_points():
    st = GridSettings(points=(("P_d", 3), ("b", 2)), basis=("P_d",), rate_bounds=(("P_d", 1.0),), constant="Y",
                      table_factor=2, dense_factor=2)
    bounds = np.array([[0.5, 2.0], [0.0, 2.0]])
    g = grid_synthesis(small_plant, bounds, ["b", "P_d"], 1, st, "small", SynthesisOptions.from_kwargs({"r_max": 50.0}))
    assert g.info["verified"] and g.info["table_check"]["ok"]
    assert g.info["grid_method"]["unbounded_rate"] == ["b"] and not g.info["grid_method"]["controller_needs_rate"]
    assert [len(a) for a in g.table_axes] == [3, 5]
    assert g.info["table_check"]["points"] == 5 * 9  # table points and midpoints
    for rho, K in zip(tensor_points(g.table_axes), g.controllers):
        direct = g.synthesis.controller(rho)
        T = interpolate_table(g.controllers, g.table_axes, rho)
        for f in "ABCD":
            np.testing.assert_allclose(getattr(T, f), getattr(direct, f), rtol=1e-12, atol=1e-12)
            np.testing.assert_array_equal(getattr(K, f), getattr(direct, f))
    # between table points the table is an interpolation of the grid controller, not equal to it
    mids = tensor_points([a[:-1] + np.diff(a) / 2 for a in g.table_axes])
    gap = max(np.max(np.abs(interpolate_table(g.controllers, g.table_axes, r).D - g.synthesis.controller(r).D))
              for r in mids)
    assert gap > 0.0
    dense = tensor_points(refine_axes(g.table_axes, 2))
    assert len(dense) == g.info["table_check"]["points"]
    # the gate reads the table that runs: one spoiled entry (its output gain x 50) fails it
    bad = list(g.controllers)
    K = bad[7]
    bad[7] = ControllerMatrices(K.A, K.B, 50.0 * K.C, 50.0 * K.D)
    rep = check_table(bad, g.table_axes, small_plant, g.gamma, 1e-3, PoleRegion(r_max=50.0))
    assert not rep.ok and "run-time table at rho=" in rep.diagnosis


@pytest.mark.slow
def test_vehicle_lpv_only_through_the_grid_method_runs_as_tabulated():
    """The car's LPV-only design on a 2 x 2 grid (about a minute: marked slow)."""
    sc = load_scenario(ROOT / "scenarios" / "grid.yaml", ["synthesis.grid.points={b: 2, P_d: 2}"]).scenario
    spec = design_specs(sc, nominal_model(sc))["lpv_only"]
    assert spec.grid is not None and spec.grid.basis == ("P_d",)
    r = design(spec, "lpv_only", options=synthesis_options(sc))
    assert r.info["verified"] and r.info["table_check"]["ok"] and r.info["library_grid"]["ok"]
    assert [len(a) for a in r.axes] == [3, 3] and r.AK.shape[0] == 9
    assert r.info["grid_method"]["unbounded_rate"] == ["b"]
    np.testing.assert_allclose(r.info["grid_method"]["rate_bounds"], [[0, 0], [-4, 4]])
    assert r.info["table_check"]["worst"]["norm_ratio"] <= 1 + 1e-3
    p = runtime_controller(r, TABLES).params
    rng = np.random.default_rng(3)
    for rho in [*r.rho_vertices, *rng.uniform(r.bounds[:, 0], r.bounds[:, 1], (5, 2))]:
        A, B, C, D = _frozen_controller(p, np.asarray(rho, float))
        ref = controller_at(r, rho)
        np.testing.assert_allclose(A, ref.A, atol=1e-12 * max(1.0, np.abs(ref.A).max()))
        np.testing.assert_allclose(B[:, 0], np.asarray(ref.B)[:, 0], atol=1e-12 * max(1.0, np.abs(ref.B).max()))
