"""Typed values cross the boundaries of the synthesis and design rooms, not free-form dicts.

A public function or method of ``ulmlpv/synthesis`` or ``ulmlpv/design`` whose parameters or
result are annotated as a free-form mapping (``dict``, ``dict[str, Any]``, ``Mapping[str, Any]``)
may serve its own room (the synthesis chain writes the record it is building), but nothing in
another room imports it, from its module or through its package's namespace. The methods that
turn a typed object into its JSON or keyword form, or back, are the exception by name
(:data:`SERIAL_FORMS`). The scan reads annotations: the python-control style ``**options`` of the
synthesis entry points (option names, each typed by :class:`~ulmlpv.synthesis.SynthesisOptions`)
and unannotated parameters are outside it.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
ROOMS = ("synthesis", "design")
#: Methods that are the JSON or keyword form of a typed object (``LoopCheck.record()``,
#: ``SynthesisOptions.from_kwargs`` / ``keywords``, ``HinfInfo.to_dict``, ...).
SERIAL_FORMS = {"record", "to_dict", "from_kwargs", "keywords", "from_info"}
FREE = re.compile(r"^(dict|Mapping|MutableMapping)(\[str, Any\])?( \| None)?$")


def _module(path: Path) -> str:
    return ".".join(path.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__")


def _free(annotation: ast.expr | None) -> bool:
    return annotation is not None and bool(FREE.match(ast.unparse(annotation)))


def _loose_names() -> dict[tuple[str, str], str]:
    """(module, top-level name) -> the function or method with a free-form signature."""
    out = {}
    for room in ROOMS:
        for path in sorted((ROOT / "ulmlpv" / room).rglob("*.py")):
            for node in ast.parse(path.read_text()).body:
                if isinstance(node, ast.FunctionDef):
                    fns = [(node.name, node.name, node)]
                elif isinstance(node, ast.ClassDef):
                    fns = [(node.name, f"{node.name}.{f.name}", f) for f in node.body
                           if isinstance(f, ast.FunctionDef) and f.name not in SERIAL_FORMS]
                else:
                    continue
                for top, name, f in fns:
                    if name.split(".")[-1].startswith("_"):
                        continue
                    if any(_free(a.annotation) for a in f.args.args + f.args.kwonlyargs) or _free(f.returns):
                        out[(_module(path), top)] = name
    return out


def _reexports(loose: dict[tuple[str, str], str]) -> dict[tuple[str, str], str]:
    """The same names as the rooms' packages hand them out (``from ulmlpv.synthesis import X``)."""
    out = dict(loose)
    for room in ROOMS:
        package = f"ulmlpv.{room}"
        for node in ast.parse((ROOT / "ulmlpv" / room / "__init__.py").read_text()).body:
            if isinstance(node, ast.ImportFrom) and node.module:
                for alias in node.names:
                    if (node.module, alias.name) in loose:
                        out[(package, alias.asname or alias.name)] = loose[(node.module, alias.name)]
    return out


def test_no_free_form_dict_crosses_a_room_boundary():
    loose = _reexports(_loose_names())
    assert loose, "the scan found nothing at all: it is not reading the rooms"
    crossing = []
    for path in sorted((ROOT / "ulmlpv").rglob("*.py")):
        mod = _module(path)
        room = mod.split(".")[1] if "." in mod else ""
        for node in ast.walk(ast.parse(path.read_text())):
            if not (isinstance(node, ast.ImportFrom) and node.module):
                continue
            for alias in node.names:
                name = loose.get((node.module, alias.name))
                if name is not None and node.module.split(".")[1] != room:
                    crossing.append(f"{mod} imports {node.module}.{name}")
    assert not crossing, crossing


def test_the_scan_sees_a_free_form_signature():
    tree = ast.parse("def f(info: dict[str, Any]) -> None: ...\ndef g(x: dict[str, float]) -> None: ...")
    f, g = tree.body
    assert _free(f.args.args[0].annotation) and not _free(g.args.args[0].annotation)
