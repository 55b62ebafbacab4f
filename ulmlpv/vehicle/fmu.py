"""An FMI 2.0 co-simulation FMU as a plant (``vehicle.plant: {fmu: ...}``; ``pip install 'ulmlpv[fmi]'``).

:class:`FmuPlant` implements the plant protocol of :mod:`ulmlpv.vehicle.interface` over fmpy's
``FMU2Slave``: ``reset(v0)`` re-initialises the FMU at the start speed (a parameter, or
``start_speed: snapshot``: driven up to the speed once, its state saved with
``fmi2GetFMUstate`` and restored on every later reset to it), ``step(u, dt)`` sets the pedal
inputs, calls ``fmi2DoStep`` and reads the measurements. The identification bench and the
simulator step it at ``simulation.plant_dt``.

:func:`check_fmu` reads the model description and checks everything that can be checked
without running it: FMI version, co-simulation, a binary for this platform, every mapped
variable present with the right causality, a mass, a start-speed mechanism. Each problem is a
:class:`~ulmlpv.errors.PlantError` (exit 2) naming the FMU and the variable or capability.
"""

from __future__ import annotations

import atexit
import functools
import shutil
import sys
import zipfile
from dataclasses import dataclass
from pathlib import Path
from xml.etree import ElementTree

from ulmlpv.config.schema import FmuPlantConfig
from ulmlpv.errors import PlantError, PlantFault
from ulmlpv.vehicle.interface import GuardedPlant

#: Speeds of a snapshot start are reached by this proportional pedal law, within this tolerance (m/s).
SNAPSHOT_TOLERANCE = 0.02
#: The longest drive-up to a snapshot speed (s of plant time).
SNAPSHOT_MAX_S = 600.0


@dataclass(frozen=True)
class FmuMeasurement:
    """What one step of an FMU plant measured."""

    v: float
    a: float
    gear: int
    engine_speed: float
    shift_in_progress: int


def _platform() -> str:
    return {"linux": "linux64", "darwin": "darwin64", "win32": "win64"}.get(sys.platform, sys.platform)


@dataclass(frozen=True)
class FmuDescription:
    """What :func:`check_fmu` found: the model, its identifier and the value references by name."""

    path: Path
    guid: str
    model_identifier: str
    references: dict[str, int]
    types: dict[str, str]
    can_snapshot: bool
    step_size: float | None
    #: ``canBeInstantiatedOnlyOncePerProcess``: each instance then gets its own copy of the binary
    one_per_process: bool = False


def _fmpy():
    try:
        import fmpy  # lazy: an optional extra (see tests/architecture/import_graph.py)
        from fmpy import model_description
    except ImportError:
        raise PlantError("vehicle.plant.fmu: FMU plants need the optional extra: pip install 'ulmlpv[fmi]'") from None
    return fmpy, model_description


def _fmi_version(path: Path) -> str:
    """The ``fmiVersion`` of an FMU's model description (its root element alone is read)."""
    with zipfile.ZipFile(path) as z, z.open("modelDescription.xml") as f:
        for _, element in ElementTree.iterparse(f, events=("start",)):
            return str(element.get("fmiVersion"))
    return "?"


@functools.lru_cache(maxsize=16)
def _model_description(path: str, mtime_ns: int, size: int):
    """The validated model description of an FMU file, read once per content stamp and process."""
    _, model_description = _fmpy()
    return model_description.read_model_description(path, validate=True)


@functools.lru_cache(maxsize=16)
def _extracted(path: str, mtime_ns: int, size: int) -> str:
    """The FMU unzipped once per content stamp and process (removed at exit): its instances share it."""
    fmpy, _ = _fmpy()
    folder = fmpy.extract(path)
    atexit.register(shutil.rmtree, folder, True)
    return folder


