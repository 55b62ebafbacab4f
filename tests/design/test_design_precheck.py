"""design() refuses, by name and before any solve, a design no controller can place in the region."""

import time

import pytest
from plants.shiftcar import ShiftCar

from ulmlpv.config.schema import Scenario
from ulmlpv.design import vehicle as vehicle_design
from ulmlpv.design.lpv import design, precheck
from ulmlpv.errors import InfeasibleError
from ulmlpv.vehicle import identify_nominal


@pytest.fixture(scope="module")
def shiftcar_specs():
    nom = identify_nominal(ShiftCar())

    def specs(alpha):
        sc = Scenario.model_validate({"vehicle": {"plant": "plants.shiftcar:ShiftCar"}, "ulm": {"alpha": alpha}})
        return vehicle_design.design_specs(sc, nom)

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
    assert "infeasible" not in rec.placement.values() and not rec.skipped


def test_the_alpha_remedy_is_checked_on_the_same_filter():
    """The alpha remedy's placement check runs on the scenario's filter (kind paper, its T, the estimated
    acceleration, the gain ratio), not on the default lag: only alpha changes."""
    from ulmlpv.config.schema import WeightsConfig
    from ulmlpv.design.generalised import UlmSetup, Weights
    from ulmlpv.design.lpv import DesignSpec, _with_alpha
    from ulmlpv.ulm.extended import DesignModel

    ulm = UlmSetup(alpha=5.0, kind="paper", T=0.03, h=0.01, acceleration="estimated", alpha_gain_ratio=None)
    spec = DesignSpec(DesignModel(1500.0, 0.396, 0.3), Weights.from_config(WeightsConfig()), 0.05, (10.0, 200.0),
                      (1.0, 40.0), ulm, 0.01, grid_points=5)
    other = _with_alpha(spec, 20.0).ulm
    assert other.alpha == 20.0
    assert (other.kind, other.T, other.acceleration, other.tau, other.h) == ("paper", 0.03, "estimated", 0.1, 0.01)
