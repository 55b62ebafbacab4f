"""What an edit of the report layer costs: ``ulmlpv compare`` after it re-synthesises nothing.

In a copy of the package (so that the working tree is not touched), against a fresh results
folder: ``compare`` cold (the reference), ``compare`` again (every stage a cache hit), then an
edit of ``ulmlpv/report/compare.py`` (a comment appended: a report-only change) and ``compare``
once more. Prints, per run, the wall time and the stages computed rather than served from the
cache; and, for contrast, the same after an edit of ``ulmlpv/synthesis/lmi.py``.

Usage: ``python benchmarks/bench_report_edit.py [--scenario tests/data/fast.yaml] [-j 2]``
(``scenarios/paper.yaml``: about 3 min cold on 2 cores). Exit code 1 if the report edit made
any synthesis run.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _compare(copy: Path, scenario: Path, results: Path, jobs: int) -> tuple[float, list[str]]:
    env = {**os.environ, "PYTHONPATH": str(copy)}
    t0 = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "ulmlpv", "compare", str(scenario), "--results-dir", str(results),
                           "-j", str(jobs), "--format", "json", "--quiet"], capture_output=True, text=True, env=env,
                          cwd=copy)
    wall = time.perf_counter() - t0
    if done.returncode != 0:
        raise SystemExit(f"compare failed ({done.returncode}): {done.stderr[-2000:]}")
    stages = json.loads(done.stdout)["stages"]
    return wall, sorted({s["stage"] for s in stages if not s["cache_hit"]})


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", type=Path, default=ROOT / "tests" / "data" / "fast.yaml")
    ap.add_argument("-j", "--jobs", type=int, default=2)
    args = ap.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        copy = Path(tmp) / "tree"
        shutil.copytree(ROOT / "ulmlpv", copy / "ulmlpv", ignore=shutil.ignore_patterns("__pycache__"))
        for folder in ("scenarios", "configs", "tests"):
            if (ROOT / folder).is_dir():
                shutil.copytree(ROOT / folder, copy / folder, ignore=shutil.ignore_patterns("__pycache__"))
        scenario = copy / args.scenario.resolve().relative_to(ROOT)
        results = Path(tmp) / "results"
        rows.append(("cold (the reference)", *_compare(copy, scenario, results, args.jobs)))
        rows.append(("again, nothing edited", *_compare(copy, scenario, results, args.jobs)))
        with open(copy / "ulmlpv" / "report" / "compare.py", "a") as f:
            f.write("\n# a report-only edit\n")
        rows.append(("after an edit of ulmlpv/report/compare.py", *_compare(copy, scenario, results, args.jobs)))
        with open(copy / "ulmlpv" / "synthesis" / "lmi.py", "a") as f:
            f.write("\n# an edit of the synthesis\n")
        rows.append(("after an edit of ulmlpv/synthesis/lmi.py", *_compare(copy, scenario, results, args.jobs)))
    print(f"compare {args.scenario} -j {args.jobs}, each run a fresh process")
    print("| run | wall | stages computed |")
    print("|---|---|---|")
    for what, wall, computed in rows:
        print(f"| {what} | {wall:.1f} s | {', '.join(computed) or 'none (all cache hits)'} |")
    synth_after_report = [s for s in rows[2][2] if s.startswith("synth") or s == "identify"]
    return 1 if synth_after_report else 0


if __name__ == "__main__":
    raise SystemExit(main())
