"""Simulation speed: compiled closed loop against the same code run as plain Python.

Prints a table of real-time factors (simulated seconds per wall-clock second):

* one scenario: WLTC class 3b (1800 s), sedan, 1 kHz plant, 100 Hz PI driver, numba
  compile time excluded (measured separately on a first, short run);
* a batch of random profiles, one after the other, under ``numba.prange``, and split over
  threads of one process (what a stage does: the loop releases the GIL);
* the plain-Python reference: the very same functions with ``NUMBA_DISABLE_JIT=1`` (each
  ``@njit`` function is then its ``.py_func``), run in a subprocess on a short horizon and
  extrapolated as a rate;
* the LPV controller's trapezoidal state update at order 11 (the vehicle designs' order),
  :func:`ulmlpv.design.scheduled.trapezoid_step`, against the same update through
  ``np.linalg.solve`` (LAPACK ``dgesv``), in ns a sample.

Usage: ``python benchmarks/bench_simulation.py [--batch 32] [--ref-seconds 10]``.
Exit code 1 if the compiled one-scenario factor is below 25x the reference.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

_REF_CODE = r"""
import json, sys, time
from ulmlpv.simulation import PIDriver, drive_cycle, simulate
from ulmlpv.simulation.profiles import Profile
from ulmlpv.vehicle import Vehicle
import numba
assert numba.config.DISABLE_JIT
dur = float(sys.argv[1])
full = drive_cycle("wltc_class3b")
k = (full.t >= 300.0) & (full.t < 300.0 + dur)   # a stretch with motion, shifts and braking
prof = Profile(full.t[k] - 300.0, full.v[k], full.a[k], full.jerk[k], "wltc-slice")
veh = Vehicle.from_preset("sedan")
t0 = time.perf_counter()
res = simulate(veh, PIDriver(), prof, seed=0)
wall = time.perf_counter() - t0
print(json.dumps({"sim_s": float(prof.duration + prof.dt), "wall_s": wall, "diverged": res.diverged}))
"""


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=32, help="random profiles in the batch")
    ap.add_argument("--batch-duration", type=float, default=120.0, help="s per random profile")
    ap.add_argument("--ref-seconds", type=float, default=10.0, help="simulated s for the Python reference")
    args = ap.parse_args(argv)

    from ulmlpv.simulation import PIDriver, constant_profile, drive_cycle, random_profile, simulate, simulate_batch
    from ulmlpv.vehicle import Vehicle

    veh = Vehicle.from_preset("sedan")
    pi = PIDriver(h=0.01)
    t0 = time.perf_counter()
    simulate(veh, pi, constant_profile(10.0, 1.0))          # compiles (or loads the cache)
    simulate_batch(veh, pi, [constant_profile(10.0, 1.0)] * 2, parallel=True)
    compile_s = time.perf_counter() - t0

    prof = drive_cycle("wltc_class3b")
    sim_s = prof.duration + prof.dt
    walls = []
    for _ in range(3):
        t0 = time.perf_counter()
        res = simulate(veh, pi, prof, seed=0)
        walls.append(time.perf_counter() - t0)
    one = sim_s / min(walls)
    assert not res.diverged

    profs = [random_profile(s, duration=args.batch_duration) for s in range(args.batch)]
    batch_sim = sum(p.duration + p.dt for p in profs)
    t0 = time.perf_counter()
    seq = simulate_batch(veh, pi, profs)
    w_seq = time.perf_counter() - t0
    t0 = time.perf_counter()
    par = simulate_batch(veh, pi, profs, parallel=True)
    w_par = time.perf_counter() - t0
    from ulmlpv.experiments.parallel import run_threaded

    threads = min(2, os.cpu_count() or 1)
    t0 = time.perf_counter()
    thr = run_threaded(lambda ps: simulate_batch(veh, pi, ps), [profs[i::threads] for i in range(threads)],
                       jobs=threads, quiet=True)
    w_thr = time.perf_counter() - t0
    assert all(not r.diverged for r in seq + par + [r for part in thr for r in part])

    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    out = subprocess.run([sys.executable, "-c", _REF_CODE, str(args.ref_seconds)], env=env, capture_output=True,
                         text=True, check=True)
    ref = json.loads(out.stdout.strip().splitlines()[-1])
    ref_rtf = ref["sim_s"] / ref["wall_s"]

    import numba

    ns_new, ns_lapack, dev = _trapezoid_update_ns()
    rows = [
        ("one scenario: WLTC 1800 s, 1 kHz plant, 100 Hz PI (compiled)", one, f"{min(walls):.2f} s wall"),
        (f"batch {args.batch} x {args.batch_duration:g} s, sequential (compiled)", batch_sim / w_seq, f"{w_seq:.2f} s"),
        (f"batch {args.batch} x {args.batch_duration:g} s, prange on {numba.get_num_threads()} threads",
         batch_sim / w_par, f"{w_par:.2f} s"),
        (f"batch {args.batch} x {args.batch_duration:g} s, {threads} threads of one process (the stages' route)",
         batch_sim / w_thr, f"{w_thr:.2f} s"),
        (f"plain-Python reference (NUMBA_DISABLE_JIT, {ref['sim_s']:g} s)", ref_rtf, f"{ref['wall_s']:.2f} s"),
    ]
    print(f"{'case':<66} {'real-time factor':>17}  note")
    for name, rtf, note in rows:
        print(f"{name:<66} {rtf:>16.1f}x  {note}")
    ratio = one / ref_rtf
    print(f"\ncompiled / plain Python (one scenario): {ratio:.0f}x   (target >= 25x)")
    print(f"numba compile / cache load before the first run: {compile_s:.2f} s")
    print(f"extrapolated plain-Python time for the 1800 s WLTC: {sim_s / ref_rtf / 60:.1f} min")
    print(f"batch: prange {'faster' if w_par < w_seq else 'slower'} than sequential "
          f"({w_seq / w_par:.2f}x) on {os.cpu_count()} cores")
    print(f"LPV controller update, order 11: trapezoid_step {ns_new:.0f} ns, the same through np.linalg.solve "
          f"(LAPACK dgesv) {ns_lapack:.0f} ns ({ns_lapack / ns_new:.1f}x); states differ by {dev:.1e} (rounding)")
    return 0 if ratio >= 25.0 else 1


def _trapezoid_update_ns(nx: int = 11, n: int = 200_000) -> tuple[float, float, float]:
    """ns per trapezoidal update (lu_solve, then LAPACK) on one stable random system, best of 5; and
    the largest state difference of the two after n steps."""
    import numba
    import numpy as np

    from ulmlpv.design.scheduled import trapezoid_step

    @numba.njit
    def ours(A0, B, x, y, h, n):
        A = np.empty_like(A0)
        for k in range(n):
            A[:] = A0
            y[0] = np.sin(0.01 * k)
            trapezoid_step(A, B, x, y, h)
        return x

    @numba.njit
    def lapack(A, B, x, y, h, n):
        for k in range(n):
            y[0] = np.sin(0.01 * k)
            M = np.eye(A.shape[0]) - 0.5 * h * A
            x = np.linalg.solve(M, x + 0.5 * h * (A @ x) + h * (B @ y))
        return x

    rng = np.random.default_rng(0)
    A = -5.0 * np.eye(nx) + rng.normal(size=(nx, nx))
    B = rng.normal(size=(nx, 1))
    best = {}
    out = {}
    for name, f in (("ours", ours), ("lapack", lapack)):
        f(A, B, np.zeros(nx), np.zeros(1), 0.01, 10)
        for _ in range(5):
            t0 = time.perf_counter()
            out[name] = f(A, B, np.zeros(nx), np.zeros(1), 0.01, n)
            best[name] = min(best.get(name, 1e9), (time.perf_counter() - t0) / n * 1e9)
    return best["ours"], best["lapack"], float(np.max(np.abs(out["ours"] - out["lapack"])))


if __name__ == "__main__":
    sys.exit(main())
