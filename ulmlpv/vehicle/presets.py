"""Vehicle parameter presets: discovery, loading, overrides, validation.

A preset is a YAML file in ``ulmlpv/data/vehicles/`` (figures and their basis in the
``SOURCES.md`` beside them). :func:`load_preset` returns the validated nested dict;
:func:`ulmlpv.vehicle.Vehicle.from_preset` packs it for the kernel.

Overrides (keyword arguments) are either

* a flat alias: ``payload_kg``, ``mass_kg``, ``mu`` (road friction scale, multiplies the
  tyre's peak friction), ``speed_noise_std``, ``accel_noise_std``, ``speed_quantum``,
  ``accel_quantum``, ``delay_s`` (sensor delay), ``grade_pct``, ``wind_mps`` (head wind +),
  ``gear_lock`` (0 = automatic), ``seed`` (sensor-noise RNG of the Python wrapper);
* or a nested path with ``__``: ``engine__idle_rpm=800``, ``tyre__mu=0.8``.

Unknown keys, non-numeric or out-of-range values raise :class:`~ulmlpv.errors.ConfigError`.
"""

from __future__ import annotations

import copy
import functools
import math
from importlib import resources
from pathlib import Path

import numpy as np
import yaml

from ulmlpv.errors import ConfigError
from ulmlpv.vehicle.gearbox import check_schedule, schedule_tables

# alias -> nested path (None: handled by the Vehicle wrapper, not part of the preset)
_ALIASES = {
    "payload_kg": ("body", "payload_kg"),
    "mass_kg": ("body", "mass_kg"),
    "speed_noise_std": ("sensors", "speed_noise_std"),
    "accel_noise_std": ("sensors", "accel_noise_std"),
    "speed_quantum": ("sensors", "speed_quantum"),
    "accel_quantum": ("sensors", "accel_quantum"),
    "delay_s": ("sensors", "delay_s"),
}
WRAPPER_KEYS = ("mu", "grade_pct", "wind_mps", "gear_lock", "seed")

# (path, lo, hi) for scalars that must lie in a physical range
_RANGES = [
    (("body", "mass_kg"), 100.0, 1.0e5),
    (("body", "payload_kg"), 0.0, 5.0e4),
    (("body", "wheelbase_m"), 1.0, 10.0),
    (("body", "front_static_share"), 0.05, 0.95),
    (("body", "cg_height_m"), 0.1, 3.0),
    (("body", "speed_limiter_kmh"), 0.0, 500.0),
    (("aero", "c_d"), 0.05, 2.0),
    (("aero", "area_m2"), 0.3, 20.0),
    (("aero", "rho_air"), 0.5, 1.6),
    (("rolling", "crr0"), 0.0, 0.1),
    (("rolling", "crr2_s2pm2"), 0.0, 1.0e-3),
    (("engine", "idle_rpm"), 300.0, 2000.0),
    (("engine", "rev_limit_rpm"), 1500.0, 20000.0),
    (("engine", "rev_limit_band_rpm"), 0.0, 2000.0),
    (("engine", "inertia_kgm2"), 0.01, 10.0),
    (("engine", "torque_lag_s"), 0.0, 5.0),
    (("engine", "idle_gain_nm_per_rads"), 0.0, 100.0),
    (("engine", "idle_torque_max_nm"), 0.0, 2000.0),
    (("torque_converter", "stall_rpm"), 500.0, 6000.0),
    (("torque_converter", "stall_torque_nm"), 10.0, 5000.0),
    (("torque_converter", "overrun_factor"), 0.0, 5.0),
    (("torque_converter", "turbine_inertia_kgm2"), 0.0, 5.0),
    (("torque_converter", "lockup", "min_gear"), 1.0, 20.0),
    (("torque_converter", "lockup", "capacity_nm"), 0.0, 1.0e4),
    (("torque_converter", "lockup", "slip_rads"), 0.1, 200.0),
    (("torque_converter", "lockup", "engage_s"), 0.0, 10.0),
    (("torque_converter", "lockup", "release_s"), 0.0, 10.0),
    (("gearbox", "shift_time_s"), 0.0, 5.0),
    (("gearbox", "torque_dip"), 0.0, 1.0),
    (("gearbox", "min_interval_s"), 0.0, 60.0),
    (("gearbox", "tcu_pedal_lag_s"), 0.0, 10.0),
    (("driveline", "final_drive"), 0.5, 20.0),
    (("driveline", "efficiency"), 0.3, 1.0),
    (("driveline", "front_drive_share"), 0.0, 1.0),
    (("brakes", "max_torque_nm"), 0.0, 1.0e5),
    (("brakes", "front_share"), 0.0, 1.0),
    (("brakes", "dead_time_s"), 0.0, 0.25),
    (("brakes", "lag_s"), 0.0, 5.0),
    (("brakes", "abs_margin"), 0.1, 1.0),
    (("brakes", "standstill_rads"), 0.01, 10.0),
    (("tyre", "radius_m"), 0.1, 2.0),
    (("tyre", "mu"), 0.05, 2.5),
    (("tyre", "B"), 1.0, 50.0),
    (("tyre", "C"), 0.5, 3.0),
    (("tyre", "E"), -5.0, 1.0),
    (("tyre", "wheel_inertia_kgm2"), 0.05, 50.0),
    (("tyre", "low_speed_ms"), 0.01, 5.0),
    (("sensors", "speed_noise_std"), 0.0, 10.0),
    (("sensors", "accel_noise_std"), 0.0, 50.0),
    (("sensors", "speed_quantum"), 0.0, 1.0),
    (("sensors", "accel_quantum"), 0.0, 1.0),
    (("sensors", "delay_s"), 0.0, 0.25),
]


