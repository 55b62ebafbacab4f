"""Every compiled function of the package is cached under the package's source stamp, so an edit
of any file (say the controller kernel, which the closed loop carries compiled inside it) cannot
leave stale machine code in numba's cache."""

import ast
from pathlib import Path

import ulmlpv.jit as jit
from ulmlpv.design.scheduled import controller_kernel
from ulmlpv.simulation import closed_loop

ROOT = Path(jit.__file__).resolve().parent


def test_no_module_takes_njit_from_numba():
    offenders = []
    for f in sorted(ROOT.rglob("*.py")):
        if f.name == "jit.py" and f.parent == ROOT:
            continue
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module == "numba":
                if {a.name for a in node.names} & {"njit", "jit", "generated_jit"}:
                    offenders.append(str(f.relative_to(ROOT)))
    assert offenders == [], offenders


def test_package_functions_carry_the_package_stamp():
    for fn in (closed_loop._run_core, closed_loop._run_batch_parallel, controller_kernel):
        locator = fn._cache._impl.locator
        assert isinstance(locator, (jit.PackageInTreeLocator, jit.PackageUserWideLocator)), type(locator)
        assert locator.get_source_stamp() == jit.package_source_hash()


def test_functions_outside_the_package_keep_numba_s_own_locator(tmp_path):
    src = tmp_path / "elsewhere.py"
    src.write_text("def f(x):\n    return x + 1\n")
    ns: dict = {}
    exec(compile(src.read_text(), str(src), "exec"), ns)
    assert jit.PackageInTreeLocator.from_function(ns["f"], str(src)) is None
    assert jit.PackageUserWideLocator.from_function(ns["f"], str(src)) is None


def test_the_stamp_changes_with_any_source_file(tmp_path, monkeypatch):
    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "a.py").write_text("x = 1\n")
    (pkg / "sub" / "b.py").write_text("y = 2\n")
    monkeypatch.setattr(jit, "PACKAGE_ROOT", pkg)
    stamps = []
    for edit in (None, ("sub/b.py", "y = 3\n"), ("a.py", "x = 1\n# comment\n")):
        if edit:
            (pkg / edit[0]).write_text(edit[1])
        monkeypatch.setattr(jit, "_SOURCE_HASH", None)
        stamps.append(jit.package_source_hash())
    assert len(set(stamps)) == 3
