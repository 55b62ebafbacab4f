"""Grid-based LPV synthesis with parameter-dependent Lyapunov matrices (hinfsyn_grid)."""

from dataclasses import replace

import numpy as np
import pytest
from conftest import load, to_ss

from ulmlpv.errors import InfeasibleError, UndecidedError, UsageError
from ulmlpv.synthesis import hinfsyn_grid
from ulmlpv.synthesis.grid import tensor_axes
from ulmlpv.synthesis.grid_lmi import rate_vertices

TRIG = [lambda r: 1.0, np.cos, np.sin]
DTRIG = [lambda r: 0.0, lambda r: -np.sin(r), np.cos]


def wu96():
    d = load("LPV_Wu96_LPVTools_grid")
    base = {k: np.asarray(d["points"][0][k], dtype=float) for k in
            ("A", "B1", "B2", "C1", "C2", "D11", "D12", "D21", "D22")}

    def plant_at(rho):
        A = base["A"].copy()
        A[0, 2], A[0, 3], A[1, 2], A[1, 3] = np.cos(rho), np.sin(rho), -np.sin(rho), np.cos(rho)
        return to_ss({**base, "A": A})

    grid = np.array([p["param"]["rho"] for p in d["points"]])
    return plant_at, grid, d


@pytest.fixture(scope="module")
def wu96_result():
    plant_at, grid, d = wu96()
    for p in d["points"]:  # plant_at is the file's plant at every point
        P = plant_at(p["param"]["rho"])
        assert np.allclose(P.A, p["A"]) and np.allclose(P.B, np.hstack([p["B1"], p["B2"]]))
    return hinfsyn_grid(plant_at, grid, TRIG, DTRIG, [(-5.0, 5.0)], 2, 2, gamma_backoff=1.02)


def test_wu96_reproduces_lpvtools_bound_verified_on_denser_grid(wu96_result):
    res = wu96_result
    info = res.info
    # LPVTools: 0.925 with its 2 % back-off; ours with the same back-off, within 2 % or below
    assert res.gamma <= 0.925 * 1.02
    assert res.gamma == pytest.approx(1.02 * info["gamma_opt"], rel=1e-9)
    assert info["verified"] and info["step"] == "backoff"
    assert info["grid"]["ok"] and info["grid"]["points"] > len(res.grid)
    assert info["grid"]["worst"]["norm_ratio"] <= 1.0 + 1e-3
    assert info["verification"]["dissipation"]["ok"]
    assert info["controller_needs_rate"]
    assert info["dense_lmi"]["points"] == info["grid"]["points"] and not info["dense_lmi"]["gate"]


def test_wu96_controller_uses_the_rate(wu96_result):
    """The rate term given back to Ah matters: at rho_dot = +-5 the controller differs from
    the frozen one, and at the design points each satisfies the closed-loop dissipation
    inequality (checked independently, P_cl rebuilt and differentiated numerically) at its
    own rate. Between design points the inequality is not imposed and is reported only
    (info['dense_lmi'])."""
    from ulmlpv.synthesis.grid import _Basis, _dissipation_margin

    res = wu96_result
    st = res._state
    g_s = res.gamma / st.scaling.cz
    K0 = res.controller(0.3)
    Kp = res.controller(0.3, 5.0)
    assert np.max(np.abs(Kp.A - K0.A)) > 1e-6 * np.max(np.abs(K0.A))
    # the term Ydot X handed back to Ah, with its sign flipped or left out, breaks the
    # inequality (measured: margins -8e-6 / -4e-6 against +3e-12 relative)
    neg = _Basis(st.by.funcs, [lambda r, f=f: -np.asarray(f(r)) for f in st.by.grads], 1)
    zero = _Basis(st.by.funcs, [lambda r: 0.0 for _ in st.by.grads], 1)
    for rho in res.grid[[1, 3], 0]:
        for rd in (-5.0, 5.0):
            assert _dissipation_margin(st, rho, [rd], g_s) > -1e-7
            assert _dissipation_margin(replace(st, by=neg), rho, [rd], g_s) < -1e-6
            assert _dissipation_margin(replace(st, by=zero), rho, [rd], g_s) < -1e-6


def _frozen_lti_gamma(P):
    """LTI optimum of one frozen plant (the LTI pipeline's refined gamma_opt): a lower
    bound of every design over a grid containing that point."""
    from ulmlpv.synthesis import hinfsyn

    return hinfsyn(P, 2, 2)[3]["gamma_opt"]


def test_wu96_bracketing_frozen_below_rate_bounded_below_fast_rates(wu96_result):
    plant_at, grid, _ = wu96()
    g5 = wu96_result.info["gamma_opt"]
    kw = dict(gamma_only=True, refine=1)
    g0 = hinfsyn_grid(plant_at, grid, TRIG, DTRIG, [(0.0, 0.0)], 2, 2, **kw).gamma
    g50 = hinfsyn_grid(plant_at, grid, TRIG, DTRIG, [(-50.0, 50.0)], 2, 2, **kw).gamma
    # every frozen plant is a rotation of the others (same optimum): one point suffices;
    # 1 % covers the two solvers' stalling above the infimum (the interval is 0.80 .. 3.98)
    frozen = _frozen_lti_gamma(plant_at(grid[3]))
    assert frozen <= g0 * (1 + 1e-2)
    assert g0 <= g5 * (1 + 1e-3)
    assert g5 < g50
    # the constant pair is the limit of unbounded rates: above every rate-bounded bound
    try:
        gq = hinfsyn_grid(plant_at, grid, TRIG, DTRIG, [(-5.0, 5.0)], 2, 2, constant="XY",
                          **kw).gamma
    except (InfeasibleError, UndecidedError):
        gq = np.inf
    assert gq >= g50 * (1 - 1e-3)


