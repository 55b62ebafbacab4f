"""The Examples sections of the docstrings run, and every name of the curated namespaces has one.

Every module of ``ulmlpv`` is run through :mod:`doctest` from the repository root, except
:mod:`ulmlpv.api`, whose examples design and simulate the paper's scenario: they run after the
README's headline in ``tests/docs/test_readme.py``, on its warm results folder.
"""

import doctest
import importlib
import inspect
import io
import pkgutil
from pathlib import Path

import pytest

import ulmlpv
import ulmlpv.synthesis

ROOT = Path(__file__).resolve().parents[2]
#: Modules whose examples need something this test does not set up.
ELSEWHERE = {"ulmlpv.api": "tests/docs/test_readme.py, on the headline's warm results folder",
             "ulmlpv.__main__": "runs the CLI on import"}
FLAGS = doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE


def _modules() -> list[str]:
    names = ["ulmlpv", *(m.name for m in pkgutil.walk_packages(ulmlpv.__path__, "ulmlpv."))]
    out = []
    for name in names:
        if name in ELSEWHERE:
            continue
        spec = importlib.util.find_spec(name)
        if spec is not None and spec.origin and ">>>" in Path(spec.origin).read_text():
            out.append(name)
    return out


def run_examples(module) -> tuple[int, str]:
    """(failures, report) of the module's docstring examples, run from the repository root."""
    finder = doctest.DocTestFinder()
    out = io.StringIO()
    runner = doctest.DocTestRunner(optionflags=FLAGS)
    for test in finder.find(module, module.__name__):
        runner.run(test, out=out.write)
    return runner.failures, out.getvalue()


@pytest.mark.parametrize("name", _modules())
def test_docstring_examples_run(name, monkeypatch):
    monkeypatch.chdir(ROOT)
    failures, report = run_examples(importlib.import_module(name))
    assert failures == 0, report


def _public():
    names = [(ulmlpv, n) for n in ulmlpv.__all__ if n != "__version__"]
    return names + [(ulmlpv.synthesis, n) for n in ulmlpv.synthesis.__all__]


@pytest.mark.parametrize("module,name", _public(), ids=lambda x: x if isinstance(x, str) else x.__name__)
def test_every_public_name_has_an_example_that_runs(module, name):
    """An Examples section with at least one line that is not skipped."""
    doc = inspect.getdoc(getattr(module, name)) or ""
    assert "Examples\n--------" in doc, f"{module.__name__}.{name} has no Examples section"
    lines = [ln for ln in doc.splitlines() if ln.lstrip().startswith(">>>")]
    assert lines and not all("+SKIP" in ln for ln in lines), f"{module.__name__}.{name}: every example is skipped"
