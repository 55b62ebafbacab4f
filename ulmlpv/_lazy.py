"""Lazy re-exports: a package names its public objects without importing their modules.

Used so that ``import ulmlpv.vehicle`` (and the CLI's start-up) does not load numba.
"""

from __future__ import annotations

import importlib


def lazy_getattr(package: str, table: dict[str, tuple[str, str]]):
    """A module ``__getattr__`` resolving ``name`` to ``table[name] = (submodule, attribute)``."""

    def __getattr__(name):
        if name in table:
            mod, attr = table[name]
            module = importlib.import_module(package)
            value = getattr(importlib.import_module(f".{mod}", package), attr)
            setattr(module, name, value)
            return value
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    return __getattr__
