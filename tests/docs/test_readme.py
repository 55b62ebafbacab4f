"""README.md and docs/ say what the code does: the headline table is what the demo computes, the
code blocks print what they show, every relative link resolves, and the README stays short."""

import contextlib
import io
import json
import os
import re
import subprocess
import sys
import warnings
from pathlib import Path

import pytest
from conftest import run_cli

from ulmlpv.report.compare import table_text
from ulmlpv.report.docs import GROUPS, blocks, render_group

ROOT = Path(__file__).resolve().parents[2]
README = ROOT / "README.md"
DOCS = sorted((ROOT / "docs").glob("*.md"))
#: A python code block followed by the text block it prints.
EXAMPLE = re.compile(r"```python\n(?P<code>.*?)```\s*```text\n(?P<out>.*?)```", re.S)
#: The README's library quick start: an example that needs the headline's cache (run by the headline test).
QUICKSTART = re.compile(r"<!-- library-quickstart[^>]*-->\n```python\n(?P<code>.*?)```\s*```text\n(?P<out>.*?)```",
                        re.S)
LINK = re.compile(r"\]\((?P<target>[^)#\s]+)(?:#(?P<anchor>[^)]*))?\)")
MAX_README_LINES = 250


@pytest.mark.slow
def test_readme_headline_is_what_the_demo_computes(tmp_path):
    """The demo's comparison, cold in an empty results folder: its headline rendered as the
    README's block, to the last printed digit, and the same cells in what the demo prints.
    The longest test (about 3 minutes beside the other worker's tests on 2 cores): the README's
    headline is checked against what the code computes from nothing, 11 syntheses included."""
    args = GROUPS["headline"][0]
    res = run_cli(*args, "-j", "2", "--format", "json", "--quiet", "--results-dir", tmp_path, timeout=1800)
    assert res.returncode == 0, res.stderr[-3000:]
    doc = json.loads(res.stdout)
    want = render_group("headline", doc)["headline"]
    have = blocks(README.read_text())["headline"]
    assert have == want, ("README.md's headline differs from what the code computes; run "
                          "`python docs/generate.py` and commit the tables it rewrites")
    printed = table_text(doc)
    for line in want.splitlines()[4:]:
        if line.startswith("| ") and "%" in line:
            for cell in line.strip("| ").split(" | ")[1:]:
                assert cell in printed, cell
    # the library quick start, verbatim, on the same results folder: it prints what the README
    # shows, and its second run is served from the cache (no entry is added)
    quick = QUICKSTART.search(README.read_text())
    assert quick is not None and len(quick["code"].strip().splitlines()) <= 10
    assert "ulmlpv.experiments" not in quick["code"]
    entries = []
    for _ in range(2):
        out = subprocess.run([sys.executable, "-c", quick["code"]], cwd=ROOT, capture_output=True, text=True,
                             timeout=900, env={**os.environ, "ULMLPV_RESULTS_DIR": str(tmp_path)})
        assert out.returncode == 0, out.stderr[-3000:]
        assert out.stdout == quick["out"], (out.stdout, quick["out"])
        entries.append(sorted(p.name for p in (tmp_path / "cache").iterdir()))
    assert entries[0] == entries[1]
    # the API's docstring examples (tests/docs/test_docstrings.py runs every other module's), on
    # the same warm results folder
    code = ("import doctest, sys, ulmlpv.api as m; "
            "r = doctest.testmod(m, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE); "
            "sys.exit(1 if r.failed or not r.attempted else 0)")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=900,
                         env={**os.environ, "ULMLPV_RESULTS_DIR": str(tmp_path)})
    assert out.returncode == 0, out.stdout[-5000:] + out.stderr[-3000:]


def _examples(path: Path):
    text = QUICKSTART.sub("", path.read_text())  # the quick start runs in the headline test, on its cache
    return [(m["code"], m["out"]) for m in EXAMPLE.finditer(text)]


@pytest.mark.parametrize("path", [README, *DOCS], ids=lambda p: p.name)
def test_code_examples_print_what_they_show(path):
    for code, out in _examples(path):
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf), warnings.catch_warnings():
            warnings.simplefilter("ignore")  # python-control's FutureWarnings are not the example's output
            exec(compile(code, f"{path.name}:example", "exec"), {"__name__": "example"})
        assert buf.getvalue() == out, (path.name, buf.getvalue(), out)


def test_the_readme_has_its_examples():
    assert len(_examples(README)) >= 1 and len(_examples(ROOT / "docs" / "synthesis.md")) >= 2


def _anchors(path: Path) -> set[str]:
    """GitHub's anchors of a markdown file's headings."""
    heads = re.findall(r"^#+ (.+)$", path.read_text(), re.M)
    return {re.sub(r"[^\w\- ]", "", h.strip().lower()).replace(" ", "-") for h in heads}


@pytest.mark.parametrize("path", [README, *DOCS, ROOT / "CHANGELOG.md"], ids=lambda p: p.name)
def test_relative_links_resolve(path):
    bad = []
    for m in LINK.finditer(path.read_text()):
        if m["target"].startswith(("http://", "https://", "mailto:")):
            continue
        target = path.parent / m["target"]
        if not target.exists():
            bad.append(m["target"])
        elif m["anchor"] and m["anchor"] not in _anchors(target):
            bad.append(f"{m['target']}#{m['anchor']}")
    assert not bad, f"{path.name}: {bad}"


def test_every_generated_block_has_a_renderer_and_is_filled():
    names = {b for _, renderers in GROUPS.values() for b in renderers}
    for path in (README, ROOT / "docs" / "results.md"):
        found = blocks(path.read_text())
        assert set(found) <= names, (path.name, set(found) - names)
        assert all(body.startswith("Command: `ulmlpv ") for body in found.values()), path.name


def test_the_readme_is_a_page_a_newcomer_reads():
    text = README.read_text()
    assert len(text.splitlines()) <= MAX_README_LINES
    for cmd in ("python3 bootstrap.py demo", "python3 bootstrap.py test"):
        assert cmd in text
