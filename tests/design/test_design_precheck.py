"""design() refuses, by name and before any solve, a design no controller can place in the region."""

import time

import pytest
from plants.shiftcar import ShiftCar

from ulmlpv.config.schema import Scenario
from ulmlpv.design.lpv import design, precheck
from ulmlpv.errors import InfeasibleError
from ulmlpv.experiments import build
from ulmlpv.vehicle import identify_nominal


@pytest.fixture(scope="module")
def shiftcar_specs():
    nom = identify_nominal(ShiftCar())

    def specs(alpha):
        sc = Scenario.model_validate({"vehicle": {"plant": "plants.shiftcar:ShiftCar"}, "ulm": {"alpha": alpha}})
        return build.design_specs(sc, nom)

    return specs


def test_ulm_loop_outside_the_region_is_refused_with_cause_and_remedy(shiftcar_specs):
    spec = shiftcar_specs(5.0)["lpv_ulm"]
    t0 = time.perf_counter()
    with pytest.raises(InfeasibleError) as exc:
        design(spec, "lpv_ulm")
    seconds = time.perf_counter() - t0
    msg, hint = exc.value.message, exc.value.hint
    print(f"refused in {seconds:.1f} s: {msg}\n  hint: {hint}")
    assert msg.startswith("lpv_ulm: no controller can place the closed loop in the pole region |s| < 50")
    assert "vertex" in msg and "states F, gamma" in msg and "ULM loop" in msg
    assert "ulm.alpha = 10 passes" in hint and "max_modulus" in hint
    assert exc.value.details["placement"]["measurement"] == "infeasible"


def test_the_same_plant_passes_at_the_suggested_alpha(shiftcar_specs):
    rec = precheck(shiftcar_specs(10.0)["lpv_ulm"], "lpv_ulm")
    assert "infeasible" not in rec["placement"].values()
