"""Hashes of the code a result depends on: a module and every module of the package it imports.

A cached result (a stage's entry, a numba function's machine code) must be recomputed when the
code that made it changes, and only then: a plot colour must not invalidate a synthesis. The
package's import graph is read from the source (every ``import`` statement, at module level or
inside a function, and the packages above each imported module, whose ``__init__`` runs
first); :func:`code_hash` is the sha256 over the source of every module in the closure of some
root modules, with whole subpackages left out where the caller says so (the report layer for
the stages whose entries hold numbers only), plus any non-Python files the result is built
from (the exporter's C sources). The top of the package (``ulmlpv.api``, ``ulmlpv.cli``) is
never part of a closure: no stage or compiled function runs it.
"""

from __future__ import annotations

import functools
import hashlib
import re
from collections.abc import Iterable
from pathlib import Path

#: The package's root folder.
PACKAGE_ROOT = Path(__file__).resolve().parent
#: Modules that are never part of a closure: the library's front door and the command line.
TOP = ("ulmlpv.api", "ulmlpv.cli", "ulmlpv.__main__")

__all__ = ["PACKAGE_ROOT", "closure", "code_hash", "module_of_file"]


def module_of_file(path: str | Path) -> str | None:
    """The dotted module name of a source file of the package (None for a file outside it).

    Parameters
    ----------
    path : str or Path
        The file.
    """
    try:
        rel = Path(path).resolve().relative_to(PACKAGE_ROOT.parent)
    except (ValueError, OSError):
        return None
    parts = list(rel.with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _resolve(name: str, known: dict) -> str | None:
    """The module an imported dotted name lives in (``a.b.c`` is ``a.b`` when ``c`` is an attribute)."""
    while name and name not in known:
        name = name.rpartition(".")[0]
    return name or None


#: ``import a.b`` and ``from a.b import c, d`` (parenthesised lists over several lines too), at
#: any indentation: the package's imports, read without parsing (a docstring line that looks like an
#: import only makes a closure larger, never smaller).
_IMPORT = re.compile(r"^[ \t]*(?:from[ \t]+(\.*[\w.]*)[ \t]+import[ \t]+(\([^)]*\)|[^\n]*)|import[ \t]+([^\n]+))",
                     re.MULTILINE)


def imported_names(source: str, package: str) -> list[str]:
    """The dotted names a module's source imports (``from a import b`` gives ``a`` and ``a.b``).

    Parameters
    ----------
    source : str
        The module's source.
    package : str
        The package the module is in (for relative imports).
    """
    out = []
    for m in _IMPORT.finditer(source):
        if m.group(3) is not None:
            out += [part.split(" as ")[0].strip() for part in m.group(3).split("#")[0].split(",")]
            continue
        base, names = m.group(1), m.group(2).split("#")[0].strip("() \t")
        level = len(base) - len(base.lstrip("."))
        if level:
            parts = package.split(".")
            up = ".".join(parts[: len(parts) - level + 1])
            base = f"{up}.{base[level:]}" if base[level:] else up
        out.append(base)
        for part in re.split(r"[,\s]+", names):
            if part and part not in ("as",) and part.isidentifier():
                out.append(f"{base}.{part}")
    return [n for n in out if n]


@functools.cache
def _graph() -> dict[str, tuple[str, frozenset[str]]]:
    """Module -> (sha256 of its source, the package modules it imports, parents included)."""
    files: dict[str, Path] = {}
    for f in sorted(PACKAGE_ROOT.rglob("*.py")):
        files[str(module_of_file(f))] = f
    out: dict[str, tuple[str, frozenset[str]]] = {}
    for name, f in files.items():
        source = f.read_bytes()
        package = name if f.name == "__init__.py" else name.rpartition(".")[0]
        targets: set[str] = set()
        for n in imported_names(source.decode("utf-8"), package):
            m = _resolve(n, files)
            while m:  # the packages above run first
                targets.add(m)
                m = m.rpartition(".")[0]
        parents = set()
        p = name.rpartition(".")[0]
        while p:
            parents.add(p)
            p = p.rpartition(".")[0]
        out[name] = (hashlib.sha256(source).hexdigest(), frozenset((targets | parents) - {name}))
    return out


def closure(roots: Iterable[str], exclude: Iterable[str] = ()) -> list[str]:
    """Every package module the roots import, directly or not, the roots included, sorted.

    Parameters
    ----------
    roots : iterable of str
        Dotted module names of the package.
    exclude : iterable of str
        Subpackages (dotted prefixes) left out, unless a module of one is itself a root.

    Raises
    ------
    KeyError
        A root that is not a module of the package.
    """
    graph = _graph()
    roots = list(roots)
    for r in roots:
        if r not in graph:
            raise KeyError(f"{r!r} is not a module of the package")
    skip = tuple(exclude)

    def left_out(m: str) -> bool:
        return m in TOP or m.startswith(tuple(t + "." for t in TOP)) or any(
            m == s or m.startswith(s + ".") for s in skip)

    seen: set[str] = set()
    todo = list(roots)
    while todo:
        m = todo.pop()
        if m in seen:
            continue
        seen.add(m)
        todo.extend(t for t in graph[m][1] if t not in seen and not left_out(t))
    return sorted(seen)


def code_hash(roots: Iterable[str], exclude: Iterable[str] = (), files: Iterable[str | Path] = ()) -> str:
    """sha256 over the source of :func:`closure` (names and contents) and of ``files``.

    Parameters
    ----------
    roots : iterable of str
        Dotted module names of the package.
    exclude : iterable of str
        Subpackages left out of the closure (see :func:`closure`).
    files : iterable of path
        Other files the result is built from, relative to the package root (or absolute).
    """
    graph = _graph()
    h = hashlib.sha256()
    for m in closure(roots, exclude):
        h.update(f"{m}\0{graph[m][0]}\0".encode())
    for f in sorted(str(x) for x in files):
        p = Path(f) if Path(f).is_absolute() else PACKAGE_ROOT / f
        h.update(f"{Path(f).as_posix()}\0{hashlib.sha256(p.read_bytes()).hexdigest()}\0".encode())
    return h.hexdigest()