def check_fmu(cfg: FmuPlantConfig) -> FmuDescription:
    """Everything about an FMU plant that can be checked without running it.

    Parameters
    ----------
    cfg : FmuPlantConfig
        The scenario's ``vehicle.plant``.

    Returns
    -------
    FmuDescription

    Raises
    ------
    PlantError
        (exit 2) a missing or unreadable file, another FMI version, a model-exchange-only FMU,
        no binary for this platform, or a mapped variable that is missing or has the wrong
        causality, naming it.
    """
    path = Path(cfg.fmu)
    where = f"vehicle.plant.fmu {path}"
    if not path.is_file():
        raise PlantError(f"{where}: no such file")
    fmpy, _ = _fmpy()
    stat = path.stat()
    try:
        version = _fmi_version(path)
        if version != "2.0":
            raise PlantError(f"{where}: FMI {version}; FMU plants are FMI 2.0 co-simulation")
        md = _model_description(str(path.resolve()), stat.st_mtime_ns, stat.st_size)
    except PlantError:
        raise
    except Exception as exc:  # a zip without modelDescription.xml, XML that fails the schema, ...
        raise PlantError(f"{where}: not a readable FMU ({type(exc).__name__}: {str(exc)[:300]})") from None
    if md.coSimulation is None:
        raise PlantError(f"{where}: a model-exchange FMU; FMU plants are co-simulation FMUs (they carry their solver)")
    ident = md.coSimulation.modelIdentifier
    platforms = fmpy.supported_platforms(str(path))
    if _platform() not in platforms:
        raise PlantError(f"{where}: no binary for {_platform()} (it has {', '.join(platforms) or 'none'})")
    variables = {v.name: v for v in md.modelVariables}

    def need(role: str, name: str, causalities: tuple[str, ...], types: tuple[str, ...] = ("Real",)) -> None:
        v = variables.get(name)
        if v is None:
            raise PlantError(f"{where}: {role} = {name!r} is not a variable of the FMU",
                             hint="variables: " + ", ".join(sorted(variables)[:30]))
        if v.causality not in causalities:
            raise PlantError(f"{where}: {role} = {name!r} has causality {v.causality}, expected "
                             f"{' or '.join(causalities)}")
        if v.type not in types:
            raise PlantError(f"{where}: {role} = {name!r} is a {v.type} variable, expected {' or '.join(types)}")

    need("inputs.throttle", cfg.inputs.throttle, ("input",))
    need("inputs.brake", cfg.inputs.brake, ("input",))
    for role in ("speed", "acceleration", "gear", "engine_speed", "shift"):
        name = getattr(cfg.outputs, role)
        if name is not None:
            counted = ("Real", "Integer", "Boolean") if role in ("gear", "shift") else ("Real",)
            need(f"outputs.{role}", name, ("output", "local"), counted)
    for name in cfg.parameters:
        need(f"parameters.{name}", name, ("parameter",))
    if isinstance(cfg.mass, str):
        need("mass", cfg.mass, ("parameter", "calculatedParameter", "local", "output"))
    can_snapshot = bool(md.coSimulation.canGetAndSetFMUstate)
    if cfg.start_speed == "snapshot":
        if not can_snapshot:
            raise PlantError(f"{where}: start_speed: snapshot needs canGetAndSetFMUstate, which this FMU lacks",
                             hint="name the parameter that sets the start speed instead")
    else:
        need("start_speed", cfg.start_speed, ("parameter",))
    step = md.defaultExperiment.stepSize if md.defaultExperiment is not None else None
    return FmuDescription(path, md.guid, ident, {n: v.valueReference for n, v in variables.items()},
                          {n: v.type for n, v in variables.items()}, can_snapshot,
                          float(step) if step else None,
                          bool(md.coSimulation.canBeInstantiatedOnlyOncePerProcess))


class FmuError(RuntimeError):
    """An FMI call returned an error (raised inside a plant call: the run's fault, exit 3)."""


