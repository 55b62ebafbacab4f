"""A user plant in the scenario: declared road/payload, the sensor chain, the report line."""

import pytest

from ulmlpv.config.schema import Scenario
from ulmlpv.errors import ConfigError
from ulmlpv.vehicle import scenario as vehicle_scenario
from ulmlpv.vehicle.sensed import SensedPlant


def _sc(**vehicle):
    return Scenario.model_validate({"vehicle": {"plant": "plants.shiftcar:ShiftCar", **vehicle}})


def test_declared_keywords_are_passed_and_others_refused():
    sc = _sc(payload_kg=200.0, road={"grade_pct": 3.0})
    plant = vehicle_scenario.build_vehicle(sc, seed=1)
    assert isinstance(plant, SensedPlant) and plant.mass == pytest.approx(1550.0) and plant.grade == pytest.approx(0.03)
    raw = vehicle_scenario.build_vehicle(sc, sensed=False)
    assert not isinstance(raw, SensedPlant)
    with pytest.raises(ConfigError, match=r"vehicle.road.wind_mps = 5: plant plants.shiftcar:ShiftCar does not accept"):
        vehicle_scenario.build_vehicle(_sc(road={"wind_mps": 5.0}))
    with pytest.raises(ConfigError, match="mu"):
        vehicle_scenario.build_vehicle(_sc(road={"mu": 0.5}))
    # defaults that the class does not declare are no loss: accepted silently
    from ulmlpv.vehicle.interface import load_plant_class

    assert vehicle_scenario.user_plant_kwargs(_sc(), load_plant_class("plants.shiftcar:ShiftCar")) == {
        "payload_kg": 0.0, "grade_pct": 0.0}


def test_sensors_of_the_scenario_wrap_the_plant():
    sc = _sc(sensors={"speed_noise_std": 0.1, "accel_noise_std": 0.0, "speed_quantum": 0.0, "accel_quantum": 0.0,
                      "delay_s": 0.02})
    p = vehicle_scenario.build_vehicle(sc, seed=3)
    assert p.std == (0.1, 0.0) and p.delay_s == 0.02 and p.seed == 3


def test_report_line_names_the_plant_used():
    line = vehicle_scenario.plant_description(_sc(payload_kg=100.0))
    assert "user plant `plants.shiftcar:ShiftCar`" in line and "payload_kg = 100" in line
    assert "applied by ulmlpv" in line
    assert "preset" not in line
    assert "built-in vehicle preset `sedan`" in vehicle_scenario.plant_description(Scenario())


ZERO_SENSORS = {"speed_noise_std": 0.0, "accel_noise_std": 0.0, "speed_quantum": 0.0, "accel_quantum": 0.0,
                "delay_s": 0.0}


def test_a_plant_that_models_its_sensors_gets_none_from_ulmlpv():
    own = {"plant": "plants.shiftcar:SensedShiftCar"}
    sc = Scenario.model_validate({"vehicle": {**own, "sensors": ZERO_SENSORS}})
    plant = vehicle_scenario.build_vehicle(sc, seed=1)
    assert not isinstance(plant, SensedPlant)
    assert "its own sensors (models_sensors)" in vehicle_scenario.plant_description(sc)
    from ulmlpv.experiments.preflight import check_vehicle

    check_vehicle(sc)
    both = Scenario.model_validate({"vehicle": {**own, "sensors": {**ZERO_SENSORS, "delay_s": 0.02}}})
    with pytest.raises(ConfigError, match=r"models its sensors \(models_sensors = True\), so vehicle.sensors must "
                                          r"add none; set vehicle.sensors.delay_s to 0"):
        check_vehicle(both)
    with pytest.raises(ConfigError, match="models its sensors"):
        vehicle_scenario.build_vehicle(both)


def _robust(plant: str, cases: dict, **vehicle) -> Scenario:
    return Scenario.model_validate({"vehicle": {"plant": plant, **vehicle}, "robustness": {"cases": cases}})


def test_robustness_cases_of_a_user_plant_are_what_the_class_can_take():
    from ulmlpv.experiments.preflight import check_robustness

    check_robustness(_robust("plants.shiftcar:ShiftCar", {"heavy": {"payload_kg": 300.0},
                                                           "hill": {"grade_step": {"at_s": 30.0, "to_pct": 4.0}},
                                                           "noisy": {"accel_noise_std": 0.2}}))
    with pytest.raises(ConfigError, match=r"robustness.cases.fade.brake_fade: not a change user plant "
                                          r"plants.shiftcar:ShiftCar can take"):
        check_robustness(_robust("plants.shiftcar:ShiftCar", {"fade": {"brake_fade": 0.7}}))
    with pytest.raises(ConfigError, match=r"robustness.cases.ice: .*does not accept mu"):
        check_robustness(_robust("plants.shiftcar:ShiftCar", {"ice": {"mu": 0.4}}))
    with pytest.raises(ConfigError, match=r"robustness.cases.noisy: accel_noise_std: the plant models its sensors"):
        check_robustness(_robust("plants.shiftcar:SensedShiftCar", {"noisy": {"accel_noise_std": 0.2}},
                                 sensors=ZERO_SENSORS))
