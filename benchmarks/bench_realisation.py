"""ulmlpv.synthesis.hinfsyn at default options under similarity transforms of the plant.

    python benchmarks/bench_realisation.py [--transforms 6] [--spreads 1 2 3]

Every LTI benchmark of the synthesis tests (``../shared/benchmarks``, or the copy in
tests/synthesis/data) and python-control's robust_siso / robust_mimo plants, each under
``--transforms`` realisations per spread s: ``x = T x'`` with T = Q diag(10**U(-s, s)) (Q
orthogonal on even seeds, the identity on odd ones), ``u = Su u'``, ``y' = y / Sy`` (the
transforms of ``tests/synthesis/test_certified_bracket.py``; spread 3 reaches cond(T) ~1e6).
None of them changes the optimum, so every row is compared with the stored SB10AD optimum of
the untransformed plant. Per plant and spread: the largest cond(T), the worst returned gamma
over the optimum, the widest certified bracket (gamma over the certified lower bound), how
many results warned, how many certified lower bounds lie above the optimum (a false
certificate: must be 0) and the median time of a call.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
import warnings
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests" / "synthesis"))

from conftest import load, lti_names, to_ss  # noqa: E402
from test_certified_bracket import scaled_transform  # noqa: E402
from test_realisation import RIC, robust_examples  # noqa: E402

from ulmlpv.synthesis import hinfsyn  # noqa: E402

#: A certified lower bound counts as false when it exceeds the optimum by more than this
#: (relative; the stored optimum itself is SB10AD's to gtol 1e-10).
FALSE_RTOL = 1e-6


def plants() -> list[tuple[str, object, int, int, float]]:
    """(name, plant, nmeas, ncon, SB10AD optimum) of every plant of the table."""
    out = []
    for name in lti_names():
        d = load(name)
        out.append((name, to_ss(d), int(np.shape(d["C2"])[0]), int(np.shape(d["B2"])[1]),
                    float(d["gamma_recomputed"]["slycot_sb10ad"])))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)  # augw's connect()
        for name, (P, nmeas, ncon) in robust_examples().items():
            out.append((name, P, nmeas, ncon, RIC[name]))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--transforms", type=int, default=6)
    ap.add_argument("--spreads", type=float, nargs="+", default=[1.0, 2.0, 3.0])
    args = ap.parse_args()
    head = f"{'plant':24s} {'spread':>6s} {'max cond(T)':>11s} {'worst g/opt':>11s} {'widest g/lb':>11s} " \
           f"{'warned':>6s} {'false lb':>8s} {'median s':>8s}"
    print(head)
    print("-" * len(head))
    total = warned_total = false_total = within = 0
    worst_all = 0.0
    for name, P0, nmeas, ncon, opt in plants():
        for spread in args.spreads:
            ratios, widths, secs, conds = [], [], [], []
            warned = false = 0
            for seed in range(args.transforms):
                P, cond = scaled_transform(P0, nmeas, ncon, seed, spread)
                with warnings.catch_warnings(record=True) as caught:
                    warnings.simplefilter("always")
                    t0 = time.perf_counter()
                    _, _, gamma, info = hinfsyn(P, nmeas, ncon)
                    secs.append(time.perf_counter() - t0)
                lb = info.get("gamma_lower_bound") or 0.0
                warned += any("gamma" in str(m.message) for m in caught)
                false += lb > opt * (1.0 + FALSE_RTOL)
                ratios.append(gamma / opt)
                widths.append(gamma / lb if lb else float("inf"))
                conds.append(cond)
                within += gamma <= 1.005 * opt
            total += args.transforms
            warned_total += warned
            false_total += false
            worst_all = max(worst_all, max(ratios))
            print(f"{name:24s} {spread:6.1f} {max(conds):11.2g} {max(ratios):11.5f} {max(widths):11.5f} "
                  f"{warned:6d} {false:8d} {statistics.median(secs):8.3f}")
    print()
    print(f"{total} results: {within} within 0.5 % of the optimum, worst {worst_all:.5f} x, "
          f"{warned_total} warned (bracket stated), {false_total} false lower bounds")


if __name__ == "__main__":
    main()
