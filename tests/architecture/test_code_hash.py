"""Cache keys follow the code that makes each stage's files: a report-only edit re-synthesises nothing."""

import ast
import shutil

import pytest

from ulmlpv import codehash
from ulmlpv.experiments import cache
from ulmlpv.experiments.artefacts import STAGE_FILES


def test_the_import_graph_read_without_parsing_is_the_parsed_one():
    files = {codehash.module_of_file(f): f for f in sorted(codehash.PACKAGE_ROOT.rglob("*.py"))}
    graph = codehash._graph()
    for name, f in files.items():
        ref = set()
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                names = [f"{node.module}.{a.name}" for a in node.names] + [node.module]
            else:
                continue
            for n in names:
                m = codehash._resolve(n or "", files)
                while m:
                    ref.add(m)
                    m = m.rpartition(".")[0]
        parents, p = set(), name.rpartition(".")[0]
        while p:
            parents.add(p)
            p = p.rpartition(".")[0]
        assert (ref | parents) - {name} <= set(graph[name][1]), name


def test_every_stage_has_its_code():
    assert set(cache.STAGE_CODE) == set(STAGE_FILES)
    for stage in cache.STAGE_CODE:
        assert len(cache.stage_code_hash(stage)) == 64
    synth = codehash.closure(*cache.STAGE_CODE["synth"][:2])
    assert [m for m in synth if m.startswith("ulmlpv.report")] == ["ulmlpv.report.design_plot", "ulmlpv.report.mpl"]
    assert {"ulmlpv.synthesis.lmi", "ulmlpv.synthesis.verify", "ulmlpv.design.lpv", "ulmlpv.vehicle.identification",
            "ulmlpv.design.vehicle", "ulmlpv.vehicle.scenario", "ulmlpv.config.schema"} <= set(synth)
    assert "ulmlpv.report.compare" in codehash.closure(*cache.STAGE_CODE["compare"][:2])


@pytest.fixture
def package_copy(tmp_path, monkeypatch):
    """A copy of the package that the code hashes read instead of the installed one."""
    pkg = tmp_path / "ulmlpv"
    shutil.copytree(codehash.PACKAGE_ROOT, pkg, ignore=shutil.ignore_patterns("__pycache__", "*.nbi", "*.nbc"))
    monkeypatch.setattr(codehash, "PACKAGE_ROOT", pkg)
    codehash._graph.cache_clear()
    yield pkg
    codehash._graph.cache_clear()


def _hashes():
    codehash._graph.cache_clear()
    return {s: cache.stage_code_hash(s) for s in cache.STAGE_CODE}


#: The stages whose entries hold numbers (and the design plot) only.
NUMBERS = {"identify", "synth", "synth-lpv_only", "synth-lpv_2dof", "tune-eval", "export-fmu"}


@pytest.mark.parametrize("edit, changes, keeps", [
    ("report/compare.py", {"compare"}, NUMBERS | {"simulate"}),
    ("report/format.py", {"compare", "robustness"}, NUMBERS),
    ("report/figures.py", {"simulate", "compare", "tune-alpha", "tune-baseline"}, NUMBERS),
    ("cli/app.py", set(), set(cache.STAGE_CODE)),
    ("api.py", set(), set(cache.STAGE_CODE)),
    ("synthesis/lmi.py", set(cache.STAGE_CODE), set()),
    ("report/design_plot.py", {"synth", "synth-lpv_only", "synth-lpv_2dof"}, {"identify", "tune-eval", "export-fmu"}),
    ("export/c/ulmlpv_kernel.c", {"export-fmu"}, set(cache.STAGE_CODE) - {"export-fmu"}),
])
def test_an_edit_changes_the_keys_of_the_stages_whose_files_it_makes(package_copy, edit, changes, keeps):
    before = _hashes()
    with open(package_copy / edit, "a") as f:
        f.write("\n/* an edit */\n" if edit.endswith(".c") else "\n# an edit\n")
    after = _hashes()
    changed = {s for s in before if before[s] != after[s]}
    assert changes <= changed and not (keeps & changed), sorted(changed)
