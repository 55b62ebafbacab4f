"""The import graph has the pipeline's shape: one way up, no circles, lazy imports only where they pay.

``python tests/architecture/import_graph.py`` prints the same checks as a report.
"""

from __future__ import annotations

import import_graph as graph  # the checker beside this file (tests/architecture/import_graph.py)

EDGES = graph.imports()


def test_every_module_is_in_a_layer():
    for mod in graph.modules():
        graph.layer_of(mod)


def test_no_import_runs_back_up_the_pipeline():
    up = [f"{e.source}:{e.line} -> {e.target}" for e in graph.upward(EDGES)]
    assert not up, "imports from a lower layer of a higher one:\n" + "\n".join(up)


def test_no_circle_of_imports():
    assert not graph.cycles(EDGES)


def test_imports_inside_functions_only_at_the_cli_or_for_heavy_optional_packages():
    bad = [f"{e.source}:{e.line} -> {e.target}" for e in graph.lazy(EDGES)]
    assert not bad, "imports inside function bodies:\n" + "\n".join(bad)


def test_the_checker_sees_a_planted_cycle_and_an_upward_arrow():
    planted = [graph.Import("ulmlpv.synthesis.core", "ulmlpv.experiments.cache", 1, False),
               graph.Import("ulmlpv.experiments.cache", "ulmlpv.synthesis.core", 1, True)]
    assert graph.upward(planted) == planted[:1]
    assert graph.cycles(planted) == [["ulmlpv.experiments.cache", "ulmlpv.synthesis.core"]]
    assert graph.lazy(planted) == planted[1:]
