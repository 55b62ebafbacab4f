"""The truth plant and the nominal model of a scenario: the built-in vehicle, a user's Python
plant or an FMU, wrapped as the scenario says, and its identification.

Pure functions of the validated scenario; the stages (:mod:`ulmlpv.experiments.stages`) call
them and take care of caching. A scenario-level inconsistency the schema cannot see alone
(a user plant that does not accept the scenario's payload, ...) is a
:class:`~ulmlpv.errors.ConfigError` naming the keys.
"""

from __future__ import annotations

import inspect
import json
from pathlib import Path

from ulmlpv.config.schema import FmuPlantConfig, Scenario, VehicleConfig
from ulmlpv.errors import ConfigError
from ulmlpv.vehicle.bench import PlantBench
from ulmlpv.vehicle.fmu import FmuPlant
from ulmlpv.vehicle.identification import BENCH_DT, identify_nominal
from ulmlpv.vehicle.interface import GuardedPlant, check_sensors_once, load_plant_class, models_own_sensors
from ulmlpv.vehicle.nominal import NominalModel
from ulmlpv.vehicle.presets import presets
from ulmlpv.vehicle.sensed import SensedPlant
from ulmlpv.vehicle.vehicle import Vehicle

__all__ = ["build_vehicle", "user_plant_kwargs", "plant_description", "bench_points_task", "nominal_model",
           "PLANT_OPTIONS", "BENCH_TASKS_PER_WORKER"]


def build_vehicle(sc, seed: int = 0, sensed: bool = True, **preset_overrides):
    """The truth plant of the scenario (built-in preset, or the user's ``module:Class``).

    A user plant gets the scenario's payload and road as constructor keywords it declares
    (:func:`user_plant_kwargs`) and, with ``sensed``, the sensor chain around its
    measurements (:class:`~ulmlpv.vehicle.sensed.SensedPlant`, noise seeded by ``seed``);
    the identification bench uses it unsensed. ``preset_overrides`` (nested ``section__key``
    paths of :mod:`ulmlpv.vehicle.presets`) change the built-in preset further, e.g.
    ``brakes__max_torque_nm`` for a brake-fade case.

    Parameters
    ----------
    sc : Scenario
        The validated scenario.
    seed : int
        Seed of the sensor noise.
    sensed : bool
        Wrap a user plant in the scenario's sensor chain.
    preset_overrides : float
        Nested ``section__key`` values of the built-in preset (keywords).
    """
    v = sc.vehicle
    if isinstance(v.plant, FmuPlantConfig):
        fmu = GuardedPlant(FmuPlant(v.plant), v.plant.fmu, v.plant_timeout_s)  # its faults are the FMU's (exit 3)
        if not sensed or v.plant.models_sensors:  # the FMU's own sensors: ulmlpv adds none
            return fmu
        s = v.sensors
        return SensedPlant(fmu, s.speed_noise_std, s.accel_noise_std, s.speed_quantum, s.accel_quantum,
                           s.delay_s, seed=seed)
    if v.plant:
        cls = load_plant_class(v.plant)
        kwargs = user_plant_kwargs(sc, cls)
        try:
            plant = GuardedPlant(cls(**kwargs), v.plant, v.plant_timeout_s)  # its faults are the user's (exit 3)
        except BaseException as exc:  # user code, sys.exit() included: report, do not crash
            raise ConfigError(f"vehicle.plant: {v.plant}() failed: {type(exc).__name__}: {exc}") from None
        if not sensed or check_sensors_once(cls, v.plant, v.sensors):  # its own sensors: ulmlpv adds none
            return plant
        s = v.sensors
        return SensedPlant(plant, s.speed_noise_std, s.accel_noise_std, s.speed_quantum, s.accel_quantum,
                           s.delay_s, seed=seed)
    if v.preset not in presets():
        raise ConfigError(f"vehicle.preset: unknown preset {v.preset!r}", hint=f"known: {', '.join(presets())}")
    s = v.sensors
    return Vehicle.from_preset(
        v.preset,
        payload_kg=v.payload_kg,
        speed_noise_std=s.speed_noise_std,
        accel_noise_std=s.accel_noise_std,
        speed_quantum=s.speed_quantum,
        accel_quantum=s.accel_quantum,
        delay_s=s.delay_s,
        mu=v.road.mu,
        grade_pct=v.road.grade_pct,
        wind_mps=v.road.wind_mps,
        seed=seed,
        **preset_overrides,
    )


#: scenario values a user plant may accept, as constructor keywords of the same name
PLANT_OPTIONS = {"payload_kg": ("vehicle", "payload_kg"), "grade_pct": ("vehicle", "road", "grade_pct"),
                 "wind_mps": ("vehicle", "road", "wind_mps"), "mu": ("vehicle", "road", "mu")}


