"""The truth plant (a nonlinear longitudinal vehicle), the nominal model and its identification.

* :func:`presets`, :func:`load_preset` - the shipped presets ("sedan", "bmw_m8") as validated dicts.
* :class:`Vehicle` - ``Vehicle.from_preset(name, **overrides)``, ``.reset(v0)``,
  ``.step(u, dt)``; compiled kernel in :mod:`ulmlpv.vehicle.kernel` (components in
  :mod:`.engine`, :mod:`.torque_converter`, :mod:`.gearbox`, :mod:`.driveline`,
  :mod:`.brakes`, :mod:`.tyre`, :mod:`.resistance`, sensors in :mod:`.sensors` / :mod:`.sensed`).
* :class:`TruthPlant`, :func:`load_plant_class` - the truth-plant protocol and user plants
  (:mod:`.interface`).
* :class:`NominalModel` - paper eqs. 10-15; :func:`identify_nominal` builds one from
  test-bench runs on a truth plant (:mod:`.identification`, :mod:`.bench`).
* :mod:`.scenario` - the truth plant and nominal model of a scenario: the built-in vehicle, a
  user's Python plant or an FMU with the scenario's sensors (:func:`~.scenario.build_vehicle`),
  identified or read (:func:`~.scenario.nominal_model`).
"""

from __future__ import annotations

from ulmlpv.vehicle.identification import identify_nominal
from ulmlpv.vehicle.interface import Measurement, TruthPlant, load_plant_class
from ulmlpv.vehicle.nominal import NominalModel
from ulmlpv.vehicle.presets import load_preset, presets
from ulmlpv.vehicle.vehicle import Vehicle, VehicleMeasurement

__all__ = ["presets", "load_preset", "Vehicle", "VehicleMeasurement", "TruthPlant", "Measurement",
           "load_plant_class", "NominalModel", "identify_nominal"]
