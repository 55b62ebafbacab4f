"""Timing of the grid (parameter-dependent Lyapunov) synthesis on Wu96, against plain cvxpy,
and on the vehicle design against the polytopic quadratic design.

    python benchmarks/bench_grid.py
    python benchmarks/bench_grid.py --vehicle [scenarios/grid.yaml] [--design lpv_ulm]

``--vehicle``: the scenario's design (``synthesis.method: grid``, e.g. ``scenarios/grid.yaml``)
through :func:`ulmlpv.design.lpv.design` twice in the same run, the grid method and the
polytopic method (the same weights, plant, box and pole region; ``synthesis.method`` the only
difference), with gamma, seconds, the table and the machine load (``os.getloadavg``) printed.

The plant is the shared benchmark ``LPV_Wu96_LPVTools_grid.json`` (LPVTools Grid_Synthesis
tutorial, Wu, Yang, Packard and Becker 1996): 7 grid points on [-pi, pi], rate bounds
+-5, X and Y in span{1, cos rho, sin rho}. Rows:

* ``ulmlpv``: :func:`ulmlpv.synthesis.hinfsyn_grid` with LPVTools' 2 % back-off: scaling,
  projected gamma solve, two Lyapunov-balanced refinements, coupling-target solves, the
  conditioning solve (and any fallback steps), reconstruction and the a-posteriori check
  (closed-loop dissipation inequality at every design point and rate vertex, frozen loops
  on a 3x denser grid). Several solver calls; its solver time is their sum.
* ``cvxpy``: the same projected Wu96 LMIs (min gamma, one solve) written as cvxpy
  expressions and solved by ``prob.solve(solver=CLARABEL)``; no scaling, no controller, no
  verification. Its gamma shows what an unscaled one-shot solve returns.

Both in the same run (the machine may be loaded: compare the ratio, not the seconds).
"""

from __future__ import annotations

import argparse
import json
import os
import time
from dataclasses import replace
from pathlib import Path

import control
import cvxpy as cp
import numpy as np
import scipy.linalg as sla

from ulmlpv.synthesis import hinfsyn_grid

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "synthesis" / "data" / "LPV_Wu96_LPVTools_grid.json"
NAMES = ("A", "B1", "B2", "C1", "C2", "D11", "D12", "D21", "D22")
BASIS = [lambda r: 1.0, np.cos, np.sin]
DBASIS = [lambda r: 0.0, lambda r: -np.sin(r), np.cos]


def wu96():
    """(plant_at, grid) of the benchmark; plant_at(rho) rebuilds the file's points."""
    d = json.loads(DATA.read_text())
    base = {k: np.asarray(d["points"][0][k], dtype=float) for k in NAMES}

    def plant_at(rho):
        A = base["A"].copy()
        A[0, 2], A[0, 3], A[1, 2], A[1, 3] = np.cos(rho), np.sin(rho), -np.sin(rho), np.cos(rho)
        return control.ss(A, np.hstack([base["B1"], base["B2"]]),
                          np.vstack([base["C1"], base["C2"]]),
                          np.block([[base["D11"], base["D12"]], [base["D21"], base["D22"]]]))

    grid = np.array([p["param"]["rho"] for p in d["points"]])
    for p in d["points"]:
        assert np.allclose(plant_at(p["param"]["rho"]).A, p["A"])
    return plant_at, grid, d


def naive_cvxpy(plant_at, grid, rate, nmeas=2, ncon=2):
    """Plain cvxpy, projected Wu96 LMIs at every grid point and rate vertex, one solve."""
    t0 = time.perf_counter()
    P0 = plant_at(grid[0])
    n = P0.nstates
    nw, nz = P0.ninputs - ncon, P0.noutputs - nmeas
    Xs = [cp.Variable((n, n), symmetric=True) for _ in BASIS]
    Ys = [cp.Variable((n, n), symmetric=True) for _ in BASIS]
    g = cp.Variable()
    cons = []
    for rho in grid:
        P = plant_at(rho)
        A, B, C, D = (np.asarray(M) for M in (P.A, P.B, P.C, P.D))
        B1, B2, C1, C2 = B[:, :nw], B[:, nw:], C[:nz], C[nz:]
        D11, D12, D21 = D[:nz, :nw], D[:nz, nw:], D[nz:, :nw]
        NR = sla.block_diag(sla.null_space(np.hstack([B2.T, D12.T])), np.eye(nw))
        NS = sla.block_diag(sla.null_space(np.hstack([C2, D21])), np.eye(nz))
        X = sum(f(rho) * Xk for f, Xk in zip(BASIS, Xs))
        Y = sum(f(rho) * Yk for f, Yk in zip(BASIS, Ys))
        cons.append(cp.bmat([[X, np.eye(n)], [np.eye(n), Y]]) >> 1e-8 * np.eye(2 * n))
        for rd in (-rate, rate):
            Xd = sum(df(rho) * rd * Xk for df, Xk in zip(DBASIS, Xs))
            Yd = sum(df(rho) * rd * Yk for df, Yk in zip(DBASIS, Ys))
            MR = cp.bmat([[A @ X + X @ A.T - Xd, X @ C1.T, B1],
                          [C1 @ X, -g * np.eye(nz), D11],
                          [B1.T, D11.T, -g * np.eye(nw)]])
            MS = cp.bmat([[A.T @ Y + Y @ A + Yd, Y @ B1, C1.T],
                          [B1.T @ Y, -g * np.eye(nw), D11.T],
                          [C1, D11, -g * np.eye(nz)]])
            R = NR.T @ MR @ NR
            S = NS.T @ MS @ NS
            cons.append(0.5 * (R + R.T) << -1e-8 * np.eye(R.shape[0]))
            cons.append(0.5 * (S + S.T) << -1e-8 * np.eye(S.shape[0]))
    prob = cp.Problem(cp.Minimize(g), cons)
    t1 = time.perf_counter()
    status = "ok"
    try:
        prob.solve(solver=cp.CLARABEL)
    except cp.error.SolverError as exc:
        status = f"failed ({exc.__class__.__name__})"
    t2 = time.perf_counter()
    st = prob.solver_stats
    solver = float(st.solve_time) if st is not None and st.solve_time else float("nan")
    return {"build": t1 - t0, "total": t2 - t0, "solver": solver,
            "gamma": float(g.value) if g.value is not None else float("nan"),
            "status": prob.status if status == "ok" else status}