def user_plant_kwargs(sc, cls) -> dict:
    """The payload/road keywords of a user plant class: those its constructor declares.

    A value the class does not declare is refused (:class:`ConfigError` naming the key and
    the class) unless it has its default, so a scenario never silently loses its payload,
    grade, wind or friction.

    Parameters
    ----------
    sc : Scenario
        The validated scenario.
    cls : type
        The user plant class (``vehicle.plant``).
    """
    try:
        params = inspect.signature(cls).parameters
    except (TypeError, ValueError):
        params = {}
    var_kw = any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values())
    default = VehicleConfig()
    out = {}
    for name, path in PLANT_OPTIONS.items():
        value, ref = sc, default
        for k in path:
            value = getattr(value, k)
        for k in path[1:]:
            ref = getattr(ref, k)
        if name in params or var_kw:
            out[name] = float(value)
        elif value != ref:
            raise ConfigError(
                f"{'.'.join(path)} = {value:g}: plant {sc.vehicle.plant} does not accept {name} "
                f"({cls.__name__}() has no keyword argument {name!r})",
                hint=f"remove {'.'.join(path)} from the scenario, or give {cls.__name__}.__init__ a keyword "
                     f"argument {name} (see ulmlpv.vehicle.interface)",
            )
    return out


def plant_description(sc) -> str:
    """One line naming the truth plant actually used (for reports).

    Parameters
    ----------
    sc : Scenario
        The validated scenario.
    """
    v = sc.vehicle
    s = v.sensors
    sensors = (f"sensors: speed noise {s.speed_noise_std} m/s, acceleration noise {s.accel_noise_std} m/s^2, "
               f"quantum {s.speed_quantum} m/s / {s.accel_quantum} m/s^2, delay {s.delay_s} s")
    if isinstance(v.plant, FmuPlantConfig):
        own = "its own sensors (models_sensors)" if v.plant.models_sensors else f"{sensors} (applied by ulmlpv)"
        return f"FMU plant `{Path(v.plant.fmu).name}` (FMI 2.0 co-simulation); {own}"
    if v.plant:
        try:
            passed = user_plant_kwargs(sc, load_plant_class(v.plant))
        except ConfigError:
            passed = {}
        given = ", ".join(f"{k} = {val:g}" for k, val in passed.items()) or "none (it declares none)"
        try:
            own = models_own_sensors(load_plant_class(v.plant))
        except ConfigError:
            own = False
        measured = "its own sensors (models_sensors)" if own else f"{sensors} (applied by ulmlpv)"
        return f"user plant `{v.plant}` (constructor keywords passed: {given}); {measured}"
    return (f"built-in vehicle preset `{v.preset}`, payload {v.payload_kg:g} kg, grade {v.road.grade_pct:g} %, "
            f"wind {v.road.wind_mps:g} m/s, mu {v.road.mu:g}; {sensors}")


#: Bench points per task of a parallel identification (a few tasks per worker balance the load).
BENCH_TASKS_PER_WORKER = 4
_BENCH_PLANTS: dict[str, object] = {}


def bench_points_task(task: tuple) -> list[tuple[float, float, int]]:
    """Bench points on this process's own instance of the scenario's plant (a worker's share of
    :func:`nominal_model`'s map); module-level so that it runs in a worker process.

    Parameters
    ----------
    task : tuple
        (scenario as JSON data, plant step s, mass kg, [(v0, u)], hold steps, averaged steps).
    """
    sc_json, dt, mass, points, n_steps, n_avg = task
    key = json.dumps(sc_json, sort_keys=True)
    if key not in _BENCH_PLANTS:
        _BENCH_PLANTS.clear()  # one scenario at a time per worker
        _BENCH_PLANTS[key] = build_vehicle(Scenario.model_validate(sc_json), sensed=False)
    return PlantBench(_BENCH_PLANTS[key], mass, dt).points(points, n_steps, n_avg)


def nominal_model(sc, vehicle=None, progress=None, threads: int = 1, map_points=None):
    """Identify the nominal model on the truth plant (any plant: the bench of
    :mod:`ulmlpv.vehicle.identification`), or read it from ``nominal.file``.

    ``progress(done, total)`` is called as the bench's test points complete.

    Parameters
    ----------
    sc : Scenario
        The validated scenario.
    vehicle : plant, optional
        The plant to run the bench on (default: the scenario's, unsensed).
    progress : callable, optional
        ``progress(done, total)`` as the bench's test points complete.
    threads : int
        The built-in vehicle's bench points on this many threads (the same model on any number).
    map_points : callable, optional
        A user or FMU plant's bench points elsewhere (``identify_nominal``'s ``map_points``, e.g.
        :func:`bench_points_task` over worker processes); None: one after another, here.
    """
    n = sc.nominal
    if n.source == "config":
        p = Path(n.file)
        if not p.is_file():
            raise ConfigError(f"nominal.file: {p} not found")
        nm = NominalModel.load(p)
    else:
        plant = vehicle or build_vehicle(sc, sensed=False)
        # an FMU is stepped at the plant step it will run at (its communication step may be fixed)
        dt = sc.simulation.plant_dt if isinstance(sc.vehicle.plant, FmuPlantConfig) else BENCH_DT
        nm = identify_nominal(plant, include_rolling=n.include_rolling_resistance, mass=n.mass_kg,
                              progress=progress, dt=dt, threads=threads, map_points=map_points)
    if n.actuator_T is not None:
        nm.T = float(n.actuator_T)
    if n.mass_kg is not None:
        nm.mass = float(n.mass_kg)
    return nm
