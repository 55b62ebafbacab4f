"""The package's import graph, read from the source (every ``import``, at module level or not).

Run it as a script for a report anyone can read::

    python tests/architecture/import_graph.py        # layers, upward arrows, cycles, lazy imports
"""

from __future__ import annotations

import ast
import sys
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = ROOT / "ulmlpv"

#: The pipeline, bottom to top: a module may import from its own layer and the layers below.
LAYERS: list[tuple[str, ...]] = [
    ("ulmlpv", "ulmlpv.blas_kernel", "ulmlpv.codehash", "ulmlpv.defaults", "ulmlpv.errors", "ulmlpv.io",
     "ulmlpv.boundary", "ulmlpv.jit"),
    ("ulmlpv.config",),
    ("ulmlpv.synthesis",),
    ("ulmlpv.vehicle",),
    ("ulmlpv.ulm",),
    ("ulmlpv.design",),
    ("ulmlpv.simulation",),
    ("ulmlpv.export",),
    ("ulmlpv.report",),
    ("ulmlpv.experiments",),
    ("ulmlpv.api", "ulmlpv.cli", "ulmlpv.__main__"),
]

#: The package's ``__getattr__`` hands out :mod:`ulmlpv.api` on first use (``ulmlpv.synth``):
#: the one arrow from the ground floor to the top, lazy, so never part of an import-time circle.
FRONT_DOOR = ("ulmlpv", "ulmlpv.api")

#: Where an import may sit inside a function: the CLI (start-up time), and third-party
#: packages that are optional (slycot, dask, distributed) or heavy and needed on one path
#: only, so that a command served from the cache does not pay for them. Import times on the
#: project's machine: control 1.1 s (it loads matplotlib.pyplot and scipy.signal), cvxpy
#: 0.7 s, matplotlib.pyplot 0.4 s, pandas 0.35 s; a warm ``ulmlpv simulate`` is 0.3 s.
LAZY_PACKAGES = {"ulmlpv.cli", "ulmlpv.__main__"}
LAZY_THIRD_PARTY = {"slycot", "dask", "distributed", "fmpy", "matplotlib", "pandas", "pyarrow", "control", "cvxpy",
                    # one function each uses them, and they cost a warm-cache command ~0.3 s
                    "scipy.optimize", "scipy.io",
                    # the LMI data only: 0.08 s of every command that is served from the cache
                    "scipy.sparse"}


@dataclass(frozen=True)
class Import:
    """One import statement: from module ``source`` (line ``line``) of ``target``."""

    source: str
    target: str
    line: int
    in_function: bool


def module_name(path: Path) -> str:
    """Dotted name of a source file of the package."""
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def modules() -> dict[str, Path]:
    """Every module of the package, by dotted name."""
    return {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def _resolve(name: str, known: dict[str, Path]) -> str:
    """The module an imported dotted name lives in (``a.b.c`` -> ``a.b`` if ``c`` is an attribute)."""
    while name and name not in known:
        name = name.rpartition(".")[0]
    return name


def _walk(tree: ast.AST):
    """Import nodes with whether they sit inside a function body."""
    stack = [(tree, False)]
    while stack:
        node, inside = stack.pop()
        for child in ast.iter_child_nodes(node):
            fn = inside or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
            if isinstance(child, (ast.Import, ast.ImportFrom)):
                yield child, inside
            stack.append((child, fn))


def imports() -> list[Import]:
    """All imports in the package; targets inside ulmlpv resolved to modules, others left as written."""
    known = modules()
    out = []
    for mod, path in known.items():
        is_pkg = path.name == "__init__.py"
        for node, inside in _walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            else:
                base = node.module or ""
                if node.level:
                    pkg = mod.split(".") if is_pkg else mod.split(".")[:-1]
                    pkg = pkg[: len(pkg) - (node.level - 1)]
                    base = ".".join(pkg + ([base] if base else []))
                names = [f"{base}.{a.name}" for a in node.names]
            for n in names:
                target = _resolve(n, known) if n.startswith("ulmlpv") else n
                if target != mod:
                    out.append(Import(mod, target, node.lineno, inside))
    return out


def layer_of(module: str) -> int:
    """Index in :data:`LAYERS` of the layer a module belongs to (longest matching prefix)."""
    best, rank = -1, -1
    for i, layer in enumerate(LAYERS):
        for prefix in layer:
            if (module == prefix or module.startswith(prefix + ".")) and len(prefix) > best:
                best, rank = len(prefix), i
    if rank < 0:
        raise KeyError(f"{module} is in no layer of tests/architecture/import_graph.py")
    return rank


def _front_door(e: Import) -> bool:
    return (e.source, e.target) == FRONT_DOOR and e.in_function


def upward(edges: list[Import]) -> list[Import]:
    """Imports from a lower layer of a higher one (the lazy :data:`FRONT_DOOR` aside)."""
    return [e for e in edges if e.target.startswith("ulmlpv") and layer_of(e.target) > layer_of(e.source)
            and not _front_door(e)]


def cycles(edges: list[Import]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan), each sorted."""
    graph: dict[str, set[str]] = {}
    for e in edges:
        if e.target.startswith("ulmlpv") and not _front_door(e):
            graph.setdefault(e.source, set()).add(e.target)
            graph.setdefault(e.target, set())
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    found = []
    sys.setrecursionlimit(10000)

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def lazy(edges: list[Import]) -> list[Import]:
    """Imports inside functions that the house rules do not allow."""
    bad = []
    for e in edges:
        if not e.in_function or _front_door(e) or any(e.source == p or e.source.startswith(p + ".")
                                                      for p in LAZY_PACKAGES):
            continue
        if any(e.target == p or e.target.startswith(p + ".") for p in LAZY_THIRD_PARTY):
            continue
        bad.append(e)
    return bad


def main() -> int:
    """Print the report; exit 1 if any rule is broken."""
    edges = imports()
    up, cyc, lz = upward(edges), cycles(edges), lazy(edges)
    for i, layer in enumerate(LAYERS):
        print(f"layer {i}: {', '.join(layer)}")
    print(f"\n{len(edges)} imports; {len(up)} upward, {len(cyc)} cycles, {len(lz)} imports inside functions")
    for e in up:
        print(f"  upward: {e.source}:{e.line} -> {e.target}")
    for c in cyc:
        print(f"  cycle: {' <-> '.join(c)}")
    for e in lz:
        print(f"  inside a function: {e.source}:{e.line} -> {e.target}")
    return 1 if (up or cyc or lz) else 0


if __name__ == "__main__":
    sys.exit(main())
