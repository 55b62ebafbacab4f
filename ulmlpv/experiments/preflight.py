"""The pre-flight: every cheap check of a command, before its run record or any stage.

A configuration error found after minutes of synthesis is a defect (a ``controller_dt``
the simulator refuses used to surface after 382 s of syntheses). :func:`preflight`
builds and checks everything that costs milliseconds, in this order, and raises the
first problem as an exit-2 error; only then is anything written:

1. the vehicle: a known ``vehicle.preset``, or the user plant imported, instantiated,
   ``reset`` and stepped once (:func:`ulmlpv.vehicle.interface.probe_plant`), or the FMU
   checked, instantiated, ``reset`` and stepped once at ``simulation.plant_dt``
   (:func:`ulmlpv.vehicle.fmu.probe_fmu`);
2. the nominal model: ``nominal.file`` read and parsed; ``source: identify`` needs the
   built-in vehicle;
3. timing: ``simulation.controller_dt`` inside what the simulator accepts
   (:data:`CONTROLLER_DT_RANGE`; the schema alone allows up to 1 s);
4. the weights (``W_ref`` relative degree >= 3, static gains static:
   :meth:`ulmlpv.config.schema.WeightsConfig.check_shapes`);
5. the profiles the command will run: at least one, every CSV parsed (limits, BOM,
   plausibility, span) on the controller grid, the first random profile generated; with
   ``compare --robustness`` the robustness cases (:func:`check_robustness`); ``export-fmu``'s
   tools (:func:`ulmlpv.export.fmu.check_export_tools`);
6. every input file hashed (:mod:`ulmlpv.experiments.inputs`, for the keys and the record);
7. the results folder: a folder (not a file) that can be created and written.
"""

from __future__ import annotations

import os
from pathlib import Path

from ulmlpv.config.loader import LoadedScenario
from ulmlpv.config.schema import FmuPlantConfig, Scenario
from ulmlpv.errors import ConfigError, UsageError
from ulmlpv.experiments.cases import CASE_FIELDS, case_scenario, plant_kind
from ulmlpv.experiments.inputs import collect
from ulmlpv.experiments.profiles import make_profile, profile_specs, with_random_count
from ulmlpv.export.fmu import check_export_tools
from ulmlpv.vehicle import presets
from ulmlpv.vehicle.fmu import probe_fmu
from ulmlpv.vehicle.interface import check_sensors_once, load_plant_class, models_own_sensors, probe_plant
from ulmlpv.vehicle.nominal import NominalModel
from ulmlpv.vehicle.scenario import build_vehicle

#: The controller sample times the closed-loop simulator accepts (s): 1 kHz .. 100 Hz
#: (``ulmlpv.simulation.closed_loop._check_controller``; a test keeps the two equal).
CONTROLLER_DT_RANGE = (1.0e-3, 1.0e-2)

#: How many seeded random profiles each command runs (the rest of the runs are files).
RANDOM_COUNT = {
    "simulate": lambda sc: sc.simulation.random.count,
    "compare": lambda sc: sc.compare.runs,
    "tune-alpha": lambda sc: sc.tune_alpha.runs,
    "export-fmu": lambda sc: sc.simulation.random.count,  # its verification run: the first profile
}


#: Slack of the sample-time range check (s), for values typed in decimal.
DT_TOLERANCE = 1e-12


def check_vehicle(sc: Scenario) -> None:
    """A known preset, or the user plant imported, instantiated, reset and stepped once.

    Parameters
    ----------
    sc : Scenario
        The validated scenario.
    """
    v = sc.vehicle
    if isinstance(v.plant, FmuPlantConfig):
        probe_fmu(v.plant, sc.simulation.plant_dt, timeout_s=v.plant_timeout_s)
        return
    if v.plant:
        probe_plant(v.plant, sc.simulation.plant_dt, timeout_s=v.plant_timeout_s)
        check_sensors_once(load_plant_class(v.plant), v.plant, v.sensors)
        return
    if v.preset not in presets():
        raise ConfigError(f"vehicle.preset: unknown preset {v.preset!r}", hint=f"known: {', '.join(presets())}")