# -- small synthetic plant: fast checks of the modes and of the input handling ----------
def scalar_plant(rho):
    """x' = (-1 + rho) x + w + u, z = [x; 0.1 u], y = x + 0.1 w2 (n = 1, rho in [0, 2])."""
    import control

    A = np.array([[-1.0 + rho]])
    B = np.array([[1.0, 0.0, 1.0]])
    C = np.array([[1.0], [0.0], [1.0]])
    D = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.1], [0.0, 0.1, 0.0]])
    return control.ss(A, B, C, D)


AFF = [lambda r: 1.0, lambda r: r]
DAFF = [lambda r: 0.0, lambda r: 1.0]
GRID = np.linspace(0.0, 2.0, 5)


@pytest.mark.parametrize("constant", [None, "X", "Y"])
def test_scalar_plant_modes_verify_and_rate_independence(constant):
    res = hinfsyn_grid(scalar_plant, GRID, AFF, DAFF, [(-1.0, 1.0)], 1, 1,
                       constant=constant, dense_factor=2)
    assert res.info["verified"] and res.info["grid"]["points"] == 9
    K_lo, K_hi = res.controller(0.7, -1.0), res.controller(0.7, 1.0)
    differ = max(np.max(np.abs(getattr(K_lo, f) - getattr(K_hi, f))) for f in "ABCD")
    if constant is None:
        assert res.info["controller_needs_rate"]
    else:  # the standard simplification: one Lyapunov matrix constant, no rho_dot
        assert not res.info["controller_needs_rate"] and differ < 1e-9


def test_scalar_plant_gamma_grows_with_the_rate_bound():
    gs = [hinfsyn_grid(scalar_plant, GRID, AFF, DAFF, [(-r, r)], 1, 1, gamma_only=True).gamma
          for r in (0.0, 1.0, 10.0)]
    gq = hinfsyn_grid(scalar_plant, GRID, AFF, DAFF, [(-1.0, 1.0)], 1, 1, gamma_only=True,
                      constant="XY").gamma
    assert gs[0] <= gs[1] * (1 + 1e-4)
    assert gs[1] <= gs[2] * (1 + 1e-4)
    assert gs[2] <= gq * (1 + 1e-3)


def test_rate_vertices_and_tensor_axes():
    assert rate_vertices([(-1, 1), (0, 0)]).tolist() == [[-1, 0], [1, 0]]
    axes, index = tensor_axes([[0, 0], [0, 1], [1, 0], [1, 1]])
    assert [a.tolist() for a in axes] == [[0, 1], [0, 1]] and index.tolist() == [[0, 1], [2, 3]]


@pytest.mark.parametrize("kwargs, match", [
    (dict(grid=[[0, 0], [1, 1], [0, 1]]), "tensor product"),
    (dict(rate_bounds=[(-np.inf, np.inf)]), "finite"),
    (dict(rate_bounds=[(1.0, -1.0)]), "lo <= hi"),
    (dict(basis=AFF[:1]), "same length"),
    (dict(constant="Z"), "constant"),
    (dict(dense_factor=1), "denser"),
    (dict(no_such_option=1), "unknown synthesis option"),
])
def test_bad_input_is_a_usage_error(kwargs, match):
    args = dict(plant_at=scalar_plant, grid=GRID, basis=AFF, basis_derivatives=DAFF,
                rate_bounds=[(-1.0, 1.0)], nmeas=1, ncon=1)
    args.update(kwargs)
    with pytest.raises(UsageError, match=match):
        hinfsyn_grid(**args)


def test_grid_interpolation_is_multilinear_on_a_shuffled_two_parameter_grid():
    from ulmlpv.synthesis.grid import _dense_points, _grid_weights

    pts = np.array([[a, b] for a in (0.0, 1.0, 3.0) for b in (-1.0, 2.0)])
    pts = pts[np.random.default_rng(0).permutation(len(pts))]
    axes, index = tensor_axes(pts)
    f = lambda p: 2.0 + p[0] - 3.0 * p[1] + 0.5 * p[0] * p[1]  # noqa: E731
    vals = np.array([f(p) for p in pts])
    for rho in ([0.5, 0.0], [2.0, 1.5], [3.0, -1.0]):
        w = _grid_weights(rho, axes, index)
        assert sum(wi for _, wi in w) == pytest.approx(1.0)
        assert sum(wi * vals[r] for r, wi in w) == pytest.approx(f(rho))
    dense = _dense_points(axes, 2)
    assert dense.shape == (5 * 3, 2) and {tuple(p) for p in pts} <= {tuple(p) for p in dense}
