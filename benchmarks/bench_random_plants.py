"""ulmlpv.synthesis.hinfsyn at default options against SLICOT SB10AD on seeded random plants.

    python benchmarks/bench_random_plants.py [--count 36] [--first 0] [--timeout 30]
        [--riccati-fallback {off,failure,stalled}] [--order16 N]

``--order16 N`` adds a second table of N order-16 plants (:func:`order16`). The column
``SB K/g`` is the closed-loop norm of SB10AD's own central controller at 1.003 x its
optimum (``job=4``) over that level: above 1 (inf: unstable) SB10AD's figure is not reached
by a controller it returns; nan: SB10AD refused that level. ``--riccati-fallback``
(default ``failure``) is passed to ``hinfsyn`` as ``riccati_fallback`` (the LMI route's
fallback to the central Riccati controller, :mod:`ulmlpv.synthesis.dgkf`, for the problems
the gamma iteration does not take first). ``--first`` is the first seed (the table's seeds
are ``first .. first + count - 1``).

Four families, in turn (seed k -> family k % 4), orders 2-10:

* ``regular``: random A (stable or unstable), D12/D21 of full rank, some badly scaled
  (state scaled by 10**U(-2, 2));
* ``mixsens``: ``augw(G, W_S, 1)`` with G a random stable plant of order 1-3 and a
  squared near-integrating sensitivity weight ``W_S = ((s/M**0.5 + wb) / (s + wb A))**2``,
  A in [1e-4, 1e-2] (the structure of python-control's robust_siso.py design 2);
* ``zero``: optimum 0 (disturbance and control enter together and the measurement sees
  the whole state: ``x' = A x + B (w + u)``, ``z = C x + u``, ``y = C x + w`` with
  ``C = B^T`` scalar channels, python-control's testHinfsyn family);
* ``unstable``: strongly unstable A (eigenvalues up to Re = +20) with a state spread of
  10**U(-2, 2).

For each plant: SB10AD (``job=1``, in a subprocess with a timeout; its own call timed in
the subprocess) is the reference gamma; ulmlpv returns its certified gamma (verified
independently inside). The table prints both, the ratio, the step, whether a
``GammaGapWarning`` stated the certified bracket, the bracket's width (gamma over the
certified lower bound) and both times; the summary gives the fraction within
0.5 %, the worst ratio, the failures and the median times. Machine load changes the
seconds, not the ratios.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
import warnings

import control
import numpy as np
from control import augw, ss, tf

from ulmlpv.synthesis import hinfsyn

#: hinfsyn's default gamma_backoff: SB10AD's own controller is computed at this multiple of
#: its optimum for the column ``SB K/g``.
BACKOFF = 1.003

_SB10AD = r"""
import json, sys, time
d = json.load(sys.stdin)
import numpy as np
import slycot
A, B, C, D = (np.asarray(d[k], dtype=float).reshape(d["s" + k]) for k in "ABCD")
t0 = time.perf_counter()
try:
    g = float(slycot.sb10ad(A.shape[0], B.shape[1], C.shape[0], d["ncon"], d["nmeas"], 1e8,
                            A, B, C, D, job=1, gtol=1e-9)[0])
except Exception as exc:
    g = None
t = time.perf_counter() - t0
K = None
if g is not None:
    try:  # its own controller at the back-off ulmlpv uses (job=4: at the given gamma)
        out = slycot.sb10ad(A.shape[0], B.shape[1], C.shape[0], d["ncon"], d["nmeas"],
                            d["backoff"] * g, A, B, C, D, job=4)
        K = [np.asarray(M).tolist() for M in out[1:5]]
    except Exception as exc:
        K = None
print(json.dumps({"gamma": g, "seconds": t, "K": K}))
"""


def sb10ad(P, nmeas, ncon, timeout):
    d = {"ncon": ncon, "nmeas": nmeas, "backoff": BACKOFF}
    for k in "ABCD":
        M = np.asarray(getattr(P, k), dtype=float)
        d[k], d["s" + k] = M.ravel().tolist(), list(M.shape)
    try:
        r = subprocess.run([sys.executable, "-c", _SB10AD], input=json.dumps(d), text=True,
                           capture_output=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return None, timeout
    if r.returncode != 0:
        return None, np.nan
    out = json.loads(r.stdout)
    sb10ad.controller = out["K"]  # of the last call: read by own_norm_ratio
    return out["gamma"], out["seconds"]


def own_norm_ratio(P, nmeas, ncon, gamma):
    """``||lft(P, K)||_inf / (BACKOFF gamma)`` of SB10AD's own central controller at
    ``BACKOFF`` times its optimum (``job=4``, from the last :func:`sb10ad` call; positive
    feedback, python-control's convention; inf if unstable, nan if SB10AD refused that
    level): whether SB10AD's figure is reached by a controller it returns."""
    from ulmlpv.synthesis.plant import ControllerMatrices, partition
    from ulmlpv.synthesis.verify import check_closed_loop

    K = getattr(sb10ad, "controller", None)
    if K is None or not gamma:
        return np.nan
    Km = ControllerMatrices(*(np.atleast_2d(np.asarray(M, dtype=float)) for M in K))
    g = BACKOFF * gamma
    return check_closed_loop(partition(P, nmeas, ncon), Km, g).norm / g