class FmuPlant:
    """An FMI 2.0 co-simulation FMU driven through the plant protocol.

    Parameters
    ----------
    cfg : FmuPlantConfig
        The scenario's ``vehicle.plant``.

    Attributes
    ----------
    mass : float
        kg (the parameter ``cfg.mass`` names, read after initialisation, or the number given).
    v_max : float
        m/s.
    """

    def __init__(self, cfg: FmuPlantConfig):
        self.cfg = cfg
        self.desc = check_fmu(cfg)
        fmpy, _ = _fmpy()
        from fmpy.fmi2 import FMU2Slave  # lazy: an optional extra

        if self.desc.one_per_process:  # its binary keeps state in globals: a private copy per instance
            self._dir = fmpy.extract(str(self.desc.path))
            atexit.register(shutil.rmtree, self._dir, True)
        else:
            stat = self.desc.path.stat()
            self._dir = _extracted(str(self.desc.path.resolve()), stat.st_mtime_ns, stat.st_size)
        self.name = self.desc.path.name
        self.v_max = float(cfg.v_max)
        self._fmu = FMU2Slave(guid=self.desc.guid, unzipDirectory=self._dir,
                              modelIdentifier=self.desc.model_identifier, instanceName="ulmlpv-plant")
        self._call("fmi2Instantiate", self._fmu.instantiate)
        self._initialised = False
        self._snapshots: dict[float, object] = {}
        ref = self.desc.references
        self._u = [ref[cfg.inputs.throttle], ref[cfg.inputs.brake]]
        # the measurements, read in one call per variable type at every step
        named = {"v": cfg.outputs.speed, "a": cfg.outputs.acceleration, "gear": cfg.outputs.gear,
                 "engine_speed": cfg.outputs.engine_speed, "shift": cfg.outputs.shift}
        reads: dict[str, tuple[list[str], list[int]]] = {}
        for field_, name in named.items():
            if name is not None:
                fields, refs = reads.setdefault(self.desc.types[name], ([], []))
                fields.append(field_)
                refs.append(ref[name])
        #: (call name, fmpy getter, measurement fields, value references), one per variable type
        self._reads = [(f"fmi2Get{kind}", getattr(self._fmu, f"get{kind}"), fields, refs)
                       for kind, (fields, refs) in reads.items()]
        self.t = 0.0
        self._initialise(0.0)
        self.mass = float(cfg.mass) if not isinstance(cfg.mass, str) else self._real(ref[cfg.mass])

    # ------------------------------------------------------------------ FMI calls
    def _call(self, what, fn, *args):
        """``fn(*args)``, an FMI error raised as :class:`FmuError` naming ``what`` (a str, or a
        function giving it: a per-step name is made only when the call fails)."""
        try:
            return fn(*args)
        except Exception as exc:  # fmpy raises on fmi2Error / fmi2Fatal
            raise FmuError(f"{self.name}: {what() if callable(what) else what} failed ({str(exc)[:200]})") from None

    def _real(self, vr: int) -> float:
        return float(self._call("fmi2GetReal", self._fmu.getReal, [vr])[0])

    def _initialise(self, v0: float) -> None:
        fmu, cfg, ref = self._fmu, self.cfg, self.desc.references
        if self._initialised:
            self._call("fmi2Reset", fmu.reset)
        values = dict(cfg.parameters)
        if cfg.start_speed != "snapshot":
            values[cfg.start_speed] = float(v0)
        if values:
            self._call("fmi2SetReal", fmu.setReal, [ref[n] for n in values], list(values.values()))
        self._call("fmi2SetupExperiment", fmu.setupExperiment, None, 0.0)
        self._call("fmi2EnterInitializationMode", fmu.enterInitializationMode)
        self._call("fmi2ExitInitializationMode", fmu.exitInitializationMode)
        self._initialised = True
        self.t = 0.0

    def _measure(self) -> FmuMeasurement:
        got: dict[str, float] = {"gear": 1, "engine_speed": 0.0, "shift": 0}
        for what, get, fields, refs in self._reads:
            got.update(zip(fields, self._call(what, get, refs)))
        return FmuMeasurement(float(got["v"]), float(got["a"]), int(round(got["gear"])), float(got["engine_speed"]),
                              int(round(got["shift"])))

    # ------------------------------------------------------------------ the plant protocol
    def reset(self, v0: float = 0.0) -> FmuMeasurement:
        """Start at speed ``v0`` (m/s), steady, at plant time 0.

        Parameters
        ----------
        v0 : float
            Start speed, m/s.
        """
        if self.cfg.start_speed != "snapshot":
            self._initialise(v0)
            return self._measure()
        key = round(float(v0), 6)
        if key not in self._snapshots:
            self._initialise(0.0)
            self._drive_up(float(v0))
            self._snapshots[key] = self._call("fmi2GetFMUstate", self._fmu.getFMUstate)
        self._call("fmi2SetFMUstate", self._fmu.setFMUstate, self._snapshots[key])
        self.t = 0.0
        return self._measure()

    def _drive_up(self, v0: float) -> None:
        """Drive to ``v0`` and hold it until speed and acceleration settle (a PI law on the pedal,
        its integral held while the pedal saturates)."""
        dt = self.desc.step_size or 1e-3
        settled, integral = 0, 0.0
        for _ in range(int(SNAPSHOT_MAX_S / dt)):
            m = self._measure()
            e = v0 - m.v
            raw = 40.0 * e + 10.0 * integral - 5.0 * m.a
            u = max(-100.0, min(100.0, raw))
            if u == raw:
                integral += e * dt
            self.step(u, dt)
            settled = settled + 1 if abs(e) < SNAPSHOT_TOLERANCE and abs(m.a) < 0.01 else 0
            if settled * dt >= 2.0:
                return
        raise FmuError(f"{self.name}: start_speed: snapshot could not hold {v0:g} m/s within {SNAPSHOT_MAX_S:g} s")

    def step(self, u: float, dt: float) -> FmuMeasurement:
        """Advance ``dt`` s under the signed pedal ``u`` (%); the measurements at the end of the step.

        Parameters
        ----------
        u : float
            Signed pedal, % (> 0 throttle, < 0 brake).
        dt : float
            Step, s.
        """
        thr = max(float(u), 0.0) / 100.0 * self.cfg.inputs.throttle_scale
        brk = max(-float(u), 0.0) / 100.0 * self.cfg.inputs.brake_scale
        self._call("fmi2SetReal", self._fmu.setReal, self._u, [thr, brk])
        self._call(lambda: f"fmi2DoStep(t = {self.t:.6g} s, h = {dt:g} s)", self._fmu.doStep, self.t, dt)
        self.t += dt
        return self._measure()


def probe_fmu(cfg: FmuPlantConfig, dt: float, timeout_s: float | None = None) -> None:
    """The pre-flight of an FMU plant: :func:`check_fmu`, then instantiate, ``reset(0)`` and one ``step(0, dt)``.

    Parameters
    ----------
    cfg : FmuPlantConfig
        The scenario's ``vehicle.plant``.
    dt : float
        The plant step (``simulation.plant_dt``), s: a step the FMU cannot take is found here.
    timeout_s : float, optional
        The time limit of each call (``vehicle.plant_timeout_s``).

    Raises
    ------
    PlantError
        (exit 2) naming the FMU and the check or call that failed.
    """
    try:
        plant = FmuPlant(cfg)
    except FmuError as exc:
        raise PlantError(f"vehicle.plant.fmu {cfg.fmu}: {exc} (pre-flight)") from None
    guard = GuardedPlant(plant, cfg.fmu, timeout_s)
    try:
        guard.reset(0.0)
        guard.step(0.0, dt)
    except PlantFault as exc:
        hint = f"the FMU's step is {plant.desc.step_size:g} s" if plant.desc.step_size else None
        raise PlantError(exc.message.replace(" at t = ", " (pre-flight probe) at t = ", 1), hint=hint) from None
