"""How early the synthesis pre-check refuses a design no controller can place.

    python benchmarks/bench_precheck.py

The LPV+ULM design of tests/plants/shiftcar.py at alpha = 5 (its ULM loop mode lies at
-66..-134 rad/s, outside |s| < 50 rad/s). Measured in the same run: the pre-check
(PBH at every vertex, placement LMIs, the remedy search) and, as the reference, the
synthesis without it until the solver reports the LMIs infeasible.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from plants.shiftcar import ShiftCar  # noqa: E402

from ulmlpv.config.schema import Scenario  # noqa: E402
from ulmlpv.design import lpv  # noqa: E402
from ulmlpv.design import vehicle as vehicle_design  # noqa: E402
from ulmlpv.errors import InfeasibleError  # noqa: E402
from ulmlpv.vehicle import identify_nominal  # noqa: E402


def main() -> None:
    sc = Scenario.model_validate({"vehicle": {"plant": "plants.shiftcar:ShiftCar"}})
    spec = vehicle_design.design_specs(sc, identify_nominal(ShiftCar()))["lpv_ulm"]
    t0 = time.perf_counter()
    try:
        lpv.precheck(spec, "lpv_ulm")
        verdict = "passed"
    except InfeasibleError:
        verdict = "refused"
    t_pre = time.perf_counter() - t0
    t0 = time.perf_counter()
    try:
        lpv.design(spec, "lpv_ulm", options=vehicle_design.synthesis_options(sc), checks=lpv.Precheck.skip())
        ref = "solved"
    except InfeasibleError as exc:
        ref = "infeasible: " + exc.message[:60]
    t_syn = time.perf_counter() - t0
    print(f"{'step':<44} {'seconds':>8}  outcome")
    print(f"{'pre-check (PBH, placement LMIs, remedies)':<44} {t_pre:>8.2f}  {verdict}")
    print(f"{'synthesis without pre-check (reference)':<44} {t_syn:>8.2f}  {ref}")
    print(f"\nratio reference / pre-check: {t_syn / t_pre:.1f}x")


if __name__ == "__main__":
    main()
