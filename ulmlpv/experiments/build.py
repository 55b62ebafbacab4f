"""From a validated scenario to library objects: vehicle, nominal model, design specs, controllers, profiles.

Pure functions of (scenario, upstream artefacts); the stages in :mod:`.stages` call
them and take care of caching. Every scenario-level inconsistency that the schema
cannot see alone (a filter faster than the sample time, alpha outside its scheduled
range, ...) is a :class:`~ulmlpv.errors.ConfigError` naming the keys.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ulmlpv.errors import ConfigError

CONTROLLERS = ("lpv_ulm", "lpv_only", "lpv_ff", "lpv_2dof", "ip", "lpv_only_untuned")
DESCRIPTIONS = {
    "lpv_ulm": "LPV + error-based ULM (synthesised on the extended plant)",
    "lpv_only": "LPV-only (no ULM: the paper's baseline)",
    "lpv_ff": "LPV-only + nominal feedforward u_nomref",
    "lpv_2dof": "2-DOF LPV measuring v_ref - v_m and a_ref - a_m, + nominal feedforward u_nomref",
    "ip": "Fliess-Join iPI (no LPV part, no nominal model)",
    "lpv_only_untuned": "LPV-only with LPV+ULM's weights (untuned, the earlier baseline)",
}
#: The synthesis (design structure) each controller runs on.
DESIGN_OF = {"lpv_ulm": "lpv_ulm", "lpv_only": "lpv_only", "lpv_ff": "lpv_only", "lpv_2dof": "lpv_2dof",
             "lpv_only_untuned": "lpv_only"}


# ----------------------------------------------------------------------------- vehicle
def build_vehicle(sc, seed: int = 0, sensed: bool = True, **preset_overrides):
    """The truth plant of the scenario (built-in preset, or the user's ``module:Class``).

    A user plant gets the scenario's payload and road as constructor keywords it declares
    (:func:`user_plant_kwargs`) and, with ``sensed``, the sensor chain around its
    measurements (:class:`~ulmlpv.vehicle.sensed.SensedPlant`, noise seeded by ``seed``);
    the identification bench uses it unsensed. ``preset_overrides`` (nested ``section__key``
    paths of :mod:`ulmlpv.vehicle.presets`) change the built-in preset further, e.g.
    ``brakes__max_torque_nm`` for a brake-fade case.
    """
    v = sc.vehicle
    if v.plant:
        from ulmlpv.vehicle.interface import GuardedPlant, load_plant_class
        from ulmlpv.vehicle.sensed import SensedPlant

        cls = load_plant_class(v.plant)
        kwargs = user_plant_kwargs(sc, cls)
        try:
            plant = GuardedPlant(cls(**kwargs), v.plant)  # its faults are named as the user's (exit 3)
        except Exception as exc:  # user code: report, do not crash
            raise ConfigError(f"vehicle.plant: {v.plant}() failed: {type(exc).__name__}: {exc}") from None
        if not sensed:
            return plant
        s = v.sensors
        return SensedPlant(plant, s.speed_noise_std, s.accel_noise_std, s.speed_quantum, s.accel_quantum,
                           s.delay_s, seed=seed)
    from ulmlpv.vehicle import Vehicle, presets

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
    """
    import inspect

    from ulmlpv.config.schema import VehicleConfig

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
    """One line naming the truth plant actually used (for reports)."""
    v = sc.vehicle
    s = v.sensors
    sensors = (f"sensors: speed noise {s.speed_noise_std} m/s, acceleration noise {s.accel_noise_std} m/s^2, "
               f"quantum {s.speed_quantum} m/s / {s.accel_quantum} m/s^2, delay {s.delay_s} s")
    if v.plant:
        from ulmlpv.vehicle.interface import load_plant_class

        try:
            passed = user_plant_kwargs(sc, load_plant_class(v.plant))
        except ConfigError:
            passed = {}
        given = ", ".join(f"{k} = {val:g}" for k, val in passed.items()) or "none (it declares none)"
        return f"user plant `{v.plant}` (constructor keywords passed: {given}); {sensors} (applied by ulmlpv)"
    return (f"built-in vehicle preset `{v.preset}`, payload {v.payload_kg:g} kg, grade {v.road.grade_pct:g} %, "
            f"wind {v.road.wind_mps:g} m/s, mu {v.road.mu:g}; {sensors}")


def nominal_model(sc, vehicle=None, progress=None):
    """Identify the nominal model on the truth plant (any plant: the bench of
    :mod:`ulmlpv.vehicle.identification`), or read it from ``nominal.file``.

    ``progress(done, total)`` is called as the bench's test points complete.
    """
    from ulmlpv.vehicle.nominal import NominalModel

    n = sc.nominal
    if n.source == "config":
        p = Path(n.file)
        if not p.is_file():
            raise ConfigError(f"nominal.file: {p} not found")
        nm = NominalModel.load(p)
    else:
        from ulmlpv.vehicle.identification import identify_nominal

        plant = vehicle or build_vehicle(sc, sensed=False)
        nm = identify_nominal(plant, include_rolling=n.include_rolling_resistance, mass=n.mass_kg,
                              progress=progress)
    if n.actuator_T is not None:
        nm.T = float(n.actuator_T)
    if n.mass_kg is not None:
        nm.mass = float(n.mass_kg)
    return nm


# ----------------------------------------------------------------------------- design
def gain_box(sc, nm) -> tuple[float, float]:
    """The box of b (N per % pedal): throttle and brake gains over the design speed range."""
    lo_v, hi_v = sc.design.speed_range
    r = nm.gain_ranges(lo_v, hi_v, sc.nominal.gain_kind, u_min=sc.nominal.gain_floor_pct)
    lo = min(r["A_t"][0], r["A_b"][0])
    hi = max(r["A_t"][1], r["A_b"][1])
    # a slope characteristic can be flat (gain ~ 0): the plant would lose its input there
    lo = max(lo, 0.05 * hi)
    return float(lo), float(hi)


def design_specs(sc, nm) -> dict:
    """DesignSpec of the LPV+ULM, LPV-only and 2-DOF LPV designs (same weights and box; the
    2-DOF design measures a_ref - a_m as well)."""
    from ulmlpv.design.generalised import UlmSetup, Weights
    from ulmlpv.design.lpv import DesignSpec
    from ulmlpv.ulm.extended import DesignModel

    h = sc.simulation.controller_dt
    k_drag = 0.5 * nm.rho_air * nm.c_d * nm.area
    model = DesignModel(nm.mass, k_drag, nm.T)
    weights = Weights.from_config(sc.design.weights)
    u = sc.ulm
    ulm = UlmSetup(u.alpha, u.form, u.filter.kind, u.filter.tau, h, u.alpha_gain_ratio, u.filter.T,
                   acceleration_mode(u))
    pr = sc.synthesis.pole_region
    common = dict(
        model=model, weights=weights, tau_in=sc.design.input_filter_tau, b_range=gain_box(sc, nm),
        speed_range=tuple(sc.design.speed_range), h=h,
        r_max=pr.max_modulus, alpha_min=pr.min_decay or None, zeta_min=pr.min_damping or None,
        gamma_backoff=sc.synthesis.gamma_backoff, grid_points=sc.synthesis.grid_points,
    )
    return {
        "lpv_ulm": DesignSpec(ulm=ulm, alpha_range=tuple(u.alpha_range) if u.schedule_alpha else None, **common),
        "lpv_only": DesignSpec(ulm=None, **common),
        "lpv_2dof": DesignSpec(ulm=None, measure_accel=True, **common),
    }


def synthesis_options(sc) -> dict:
    t = sc.synthesis.tolerance
    opts = {"tolerances": {"tol_gap_abs": t, "tol_gap_rel": t, "tol_feas": t}}
    if sc.synthesis.lyapunov_bound is not None:
        opts["lyap_bound"] = sc.synthesis.lyapunov_bound
    return opts


# ----------------------------------------------------------------------------- run time
def acceleration_mode(u) -> str:
    """The ULM's acceleration signal: "raw" a_m, "filtered" a_m through G, or "estimated" G_f[v_m]."""
    if u.acceleration == "estimated":
        return "estimated"
    return "filtered" if u.filter.acceleration else "raw"


def ulm_filter(sc):
    """The scenario's filter G (:class:`ulmlpv.ulm.filters.UlmFilter`) at the controller sample time."""
    from ulmlpv.ulm.filters import UlmFilter

    f = sc.ulm.filter
    return UlmFilter(f.kind, f.tau, f.T, sc.simulation.controller_dt)


def gain_tables(nm, kind: str):
    from ulmlpv.design.scheduled import GainTables

    U, V = np.meshgrid(nm.u_t, nm.v, indexing="ij")
    return GainTables(
        pedal=nm.u_t.copy(), speed=nm.v.copy(), throttle=np.asarray(nm.throttle_gain(U, V, kind), float),
        brake_pedal=nm.u_b.copy(), brake=np.asarray(nm.brake_gain(nm.u_b, kind), float),
    )


class _NomRef:
    """u_nomref(profile) for the kernel controllers (picklable)."""

    def __init__(self, nm):
        self.nm = nm

    def __call__(self, prof):
        return self.nm.u_nomref(prof.v, prof.a, prof.jerk)


def runtime_controllers(sc, designs: dict, nm, names=None) -> dict:
    """The kernel controllers of the comparison, by name (see :data:`CONTROLLERS`).

    ``designs`` maps a controller name (a tuned baseline has its own synthesis) or a
    design name (:data:`DESIGN_OF`) to its DesignResult; the controller's own entry wins.
    Each is built by :func:`ulmlpv.design.runtime.runtime_controller`, which takes h and
    alpha from the design (a scheduled alpha: checks ``ulm.alpha`` against its range).
    """
    from ulmlpv.design.runtime import UlmRuntime, runtime_controller
    from ulmlpv.ulm.filters import lag_pole

    names = list(names or CONTROLLERS)
    u = sc.ulm
    phi = lag_pole(sc.simulation.controller_dt, u.filter.kind, u.filter.tau) if u.filter.kind != "paper" else 0.0
    ulm = UlmRuntime(form=u.form, phi=phi, filter=ulm_filter(sc).discrete(), acceleration=acceleration_mode(u),
                     shift_hold=u.shift_hold_s, alpha_gain_ratio=u.alpha_gain_ratio,
                     mass=nm.mass if u.alpha_gain_ratio is not None else 0.0)
    tables = gain_tables(nm, sc.nominal.gain_kind)
    common = dict(band=sc.design.brake_hysteresis_pct, u_floor=sc.nominal.gain_floor_pct)
    nomref = _NomRef(nm)
    out = {}
    for name in names:
        if name == "lpv_ulm":
            out[name] = runtime_controller(designs["lpv_ulm"], tables, ulm=ulm, alpha=u.alpha, name=name,
                                           u_nomref=nomref, **common)
        elif name in ("lpv_only", "lpv_ff", "lpv_2dof", "lpv_only_untuned"):
            d = designs[name] if name in designs else designs[DESIGN_OF[name]]
            ff = name in ("lpv_ff", "lpv_2dof")
            out[name] = runtime_controller(d, tables, name=name, add_ff=ff, u_nomref=nomref if ff else None, **common)
        elif name == "ip":
            out[name] = ip_controller(sc, tables, ulm)
        else:
            raise ConfigError(f"unknown controller {name!r}; known: {', '.join(CONTROLLERS)}")
    return out


def ip_controller(sc, tables, ulm):
    """Fliess-Join iPI: u = G[u] + (a_ref - a_m + K_P e + K_I int e) / alpha, no nominal model.

    The same kernel with the ULM on (form "disturbance", u_nomref = 0, so the law is
    exactly the original iP one; alpha fixed, the gain tables' default floor) and a
    one-state PI as the "LPV" part (:func:`ulmlpv.design.runtime.ip_design`). ``ulm`` is the
    scenario's :class:`ulmlpv.design.runtime.UlmRuntime`.
    """
    from dataclasses import replace

    from ulmlpv.design.runtime import ip_design, runtime_controller

    u = sc.ulm
    ip_ulm = replace(ulm, form="disturbance", alpha_gain_ratio=None, mass=0.0)
    return runtime_controller(ip_design(u.ip_kp, u.ip_ki, u.alpha, sc.simulation.controller_dt), tables, ulm=ip_ulm,
                              band=sc.design.brake_hysteresis_pct)


# ----------------------------------------------------------------------------- profiles
def profile_specs(sc, count: int | None = None, cycle_repeats: int = 1) -> list[tuple]:
    """What to run on, with the seeds of each run.

    ``("random", index, profile_seed, noise_seed)`` for the seeded random profiles and
    ``("file", path, noise_seed)`` for drive cycles; with ``cycle_repeats`` r > 1 each cycle
    runs r times, ``("file", path, repeat, noise_seed)``, each repeat with its own noise seed
    (the first repeat's seed is the one a single run gets). Seeds come from the root seed by
    position (:func:`~ulmlpv.experiments.parallel.run_seeds`); a run's noise seed is a child
    of its own seed, so the profile and the noise are independent streams, and every
    controller of a comparison sees the same profile and the same noise.
    """
    from ulmlpv.experiments.parallel import run_seeds

    n = sc.simulation.random.count if count is None else count
    files = list(sc.simulation.files)
    seeds = run_seeds(sc.seed, n + len(files))
    specs = [("random", i, s, run_seeds(s, 1)[0]) for i, s in enumerate(seeds[:n])]
    if cycle_repeats <= 1:
        specs += [("file", f, run_seeds(s, 1)[0]) for f, s in zip(files, seeds[n:])]
    else:
        specs += [("file", f, j, z) for f, s in zip(files, seeds[n:])
                  for j, z in enumerate(run_seeds(s, cycle_repeats))]
    if not specs:
        raise ConfigError("no profiles: no random profiles requested and simulation.files is empty")
    return specs


def noise_seed(spec) -> int:
    return int(spec[-1])


def make_profile(sc, spec):
    from ulmlpv.simulation.profiles import drive_cycle, random_profile

    h = sc.simulation.controller_dt
    if spec[0] == "random":
        r = sc.simulation.random
        return random_profile(spec[2], duration=r.duration_s, dt=h, v_min=r.v_min, v_max=r.v_max, a_max=r.a_max,
                              jerk_max=r.jerk_max, hold_min=r.hold_min_s, hold_max=r.hold_max_s,
                              name=f"random-{spec[1]}")
    return drive_cycle(spec[1], dt=h)
