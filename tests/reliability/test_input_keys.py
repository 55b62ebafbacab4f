"""Every file a stage reads enters its key by content; one rule for relative paths."""

import json
import os

from conftest import ROOT, run_cli
from userplant import env, scenario, write_plant

from ulmlpv.config.loader import load_scenario
from ulmlpv.experiments.cache import cache_key
from ulmlpv.experiments.stages import stage_config

SCEN = ROOT / "tests" / "data" / "ip_only.yaml"


def _csv(path, speeds):
    path.write_text("t_s,v_kmh\n" + "".join(f"{i},{v}\n" for i, v in enumerate(speeds)))
    return path


def _key(loaded, stage="simulate"):
    return cache_key(stage, stage_config(loaded, stage))


def test_editing_a_profile_csv_changes_the_key(tmp_path):
    f = _csv(tmp_path / "cycle.csv", [0, 10, 20, 20, 10, 0])
    before = _key(load_scenario(SCEN, [f"simulation.files=[{f}]"]))
    _csv(f, [0, 10, 30, 30, 10, 0])
    after = _key(load_scenario(SCEN, [f"simulation.files=[{f}]"]))
    assert before != after
    # the same bytes at another path are the same input (content, not name)... of the same name
    other = tmp_path / "sub"
    other.mkdir()
    _csv(other / "cycle.csv", [0, 10, 30, 30, 10, 0])
    assert _key(load_scenario(SCEN, [f"simulation.files=[{other / 'cycle.csv'}]"])) == after


def test_nominal_file_content_enters_every_key(tmp_path):
    nom = tmp_path / "nominal.json"
    nom.write_text((ROOT / "tests" / "data" / "nominal_sedan.json").read_text())
    ov = ["nominal.source=config", f"nominal.file={nom}"]
    keys = {st: _key(load_scenario(SCEN, ov), st) for st in ("identify", "synth", "simulate")}
    data = json.loads(nom.read_text())
    data["mass"] = data["mass"] + 1.0
    nom.write_text(json.dumps(data))
    for st, k in keys.items():
        assert _key(load_scenario(SCEN, ov), st) != k, st


def test_relative_paths_resolve_against_the_scenario_file(tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    _csv(tmp_path / "a" / "cycle.csv", [0, 10, 20, 10, 0])
    _csv(tmp_path / "b" / "cycle.csv", [0, 30, 40, 30, 0])
    sc = tmp_path / "a" / "s.yaml"
    sc.write_text("extends: default\nsimulation:\n  files: [cycle.csv]\n")
    cwd = os.getcwd()
    try:
        os.chdir(tmp_path / "b")  # a file of the same name in the working directory must not be read
        loaded = load_scenario(sc)
    finally:
        os.chdir(cwd)
    assert loaded.scenario.simulation.files == [str(tmp_path / "a" / "cycle.csv")]
    # a --set path is relative to the working directory
    try:
        os.chdir(tmp_path / "b")
        loaded = load_scenario(sc, ["simulation.files=[cycle.csv]"])
    finally:
        os.chdir(cwd)
    assert loaded.scenario.simulation.files == [str(tmp_path / "b" / "cycle.csv")]


def test_user_plant_source_and_package_enter_the_key(tmp_path):
    pkg = write_plant(tmp_path, name="keyplant")
    (pkg / "tables.py").write_text("GAIN = 0.03\n")
    sc = scenario(tmp_path)
    sc.write_text(sc.read_text().replace("toyplant:Toy", "keyplant:Toy"))
    import sys

    from ulmlpv.experiments.preflight import preflight

    sys.path.insert(0, str(tmp_path))
    try:
        def key():
            for m in [m for m in sys.modules if m.startswith("keyplant")]:
                del sys.modules[m]
            loaded = load_scenario(sc)
            preflight(loaded, "simulate")
            rec = {r["role"] for r in loaded.inputs["plant"]} and [r["path"] for r in loaded.inputs["plant"]]
            assert str(pkg / "__init__.py") in rec and str(pkg / "tables.py") in rec
            return _key(loaded)

        k0 = key()
        (pkg / "tables.py").write_text("GAIN = 0.04\n")  # a module the plant's package holds
        k1 = key()
        (pkg / "__init__.py").write_text((pkg / "__init__.py").read_text() + "\n# edited\n")
        k2 = key()
    finally:
        sys.path.remove(str(tmp_path))
    assert len({k0, k1, k2}) == 3


def test_edited_profile_is_recomputed_and_the_record_lists_inputs(tmp_path):
    """End to end: the second run after an edit is a miss with other metrics (was a stale hit)."""
    write_plant(tmp_path)
    sc = scenario(tmp_path, count=0)
    f = _csv(tmp_path / "cycle.csv", [0, 4, 8, 12, 12, 12, 8, 4, 0])
    args = ("simulate", sc, "--profile", f, "--results-dir", tmp_path / "res", "--format", "json")
    first = run_cli(*args, env=env(tmp_path))
    assert first.returncode == 0, first.stderr
    _csv(f, [0, 4, 8, 12, 16, 16, 12, 8, 4, 0])
    second = run_cli(*args, env=env(tmp_path))
    assert second.returncode == 0, second.stderr
    a, b = json.loads(first.stdout), json.loads(second.stdout)
    sim = lambda out: next(s for s in out["stages"] if s["stage"] == "simulate")  # noqa: E731
    assert sim(b)["cache_hit"] is False and sim(a)["key"] != sim(b)["key"]
    assert a["runs"][0]["mae"] != b["runs"][0]["mae"]
    rec = json.loads(open(b["run_record"]).read())
    roles = {(r["role"], os.path.basename(r["path"])) for r in rec["inputs"]}
    assert {("scenario", "toy.yaml"), ("extends", "default.yaml"), ("profile", "cycle.csv"),
            ("nominal", "nominal_sedan.json"), ("plant", "__init__.py")} <= roles
    assert all(len(r["sha256"]) == 64 for r in rec["inputs"])
