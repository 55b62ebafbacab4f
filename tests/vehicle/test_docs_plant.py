"""The minimal plant of docs/plants.md runs through the identification bench as documented."""

import re
import sys
import types
from pathlib import Path

import numpy as np
import pytest

from ulmlpv.config.schema import Scenario
from ulmlpv.vehicle import identify_nominal
from ulmlpv.vehicle import scenario as vehicle_scenario

ROOT = Path(__file__).resolve().parents[2]


def _docs_plant():
    text = (ROOT / "docs" / "plants.md").read_text()
    code = re.search(r"```python\n(# myplants\.py\n.*?)```", text, re.S).group(1)
    mod = types.ModuleType("myplants")
    exec(compile(code, "docs/plants.md:myplants.py", "exec"), mod.__dict__)
    return mod


def test_docs_plant_identifies_to_its_own_numbers(monkeypatch):
    mod = _docs_plant()
    nom = identify_nominal(mod.PointCar())
    assert nom.T == pytest.approx(0.05, rel=0.06)
    assert float(nom.F_b(20.0) - nom.F_b(60.0)) / 40.0 == pytest.approx(100.0, rel=0.02)
    assert float(nom.throttle_gain(50.0, 20.0, "slope")) == pytest.approx(40.0, rel=0.02)
    assert nom.meta["drag"]["source"].startswith("fitted")
    # payload reaches it through the declared keyword
    monkeypatch.setitem(sys.modules, "myplants", mod)
    sc = Scenario.model_validate({"vehicle": {"plant": "myplants:PointCar", "payload_kg": 100}})
    assert vehicle_scenario.build_vehicle(sc, sensed=False).mass == 1300.0
    assert np.isfinite(nom.F_t_table).all()
