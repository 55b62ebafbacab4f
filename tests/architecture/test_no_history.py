"""The project speaks of itself only: no work-period names, issue references or work dates outside
CHANGELOG.md (README, docs/, the package, tests, benchmarks, scenarios and configs)."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
#: Where history must not appear (CHANGELOG.md and git log are where it lives).
PLACES = ["README.md", "docs", "ulmlpv", "tests", "benchmarks", "scenarios", "configs"]
SUFFIXES = {".py", ".md", ".yaml", ".yml", ".txt", ".toml", ".cfg", ".csv"}
#: A work period (the word built below), an issue reference (# and digits) or a calendar date.
HISTORY = re.compile("sess" + r"ion|#\d+\b|\b20\d\d-[01]\d-[0-3]\d\b", re.I)


def _files():
    for place in PLACES:
        p = ROOT / place
        if p.is_file():
            yield p
        elif p.is_dir():
            yield from (f for f in sorted(p.rglob("*")) if f.is_file() and f.suffix in SUFFIXES
                        and "__pycache__" not in f.parts)


def test_the_pattern_finds_each_kind():
    for text in ("as measured this sess" + "ion", "see #" + "12", "on 2026-" + "12-15",
                 "start_new_sess" + "ion=True", "&" + "#" + "39;"):
        assert HISTORY.search(text), text
    for text in ("c = 12  # 12 samples", "numpy 2.4.6", "x[#i]"):
        assert not HISTORY.search(text), text


def test_no_history_outside_the_changelog():
    hits = []
    for f in _files():
        for i, line in enumerate(f.read_text(errors="replace").splitlines(), 1):
            m = HISTORY.search(line)
            if m:
                hits.append(f"{f.relative_to(ROOT)}:{i}: {m.group(0)!r} in {line.strip()[:100]}")
    assert not hits, f"{len(hits)} lines name history (it belongs in CHANGELOG.md):\n" + "\n".join(hits[:40])