def regular(rng, n, spread):
    A = rng.standard_normal((n, n)) + rng.uniform(-1.0, 0.5) * np.eye(n)
    B1 = rng.standard_normal((n, 2))
    B2 = rng.standard_normal((n, 1))
    C1 = rng.standard_normal((2, n))
    C2 = rng.standard_normal((1, n))
    D11 = 0.1 * rng.standard_normal((2, 2))
    D12 = np.array([[0.0], [1.0]])
    D21 = np.array([[0.0, 1.0]])
    T = np.diag(10.0 ** rng.uniform(-spread, spread, n))
    Ti = np.linalg.inv(T)
    return control.ss(Ti @ A @ T, Ti @ np.hstack([B1, B2]), np.vstack([C1, C2]) @ T,
                      np.block([[D11, D12], [D21, np.zeros((1, 1))]]))


def mixsens(rng):
    s = tf([1, 0], 1)
    g = tf(1, 1)
    for _ in range(int(rng.integers(1, 4))):
        g = g / (rng.uniform(0.05, 10.0) * s + 1)
    g = float(10.0 ** rng.uniform(0, 2.5)) * g
    M, wb, a = rng.uniform(1.2, 2.0), 10.0 ** rng.uniform(-1, 1), 10.0 ** rng.uniform(-4, -2)
    ws = (s / M ** 0.5 + wb) ** 2 / (s + wb * a) ** 2
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        return augw(ss(g), ss(ws), control.ss([], [], [], [[1.0]]))


def zero(rng, n):
    A = rng.standard_normal((n, n)) - (np.sqrt(n) + 1.0) * np.eye(n)
    B = rng.standard_normal((n, 1))
    C = B.T.copy()
    return control.ss(A, np.hstack([B, B]), np.vstack([C, C]), [[0.0, 1.0], [1.0, 0.0]])


def unstable(rng, n):
    P = regular(rng, n, 0.0)
    A = np.asarray(P.A)
    lam = np.linalg.eigvals(A)
    A = A + (20.0 * rng.uniform(0.3, 1.0) - np.max(lam.real)) * np.eye(n)
    T = np.diag(10.0 ** rng.uniform(-2, 2, n))
    Ti = np.linalg.inv(T)
    return control.ss(Ti @ A @ T, Ti @ np.asarray(P.B), np.asarray(P.C) @ T, P.D)


def plant(seed):
    rng = np.random.default_rng(20261214 + seed)
    fam = ("regular", "mixsens", "zero", "unstable")[seed % 4]
    n = int(2 + (seed * 7) % 9)  # 2..10 (order 16 is bench_synthesis.py's job)
    if fam == "regular":
        return fam, regular(rng, n, 2.0 if seed % 8 == 0 else 0.0)
    if fam == "mixsens":
        return fam, mixsens(rng)
    if fam == "zero":
        return fam, zero(rng, n)
    return fam, unstable(rng, n)


def order16(k):
    """The ``k``-th order-16 case of ``--order16``: :func:`regular` (no spread) with A
    replaced by ``(A - mean eig) / 4 + U(-1, 0.5) I`` (eigenvalues within ~1.3 of the shift;
    ``regular``'s A at order 16 has Re eig up to ~4.5: optima 1e4-1e7 or none)."""
    rng = np.random.default_rng(20261214 + 1000 + k)
    n = 16
    P = regular(rng, n, 0.0)
    A = np.asarray(P.A)
    A = (A - np.trace(A) / n * np.eye(n)) / np.sqrt(n) + rng.uniform(-1.0, 0.5) * np.eye(n)
    return "regular16", control.ss(A, P.B, P.C, P.D)


