"""The stages both pipelines share (ulmlpv.synthesis.chain) and the diagonal balancing."""

import numpy as np
import pytest

import ulmlpv.synthesis.chain as chain
from ulmlpv.errors import UsageError
from ulmlpv.synthesis.core import SynthesisOptions
from ulmlpv.synthesis.lmi import LMIProblem
from ulmlpv.synthesis.scaling import balance_diagonal
from ulmlpv.synthesis.solve import SolveResult, SolverStatus


def test_fallback_steps_order_widened_step_and_floor():
    steps = chain.fallback_steps(1.0, SynthesisOptions(), 0.0)
    names = [n for n, _ in steps]
    excess = [b for b in chain.EXCESS_BACKOFFS if 1.05 < b < 2.0] + [2.0]
    assert names == ["backoff", "widened_backoff", "intermediate_backoff", "larger_backoff"] \
        + ["excess_backoff"] * len(excess) + ["bounded_lyapunov", "optimal"]
    assert [kw["gamma_fixed"] for _, kw in steps[:-2]] == [1.003, 1.01, 1.02, 1.05] + excess
    # the excess back-offs stop at max_gamma_ratio, which is one of them
    names = [n for n, _ in chain.fallback_steps(1.0, SynthesisOptions(max_gamma_ratio=1.05), 0.0)]
    assert "excess_backoff" not in names
    ladder = chain.backoff_ladder(SynthesisOptions(max_gamma_ratio=1.25))
    assert [b for _, b in ladder] == [1.003, 1.01, 1.02, 1.05] + [b for b in chain.EXCESS_BACKOFFS if b < 1.25] + [1.25]
    # the widened and intermediate steps only lie strictly between the back-off and the larger one
    names = [n for n, _ in chain.fallback_steps(1.0, SynthesisOptions(gamma_backoff=1.02), 0.0)]
    assert "widened_backoff" not in names and "intermediate_backoff" not in names
    steps = dict(chain.fallback_steps(0.0, SynthesisOptions(), 1e-4))
    assert steps["backoff"]["gamma_fixed"] == 1e-4 and steps["larger_backoff"]["gamma_fixed"] == 1e-4
    assert steps["bounded_lyapunov"]["ctrl_bound"] == SynthesisOptions().lyap_bound ** 1.5


def test_timed_solve_retries_with_regularisation(monkeypatch):
    calls = []

    def failing(prob, backend, tolerances, blas_threads):
        assert blas_threads == SynthesisOptions().blas_threads
        calls.append(dict(tolerances))
        return SolveResult(None, SolverStatus.NUMERICAL_ERROR, 3, 0.5, 0.25, np.nan, "test")

    monkeypatch.setattr(chain, "solve", failing)
    ladder = ({"static_regularization_constant": 1e-7}, {"static_regularization_constant": 1e-6})
    for retries in ((), ladder[:1], ladder):
        calls.clear()
        timings: dict = {}
        r = chain.timed_solve(LMIProblem(), SynthesisOptions(), timings, "k", retries)
        assert len(calls) == 1 + len(retries)
        assert timings["k_solver"] == 0.5 * len(calls) and timings["k_setup"] == 0.25 * len(calls)
        if retries:
            assert r.extra["retried_after"] == SolverStatus.NUMERICAL_ERROR
            assert calls[1:] == list(retries)
    # the user's tolerances win over the retry's
    calls.clear()
    chain.timed_solve(LMIProblem(), SynthesisOptions(tolerances={"static_regularization_constant": 1e-5}),
                      {}, "k", ladder[:1])
    assert calls[1]["static_regularization_constant"] == 1e-5


