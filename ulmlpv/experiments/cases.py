"""Robustness cases: which truth-plant changes a case makes, and on which kind of plant it can make them.

A case changes the scenario's ``vehicle`` section (:func:`case_scenario`) and, for what that
section cannot say, the run itself (:mod:`ulmlpv.experiments.truth`). The built-in vehicle takes
every field; a user plant class the ones its constructor and attributes can take (payload, grade
and friction as keywords it declares, a ``grade`` attribute for a grade step); an FMU plant its
parameters' start values (``fmu_parameters``). The sensor and accelerometer cases go through
ulmlpv's sensor chain and apply to every plant that does not model its own sensors.
"""

from __future__ import annotations

from ulmlpv.config.schema import FmuPlantConfig, RobustnessCase, Scenario

__all__ = ["CASE_FIELDS", "VEHICLE_KEYS", "case_scenario", "plant_kind"]

#: The case fields that change the scenario's vehicle section, in the order a case is described.
VEHICLE_KEYS = ("preset", "payload_kg", "grade_pct", "mu", "accel_noise_std")
#: The case fields each kind of truth plant can take (the others change what only the built-in
#: vehicle has: its presets, its brakes; an FMU's payload or grade is one of its parameters).
CASE_FIELDS = {
    "builtin": tuple(f for f in RobustnessCase.model_fields if f != "fmu_parameters"),
    "class": ("payload_kg", "grade_pct", "grade_step", "mu", "accel_noise_std", "accel_bias"),
    "fmu": ("fmu_parameters", "accel_noise_std", "accel_bias"),
}


def case_scenario(sc: Scenario, case: RobustnessCase) -> Scenario:
    """The scenario whose *vehicle* section is the case's truth plant (nothing else changes).

    Parameters
    ----------
    sc : Scenario
        The scenario of the comparison.
    case : RobustnessCase
        One robustness case.
    """
    v = sc.vehicle
    upd = {}
    if case.preset is not None:
        upd["preset"] = case.preset
    if case.payload_kg is not None:
        upd["payload_kg"] = case.payload_kg
    if case.grade_pct is not None or case.mu is not None:
        upd["road"] = v.road.model_copy(update={k: getattr(case, k) for k in ("grade_pct", "mu")
                                                if getattr(case, k) is not None})
    if case.accel_noise_std is not None:
        upd["sensors"] = v.sensors.model_copy(update={"accel_noise_std": case.accel_noise_std})
    if case.fmu_parameters:
        upd["plant"] = v.plant.model_copy(update={"parameters": {**v.plant.parameters, **case.fmu_parameters}})
    return sc.model_copy(update={"vehicle": v.model_copy(update=upd)})


def plant_kind(sc: Scenario) -> str:
    """``builtin``, ``class`` (a ``module:Class`` plant) or ``fmu``: the key of :data:`CASE_FIELDS`.

    Parameters
    ----------
    sc : Scenario
        The validated scenario.
    """
    p = sc.vehicle.plant
    return "fmu" if isinstance(p, FmuPlantConfig) else ("class" if p else "builtin")

