"""An independent lower bound on gamma: the Riccati (DGKF) optimum of SLICOT SB10AD.

For one LTI plant without a pole region the LMI optimum and the Riccati optimum are the
same number (Gahinet & Apkarian 1994); a gap between them says the LMI stage stalled or
the realisation defeated the solver. For a polytope, the largest vertex optimum is a lower
bound on the quadratic polytopic gamma (every vertex closed loop has norm <= gamma); a
pole region can only raise the optimum, so the bound stays valid with one.

SB10AD is called with ``job=1`` (bisection, tolerance ``gtol``) through slycot, in a
subprocess with a timeout: ``control.hinfsyn`` (``job=3``) ran past 30 s on a third of the
random test plants and SB10AD can hang on singular plants (docs/method.md §6). The call is started
before the LMI solves (:func:`start`) and collected after them (:func:`collect`), so on
two cores it costs nothing but the subprocess itself.
"""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from importlib.util import find_spec
from typing import Any

import numpy as np

from ulmlpv.synthesis.plant import Plant

__all__ = ["RiccatiJob", "start", "collect", "cancel", "slycot_available", "GAMMA0",
           "DEFAULT_TIMEOUT", "DEFAULT_GTOL"]

#: Upper end of SB10AD's gamma bisection (larger than any gamma the pipeline meets).
GAMMA0 = 1e8
#: Seconds after which the SB10AD subprocess is abandoned.
DEFAULT_TIMEOUT = 20.0
#: SB10AD's bisection tolerance on gamma.
DEFAULT_GTOL = 1e-7
#: A non-zero exit this close to the timeout (fraction) counts as timed out (killed).
_TIMEOUT_FRACTION = 0.999
#: Characters of an SB10AD error / of the subprocess' stderr kept in the report.
_ERROR_CHARS = 200
_STDERR_CHARS = 300

_SCRIPT = r"""
import json, sys
d = json.load(sys.stdin)  # first: the parent's write must not wait for the imports
import numpy as np
import slycot
out = []
for p in d["plants"]:
    A, B, C, D = (np.asarray(p[k], dtype=float).reshape(p["shape_" + k]) for k in "ABCD")
    n, m, q = A.shape[0], B.shape[1], C.shape[0]
    try:
        r = slycot.sb10ad(n, m, q, d["ncon"], d["nmeas"], d["gamma0"], A, B, C, D, job=1,
                          gtol=d["gtol"])
        out.append(float(r[0]))
    except Exception as exc:
        out.append(type(exc).__name__ + ": " + str(exc)[:d["error_chars"]])
print(json.dumps(out))
"""


def slycot_available() -> bool:
    """True when slycot can be imported (without importing it here)."""
    return find_spec("slycot") is not None


@dataclass
class RiccatiJob:
    """A running SB10AD subprocess (or the reason there is none)."""

    proc: subprocess.Popen | None
    t_start: float
    timeout: float
    reason: str = ""
    timer: threading.Timer | None = None
    result: dict | None = None


def _payload(plants: list[Plant], gtol: float) -> str:
    rows = []
    for p in plants:
        B = np.hstack([p.B1, p.B2])
        C = np.vstack([p.C1, p.C2])
        D = np.block([[p.D11, p.D12], [p.D21, p.D22]])
        row = {}
        for k, M in zip("ABCD", (p.A, B, C, D)):
            row[k] = np.asarray(M, dtype=float).ravel().tolist()
            row["shape_" + k] = list(M.shape)
        rows.append(row)
    _, _, nu, _, ny = plants[0].dims
    return json.dumps({"plants": rows, "ncon": int(nu), "nmeas": int(ny), "gamma0": GAMMA0,
                       "error_chars": _ERROR_CHARS,
                       "gtol": gtol})


