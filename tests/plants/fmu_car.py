"""Build the test FMU (``tests/plants/fmu/car.c``): a longitudinal car, FMI 2.0 co-simulation.

``build_car_fmu(folder)`` compiles it with the system C compiler against the FMI headers fmpy
ships and zips ``car.fmu``; the keywords make it wrong in one way at a time for the error tests.
Its truth: lag T = 0.1 s, throttle 60 N/% and brake 120 N/% of pedal, drag 0.42 v^2 N, rolling
resistance 0.012 m g, mass 1500 kg (parameters, all settable).
"""

from __future__ import annotations

import shutil
import subprocess
import zipfile
from pathlib import Path

from ulmlpv.export.fmu import compiler as export_compiler
from ulmlpv.export.fmu import fmi_headers

HERE = Path(__file__).resolve().parent / "fmu"
#: (name, value reference, causality, variability, start)
VARIABLES = [
    ("gas", 0, "input", "continuous", 0.0), ("brake", 1, "input", "continuous", 0.0),
    ("v", 2, "output", "continuous", None), ("a", 3, "output", "continuous", None),
    ("v0", 4, "parameter", "fixed", 0.0), ("mass", 5, "parameter", "fixed", 1500.0),
    ("T", 6, "parameter", "fixed", 0.1), ("F_throttle", 7, "parameter", "fixed", 6000.0),
    ("F_brake", 8, "parameter", "fixed", 12000.0), ("k_drag", 9, "parameter", "fixed", 0.42),
    ("c_roll", 10, "parameter", "fixed", 0.012),
]


def compiler() -> str | None:
    """The C compiler the tests use, or None (they then skip, saying so): the exporter's."""
    return export_compiler()


def model_description(*, drop: str | None = None, model_exchange_only: bool = False, version: str = "2.0",
                      step: float = 1e-3) -> str:
    rows = []
    for name, vr, causality, variability, start in VARIABLES:
        if name == drop:
            continue
        initial = ' initial="exact"' if causality == "parameter" else ""
        attrs = f'start="{start}"' if start is not None else ""
        rows.append(f'    <ScalarVariable name="{name}" valueReference="{vr}" causality="{causality}" '
                    f'variability="{variability}"{initial}><Real {attrs}/></ScalarVariable>')
    outputs = [i for i, v in enumerate([v for v in VARIABLES if v[0] != drop], 1) if v[2] == "output"]
    kind = ('<ModelExchange modelIdentifier="car"/>' if model_exchange_only else
            '<CoSimulation modelIdentifier="car" canHandleVariableCommunicationStepSize="true" '
            'canGetAndSetFMUstate="true"/>')
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="{version}" modelName="car" guid="{{8c4e810f-3df3-4a00-8276-176fa3c9f000}}"
  variableNamingConvention="flat" numberOfEventIndicators="0">
  {kind}
  <DefaultExperiment startTime="0" stepSize="{step}"/>
  <ModelVariables>
{chr(10).join(rows)}
  </ModelVariables>
  <ModelStructure>
    <Outputs>
{chr(10).join(f'      <Unknown index="{i}"/>' for i in outputs)}
    </Outputs>
    <InitialUnknowns>
{chr(10).join(f'      <Unknown index="{i}"/>' for i in outputs)}
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
"""


def build_car_fmu(folder: Path, name: str = "car.fmu", **kw) -> Path:
    """Compile and zip the car FMU into ``folder`` (``kw``: see :func:`model_description`)."""
    folder = Path(folder)
    stage = folder / (name + ".d")
    (stage / "binaries" / "linux64").mkdir(parents=True, exist_ok=True)
    (stage / "sources").mkdir(exist_ok=True)
    shutil.copy(HERE / "car.c", stage / "sources" / "car.c")
    (stage / "modelDescription.xml").write_text(model_description(**kw))
    subprocess.run([compiler(), "-shared", "-fPIC", "-O2", "-ffp-contract=off", f"-I{fmi_headers()}",
                    str(HERE / "car.c"), "-o", str(stage / "binaries" / "linux64" / "car.so"), "-lm"],
                   check=True, capture_output=True, text=True)
    fmu = folder / name
    with zipfile.ZipFile(fmu, "w") as z:
        for f in sorted(stage.rglob("*")):
            if f.is_file():
                z.write(f, f.relative_to(stage).as_posix())
    shutil.rmtree(stage)
    return fmu
