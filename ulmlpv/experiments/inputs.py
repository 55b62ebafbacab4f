"""The input files of a scenario, by content: what enters the cache keys and the run record.

A stage's key covers every file the stage reads, by the sha256 of its bytes, never by
its name (DESIGN: a reproducibility tool whose cache can return stale results is worse
than no cache):

=================  ==========================================  ===================
role               files                                        keys it enters
=================  ==========================================  ===================
``profile``        each ``simulation.files`` / ``--profile``    simulate, compare,
                   CSV (and shipped cycles' data files)         tune-alpha
``nominal``        ``nominal.file`` (``source: config``)        every stage
``plant``          the user plant's module and every file of    every stage
                   its top-level package (``vehicle.plant``)
``scenario``,      the scenario and its ``extends:`` chain      (their values, once
``extends``                                                      merged: see below)
=================  ==========================================  ===================

The scenario and its ``extends:`` targets enter the keys through the values they set
(the validated, merged scenario), so a comment edit does not invalidate the cache;
they are listed in the run record with their sha256 like every other input. A profile
enters the key as its name (the stem, which names the run in the results) and its
sha256, so the same bytes at another path are a cache hit.
"""

from __future__ import annotations

import hashlib
import os
import sys
from pathlib import Path

from ulmlpv.config.schema import FmuPlantConfig
from ulmlpv.errors import ConfigError
from ulmlpv.io import open_regular
from ulmlpv.simulation.profiles import cycle_dir
from ulmlpv.vehicle.interface import load_plant_class

#: A plant's package larger than this is refused rather than hashed at every run.
MAX_PLANT_FILES = 20_000
MAX_PLANT_BYTES = 500_000_000


def file_digest(path: str | os.PathLike) -> tuple[str, int]:
    """(sha256 hex, size in bytes) of a file's content.

    Parameters
    ----------
    path : path-like
        The file.
    """
    h = hashlib.sha256()
    n = 0
    with open_regular(path) as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
            n += len(chunk)
    return h.hexdigest(), n


def _record(role: str, path: Path) -> dict:
    try:
        sha, size = file_digest(path)
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read ({exc.strerror or exc})") from None
    return {"role": role, "path": str(path), "sha256": sha, "bytes": size}


def profile_path(entry: str) -> Path:
    """The file behind a ``simulation.files`` entry (a CSV path or a shipped cycle name)."""
    if entry.lower().endswith(".csv"):
        return Path(entry)
    return cycle_dir() / f"{entry}.csv"


def plant_files(spec: str) -> list[Path]:
    """The files a user plant ``module:Class`` is made of: its module and, if the module is
    part of a package, every file under the top-level package's folder (``__pycache__`` and
    hidden folders skipped). The module must already be imported.

    Parameters
    ----------
    spec : str
        The ``vehicle.plant`` entry, ``module:Class``.
    """
    mod_name = spec.split(":", 1)[0]
    module = sys.modules.get(mod_name)
    if module is None or not getattr(module, "__file__", None):
        return []
    files = {Path(module.__file__).resolve()}
    top = sys.modules.get(mod_name.split(".", 1)[0])
    roots = list(getattr(top, "__path__", None) or [])  # empty for a plain top-level module
    for root in roots:
        for dirpath, dirnames, filenames in os.walk(root):
            dirnames[:] = sorted(d for d in dirnames if d != "__pycache__" and not d.startswith("."))
            for f in filenames:
                if not f.endswith((".pyc", ".pyo")):
                    files.add(Path(dirpath, f).resolve())
            if len(files) > MAX_PLANT_FILES:
                raise ConfigError(f"vehicle.plant: {spec}: its package {root} has more than {MAX_PLANT_FILES} files "
                                  "to hash for the cache key", hint="put the plant in a package of its own")
    return sorted(files)


def collect(loaded) -> dict[str, list[dict]]:
    """Every input file of a loaded scenario with its sha256: {role: [record, ...]}.

    A user plant's module is imported (if it is not yet) to find its files.
    """
    sc = loaded.scenario
    out: dict[str, list[dict]] = {"scenario": [], "extends": [], "profile": [], "nominal": [], "plant": []}
    for i, f in enumerate(loaded.files or [Path(loaded.path)]):
        out["scenario" if i == 0 else "extends"].append(_record("scenario" if i == 0 else "extends", Path(f)))
    for entry in sc.simulation.files:
        out["profile"].append(_record("profile", profile_path(entry)))
    if sc.nominal.source == "config" and sc.nominal.file:
        out["nominal"].append(_record("nominal", Path(sc.nominal.file)))
    if isinstance(sc.vehicle.plant, FmuPlantConfig):
        out["plant"].append(_record("plant", Path(sc.vehicle.plant.fmu)))
    elif sc.vehicle.plant:
        load_plant_class(sc.vehicle.plant)  # imported, so that its files can be found
        total = 0
        for f in plant_files(sc.vehicle.plant):
            rec = _record("plant", f)
            total += rec["bytes"]
            if total > MAX_PLANT_BYTES:
                raise ConfigError(f"vehicle.plant: {sc.vehicle.plant}: its package holds more than "
                                  f"{MAX_PLANT_BYTES // 1_000_000} MB to hash",
                                  hint="put the plant in a package of its own")
            out["plant"].append(rec)
    return out


def records(loaded) -> list[dict]:
    """The flat list of input files for the run record (computed once per loaded scenario)."""
    if not loaded.inputs:
        loaded.inputs = collect(loaded)
    return [r for recs in loaded.inputs.values() for r in recs]


def keyed(loaded, cfg: dict) -> dict:
    """``cfg`` (a stage's sections) with every file path replaced by the file's content hash.

    ``simulation.files`` -> [{name, sha256}], ``nominal.file`` -> {sha256}, and the user
    plant's files as one ``vehicle.plant_sha256`` over (path relative to the package, sha256).

    Parameters
    ----------
    loaded : LoadedScenario
        The loaded scenario (its input files hashed once, into ``loaded.inputs``).
    cfg : dict
        A stage's sections, as :func:`ulmlpv.config.loader.section` gives them.
    """
    if not loaded.inputs:
        loaded.inputs = collect(loaded)
    inp = loaded.inputs
    cfg = dict(cfg)
    if isinstance(cfg.get("simulation"), dict) and "files" in cfg["simulation"]:
        sim = dict(cfg["simulation"])
        sim["files"] = [{"name": Path(e).stem, "sha256": r["sha256"]}
                        for e, r in zip(loaded.scenario.simulation.files, inp["profile"])]
        cfg["simulation"] = sim
    if isinstance(cfg.get("nominal"), dict) and inp["nominal"]:
        cfg["nominal"] = {**cfg["nominal"], "file": {"sha256": inp["nominal"][0]["sha256"]}}
    if isinstance(cfg.get("vehicle"), dict) and inp["plant"]:
        root = os.path.commonpath([r["path"] for r in inp["plant"]]) if len(inp["plant"]) > 1 else ""
        h = hashlib.sha256()
        for r in inp["plant"]:
            h.update(os.path.relpath(r["path"], root).encode() if root else Path(r["path"]).name.encode())
            h.update(r["sha256"].encode())
        vehicle = {**cfg["vehicle"], "plant_sha256": h.hexdigest()}
        if isinstance(vehicle.get("plant"), dict):  # an FMU: by its content, not where it lies
            vehicle["plant"] = {k: v for k, v in vehicle["plant"].items() if k != "fmu"}
        cfg["vehicle"] = vehicle
    return cfg