def check_nominal(sc: Scenario) -> None:
    """``nominal.file`` read and parsed (``source: config``).

    Parameters
    ----------
    sc : Scenario
        The validated scenario.
    """
    n = sc.nominal
    if n.source == "config":
        p = Path(n.file)
        if p.exists() and not p.is_file():
            raise ConfigError(f"nominal.file: {p} is not a regular file (a folder, a FIFO or a device)")
        if not p.is_file():
            raise ConfigError(f"nominal.file: {p} not found (a relative path is relative to the scenario file)")
        try:
            NominalModel.load(p)
        except ConfigError:
            raise
        except Exception as exc:
            raise ConfigError(f"nominal.file: {p} is not a nominal model JSON ({type(exc).__name__}: "
                              f"{str(exc)[:200]})") from None


def check_robustness(sc: Scenario) -> None:
    """``compare --robustness``: cases to run, each a change the scenario's plant can take, every
    case's plant made (a preset known, a user plant built with the case's keywords, an FMU probed
    with the case's parameters).

    Parameters
    ----------
    sc : Scenario
        The validated scenario.
    """
    rb = sc.robustness
    if not rb.cases:
        raise ConfigError("compare --robustness: the scenario has no robustness.cases",
                          hint="see scenarios/paper.yaml for an example section")
    kind = plant_kind(sc)
    allowed = CASE_FIELDS[kind]
    plant = {"builtin": "the built-in vehicle", "class": f"user plant {sc.vehicle.plant}",
             "fmu": f"FMU plant {Path(getattr(sc.vehicle.plant, 'fmu', '')).name}"}[kind]
    for name, case in rb.cases.items():
        used = [k for k in type(case).model_fields if getattr(case, k) is not None]
        bad = [k for k in used if k not in allowed]
        if bad:
            raise ConfigError(f"robustness.cases.{name}.{bad[0]}: not a change {plant} can take",
                              hint=f"its cases can set {', '.join(allowed)}")
        if case.preset is not None and case.preset not in presets():
            raise ConfigError(f"robustness.cases.{name}.preset: unknown preset {case.preset!r}",
                              hint=f"known: {', '.join(presets())}")
        if kind == "builtin" or not used:
            continue
        csc = case_scenario(sc, case)
        where = f"robustness.cases.{name}"
        try:
            if kind == "fmu":
                if case.accel_noise_std is not None and sc.vehicle.plant.models_sensors:
                    raise ConfigError("accel_noise_std: the FMU models its sensors (models_sensors), ulmlpv adds none")
                if case.fmu_parameters:
                    probe_fmu(csc.vehicle.plant, sc.simulation.plant_dt, timeout_s=sc.vehicle.plant_timeout_s)
            else:
                made = build_vehicle(csc, sensed=False)
                if case.accel_noise_std is not None and models_own_sensors(load_plant_class(sc.vehicle.plant)):
                    raise ConfigError("accel_noise_std: the plant models its sensors (models_sensors), ulmlpv adds "
                                      "none")
                if case.grade_step is not None and not hasattr(made, "grade"):
                    raise ConfigError(f"grade_step: {sc.vehicle.plant} has no grade attribute to set")
        except ConfigError as exc:
            raise ConfigError(f"{where}: {exc.message}", hint=exc.hint) from None


def check_timing(sc: Scenario) -> None:
    """``simulation.controller_dt`` inside :data:`CONTROLLER_DT_RANGE`.

    Parameters
    ----------
    sc : Scenario
        The validated scenario.
    """
    h = sc.simulation.controller_dt
    lo, hi = CONTROLLER_DT_RANGE
    if not (lo - DT_TOLERANCE <= h <= hi + DT_TOLERANCE):
        raise ConfigError(f"simulation.controller_dt: {h} s is outside what the simulator runs "
                          f"({lo * 1e3:g} ms .. {hi * 1e3:g} ms, 1 kHz .. 100 Hz)")


