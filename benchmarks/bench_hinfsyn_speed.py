"""Time of :func:`ulmlpv.synthesis.hinfsyn` against SLICOT SB10AD, side by side, per plant order.

    python benchmarks/bench_hinfsyn_speed.py [--orders 8,16,30] [--count 4] [--repeat 3]

For each order, ``--count`` seeded random regular plants (two disturbances, two performance
outputs, one control input, one measurement, D12 = [0; 1], D21 = [0, 1], A with its
eigenvalues within about 1 of a random shift in [-1.5, 0]: a few unstable modes, finite optima) are solved by

* ``SB10AD``: ``slycot.sb10ad(job=1)`` (its gamma bisection, ``gtol=1e-9``) and then its
  central controller at 1.003 times that gamma (``job=4``), the same deliverable as
  ``hinfsyn``'s default (gamma, and a controller at 1.003 times the optimum);
* ``ulmlpv``: ``hinfsyn(P, 1, 1)`` at defaults (the Glover-Doyle gamma iteration, the
  certified lower bound and the independent verification of the closed loop included),

in the same process, interleaved, best of ``--repeat`` rounds each. The table prints both
gammas, their ratio, both times and the time ratio; the summary the median time ratio per
order against the targets (order 16: 3x, order 30: 5x SB10AD's time). Times are CPU-bound and
single-threaded (``hinfsyn`` caps BLAS at one thread); run it on an idle machine.
"""

from __future__ import annotations

import argparse
import time
import warnings

import control
import numpy as np

from ulmlpv.synthesis import hinfsyn

#: hinfsyn's default back-off; SB10AD's controller is computed at this multiple of its gamma.
BACKOFF = 1.003
#: The time-ratio targets per order.
TARGETS = {16: 3.0, 30: 5.0}


def plant(n: int, k: int) -> control.StateSpace:
    """The ``k``-th random regular plant of order ``n`` (seeded by both)."""
    rng = np.random.default_rng(20261225 + 100 * n + k)
    A = rng.standard_normal((n, n))
    A = (A - np.trace(A) / n * np.eye(n)) / np.sqrt(n) + rng.uniform(-1.5, 0.0) * np.eye(n)
    B = rng.standard_normal((n, 3))
    C = rng.standard_normal((3, n))
    D = np.block([[0.1 * rng.standard_normal((2, 2)), np.array([[0.0], [1.0]])],
                  [np.array([[0.0, 1.0]]), np.zeros((1, 1))]])
    return control.ss(A, B, C, D)


def sb10ad(P: control.StateSpace) -> tuple[float | None, float]:
    """SB10AD's gamma (job=1) and then its controller at BACKOFF x gamma (job=4): (gamma, seconds)."""
    import slycot

    A, B, C, D = (np.asarray(M, dtype=float) for M in (P.A, P.B, P.C, P.D))
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    t0 = time.perf_counter()
    try:
        g = float(slycot.sb10ad(n, m, p, 1, 1, 1e8, A, B, C, D, job=1, gtol=1e-9)[0])
        slycot.sb10ad(n, m, p, 1, 1, BACKOFF * g, A, B, C, D, job=4)
    except Exception:  # noqa: BLE001 - a refusal is a row of the table
        return None, time.perf_counter() - t0
    return g, time.perf_counter() - t0


def ours(P: control.StateSpace) -> tuple[float, float, str]:
    """hinfsyn at defaults: (gamma, seconds, step)."""
    t0 = time.perf_counter()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            _, _, g, info = hinfsyn(P, 1, 1)
    except Exception as exc:  # noqa: BLE001 - a failure is a row of the table
        return float("nan"), time.perf_counter() - t0, f"FAIL {type(exc).__name__}"
    return float(g), time.perf_counter() - t0, str(info["step"])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--orders", default="8,16,30")
    ap.add_argument("--count", type=int, default=4)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    ours(plant(4, 0))  # warm-up: imports, first calls
    print(f"{'n':>3s} {'case':>4s} {'SB10AD gamma':>13s} {'ulmlpv gamma':>13s} {'ratio':>7s} {'step':16s} "
          f"{'t SB10AD':>9s} {'t ulmlpv':>9s} {'t ratio':>8s}")
    summary = {}
    for n in (int(x) for x in args.orders.split(",")):
        ratios = []
        for k in range(args.count):
            P = plant(n, k)
            t_sb, t_us, g_sb, g_us, step = [], [], None, float("nan"), ""
            for _ in range(args.repeat):
                g_sb, t = sb10ad(P)
                t_sb.append(t)
                g_us, t, step = ours(P)
                t_us.append(t)
            tsb, tus = min(t_sb), min(t_us)
            gr = f"{g_sb:13.6g}" if g_sb is not None else f"{'refused':>13s}"
            ratio = g_us / (BACKOFF * g_sb) if g_sb else float("nan")
            print(f"{n:3d} {k:4d} {gr} {g_us:13.6g} {ratio:7.4f} {step[:16]:16s} {tsb:9.4f} {tus:9.4f} "
                  f"{tus / tsb:8.2f}", flush=True)
            if g_sb is not None:
                ratios.append(tus / tsb)
        summary[n] = float(np.median(ratios)) if ratios else float("nan")
    print()
    for n, r in summary.items():
        target = TARGETS.get(n)
        verdict = "" if target is None else f"  (target <= {target:g}x: {'met' if r <= target else 'NOT met'})"
        print(f"order {n:3d}: median time ratio ulmlpv / SB10AD {r:.2f}x{verdict}")
    print("ratio: ulmlpv's gamma over 1.003 x SB10AD's (1.0 = the same back-off from the same optimum)")


if __name__ == "__main__":
    main()
