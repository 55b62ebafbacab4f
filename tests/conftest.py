import os
import subprocess
import sys
from pathlib import Path

import pytest

import ulmlpv  # noqa: F401  (before anything loads numpy: ulmlpv.blas_kernel pins OpenBLAS's kernels)

ROOT = Path(__file__).resolve().parents[1]


def run_cli(*args, cwd=None, env=None, timeout=120, input=None):
    """Run ``python -m ulmlpv`` in a subprocess: the real exit code, stdout and stderr."""
    e = dict(os.environ)
    e.setdefault("MPLBACKEND", "Agg")
    e.pop("ULMLPV_RESULTS_DIR", None)
    if env:
        e.update(env)
    return subprocess.run(
        [sys.executable, "-m", "ulmlpv", *map(str, args)],
        cwd=cwd or ROOT,
        env=e,
        capture_output=True,
        text=True,
        timeout=timeout,
        input=input,
    )


@pytest.fixture
def cli():
    return run_cli


@pytest.fixture
def paper_yaml():
    return ROOT / "scenarios" / "paper.yaml"
