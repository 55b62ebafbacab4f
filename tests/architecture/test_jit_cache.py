"""Every compiled function of the package is cached under the stamp of the code it can run (its
module and every package module that module imports), so an edit of the controller kernel, which
the closed loop carries compiled inside it, cannot leave stale machine code in numba's cache, and
an edit of a report recompiles nothing."""

import ast
from pathlib import Path

import ulmlpv.jit as jit
from ulmlpv import codehash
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


def test_package_functions_carry_the_stamp_of_the_code_they_can_run():
    for fn in (closed_loop._run_core, closed_loop._run_batch_parallel, controller_kernel):
        locator = fn._cache._impl.locator
        assert isinstance(locator, (jit.PackageInTreeLocator, jit.PackageUserWideLocator)), type(locator)
        module = codehash.module_of_file(fn.py_func.__code__.co_filename)
        assert locator.get_source_stamp() == codehash.code_hash([module])
    loop = codehash.closure(["ulmlpv.simulation.closed_loop"])
    assert {"ulmlpv.design.scheduled", "ulmlpv.vehicle.kernel", "ulmlpv.ulm.law"} <= set(loop)
    assert not [m for m in loop if m.startswith(("ulmlpv.report", "ulmlpv.cli", "ulmlpv.experiments"))]


def test_functions_outside_the_package_keep_numba_s_own_locator(tmp_path):
    src = tmp_path / "elsewhere.py"
    src.write_text("def f(x):\n    return x + 1\n")
    ns: dict = {}
    exec(compile(src.read_text(), str(src), "exec"), ns)
    assert jit.PackageInTreeLocator.from_function(ns["f"], str(src)) is None
    assert jit.PackageUserWideLocator.from_function(ns["f"], str(src)) is None


def test_the_stamp_follows_the_imports(tmp_path, monkeypatch):
    """An edit changes the stamp of every module that imports the edited one, and of no other."""
    pkg = tmp_path / "pkgx"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "sub" / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from pkgx.sub import b\n\nx = b.y\n")
    (pkg / "sub" / "b.py").write_text("y = 2\n")
    (pkg / "c.py").write_text("import math\n")
    monkeypatch.setattr(codehash, "PACKAGE_ROOT", pkg)

    def stamps():
        codehash._graph.cache_clear()
        return {m: codehash.code_hash([m]) for m in ("pkgx.a", "pkgx.sub.b", "pkgx.c")}

    before = stamps()
    (pkg / "sub" / "b.py").write_text("y = 3\n")
    after = stamps()
    codehash._graph.cache_clear()
    assert after["pkgx.a"] != before["pkgx.a"] and after["pkgx.sub.b"] != before["pkgx.sub.b"]
    assert after["pkgx.c"] == before["pkgx.c"]