def start(plants: list[Plant], timeout: float = DEFAULT_TIMEOUT, gtol: float = DEFAULT_GTOL
          ) -> RiccatiJob:
    """Start SB10AD (``job=1``) on every plant in one subprocess.

    Parameters
    ----------
    plants : list of Plant
        Unscaled plants (SB10AD does its own scaling), D22 as given.
    timeout : float
        Seconds from the start after which :func:`collect` gives up and kills it.
    gtol : float
        SB10AD's bisection tolerance on gamma (relative to its own bracket).
    """
    t0 = time.perf_counter()
    if not slycot_available():
        return RiccatiJob(None, t0, timeout, "slycot is not installed")
    n = plants[0].dims[0]
    if n == 0:
        return RiccatiJob(None, t0, timeout, "order 0 (SB10AD needs n >= 1)")
    try:
        proc = subprocess.Popen([sys.executable, "-c", _SCRIPT], stdin=subprocess.PIPE,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        stdin = proc.stdin
        assert stdin is not None  # stdin=PIPE
        stdin.write(_payload(plants, gtol))
        stdin.close()
        proc.stdin = None  # written and closed: communicate() must not touch it again
    except OSError as exc:
        return RiccatiJob(None, t0, timeout, f"could not start: {exc}")
    # killed at its timeout, not when collected: a hung SB10AD (it hung on the vehicle
    # vertex plants) must not hold a core while the LMIs are solved
    timer = threading.Timer(timeout, proc.kill)
    timer.daemon = True
    timer.start()
    return RiccatiJob(proc, t0, timeout, timer=timer)


def collect(job: RiccatiJob) -> dict:
    """Wait for the job (up to its timeout from the start) and read the result.

    Returns
    -------
    dict
        ``gammas`` (list: float per plant, or the SB10AD error text), ``lower_bound``
        (largest vertex optimum SB10AD found, or None), ``seconds``, and ``reason`` when there is
        no result (not installed, timed out, failed).
    """
    if job.result is not None:  # collected before (two candidate syntheses share one job)
        return job.result
    job.result = out = _collect(job)
    return out


def _collect(job: RiccatiJob) -> dict:
    """:func:`collect` without the cache."""
    out: dict[str, Any] = {"gammas": [], "lower_bound": None}
    if job.proc is None:
        out["reason"] = job.reason
        out["seconds"] = 0.0
        return out
    left = max(0.0, job.timeout - (time.perf_counter() - job.t_start))
    try:
        stdout, stderr = job.proc.communicate(timeout=left)
    except subprocess.TimeoutExpired:
        job.proc.kill()
        # what it wrote before the kill; if it had just finished, its answer stands
        stdout, stderr = job.proc.communicate()
    if job.timer is not None:
        job.timer.cancel()
    out["seconds"] = time.perf_counter() - job.t_start
    if job.proc.returncode != 0 and out["seconds"] >= job.timeout * _TIMEOUT_FRACTION:
        out["reason"] = f"SB10AD timed out after {job.timeout:g} s"
        return out
    if job.proc.returncode != 0:
        out["reason"] = f"SB10AD subprocess failed: {stderr.strip()[-_STDERR_CHARS:]}"
        return out
    gammas = json.loads(stdout)
    out["gammas"] = gammas
    finite = [g for g in gammas if isinstance(g, float) and np.isfinite(g)]
    if len(finite) < len(gammas):
        out["reason"] = "SB10AD failed on " + "; ".join(
            f"vertex {i}: {g}" for i, g in enumerate(gammas) if not isinstance(g, float))
    # each vertex optimum is a lower bound on the polytopic one, so is their maximum over
    # the vertices SB10AD solved (its bisection ends above the optimum, within gtol)
    out["lower_bound"] = max(finite) if finite else None
    return out


def cancel(job: RiccatiJob | None) -> None:
    """Kill the subprocess if it is still running (no-op once collected).

    Parameters
    ----------
    job : RiccatiJob or None
        From :func:`start` (None: nothing was started).
    """
    if job is not None and job.timer is not None:
        job.timer.cancel()
    if job is None or job.proc is None or job.proc.poll() is not None:
        return
    job.proc.kill()
    job.proc.communicate()