def table(cases, args, fallback):
    """Run and print one table (rows of ``(seed, (family, plant))``) and its summary."""
    print(f"{'seed':>4s} {'family':9s} {'n':>3s} {'SB10AD':>11s} {'SB K/g':>8s} {'ulmlpv':>11s} "
          f"{'ratio':>8s} {'step':16s} {'gap flag':8s} {'bracket':>8s} {'t SB10AD':>8s} {'t ulmlpv':>8s}")
    rows = []
    for seed, (fam, P) in cases:
        g_ric, t_ric = sb10ad(P, 1, 1, args.timeout)
        own = own_norm_ratio(P, 1, 1, g_ric) if g_ric is not None else np.nan
        t0 = time.perf_counter()
        try:
            with warnings.catch_warnings(record=True) as w:
                warnings.simplefilter("always")
                K, CL, g, info = hinfsyn(P, 1, 1, riccati_fallback=fallback)
            step, flag = info["step"], any("GammaGap" in type(x.message).__name__ for x in w)
            lb = info.get("gamma_lower_bound")
            width = g / lb if lb else np.nan
        except Exception as exc:  # noqa: BLE001 - a failure is a row of the table
            g, step, flag, width = np.nan, f"FAIL {type(exc).__name__}", False, np.nan
        t_us = time.perf_counter() - t0
        # optimum 0: compare in absolute terms (both below 1e-3 counts as agreement)
        if g_ric is not None and g_ric < 1e-3 and np.isfinite(g) and g < 1e-3:
            ratio = 1.0
        else:
            ratio = g / g_ric if g_ric else np.nan
        rows.append(dict(seed=seed, fam=fam, n=P.nstates, g_ric=g_ric, g=g, ratio=ratio,
                         step=step, flag=flag, t_ric=t_ric, t_us=t_us, own=own))
        gr = f"{g_ric:11.5g}" if g_ric is not None else f"{'none':>11s}"
        print(f"{seed:4d} {fam:9s} {P.nstates:3d} {gr} {own:8.4g} {g:11.5g} {ratio:8.4f} "
              f"{step[:16]:16s} {'yes' if flag else '':8s} {width:8.4f} {t_ric:8.3f} {t_us:8.2f}", flush=True)
    ok = [r for r in rows if r["g_ric"] is not None]
    within = [r for r in ok if np.isfinite(r["ratio"]) and r["ratio"] <= 1.005]
    fails = [r for r in rows if not np.isfinite(r["g"])]
    ratios = [r["ratio"] for r in ok if np.isfinite(r["ratio"])]
    missed = [r for r in ok if r["g_ric"] > 1e-3 and not r["own"] <= 1.001]  # nan too
    print(f"\n{len(rows)} plants, SB10AD answered on {len(ok)}; within 0.5 %: {len(within)}/"
          f"{len(ok)} ({100 * len(within) / max(1, len(ok)):.0f} %); worst ratio "
          f"{max(ratios) if ratios else np.nan:.4g}; ulmlpv failures {len(fails)} "
          f"({', '.join(str(r['seed']) for r in fails)}); flagged gaps "
          f"{sum(r['flag'] for r in rows)}; riccati_fallback={args.riccati_fallback!r}")
    print(f"SB10AD's own controller at 1.003 x its gamma fails that level (SB K/g) on "
          f"{len(missed)} ({', '.join(str(r['seed']) for r in missed)})")
    print(f"median time: SB10AD {np.nanmedian([r['t_ric'] for r in ok]):.3f} s, ulmlpv "
          f"{np.median([r['t_us'] for r in rows]):.2f} s (machine load "
          f"{open('/proc/loadavg').read().split()[0]})")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--count", type=int, default=36)
    ap.add_argument("--first", type=int, default=0)
    ap.add_argument("--timeout", type=float, default=30.0)
    ap.add_argument("--riccati-fallback", choices=("off", "failure", "stalled"),
                    default="failure")
    ap.add_argument("--order16", type=int, default=0,
                    help="also a table of this many order-16 plants (order16())")
    args = ap.parse_args()
    fallback = False if args.riccati_fallback == "off" else args.riccati_fallback
    hinfsyn(regular(np.random.default_rng(0), 2, 0.0), 1, 1)  # warm-up (imports, threads)
    table([(seed, plant(seed)) for seed in range(args.first, args.first + args.count)], args, fallback)
    if args.order16 > 0:
        print()
        table([(k, order16(k)) for k in range(args.order16)], args, fallback)


if __name__ == "__main__":
    main()
