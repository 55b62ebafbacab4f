"""Shared helpers of the synthesis tests: benchmark plants and the slycot reference."""

import functools
import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

HERE = Path(__file__).resolve().parent
SHARED = Path(__file__).resolve().parents[2].parent / "shared" / "benchmarks"
DATA = HERE / "data"
NAMES = ("A", "B1", "B2", "C1", "C2", "D11", "D12", "D21", "D22")


def bench_dir() -> Path:
    """``../shared/benchmarks`` beside the repository if present, else the copy in data/."""
    return SHARED if SHARED.is_dir() and any(SHARED.glob("*.json")) else DATA


def load(name: str) -> dict:
    return json.loads((bench_dir() / f"{name}.json").read_text())


@functools.cache
def _bench_random_plants():
    path = HERE.parents[1] / "benchmarks" / "bench_random_plants.py"
    spec = importlib.util.spec_from_file_location("bench_random_plants", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def bench_random_plant(seed: int, family: str):
    """Plant ``seed`` of ``benchmarks/bench_random_plants.py``, drawn by the benchmark's own code
    (so a test and the README's bench figures are about the same plant); ``family`` is checked."""
    fam, P = _bench_random_plants().plant(seed)
    assert fam == family, (seed, fam, family)
    return P


def lti_names():
    return sorted(p.stem for p in DATA.glob("*.json") if not p.stem.startswith("LPV_"))


def to_ss(d: dict):
    import control

    M = {k: np.atleast_2d(np.asarray(d[k], dtype=float)) for k in NAMES}
    return control.ss(M["A"], np.hstack([M["B1"], M["B2"]]), np.vstack([M["C1"], M["C2"]]),
                      np.block([[M["D11"], M["D12"]], [M["D21"], M["D22"]]]))


_SB10AD = r"""
import json, sys
import numpy as np
import slycot
d = json.load(sys.stdin)
A, B, C, D = (np.asarray(d[k], dtype=float) for k in "ABCD")
n, m, p = A.shape[0], B.shape[1], C.shape[0]
out = slycot.sb10ad(n, m, p, d["ncon"], d["nmeas"], d["gamma0"], A, B, C, D, job=1,
                    gtol=1e-10)
print(json.dumps({"gamma": float(out[0])}))
"""


def slycot_gamma(P, nmeas, ncon, timeout=20.0):
    """Riccati optimum from SLICOT SB10AD (job=1) in a subprocess with a timeout.

    Returns None if slycot is missing, fails, or times out (the caller decides).
    """
    pytest.importorskip("slycot", reason="slycot (test extra) is needed for the Riccati "
                        "reference")
    payload = {"A": np.asarray(P.A).tolist(), "B": np.asarray(P.B).tolist(),
               "C": np.asarray(P.C).tolist(), "D": np.asarray(P.D).tolist(),
               "nmeas": int(nmeas), "ncon": int(ncon), "gamma0": 1e6}
    try:
        r = subprocess.run([sys.executable, "-c", _SB10AD], input=json.dumps(payload),
                           capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return None
    if r.returncode != 0:
        return None
    return json.loads(r.stdout)["gamma"]
