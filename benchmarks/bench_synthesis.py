"""Timing of the LMI synthesis against a plain cvxpy route, per problem size.

    python benchmarks/bench_synthesis.py [--quick] [--vehicle-only] [--no-vehicle]
        [--options] [--parallel] [--repeat N] [--variants a,b]

**Synthesis options on the vehicle designs** (``--options``, a table of its own): each
variant of :data:`VARIANTS` against the first, ``reference`` (the options before the
OpenBLAS cap, ``blas_threads=None``), measured in the same run, variants interleaved,
median of ``--repeat`` rounds: seconds per design (``--parallel``: both designs at once in
two processes, as ``ulmlpv synth --jobs 2`` runs them, and the wall time of the pair),
iterations of the full-LMI solves and of all solves (load-independent), gamma and its
change against the reference, the largest relative change of the controller matrices,
verification.

**Vehicle designs** (first table): the two polytopic designs of ``scenarios/paper.yaml``
(LPV+ULM n = 10 and LPV-only n = 8, 4 vertices, pole disk ``|s| < 0.5/h``), each through
:func:`ulmlpv.design.lpv.design` (synthesis, vertex and grid verification), printing the
total, the first gamma solve (the first solve of the LMIs that define ``gamma_opt``: the
full LMIs with the pole region), the ratio total / first gamma solve, and, in the same
run, a plain cvxpy + Clarabel solve of the same LMIs (min gamma, SGC97 per vertex with the
same disk constraint, one solve, no scaling, no verification).

**Random plants** (second table):

for plant orders 4, 8, 12, 16 and 1 or 8 vertices (seeded random plants with common B2,
C2, D12, D21), prints for

* ``ulmlpv``: the full pipeline of :func:`ulmlpv.synthesis.hinfsyn_polytopic`
  (projected gamma solve, refinement passes on the projected LMIs, conditioning solve,
  reconstruction, verification at the vertices and on a 3**p grid) with problem data assembled directly
  for Clarabel;
* ``naive``: the same SGC97 LMIs (min gamma, one solve) written as cvxpy expressions per
  vertex and solved by ``prob.solve(solver=CLARABEL)``, no scaling, no verification;

the build/compile time, the solver time, the verification time, the total and the
overhead ratio ``total / solver``. Note that the ulmlpv route makes several solver calls
(its solver time is the sum), the naive route one.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import statistics
import time
import warnings
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import control
import cvxpy as cp
import numpy as np

from ulmlpv.config.loader import load_scenario
from ulmlpv.design import vehicle as vehicle_design
from ulmlpv.design.lpv import design
from ulmlpv.synthesis import SynthesisOptions, box_vertices, hinfsyn_polytopic
from ulmlpv.synthesis.chain import EARLY_STOP_TOLERANCES, NO_REFINEMENT_TOLERANCES
from ulmlpv.vehicle import scenario as vehicle_scenario

#: The option sets of ``--options``: the first is the reference of the others.
VARIANTS = {
    "reference": {"blas_threads": None},
    "default": {},
    "early_stop": {"stage_tolerances": EARLY_STOP_TOLERANCES},
    "no_refine": {"stage_tolerances": NO_REFINEMENT_TOLERANCES},
    "refine_1": {"refine": 1},
}
#: The design names of scenarios/paper.yaml compared by ``--options``.
VEHICLE_DESIGNS = ("lpv_ulm", "lpv_only")


def random_polytope(n, nvert, seed, nw=2, nz=2, nu=1, ny=1):
    rng = np.random.default_rng(seed)
    A0 = rng.standard_normal((n, n)) / np.sqrt(n) - 1.2 * np.eye(n)
    B1 = 0.5 * rng.standard_normal((n, nw))
    B2 = rng.standard_normal((n, nu))
    C1 = 0.5 * rng.standard_normal((nz, n))
    C2 = rng.standard_normal((ny, n))
    D12 = np.vstack([np.zeros((nz - nu, nu)), np.eye(nu)])
    D21 = np.hstack([np.zeros((ny, nw - ny)), np.eye(ny)])
    p = int(round(np.log2(nvert)))
    dirs = [0.1 * rng.standard_normal((n, n)) / np.sqrt(n) for _ in range(p)]
    out = []
    for k in range(nvert):
        bits = [(k >> (p - 1 - j)) & 1 for j in range(p)]
        A = A0 + sum((2 * b - 1) * Dj for b, Dj in zip(bits, dirs))
        out.append(control.ss(A, np.hstack([B1, B2]), np.vstack([C1, C2]),
                              np.block([[np.zeros((nz, nw)), D12],
                                        [D21, np.zeros((ny, nu))]])))
    return out


def naive_cvxpy(vertices, nmeas, ncon, r_max=None):
    """Plain cvxpy: SGC97 LMIs per vertex as expressions, one solve (with the pole disk
    ``|s| < r_max`` at every vertex if given)."""
    t0 = time.perf_counter()
    V0 = vertices[0]
    n = V0.nstates
    nw, nz = V0.ninputs - ncon, V0.noutputs - nmeas
    B = np.asarray(V0.B)
    C = np.asarray(V0.C)
    D = np.asarray(V0.D)
    B2, C2 = B[:, nw:], C[nz:]
    D12, D21 = D[:nz, nw:], D[nz:, :nw]
    X = cp.Variable((n, n), symmetric=True)
    Y = cp.Variable((n, n), symmetric=True)
    g = cp.Variable()
    cons = [cp.bmat([[X, np.eye(n)], [np.eye(n), Y]]) >> 1e-8 * np.eye(2 * n)]
    for V in vertices:
        A = np.asarray(V.A)
        B1 = np.asarray(V.B)[:, :nw]
        C1 = np.asarray(V.C)[:nz]
        D11 = np.asarray(V.D)[:nz, :nw]
        Ah = cp.Variable((n, n))
        Bh = cp.Variable((n, nmeas))
        Ch = cp.Variable((ncon, n))
        Dh = cp.Variable((ncon, nmeas))
        p11 = A @ X + X @ A.T + B2 @ Ch + (B2 @ Ch).T
        p21 = Ah + (A + B2 @ Dh @ C2).T
        p22 = A.T @ Y + Y @ A + Bh @ C2 + (Bh @ C2).T
        p31 = (B1 + B2 @ Dh @ D21).T
        p32 = (Y @ B1 + Bh @ D21).T
        p41 = C1 @ X + D12 @ Ch
        p42 = C1 + D12 @ Dh @ C2
        p43 = D11 + D12 @ Dh @ D21
        M = cp.bmat([[p11, p21.T, p31.T, p41.T],
                     [p21, p22, p32.T, p42.T],
                     [p31, p32, -g * np.eye(nw), p43.T],
                     [p41, p42, p43, -g * np.eye(nz)]])
        cons.append(0.5 * (M + M.T) << -1e-8 * np.eye(M.shape[0]))
        if r_max is not None:
            Phi = cp.bmat([[A @ X + B2 @ Ch, A + B2 @ Dh @ C2], [Ah, Y @ A + Bh @ C2]])
            Q = cp.bmat([[X, np.eye(n)], [np.eye(n), Y]])
            Dk = cp.bmat([[r_max * Q, -Phi], [-Phi.T, r_max * Q]])
            cons.append(0.5 * (Dk + Dk.T) >> 1e-8 * np.eye(4 * n))
    prob = cp.Problem(cp.Minimize(g), cons)
    prob.solve(solver=cp.CLARABEL)
    t1 = time.perf_counter()
    st = prob.solver_stats.solve_time
    return {"status": prob.status, "gamma": float(g.value) if g.value is not None else np.nan,
            "total": t1 - t0, "solver": st, "build": (t1 - t0) - st}


def ours(vertices, nmeas, ncon):
    t0 = time.perf_counter()
    res = hinfsyn_polytopic(vertices, nmeas, ncon, grid_points=3 if len(vertices) > 1 else 0,
                            raise_on_failure=False)
    t1 = time.perf_counter()
    tm = res.info["timings"]
    build = tm.get("build", 0.0) + sum(v for k, v in tm.items() if k.endswith("_setup"))
    return {"status": res.info["step"] + ("" if res.info["verified"] else " (NOT verified)"),
            "gamma": res.gamma, "gamma_opt": res.info["gamma_opt"], "total": t1 - t0,
            "solver": tm["solver_total"], "build": build, "verify": tm.get("verify", 0.0),
            "solves": len(res.info["solves"])}


def _guard(route, V):
    """Run a route; a failure is a row of the table, not the end of the run."""
    t0 = time.perf_counter()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return route(V, 1, 1)
    except Exception as exc:  # noqa: BLE001 - reported in the table
        t = time.perf_counter() - t0
        return {"status": f"FAILED {type(exc).__name__}", "gamma": np.nan, "gamma_opt": np.nan,
                "total": t, "solver": np.nan, "build": np.nan, "verify": np.nan, "solves": 0}


def vehicle_designs():
    """Both designs of scenarios/paper.yaml: ours against a plain cvxpy solve, same run."""
    root = Path(__file__).resolve().parents[1]
    sc = load_scenario(root / "scenarios" / "paper.yaml").scenario
    t0 = time.perf_counter()
    nm = vehicle_scenario.nominal_model(sc)
    print(f"== vehicle designs of scenarios/paper.yaml (identification {time.perf_counter() - t0:.1f} s; "
          "times in s)")
    specs = vehicle_design.design_specs(sc, nm)
    opts = vehicle_design.synthesis_options(sc)
    print(f"{'design':9s} {'n':>3s} {'gamma_opt':>10s} {'gamma':>9s} {'solves':>6s} "
          f"{'1st gamma':>9s} {'total':>7s} {'total/1st':>9s} {'naive':>7s} {'naive gamma':>11s} "
          f"{'total/naive':>11s}")
    for name, spec in specs.items():
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            r = design(spec, name, options=opts)
        total = time.perf_counter() - t0
        info = r.info
        first = next(s["seconds"] for s in info["solves"] if s["stage"] == "gamma_region")
        verts = [spec.plant_at(rho).to_statespace() for rho in box_vertices(spec.bounds)]
        nv = _guard(lambda V, a, b, r=spec.pole_bound: naive_cvxpy(V, a, b, r_max=r), verts)
        print(f"{name:9s} {info['dims']['n']:3d} {info['gamma_opt']:10.5g} {r.gamma:9.5g} "
              f"{len(info['solves']):6d} {first:9.2f} {total:7.2f} {total / first:9.2f} "
              f"{nv['total']:7.2f} {nv['gamma']:11.5g} {total / nv['total']:11.2f}")
    print("(naive: one uncertified solve; its gamma is what Clarabel returned, unverified)\n")


def _one_design(task):
    """One vehicle design with one option set (module level: it runs in a worker process)."""
    name, spec, opts = task
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = design(spec, name, options=opts)
    total = time.perf_counter() - t0
    solves = r.info["solves"]
    return {"total": total, "gamma": r.gamma, "verified": bool(r.info["verified"]),
            "full_iters": sum(x["iterations"] for x in solves if x["form"] == "full"),
            "iters": sum(x["iterations"] for x in solves),
            "controller": [np.asarray(getattr(r, k)) for k in ("AK", "BK", "CK", "DK")]}


def _controller_change(a, b):
    """Largest relative change of the controller matrices ``b`` against ``a``."""
    return max(float(np.max(np.abs(y - x))) / max(float(np.max(np.abs(x))), 1e-300)
               for x, y in zip(a, b))


def _round(specs, base, variant, pool):
    """Both designs with one option set: in the pool (at once) or one after the other."""
    tasks = [(n, specs[n], SynthesisOptions.from_kwargs(VARIANTS[variant], base=base)) for n in VEHICLE_DESIGNS]
    t0 = time.perf_counter()
    out = list(pool.map(_one_design, tasks)) if pool is not None else [_one_design(t) for t in tasks]
    return dict(zip(VEHICLE_DESIGNS, out)), time.perf_counter() - t0


def vehicle_options(parallel: bool, repeat: int, names: list[str]):
    """The option variants ``names`` (the reference first) on both vehicle designs, same run."""
    root = Path(__file__).resolve().parents[1]
    sc = load_scenario(root / "scenarios" / "paper.yaml").scenario
    nm = vehicle_scenario.nominal_model(sc)
    specs = vehicle_design.design_specs(sc, nm)
    base = vehicle_design.synthesis_options(sc)
    pool = (ProcessPoolExecutor(max_workers=len(VEHICLE_DESIGNS), mp_context=mp.get_context("spawn"))
            if parallel else None)
    runs: dict = {v: [] for v in dict.fromkeys([next(iter(VARIANTS)), *names])}
    try:
        if pool is not None:  # workers pay for their imports before the first timed round
            list(pool.map(time.sleep, [0.0] * len(VEHICLE_DESIGNS)))
        for _ in range(repeat):
            for v in runs:
                runs[v].append(_round(specs, base, v, pool))
    finally:
        if pool is not None:
            pool.shutdown()
    how = "both designs at once, 2 processes" if parallel else "one design after the other"
    print(f"== synthesis options on the vehicle designs ({how}; median of {repeat}; times in s)")
    print(f"{'variant':11s} {'design':9s} {'total':>7s} {'pair':>7s} {'full it':>7s} {'all it':>6s} "
          f"{'gamma':>18s} {'d gamma':>9s} {'d K':>9s} {'verified':>8s}")
    ref = runs[next(iter(runs))][0][0]
    for v, rounds in runs.items():
        pair = statistics.median(w for _, w in rounds)
        for name in VEHICLE_DESIGNS:
            rs = [r[name] for r, _ in rounds]
            r0, g0 = rs[0], ref[name]["gamma"]
            print(f"{v:11s} {name:9s} {statistics.median(r['total'] for r in rs):7.2f} {pair:7.2f} "
                  f"{r0['full_iters']:7d} {r0['iters']:6d} {r0['gamma']!r:>18s} "
                  f"{r0['gamma'] / g0 - 1:9.2e} "
                  f"{_controller_change(ref[name]['controller'], r0['controller']):9.2e} "
                  f"{str(all(r['verified'] for r in rs)):>8s}")
    print("(d gamma, d K: relative change against the reference's first round; pair: wall time "
          "of both designs)\n")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="orders 4 and 8 only")
    ap.add_argument("--vehicle-only", action="store_true", help="only the vehicle designs")
    ap.add_argument("--no-vehicle", action="store_true", help="skip the vehicle designs")
    ap.add_argument("--options", action="store_true",
                    help="only the option variants on the vehicle designs (VARIANTS)")
    ap.add_argument("--parallel", action="store_true",
                    help="--options: both designs at once in two processes")
    ap.add_argument("--repeat", type=int, default=1, help="--options: rounds (median)")
    ap.add_argument("--variants", default=",".join(VARIANTS),
                    help="--options: comma-separated names of VARIANTS (the reference is always run)")
    args = ap.parse_args()
    if args.options:
        names = [v for v in args.variants.split(",") if v]
        unknown = sorted(set(names) - set(VARIANTS))
        if unknown:
            ap.error(f"unknown variant(s) {', '.join(unknown)}; known: {', '.join(VARIANTS)}")
        vehicle_options(args.parallel, args.repeat, names)
        return
    if not args.no_vehicle:
        vehicle_designs()
    if args.vehicle_only:
        return
    orders = (4, 8) if args.quick else (4, 8, 12, 16)
    # warm-up: first calls pay for imports and thread pools
    ours(random_polytope(3, 1, 0), 1, 1)
    naive_cvxpy(random_polytope(3, 1, 0), 1, 1)
    hdr = (f"{'route':7s} {'status':22s} {'gamma':>10s} {'solves':>6s} {'build':>7s} "
           f"{'solver':>7s} {'verify':>7s} {'total':>7s} {'total/solver':>12s}")
    for nvert in (1, 8):
        for n in orders:
            V = random_polytope(n, nvert, seed=1000 + 100 * n + nvert)
            print(f"\n== plant order {n}, {nvert} vertices  (times in s)")
            print(hdr)
            o = _guard(ours, V)
            nv = _guard(naive_cvxpy, V)
            print(f"{'ulmlpv':7s} {o['status'][:22]:22s} {o['gamma']:10.5g} {o['solves']:6d} "
                  f"{o['build']:7.3f} {o['solver']:7.3f} {o['verify']:7.3f} {o['total']:7.3f} "
                  f"{o['total'] / o['solver']:12.2f}")
            print(f"{'naive':7s} {nv['status'][:22]:22s} {nv['gamma']:10.5g} {1:6d} "
                  f"{nv['build']:7.3f} {nv['solver']:7.3f} {'-':>7s} {nv['total']:7.3f} "
                  f"{nv['total'] / nv['solver']:12.2f}")
            print(f"        (ulmlpv gamma_opt {o['gamma_opt']:.6g}; certified gamma is "
                  f"gamma_opt x back-off)")


if __name__ == "__main__":
    main()
