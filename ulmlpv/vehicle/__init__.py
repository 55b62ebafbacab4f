"""The truth plant (a nonlinear longitudinal vehicle), the nominal model and identification.

Public API (imported lazily, so ``import ulmlpv.vehicle`` does not load numba):

* :func:`presets` - names of the shipped presets ("sedan", "bmw_m8").
* :class:`Vehicle` - ``Vehicle.from_preset(name, **overrides)``, ``.reset(v0)``,
  ``.step(u, dt)``; compiled kernel in :mod:`ulmlpv.vehicle.kernel`.
* :class:`Plant`, :func:`load_plant_class` - the plant protocol and user plants.
* :class:`NominalModel` - paper eqs. 10-15; :func:`identify_nominal` builds one from
  test-bench runs on a truth plant.
"""

from __future__ import annotations

from .._lazy import lazy_getattr
from .presets import load_preset, presets

_LAZY = {
    "Vehicle": ("vehicle", "Vehicle"),
    "VehicleMeasurement": ("vehicle", "VehicleMeasurement"),
    "Plant": ("interface", "Plant"),
    "Measurement": ("interface", "Measurement"),
    "load_plant_class": ("interface", "load_plant_class"),
    "NominalModel": ("nominal", "NominalModel"),
    "identify_nominal": ("identification", "identify_nominal"),
}

__all__ = ["presets", "load_preset", *_LAZY]


__getattr__ = lazy_getattr(__name__, _LAZY)