def vehicle(scenario: str, name: str) -> None:
    """The scenario's design through the grid method and the polytopic method, same run."""
    from ulmlpv.config import load_scenario
    from ulmlpv.design.lpv import design
    from ulmlpv.design.vehicle import design_specs, synthesis_options
    from ulmlpv.vehicle.scenario import nominal_model

    sc = load_scenario(scenario, ["synthesis.method=grid"]).scenario
    nm = nominal_model(sc)
    spec = design_specs(sc, nm)[name]
    print(f"{scenario}: {name}, box {dict(zip(spec.rho_names, spec.bounds.tolist()))}, pole disk "
          f"{spec.pole_bound:g} rad/s; grid {spec.grid}")
    for method, sp in (("grid", spec), ("polytopic", replace(spec, grid=None))):
        load0 = os.getloadavg()[0]
        t0 = time.perf_counter()
        r = design(sp, name, options=synthesis_options(sc))
        dt = time.perf_counter() - t0
        table = "x".join(str(len(a)) for a in r.table_axes)
        gate = r.info.get("grid") or {}
        print(f"{method:9s} gamma {r.gamma:.5g} (gamma_opt {r.info.get('gamma_opt', float('nan')):.5g}), "
              f"{dt:.1f} s, step {r.info.get('step')}, controllers {table}, gate ok {gate.get('ok')} on "
              f"{gate.get('points')} points (worst norm/gamma {(gate.get('worst') or {}).get('norm_ratio', 0):.4f}), "
              f"load {load0:.1f} -> {os.getloadavg()[0]:.1f}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vehicle", nargs="?", const=str(ROOT / "scenarios" / "grid.yaml"), default=None,
                    help="time the vehicle design of this scenario (default scenarios/grid.yaml)")
    ap.add_argument("--design", default="lpv_ulm", help="lpv_ulm, lpv_only or lpv_2dof")
    args = ap.parse_args()
    if args.vehicle:
        vehicle(args.vehicle, args.design)
        return
    plant_at, grid, d = wu96()
    t0 = time.perf_counter()
    res = hinfsyn_grid(plant_at, grid, BASIS, DBASIS, [(-5.0, 5.0)], 2, 2, gamma_backoff=1.02)
    t_ul = time.perf_counter() - t0
    tm = res.info["timings"]
    naive = naive_cvxpy(plant_at, grid, 5.0)
    print(f"Wu96 (LPVTools grid tutorial), 7 points x 2 rate vertices, order "
          f"{res.info['dims']['n']}; published bound {d['gamma_published']} (2 % back-off)")
    print(f"{'route':8s} {'gamma':>9s} {'gamma_opt':>10s} {'build s':>8s} {'solver s':>9s} "
          f"{'verify s':>9s} {'total s':>8s}  note")
    print(f"{'ulmlpv':8s} {res.gamma:9.4f} {res.info['gamma_opt']:10.4f} "
          f"{tm.get('build', 0):8.2f} {tm['solver_total']:9.2f} {tm.get('verify', 0):9.2f} "
          f"{t_ul:8.2f}  step {res.info['step']}, verified {res.info['verified']}, "
          f"{len(res.info['solves'])} solves")
    print(f"{'cvxpy':8s} {'':9s} {naive['gamma']:10.4f} {naive['build']:8.2f} "
          f"{naive['solver']:9.2f} {'-':>9s} {naive['total']:8.2f}  one solve, "
          f"status {naive['status']}, no controller")
    print(f"ratio total ulmlpv / cvxpy: {t_ul / naive['total']:.2f}")


if __name__ == "__main__":
    main()