def check_weights(sc: Scenario) -> None:
    """The weights' shapes (:meth:`ulmlpv.config.schema.WeightsConfig.check_shapes`).

    Parameters
    ----------
    sc : Scenario
        The validated scenario.
    """
    sc.design.weights.check_shapes()


def check_profiles(sc: Scenario, command: str) -> None:
    """The profiles the command will run: at least one, every file parsed, the first random profile made.

    Parameters
    ----------
    sc : Scenario
        The validated scenario.
    command : str
        The CLI command (``simulate``, ``compare``, ``tune-alpha``; others run no profile here).
    """
    count = RANDOM_COUNT.get(command)
    if count is None:
        return
    files = [] if command == "tune-alpha" else list(sc.simulation.files)
    n = count(sc)
    if n == 0 and not files:
        where = {"simulate": "simulation.random.count", "export-fmu": "simulation.random.count",
                 "compare": "compare.runs (--runs)",
                 "tune-alpha": "tune_alpha.runs"}[command]
        raise ConfigError(f"no profiles to run: {where} is 0 and simulation.files is empty",
                          hint="ask for random profiles or give --profile FILE")
    view = with_random_count(sc, min(n, 1), files)
    for spec in profile_specs(view):
        make_profile(view, spec)


def check_writable_folder(path: Path, what: str, hint: str | None = None) -> Path:
    """``path`` is (or is made) a folder this process can write into; the errors name ``what`` and the path.

    Parameters
    ----------
    path : Path
        The folder.
    what : str
        What it is, first in the messages (``results folder``, ``--out``).
    hint : str, optional
        The hint of the error for a file where the folder should be.

    Raises
    ------
    UsageError
        (exit 2) a file of that name, a folder that cannot be created, or one that is not writable.
    """
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise UsageError(f"{what} {p} exists and is not a folder", hint=hint)
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"cannot create the {what} {p}: {exc.strerror or exc}") from None
    if not os.access(p, os.W_OK | os.X_OK):
        raise UsageError(f"{what} {p} is not writable (permission denied or a read-only file system)")
    return p


def check_results_dir(results_dir: Path) -> None:
    """The results folder is (or can be made) a writable folder; names the path and the cause.

    Parameters
    ----------
    results_dir : Path
        The results folder.
    """
    check_writable_folder(results_dir, "results folder", hint="give --results-dir a folder")


def _located(exc: ConfigError, loaded: LoadedScenario) -> ConfigError:
    """The error prefixed with where the key it names was set (``--set k=v`` as typed, or file:line)."""
    head = exc.message.split(": ", 1)[0]
    if " " in head or "." not in head:
        return exc
    where = loaded.origin(head)
    if where is None or exc.message.startswith(where):
        return exc
    exc.message = f"{where}: {exc.message}"
    exc.args = (exc.message, *exc.args[1:])
    return exc


def preflight(loaded: LoadedScenario, command: str, results_dir: Path | None = None,
              robustness: bool = False) -> None:
    """Run every check of the module docstring for ``command`` (``synth``, ``simulate``, ...).

    Parameters
    ----------
    loaded : LoadedScenario
        The loaded scenario; its input files are hashed into ``loaded.inputs``.
    command : str
        The CLI command.
    results_dir : Path, optional
        The results folder to check.
    robustness : bool
        ``compare --robustness``: check the robustness cases too (:func:`check_robustness`).

    Raises
    ------
    ConfigError, UsageError
        (exit 2) the first problem found; nothing has been written.
    """
    sc = loaded.scenario
    try:
        check_vehicle(sc)
        check_nominal(sc)
        check_timing(sc)
        check_weights(sc)
        check_profiles(sc, command)
        if command == "export-fmu":
            check_export_tools()
        if robustness:
            check_robustness(sc)
    except ConfigError as exc:
        raise _located(exc, loaded) from None
    loaded.inputs = collect(loaded)
    if results_dir is not None:
        check_results_dir(results_dir)
