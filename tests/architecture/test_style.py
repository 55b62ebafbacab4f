"""One style, enforced: ruff, mypy on the numerical core, documented parameters, real package
docstrings, and design-note citations that resolve."""

from __future__ import annotations

import ast
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = ROOT / "ulmlpv"
DESIGN = ROOT / "docs" / "method.md"


def _tool(name: str) -> list[str]:
    exe = shutil.which(name, path=str(Path(sys.executable).parent)) or shutil.which(name)
    assert exe, f"{name} is not installed: install the test extra (pip install -e '.[test]')"
    return [exe]


def test_ruff_finds_nothing():
    r = subprocess.run([*_tool("ruff"), "check", "--no-cache", "ulmlpv", "tests", "benchmarks", "bootstrap.py"],
                       cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr


@pytest.mark.slow
def test_mypy_passes_on_synthesis_and_ulm():
    r = subprocess.run([*_tool("mypy"), "--cache-dir", str(ROOT / ".mypy_cache")], cwd=ROOT,
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr


def _public_functions():
    """(file, qualified name, node) of every public function and public method of a public class."""
    for path in sorted(PACKAGE.rglob("*.py")):
        tree = ast.parse(path.read_text())
        for node in tree.body:
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and not node.name.startswith("_"):
                yield path, node.name, node
            if isinstance(node, ast.ClassDef) and not node.name.startswith("_"):
                for m in node.body:
                    if isinstance(m, (ast.FunctionDef, ast.AsyncFunctionDef)) and not m.name.startswith("_"):
                        yield path, f"{node.name}.{m.name}", m


def _parameters(fn: ast.FunctionDef) -> list[str]:
    a = fn.args
    names = [x.arg for x in a.posonlyargs + a.args + a.kwonlyargs if x.arg not in ("self", "cls")]
    names += [x.arg for x in (a.vararg, a.kwarg) if x is not None]
    return names


def missing_parameters(fn: ast.FunctionDef) -> list[str] | None:
    """The parameters of ``fn`` its docstring does not name (all of them without a docstring);
    None for a property or an overload, which the check leaves out."""
    decorators = {ast.unparse(d).split("(")[0] for d in fn.decorator_list}
    if decorators & {"property", "overload", "typing.overload"}:
        return None
    doc = ast.get_docstring(fn) or ""
    return [p for p in _parameters(fn) if not re.search(rf"\b{re.escape(p)}\b", doc)]


def undocumented_parameters() -> list[str]:
    """``file:line name: missing`` for every public function whose docstring does not name
    each of its parameters, or that has no docstring."""
    out = []
    for path, name, fn in _public_functions():
        missing = missing_parameters(fn)
        if missing is None:
            continue
        if missing or not ast.get_docstring(fn):
            out.append(f"{path.relative_to(ROOT)}:{fn.lineno} {name}: "
                       + ("no docstring" if not ast.get_docstring(fn) else "does not document " + ", ".join(missing)))
    return out


def test_every_public_function_documents_its_parameters():
    bad = undocumented_parameters()
    assert not bad, f"{len(bad)} public functions:\n" + "\n".join(bad)


def test_package_docstrings_say_what_is_inside():
    short = []
    for init in sorted(PACKAGE.rglob("__init__.py")):
        doc = ast.get_docstring(ast.parse(init.read_text())) or ""
        if len(doc.split()) < 8:
            short.append(f"{init.relative_to(ROOT)}: {doc!r}")
    assert not short, "package docstrings of fewer than 8 words:\n" + "\n".join(short)


def test_method_page_citations_resolve():
    sections = set(re.findall(r"^## (\d+)\.", DESIGN.read_text(), re.M))
    bad = []
    for path in sorted(PACKAGE.rglob("*.py")):
        text = path.read_text()
        for m in re.finditer(r"DESIGN(?:\.md)?\s*§\s*([\d.]+)", text):
            bad.append(f"{path.relative_to(ROOT)}: '{m.group(0)}' (cite docs/method.md §n)")
        for m in re.finditer(r"docs/design\.md\s*§\s*(\d+)", text):
            if m.group(1) not in sections:
                bad.append(f"{path.relative_to(ROOT)}: {m.group(0)} is not a section of docs/method.md")
    assert not bad, "\n".join(bad)


def test_the_docstring_check_sees_a_missing_parameter():
    body = ast.parse(
        'def f(a, b):\n    """Uses a."""\n'
        "def g(a):\n    pass\n"
        'def h(a, *rest, **opts):\n    """a, rest and opts."""\n'
        "@property\ndef k(self):\n    pass\n"
    ).body
    assert [missing_parameters(fn) for fn in body] == [["b"], ["a"], [], None]


def test_the_library_prints_nothing():
    """Messages go through logging (the CLI puts the handler on): print() only in the CLI."""
    offenders = []
    for f in sorted((ROOT / "ulmlpv").rglob("*.py")):
        if f.parent.name == "cli":
            continue
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "print":
                offenders.append(f"{f.relative_to(ROOT)}:{node.lineno}")
    assert offenders == [], offenders
