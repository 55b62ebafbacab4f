"""The modelling layer: coefficient extraction, svec, and the two back-ends."""

import numpy as np
import pytest

from ulmlpv.synthesis.lmi import LMIProblem, bblock
from ulmlpv.synthesis.solve import SolverStatus, _cone_data, solve


def _problem(rng):
    n = 3
    A = rng.standard_normal((n, n)) - 3 * np.eye(n)
    prob = LMIProblem()
    prob.sym("X", n)
    prob.full("K", 2, n)
    prob.scalar("t")

    def f(X, K, t):
        return bblock([[-(A @ X + X @ A.T) - np.eye(n), np.swapaxes(K, -1, -2)],
                       [K, np.asarray(t)[..., None, None] * np.eye(2)
                        if np.ndim(t) == 0 else t * np.eye(2)]])

    prob.add_lmi("f", f, ["X", "K", "t"])
    prob.add_lmi("Xpos", lambda X: X - 1e-3 * np.eye(n), ["X"])
    return prob, f


def test_coefficients_reproduce_the_function():
    rng = np.random.default_rng(0)
    prob, f = _problem(rng)
    lmi = prob.lmis[0]
    for _ in range(5):
        x = rng.standard_normal(prob.nv)
        v = prob.values(x)
        F = f(v["X"], v["K"], v["t"])
        m = F.shape[0]
        # undo svec: upper triangle column-major, off-diagonal * sqrt(2)
        s = lmi.const + lmi.coeff @ x
        k = 0
        for j in range(m):
            for i in range(j + 1):
                w = 1.0 if i == j else np.sqrt(2.0)
                assert s[k] == pytest.approx(w * F[i, j], abs=1e-12)
                k += 1
        assert v["X"] == pytest.approx(v["X"].T)


def test_clarabel_and_cvxpy_backends_agree():
    rng = np.random.default_rng(3)
    prob, _ = _problem(rng)
    prob.minimise(prob.selector("t") + prob.trace_row("X"))
    a = solve(prob, backend="clarabel")
    b = solve(prob, backend="cvxpy")
    assert a.status == SolverStatus.SOLVED and a.solver_status == "Solved"
    assert b.status in (SolverStatus.SOLVED, SolverStatus.ALMOST_SOLVED)
    assert b.solver_status in ("optimal", "optimal_inaccurate")
    assert a.objective == pytest.approx(b.objective, rel=1e-5)
    eig = prob.lmi_eigs(a.x)
    assert min(e["min_eig"] for e in eig.values()) > -1e-7


def test_cone_data_shapes():
    prob, _ = _problem(np.random.default_rng(1))
    A, b, cones = _cone_data(prob)
    assert A.shape == (b.size, prob.nv)
    assert [c[0] for c in cones] == ["psd", "psd"]


def test_every_solver_status_has_a_word_in_the_one_vocabulary():
    """Clarabel's statuses and cvxpy's map into SolverStatus once; only Clarabel's 'not run yet'
    and 'stopped by a callback' (which ulmlpv never installs) are unknown."""
    import clarabel
    import cvxpy.settings as cs

    from ulmlpv.synthesis.solve import solver_status

    words = [n for n in dir(clarabel.SolverStatus) if not n.startswith("_")]
    unknown = {w for w in words if solver_status(w) is SolverStatus.UNKNOWN}
    assert unknown == {"Unsolved", "CallbackTerminated"}
    for w in (cs.OPTIMAL, cs.OPTIMAL_INACCURATE, cs.INFEASIBLE, cs.INFEASIBLE_INACCURATE, cs.UNBOUNDED,
              cs.UNBOUNDED_INACCURATE, cs.USER_LIMIT, cs.SOLVER_ERROR):
        assert solver_status(w) is not SolverStatus.UNKNOWN, w
    assert solver_status("AlmostSolved") is solver_status(cs.OPTIMAL_INACCURATE) is SolverStatus.ALMOST_SOLVED
