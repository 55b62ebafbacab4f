"""Hand an :class:`~ulmlpv.synthesis.lmi.LMIProblem` to a conic solver.

Two back-ends take the same problem data:

* ``"clarabel"`` (default): the cone program is assembled directly as sparse matrices for
  ``clarabel.DefaultSolver`` (PSD cones in Clarabel's scaled upper-triangle svec). There is
  no modelling-layer compile step, which is where most of the time of a plain cvxpy route
  goes on small and medium LMIs (see ``benchmarks/bench_synthesis.py``).
* ``"cvxpy"``: the same data as a cvxpy problem solved with Clarabel, kept as an
  independent cross-check of the assembly.

Both back-ends' statuses are mapped once, here, into one vocabulary (:class:`SolverStatus`);
the solver's own word stays in :attr:`SolveResult.solver_status`.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from enum import StrEnum

import clarabel
import numpy as np

from ulmlpv import defaults
from ulmlpv.synthesis.blas_threads import limited_blas_threads
from ulmlpv.synthesis.lmi import LMIProblem, svec_index

__all__ = ["SolverStatus", "SolveResult", "solve", "solver_status", "SOLVED_STATUSES", "DEFAULT_TOLERANCES",
           "DEFAULT_BLAS_THREADS", "SOLVER_THREADS", "SMALL_PROBLEM_NV"]

#: Clarabel tolerances used unless overridden (:data:`ulmlpv.defaults.TOLERANCE`).
DEFAULT_TOLERANCES = {
    "tol_gap_abs": defaults.TOLERANCE,
    "tol_gap_rel": defaults.TOLERANCE,
    "tol_feas": defaults.TOLERANCE,
    "max_iter": 200,
}
#: Threads of Clarabel's sparse factorisation (its ``max_threads``; 0 would take one per core).
#: The factorisation's sums run in an order that depends on the thread count (measured: 55
#: against 51 iterations and gamma 4e-5 apart on the LPV+ULM design at 2 and 1 threads), so a
#: count taken from the machine would make the controllers depend on it; 2 is fixed so that
#: every machine computes the same controllers (with :mod:`ulmlpv.blas_kernel`).
SOLVER_THREADS = 2
#: Problems with at most this many variables are solved on one thread: below it the
#: factorisation is not split (measured: the vehicle designs' projected LMIs, 111 variables, give
#: bit for bit the same iterates at 1 and 2 threads) and the second thread only costs its
#: hand-offs (those solves 1.2-1.8x faster on one). The full LMIs (about 600) take SOLVER_THREADS.
SMALL_PROBLEM_NV = 200
#: OpenBLAS threads while Clarabel iterates (:mod:`ulmlpv.synthesis.blas_threads`): the
#: idle pool busy-waited on the factorisation's cores; one thread gives the same numbers.
DEFAULT_BLAS_THREADS = 1


class SolverStatus(StrEnum):
    """How a solve ended, in one vocabulary for every back-end (:func:`solver_status` maps them).

    A status is the solver's claim: ``solved`` and ``almost_solved`` return a point that is
    checked independently before it is used; ``infeasible`` certifies nothing on its own
    (:mod:`ulmlpv.synthesis.chain` decides what a failed solve means).
    """

    SOLVED = "solved"
    #: solved to reduced accuracy (Clarabel's AlmostSolved, cvxpy's optimal_inaccurate)
    ALMOST_SOLVED = "almost_solved"
    #: the solver's certificate of primal infeasibility
    INFEASIBLE = "infeasible"
    ALMOST_INFEASIBLE = "almost_infeasible"
    #: dual infeasible: the objective is unbounded below
    UNBOUNDED = "unbounded"
    ALMOST_UNBOUNDED = "almost_unbounded"
    MAX_ITERATIONS = "max_iterations"
    MAX_TIME = "max_time"
    NUMERICAL_ERROR = "numerical_error"
    INSUFFICIENT_PROGRESS = "insufficient_progress"
    UNKNOWN = "unknown"


#: Clarabel's statuses (``str(solution.status)``) and cvxpy's (``problem.status``) in :class:`SolverStatus`.
_STATUS_MAP: dict[str, SolverStatus] = {
    "Solved": SolverStatus.SOLVED, "AlmostSolved": SolverStatus.ALMOST_SOLVED,
    "PrimalInfeasible": SolverStatus.INFEASIBLE, "AlmostPrimalInfeasible": SolverStatus.ALMOST_INFEASIBLE,
    "DualInfeasible": SolverStatus.UNBOUNDED, "AlmostDualInfeasible": SolverStatus.ALMOST_UNBOUNDED,
    "MaxIterations": SolverStatus.MAX_ITERATIONS, "MaxTime": SolverStatus.MAX_TIME,
    "NumericalError": SolverStatus.NUMERICAL_ERROR, "InsufficientProgress": SolverStatus.INSUFFICIENT_PROGRESS,
    "optimal": SolverStatus.SOLVED, "optimal_inaccurate": SolverStatus.ALMOST_SOLVED,
    "infeasible": SolverStatus.INFEASIBLE, "infeasible_inaccurate": SolverStatus.ALMOST_INFEASIBLE,
    "unbounded": SolverStatus.UNBOUNDED, "unbounded_inaccurate": SolverStatus.ALMOST_UNBOUNDED,
    "user_limit": SolverStatus.MAX_ITERATIONS, "solver_error": SolverStatus.NUMERICAL_ERROR,
}
#: The statuses that return a point (to be checked).
SOLVED_STATUSES = (SolverStatus.SOLVED, SolverStatus.ALMOST_SOLVED)


def solver_status(raw: object) -> SolverStatus:
    """A back-end's status in :class:`SolverStatus` (``unknown`` for a word it does not know).

    Parameters
    ----------
    raw : object
        Clarabel's ``solution.status`` or cvxpy's ``problem.status`` (or its string).

    Examples
    --------
    >>> from ulmlpv.synthesis.solve import solver_status
    >>> solver_status("AlmostSolved"), solver_status("optimal_inaccurate")
    (<SolverStatus.ALMOST_SOLVED: 'almost_solved'>, <SolverStatus.ALMOST_SOLVED: 'almost_solved'>)
    """
    return _STATUS_MAP.get(str(raw), SolverStatus.UNKNOWN)


@dataclass
class SolveResult:
    """What came back from the solver, before anyone trusts it."""

    x: np.ndarray | None
    status: SolverStatus
    iterations: int
    solve_time: float  # s, solver's own timing
    setup_time: float  # s, building the solver's data (matrices, cones)
    objective: float
    backend: str
    extra: dict = field(default_factory=dict)
    #: the back-end's own word for ``status``
    solver_status: str = ""

    @property
    def ok(self) -> bool:
        return self.x is not None and self.status in SOLVED_STATUSES


def _cone_data(prob: LMIProblem):
    """Stack all constraints into ``A x + s = b``, ``s`` in a product cone (zero, nonnegative, PSD)."""
    import scipy.sparse as sp

    nv = prob.nv
    A_blocks, b_blocks, cones = [], [], []
    if prob.eq_E:
        E = sp.vstack([e if e.shape[1] == nv else _pad(e, nv) for e in prob.eq_E])
        A_blocks.append(-E)
        b_blocks.append(np.concatenate(prob.eq_e0))
        cones.append(("zero", E.shape[0]))
    if prob.lin_G:
        G = sp.vstack([g if g.shape[1] == nv else _pad(g, nv) for g in prob.lin_G])
        A_blocks.append(-G)
        b_blocks.append(np.concatenate(prob.lin_g0))
        cones.append(("nonneg", G.shape[0]))
    for lmi in prob.lmis:
        C = lmi.coeff if lmi.coeff.shape[1] == nv else _pad(lmi.coeff, nv)
        A_blocks.append(-C)
        b_blocks.append(lmi.const)
        cones.append(("psd", lmi.size))
    A = sp.vstack(A_blocks, format="csc")
    b = np.concatenate(b_blocks)
    return A, b, cones


def _pad(M, nv):
    import scipy.sparse as sp

    M = sp.csc_matrix(M)
    return sp.hstack([M, sp.csc_matrix((M.shape[0], nv - M.shape[1]))], format="csc")


def solve(prob: LMIProblem, backend: str = "clarabel", tolerances: Mapping[str, float | int | bool] | None = None,
          verbose: bool = False, blas_threads: int | None = DEFAULT_BLAS_THREADS) -> SolveResult:
    """Solve ``prob``; never raises on solver failure (the status says what happened).

    Parameters
    ----------
    prob : LMIProblem
        The problem as data.
    backend : {"clarabel", "cvxpy"}
        Direct Clarabel assembly, or the same data through cvxpy (a cross-check).
    tolerances : dict, optional
        Clarabel settings (``tol_gap_abs``, ``tol_gap_rel``, ``tol_feas``, ``max_iter``,
        ...) overriding :data:`DEFAULT_TOLERANCES`.
    verbose : bool
        Let the solver print its iterations.
    blas_threads : int or None
        Cap on the OpenBLAS pools during the solve (None: as they are; see
        :data:`DEFAULT_BLAS_THREADS`).
    """
    tol = dict(DEFAULT_TOLERANCES)
    tol.update(tolerances or {})
    if backend not in ("clarabel", "cvxpy"):
        raise ValueError(f"unknown backend {backend!r}")
    with limited_blas_threads(blas_threads):
        if backend == "clarabel":
            return _solve_clarabel(prob, tol, verbose)
        return _solve_cvxpy(prob, tol, verbose)


def _solve_clarabel(prob, tol, verbose):
    import scipy.sparse as sp

    t0 = time.perf_counter()
    A, b, cones = _cone_data(prob)
    make = {"zero": clarabel.ZeroConeT, "nonneg": clarabel.NonnegativeConeT, "psd": clarabel.PSDTriangleConeT}
    cl_cones = [make[kind](k) for kind, k in cones]
    q = prob.objective.get("c", np.zeros(prob.nv))
    P = sp.csc_matrix((prob.nv, prob.nv))
    settings = clarabel.DefaultSettings()
    settings.verbose = verbose
    settings.max_threads = 1 if prob.nv <= SMALL_PROBLEM_NV else SOLVER_THREADS
    for k, v in tol.items():
        setattr(settings, k, v)
    solver = clarabel.DefaultSolver(P, q, A, b, cl_cones, settings)
    t1 = time.perf_counter()
    sol = solver.solve()
    t2 = time.perf_counter()
    status = solver_status(sol.status)
    x = np.asarray(sol.x, dtype=float) if status in SOLVED_STATUSES else None
    # Clarabel's solve_time excludes the python-side call; use the wall time of solve().
    return SolveResult(x=x, status=status, iterations=int(sol.iterations),
                       solve_time=t2 - t1, setup_time=t1 - t0,
                       objective=float(sol.obj_val), backend="clarabel",
                       extra={"clarabel_solve_time": float(sol.solve_time)}, solver_status=str(sol.status))


def _solve_cvxpy(prob, tol, verbose):
    import cvxpy as cp  # heavy (0.7 s), needed only when this runs
    import scipy.sparse as sp

    t0 = time.perf_counter()
    nv = prob.nv
    x = cp.Variable(nv)
    cons = []
    for E, e0 in zip(prob.eq_E, prob.eq_e0):
        E = E if E.shape[1] == nv else _pad(E, nv)
        cons.append(E @ x + e0 == 0)
    for G, g0 in zip(prob.lin_G, prob.lin_g0):
        G = G if G.shape[1] == nv else _pad(G, nv)
        cons.append(G @ x + g0 >= 0)
    for lmi in prob.lmis:
        C = lmi.coeff if lmi.coeff.shape[1] == nv else _pad(lmi.coeff, nv)
        m = lmi.size
        # undo the svec weights and fill both triangles
        ri, ci, w_svec = svec_index(m)
        w = 1.0 / w_svec
        rows_up = ri * m + ci
        rows_lo = ci * m + ri
        Wd = sp.diags(w)
        Cw = Wd @ C
        cw = w * lmi.const
        Lfull = sp.vstack([Cw, Cw]).tocsr()
        perm = sp.csr_matrix((np.ones(2 * ri.size), (np.concatenate([rows_up, rows_lo]),
                                                     np.arange(2 * ri.size))),
                             shape=(m * m, 2 * ri.size))
        diag_fix = np.ones(m * m)
        diag_fix[np.arange(m) * (m + 1)] = 0.5  # diagonal entries were added twice
        L = sp.diags(diag_fix) @ (perm @ Lfull)
        c = diag_fix * (perm @ np.concatenate([cw, cw]))
        F = cp.reshape(L @ x + c, (m, m), order="C")
        cons.append(0.5 * (F + F.T) >> 0)
    c = prob.objective.get("c", np.zeros(nv))
    problem = cp.Problem(cp.Minimize(c @ x), cons)
    t1 = time.perf_counter()
    problem.solve(solver=cp.CLARABEL, verbose=verbose, max_threads=SOLVER_THREADS,
                  **{k: v for k, v in tol.items()})
    t2 = time.perf_counter()
    st = problem.solver_stats
    stime = float(st.solve_time) if st is not None and st.solve_time is not None else t2 - t1
    status = solver_status(problem.status)
    xv = None if x.value is None or status not in SOLVED_STATUSES else np.asarray(x.value, dtype=float)
    return SolveResult(x=xv, status=status, iterations=int(getattr(st, "num_iters", 0) or 0),
                       solve_time=stime, setup_time=(t1 - t0) + (t2 - t1 - stime),
                       objective=float(problem.value) if problem.value is not None else np.nan,
                       backend="cvxpy", solver_status=str(problem.status))