def _data_dir() -> Path:
    return Path(str(resources.files("ulmlpv") / "data" / "vehicles"))


def presets() -> list[str]:
    """Names of the shipped vehicle presets (sorted)."""
    return sorted(p.stem for p in _data_dir().glob("*.yaml"))


def preset_path(name: str) -> Path:
    """Path of preset ``name``; ConfigError listing the known names if there is none."""
    path = _data_dir() / f"{name}.yaml"
    if not path.is_file():
        raise ConfigError(f"unknown vehicle preset {name!r}", hint=f"known presets: {', '.join(presets())}")
    return path


def _get(cfg, path):
    node = cfg
    for k in path:
        if not isinstance(node, dict) or k not in node:
            raise ConfigError(f"vehicle parameter {'.'.join(path)} is missing")
        node = node[k]
    return node


def _set(cfg, path, value, where):
    node = cfg
    for k in path[:-1]:
        if not isinstance(node, dict) or k not in node:
            raise ConfigError(f"unknown vehicle parameter {where!r}")
        node = node[k]
    if not isinstance(node, dict) or path[-1] not in node:
        raise ConfigError(f"unknown vehicle parameter {where!r}", hint="see the preset YAML for the keys")
    node[path[-1]] = value


def _number(value, where) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"vehicle parameter {where} must be a number, got {value!r}")
    if not math.isfinite(value):
        raise ConfigError(f"vehicle parameter {where} must be finite, got {value!r}")
    return float(value)


def _vector(value, where, min_len=2, increasing=False) -> np.ndarray:
    if not isinstance(value, (list, tuple)) or len(value) < min_len:
        raise ConfigError(f"vehicle parameter {where} must be a list of at least {min_len} numbers")
    arr = np.array([_number(v, f"{where}[{i}]") for i, v in enumerate(value)])
    if increasing and np.any(np.diff(arr) <= 0):
        raise ConfigError(f"vehicle parameter {where} must be strictly increasing, got {list(value)}")
    return arr


def apply_overrides(cfg: dict, overrides: dict) -> dict:
    """Copy of ``cfg`` with preset-level overrides applied (wrapper keys are ignored here)."""
    out = copy.deepcopy(cfg)
    for key, value in overrides.items():
        if key in WRAPPER_KEYS:
            continue
        if key in _ALIASES:
            path = _ALIASES[key]
        elif "__" in key:
            path = tuple(key.split("__"))
        else:
            raise ConfigError(
                f"unknown vehicle override {key!r}",
                hint="use an alias (" + ", ".join(sorted([*_ALIASES, *WRAPPER_KEYS])) + ") or section__key",
            )
        _set(out, path, value, ".".join(path))
    return out


