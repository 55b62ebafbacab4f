"""The car-grade design's synthesis against the paper's, in the same run.

    python benchmarks/bench_car_synthesis.py [--designs lpv_ulm,lpv_only] [--presets exact,no_refinement]

For each design structure, ``scenarios/paper.yaml``'s synthesis (the reference) and
``scenarios/car.yaml``'s, the latter under each solver preset asked for (car.yaml sets
``exact``): seconds of :func:`ulmlpv.design.lpv.design` (pre-check, synthesis, verification;
identification excluded), the full-LMI iterations, the number of solves, gamma, and the time
ratio car / paper. One process, designs one after another, OpenBLAS capped as in the CLI.
"""

from __future__ import annotations

import argparse
import time
import warnings
from functools import cache
from pathlib import Path

from ulmlpv.config.loader import load_scenario
from ulmlpv.design import vehicle as vehicle_design
from ulmlpv.design.lpv import design
from ulmlpv.vehicle import scenario as vehicle_scenario

ROOT = Path(__file__).resolve().parents[1]


@cache
def _nominal(path: Path):
    """The scenario's identified nominal model (the solver preset does not change it)."""
    return vehicle_scenario.nominal_model(load_scenario(path).scenario)


def _one(path: Path, name: str, overrides: list[str]) -> dict:
    """One cold synthesis of ``name`` for a scenario (identified once per scenario, not timed)."""
    sc = load_scenario(path, overrides).scenario
    nm = _nominal(path)
    spec = vehicle_design.design_specs(sc, nm)[name]
    opts = vehicle_design.synthesis_options(sc)
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = design(spec, name, options=opts)
    solves = r.info["solves"]
    return {"seconds": time.perf_counter() - t0, "gamma": r.gamma, "verified": bool(r.info["verified"]),
            "solves": len(solves), "full_iterations": sum(s["iterations"] for s in solves if s["form"] == "full"),
            "preset": sc.synthesis.solver_preset, "n": r.info["dims"]["n"]}


def main() -> None:
    """Print the table of the module docstring."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--designs", default="lpv_ulm,lpv_only")
    ap.add_argument("--presets", default="exact,no_refinement")
    args = ap.parse_args()
    print(f"{'design':9s} {'scenario':22s} {'n':>3s} {'s':>7s} {'x paper':>8s} {'solves':>6s} "
          f"{'full it':>7s} {'gamma':>10s} verified")
    for name in args.designs.split(","):
        ref = _one(ROOT / "scenarios" / "paper.yaml", name, [])
        print(f"{name:9s} {'paper (' + ref['preset'] + ')':22s} {ref['n']:3d} {ref['seconds']:7.1f} {1.0:8.2f} "
              f"{ref['solves']:6d} {ref['full_iterations']:7d} {ref['gamma']:10.6g} {ref['verified']}")
        for preset in args.presets.split(","):
            r = _one(ROOT / "scenarios" / "car.yaml", name, [f"synthesis.solver_preset={preset}"])
            print(f"{name:9s} {'car (' + preset + ')':22s} {r['n']:3d} {r['seconds']:7.1f} "
                  f"{r['seconds'] / ref['seconds']:8.2f} {r['solves']:6d} {r['full_iterations']:7d} "
                  f"{r['gamma']:10.6g} {r['verified']}")


if __name__ == "__main__":
    main()