def test_balance_diagonal_powers_of_two_and_balance():
    A = np.array([[1.0, 1e4, 0.0], [1e-4, 1.0, 1e3], [0.0, 1e-3, 1.0]])
    B = np.array([[1.0], [1e-2], [1e2]])
    C = np.array([[1e2, 1.0, 1e-2]])
    t = balance_diagonal(np.abs(A), np.abs(B), np.abs(C))
    assert np.all(np.log2(t) == np.round(np.log2(t)))
    As = A * t[None, :] / t[:, None]
    assert np.max(np.abs(As)) < np.max(np.abs(A)) / 10
    assert np.array_equal(balance_diagonal(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0))),
                          np.ones(0))


def test_lyapunov_balance_equalises_the_pair():
    rng = np.random.default_rng(1)
    M = rng.standard_normal((4, 4))
    X = M @ M.T + 4 * np.eye(4)
    Y = np.linalg.inv(X) + np.diag([1.0, 2.0, 3.0, 4.0])
    T, s = chain.lyapunov_balance(X, Y)
    Ti = np.linalg.inv(T)
    assert np.allclose(Ti @ X @ Ti.T, np.diag(s)) and np.allclose(T.T @ Y @ T, np.diag(s))
    assert chain.lyapunov_balance(-X, Y) == (None, None)


def test_stage_tolerances_override_the_common_ones_in_their_stage_only(monkeypatch):
    opts = SynthesisOptions.from_kwargs({"tolerances": {"tol_gap_rel": 1e-9, "tol_feas": 1e-9},
                                         "stage_tolerances": chain.EARLY_STOP_TOLERANCES})
    assert chain.solver_settings(opts, "gamma_region") == {
        "tol_gap_rel": chain.EARLY_STOP_GAP, "tol_gap_abs": chain.EARLY_STOP_GAP,
        "tol_feas": 1e-9}
    assert chain.solver_settings(opts, "controller") == opts.tolerances
    seen = []

    def record(prob, backend, tolerances, blas_threads):
        seen.append(tolerances)
        return SolveResult(np.zeros(1), SolverStatus.SOLVED, 3, 0.5, 0.25, 0.0, "test")

    monkeypatch.setattr(chain, "solve", record)
    chain.timed_solve(LMIProblem(), opts, {}, "gamma_region")
    assert seen == [chain.solver_settings(opts, "gamma_region")]


def test_unknown_stage_in_stage_tolerances_is_refused():
    with pytest.raises(UsageError, match="gamma_regoin"):
        SynthesisOptions.from_kwargs({"stage_tolerances": {"gamma_regoin": {}}})


def test_a_numerical_stop_without_refinement_is_retried_with_it(monkeypatch):
    """The no_refinement preset's stages: a numerical stop is tried again with Clarabel's
    iterative refinement on, then along the ladder with it on; a user's own setting stands."""
    calls = []

    def failing(prob, backend, tolerances, blas_threads):
        calls.append(dict(tolerances))
        return SolveResult(None, SolverStatus.NUMERICAL_ERROR, 3, 0.5, 0.25, np.nan, "test")

    monkeypatch.setattr(chain, "solve", failing)
    ladder = ({"static_regularization_constant": 1e-7},)
    opts = SynthesisOptions(solver_preset="no_refinement")
    chain.timed_solve(LMIProblem(), opts, {}, "gamma_region", ladder)
    assert calls[0]["iterative_refinement_enable"] is False
    assert [c.get("iterative_refinement_enable", True) for c in calls[1:]] == [True, True]
    assert calls[2]["static_regularization_constant"] == 1e-7
    calls.clear()
    chain.timed_solve(LMIProblem(), opts, {}, "gamma", ladder)  # a stage the preset leaves alone
    assert len(calls) == 2 and "iterative_refinement_enable" not in calls[1]
    calls.clear()
    own = SynthesisOptions(solver_preset="no_refinement", tolerances={"iterative_refinement_enable": False})
    chain.timed_solve(LMIProblem(), own, {}, "gamma_region", ladder)
    assert len(calls) == 2 and all(c["iterative_refinement_enable"] is False for c in calls)