def validate(cfg: dict, where: str = "preset") -> dict:
    """Check a preset dict (ranges, table shapes, shift schedule); return it unchanged.

    Parameters
    ----------
    cfg : dict
        Nested preset (:func:`load_preset` layout).
    where : str
        What the messages call it (e.g. ``vehicle 'sedan'``).

    Raises
    ------
    ConfigError
        A value out of range, a malformed table or an inconsistent shift schedule.
    """
    for path, lo, hi in _RANGES:
        val = _number(_get(cfg, path), ".".join(path))
        if not lo <= val <= hi:
            raise ConfigError(f"{where}: vehicle parameter {'.'.join(path)} = {val:g} outside [{lo:g}, {hi:g}]")
    eng = cfg["engine"]
    rpm = _vector(_get(cfg, ("engine", "full_load", "rpm")), "engine.full_load.rpm", increasing=True)
    tq = _vector(_get(cfg, ("engine", "full_load", "torque_nm")), "engine.full_load.torque_nm")
    if len(rpm) != len(tq) or len(rpm) > 24 or np.any(tq < 0):
        raise ConfigError("engine.full_load: rpm and torque_nm need the same length (<= 24), torque >= 0")
    for k in ("c0_nm", "c1_nm_per_rads", "c2_nm_per_rads2"):
        if _number(_get(cfg, ("engine", "friction", k)), f"engine.friction.{k}") < 0:
            raise ConfigError(f"engine.friction.{k} must be >= 0")
    pm = eng["pedal_map"]
    ped = _vector(pm.get("pedal_pct"), "engine.pedal_map.pedal_pct", increasing=True)
    prpm = _vector(pm.get("rpm"), "engine.pedal_map.rpm", min_len=1, increasing=True)
    try:
        frac = np.array(pm["fraction"], dtype=float)
    except (TypeError, ValueError, KeyError):
        raise ConfigError("engine.pedal_map.fraction must be a pedal x rpm table of numbers") from None
    if frac.shape != (len(ped), len(prpm)) or len(ped) > 16 or len(prpm) > 8:
        raise ConfigError(
            f"engine.pedal_map.fraction must have shape ({len(ped)}, {len(prpm)}) (<= 16 x 8), got {frac.shape}"
        )
    if np.any(np.diff(frac, axis=0) < 0) or frac.min() < 0 or frac.max() > 1:
        raise ConfigError("engine.pedal_map.fraction must rise with pedal and stay within [0, 1]")
    if ped[0] != 0 or ped[-1] != 100:
        raise ConfigError("engine.pedal_map.pedal_pct must run from 0 to 100")
    if eng["rev_limit_rpm"] <= eng["idle_rpm"] * 1.5:
        raise ConfigError("engine.rev_limit_rpm must be well above idle_rpm")
    tc = cfg["torque_converter"]
    sr = _vector(tc.get("speed_ratio"), "torque_converter.speed_ratio", increasing=True)
    tr = _vector(tc.get("torque_ratio"), "torque_converter.torque_ratio")
    cs = _vector(tc.get("capacity_shape"), "torque_converter.capacity_shape")
    if not (len(sr) == len(tr) == len(cs) <= 16) or sr[0] != 0 or sr[-1] != 1 or cs[-1] != 0 or np.any(cs < 0):
        raise ConfigError(
            "torque_converter: speed_ratio (0..1), torque_ratio, capacity_shape need equal length <= 16, "
            "capacity_shape >= 0 ending at 0"
        )
    gb = cfg["gearbox"]
    ratios = _vector(gb.get("ratios"), "gearbox.ratios", min_len=1)
    if len(ratios) > 12 or np.any(np.diff(ratios) >= 0) or ratios[-1] <= 0:
        raise ConfigError("gearbox.ratios must be positive and strictly decreasing (<= 12 gears)")
    if int(tc["lockup"]["min_gear"]) > len(ratios):
        raise ConfigError("torque_converter.lockup.min_gear exceeds the number of gears")
    if tc["lockup"]["off_kmh"] >= tc["lockup"]["on_kmh"]:
        raise ConfigError("torque_converter.lockup.off_kmh must be below on_kmh (hysteresis)")
    sch = gb["schedule"]
    sped = _vector(sch.get("pedal_pct"), "gearbox.schedule.pedal_pct", min_len=1, increasing=True)
    if len(sped) > 12:
        raise ConfigError("gearbox.schedule: at most 12 pedal breakpoints")
    for k in ("upshift_rpm", "downshift_rpm"):
        arr = np.array(sch.get(k), dtype=float) if isinstance(sch.get(k), list) else None
        if arr is None or arr.shape[-1] != len(sped) or arr.ndim > 2 or (arr.ndim == 2 and arr.shape[0] != len(ratios)):
            raise ConfigError(f"gearbox.schedule.{k} must have one entry per pedal breakpoint (or one row per gear)")

    up, dn = schedule_tables(
        ratios, cfg["driveline"]["final_drive"], cfg["tyre"]["radius_m"], sped,
        sch["upshift_rpm"], sch["downshift_rpm"],
    )
    check_schedule(up, dn, sped, where=f"{where}: gearbox.schedule")
    bp = cfg["brakes"]["pedal_map"]
    bped = _vector(bp.get("pedal_pct"), "brakes.pedal_map.pedal_pct", increasing=True)
    bpr = _vector(bp.get("pressure_frac"), "brakes.pedal_map.pressure_frac")
    if len(bped) != len(bpr) or len(bped) > 16 or np.any(np.diff(bpr) < 0) or bpr[0] != 0 or bpr[-1] > 1.0:
        raise ConfigError("brakes.pedal_map: equal lengths <= 16, pressure_frac rising from 0 to <= 1")
    return cfg


def load_preset(name: str, **overrides) -> dict:
    """Validated nested parameter dict of preset ``name`` with ``overrides`` applied."""
    path = preset_path(name)
    cfg = copy.deepcopy(_parse_preset(path.read_text(), str(path)))
    cfg = apply_overrides(cfg, overrides)
    return validate(cfg, where=f"preset {name!r}")


@functools.lru_cache(maxsize=16)
def _parse_preset(text: str, where: str) -> dict:
    """Parsed preset text, kept per content: every run of a stage builds its vehicle, and
    parsing the YAML took a fifth of a 120 s run."""

    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:  # a shipped file: this is a packaging bug, but say where
        raise ConfigError(f"{where}: not valid YAML: {exc}") from None
