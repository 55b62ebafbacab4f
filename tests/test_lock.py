"""The install is locked: in bootstrap's environment every installed distribution is pinned in
constraints.txt at the version installed, so a new release of anything cannot change a number."""

import re
import sys
from importlib import metadata
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: The installer's own tools: pip is upgraded by bootstrap, the others come with the venv.
TOOLS = {"pip", "setuptools", "wheel", "ulmlpv"}


def _norm(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


@pytest.mark.skipif(Path(sys.prefix).resolve() != (ROOT / ".venv").resolve(),
                    reason="checks bootstrap's .venv (python3 bootstrap.py test)")
def test_every_installed_distribution_is_pinned():
    pins = {}
    for line in (ROOT / "constraints.txt").read_text().splitlines():
        if line.strip() and not line.startswith("#"):
            name, _, version = line.partition("==")
            pins[_norm(name)] = version.strip()
    installed = {_norm(d.metadata["Name"]): d.version for d in metadata.distributions()}
    unpinned = sorted(n for n in installed if n not in pins and n not in TOOLS)
    moved = sorted(f"{n} {installed[n]} (pinned {pins[n]})" for n in installed if n in pins and installed[n] != pins[n])
    assert not unpinned, f"installed but not in constraints.txt: {unpinned}"
    assert not moved, f"installed at another version than constraints.txt pins: {moved}"
