"""Regenerate the tables of README.md and docs/results.md from what the current code computes.

    python docs/generate.py            # run the commands (cached stages are reused), rewrite the blocks
    python docs/generate.py --check    # the same, but only report blocks that differ (exit 1)
    python docs/generate.py --only headline   # one group of commands

Each group below is one ``ulmlpv`` command with ``--format json``; its tables go into the
blocks named after it (``<!-- generated:NAME -->`` ... ``<!-- /generated:NAME -->``, see
:mod:`ulmlpv.report.docs`), each headed by the command that made it. A cold run of every group
synthesises about 110 controllers (13 for the demo's group, about 70 for the search over W_z2,
about 25 for scenarios/car.yaml) and runs about 2,400 closed loops (about 35 minutes on 2 cores;
the demo's cache covers the first group).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from ulmlpv.report.docs import GROUPS, blocks, render_group, replace_blocks  # noqa: E402

#: The documents whose blocks are generated.
DOCUMENTS = [ROOT / "README.md", ROOT / "docs" / "results.md"]


def run(args: list[str], jobs: int) -> dict:
    """One ``ulmlpv`` command with ``--format json``: its JSON document (exit codes 0 and 3 both
    carry one; 3 flags oscillating runs, which the tables show)."""
    cmd = [sys.executable, "-m", "ulmlpv", *args, "-j", str(jobs), "--format", "json", "--quiet"]
    print("+ ulmlpv " + " ".join(args), file=sys.stderr, flush=True)
    out = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, env={**os.environ, "MPLBACKEND": "Agg"})
    try:
        doc = json.loads(out.stdout)
    except json.JSONDecodeError:
        sys.exit(f"`ulmlpv {' '.join(args)}` printed no JSON (exit {out.returncode}): {out.stderr[-2000:]}")
    if out.returncode not in (0, 3):
        sys.exit(f"`ulmlpv {' '.join(args)}` failed (exit {out.returncode}): {doc.get('error')}")
    return doc


def rendered(group: str, jobs: int) -> dict[str, str]:
    """The blocks of one group (:func:`ulmlpv.report.docs.render_group` on its command's JSON)."""
    return render_group(group, run(GROUPS[group][0], jobs))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    ap.add_argument("--check", action="store_true", help="report differing blocks, write nothing (exit 1)")
    ap.add_argument("--only", action="append", choices=sorted(GROUPS), help="only these groups (repeatable)")
    ap.add_argument("-j", "--jobs", type=int, default=2, help="parallel workers of each command")
    a = ap.parse_args(argv)
    new: dict[str, str] = {}
    for group in a.only or GROUPS:
        new.update(rendered(group, a.jobs))
    stale = []
    for doc in DOCUMENTS:
        text = doc.read_text()
        mine = {k: v for k, v in new.items() if k in blocks(text)}
        out = replace_blocks(text, mine)
        if out != text:
            stale.append(doc.relative_to(ROOT))
            if not a.check:
                doc.write_text(out)
    verb = "differ" if a.check else "rewritten"
    print(f"{', '.join(map(str, stale))}: {verb}" if stale else "every block is current")
    return 1 if stale and a.check else 0


if __name__ == "__main__":
    sys.exit(main())
