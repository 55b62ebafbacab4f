"""Generated blocks of README.md and docs/: the tables the code computes, written between markers.

A block is the text between ``<!-- generated:NAME -->`` and ``<!-- /generated:NAME -->`` (each
marker on a line of its own). ``docs/generate.py`` runs the commands and rewrites the blocks;
the test suite recomputes the README's headline and compares it with its block, so a figure in
the README cannot go stale.
"""

from __future__ import annotations

import re
from collections.abc import Callable

from ulmlpv.errors import UsageError
from ulmlpv.report.compare import cycles_markdown, headline_markdown, tuning_markdown
from ulmlpv.report.robustness import robustness_markdown

__all__ = ["BLOCK", "GROUPS", "CYCLES", "blocks", "replace_blocks", "render_group"]

#: The drive cycles of the cycles table (shipped with the package).
CYCLES = [f"ulmlpv/data/drive-cycles/{c}.csv" for c in ("udds", "hwfet", "wltc_class3b")]
#: Group name -> (the ``ulmlpv`` command's arguments, run with ``--format json``; block name ->
#: the renderer of that command's JSON document).
GROUPS: dict[str, tuple[list[str], dict[str, Callable[[dict], str]]]] = {
    "headline": (["compare", "scenarios/paper.yaml"],
                 {"headline": headline_markdown, "tuning": tuning_markdown}),
    "seed-1": (["compare", "scenarios/paper.yaml", "--seed", "1"], {"headline-seed-1": headline_markdown}),
    "w_z2": (["compare", "scenarios/paper.yaml", "--set", "tune_baseline.z2_level=[0.005,0.01,0.02]",
              "--set", "tune_baseline.search_rounds=10"],
             {"headline-w_z2": headline_markdown, "tuning-w_z2": tuning_markdown}),
    "car": (["compare", "scenarios/car.yaml"], {"headline-car": headline_markdown, "tuning-car": tuning_markdown}),
    "cycles": (["compare", "scenarios/paper.yaml", "--runs", "5", *(a for c in CYCLES for a in ("--profile", c))],
               {"cycles": cycles_markdown}),
    "cycles-car": (["compare", "scenarios/car.yaml", "--runs", "5", *(a for c in CYCLES for a in ("--profile", c))],
                   {"cycles-car": cycles_markdown}),
    "robustness": (["compare", "scenarios/paper.yaml", "--robustness"],
                   {"robustness": lambda res: robustness_markdown(res["robustness"]).removeprefix("## ")}),
    "robustness-car": (["compare", "scenarios/car.yaml", "--robustness"],
                       {"robustness-car": lambda res: robustness_markdown(res["robustness"]).removeprefix("## ")}),
}

#: One generated block: its opening marker, its body, its closing marker.
BLOCK = re.compile(r"^<!-- generated:(?P<name>[\w.-]+) -->\n(?P<body>.*?)^<!-- /generated:(?P=name) -->$",
                   re.S | re.M)


def blocks(text: str) -> dict[str, str]:
    """The generated blocks of a document, name -> body (without the markers, no trailing newline).

    Parameters
    ----------
    text : str
        The document.
    """
    return {m["name"]: m["body"].rstrip("\n") for m in BLOCK.finditer(text)}


def replace_blocks(text: str, new: dict[str, str]) -> str:
    """``text`` with the body of each named block replaced; blocks not named stay as they are.

    Parameters
    ----------
    text : str
        The document.
    new : dict
        Block name -> its new body.

    Raises
    ------
    UsageError
        A name in ``new`` that the document has no block for.
    """
    missing = sorted(set(new) - set(blocks(text)))
    if missing:
        raise UsageError(f"no generated block named {', '.join(missing)} (markers <!-- generated:NAME -->)")

    def sub(m: re.Match[str]) -> str:
        name = m["name"]
        body = new[name] if name in new else m["body"].rstrip("\n")
        return f"<!-- generated:{name} -->\n{body}\n<!-- /generated:{name} -->"

    return BLOCK.sub(sub, text)


def render_group(group: str, doc: dict) -> dict[str, str]:
    """The blocks of one group from its command's JSON document, each headed by the command.

    Parameters
    ----------
    group : str
        A name of :data:`GROUPS`.
    doc : dict
        What ``ulmlpv <the group's arguments> --format json`` printed.
    """
    args, renderers = GROUPS[group]
    head = "Command: `ulmlpv " + " ".join(args) + "`"
    return {name: head + "\n\n" + render(doc) for name, render in renderers.items()}
