#!/usr/bin/env python3
"""Set up a local virtual environment and run the main job or the test suite.

    python3 bootstrap.py demo    # install what is missing, then synth -> simulate -> compare on scenarios/paper.yaml
    python3 bootstrap.py test    # install what is missing, then the whole test suite

Needs nothing but Python >= 3.11 with venv and pip. The venv lives in .venv/;
it is reinstalled only when pyproject.toml or constraints.txt changes (a stamp file
records their hash). Every package is installed at the version constraints.txt pins.
Extra arguments after the command are passed on (to pytest, or to ``ulmlpv compare``).
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import signal
import subprocess
import sys
import time
import venv
from pathlib import Path

ROOT = Path(__file__).resolve().parent
VENV = ROOT / ".venv"
STAMP = VENV / ".bootstrap-stamp"
EXTRAS = "test,slycot,dask,fmi"
CONSTRAINTS = ROOT / "constraints.txt"


def _python() -> Path:
    return VENV / ("Scripts/python.exe" if os.name == "nt" else "bin/python")


def _run(cmd: list[str], **kw) -> int:
    print("+ " + " ".join(str(c) for c in cmd), file=sys.stderr, flush=True)
    return subprocess.call([str(c) for c in cmd], **kw)


def _run_stoppable(cmd: list[str], **kw) -> int:
    """Run ``cmd`` as the leader of its own process group and wait; SIGINT or SIGTERM to this
    process are passed to the whole group (the test workers and every CLI they started), which
    gets SIGKILL if it is still there 10 s later, so that stopping the test command leaves
    nothing running. The handler only forwards the signal; the waiting is done here, outside
    it (a wait inside the handler would contend with the interrupted one for its lock)."""
    print("+ " + " ".join(str(c) for c in cmd), file=sys.stderr, flush=True)
    own_group = hasattr(os, "killpg")
    proc = subprocess.Popen([str(c) for c in cmd], start_new_session=own_group, **kw)
    stopped: list[tuple[int, float]] = []

    def signal_group(signum: int) -> None:
        try:
            if own_group:
                os.killpg(proc.pid, signum)
            elif signum == signal.SIGKILL:
                proc.kill()
            else:
                proc.terminate()
        except ProcessLookupError:
            pass

    def stop(signum, frame):
        stopped.append((signum, time.monotonic()))
        signal_group(signum)

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, stop)
    while True:
        try:
            rc = proc.wait(timeout=0.2)
            break
        except subprocess.TimeoutExpired:
            if stopped and time.monotonic() - stopped[0][1] > 10:
                signal_group(getattr(signal, "SIGKILL", signal.SIGTERM))
    if not stopped:
        return rc
    signal_group(getattr(signal, "SIGKILL", signal.SIGTERM))  # what outlived its leader
    sys.exit(128 + stopped[0][0])


def ensure_venv() -> Path:
    if sys.version_info < (3, 11):
        sys.exit(f"ulmlpv needs Python >= 3.11, this is {sys.version.split()[0]}")
    want = hashlib.sha256((ROOT / "pyproject.toml").read_bytes() + CONSTRAINTS.read_bytes()
                          + EXTRAS.encode()).hexdigest()
    py = _python()
    if py.exists() and STAMP.exists() and STAMP.read_text().strip() == want:
        return py
    if not py.exists():
        print(f"creating {VENV}", file=sys.stderr)
        venv.EnvBuilder(with_pip=True, clear=False).create(VENV)
    if _run([py, "-m", "pip", "install", "--quiet", "--upgrade", "pip"]) != 0:
        sys.exit("pip upgrade failed")
    if _run([py, "-m", "pip", "install", "--quiet", "-c", CONSTRAINTS, "-e", f"{ROOT}[{EXTRAS}]"]) != 0:
        sys.exit("installing ulmlpv and its dependencies failed")
    STAMP.write_text(want)
    return py


def _pin_blas_kernel(env: dict[str, str]) -> None:
    """The OpenBLAS kernel ulmlpv pins at import (ulmlpv/blas_kernel.py, standard library
    only), set for the child processes too, whatever they import first."""
    spec = importlib.util.spec_from_file_location("_blas_kernel", ROOT / "ulmlpv" / "blas_kernel.py")
    if spec is not None and spec.loader is not None:
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        mod.pin(env)


def main(argv: list[str]) -> int:
    if not argv or argv[0] not in ("demo", "test"):
        print(__doc__)
        return 2
    py = ensure_venv()
    env = dict(os.environ)
    env.setdefault("MPLBACKEND", "Agg")
    _pin_blas_kernel(env)
    if argv[0] == "test":
        # the pytest workers use the cores already: each command a test runs takes one worker unless told
        env.setdefault("ULMLPV_JOBS", "1")
        # one pytest worker per core (pytest-xdist, in the test extra); "-n 0" on the command line runs serially.
        # loadgroup: the tests of an xdist_group run on one worker (they share a module's cached designs)
        workers = [] if any(a.startswith(("-n", "--numprocesses")) for a in argv[1:]) \
            else ["-n", str(max(1, min(os.cpu_count() or 1, 4))), "--dist", "loadgroup"]
        return _run_stoppable([py, "-m", "pytest", *workers, *argv[1:]], cwd=ROOT, env=env)
    # the main job: the comparison stage runs synth and simulate as its upstream stages
    ulmlpv = [py, "-m", "ulmlpv"]
    return _run_stoppable([*ulmlpv, "compare", "scenarios/paper.yaml", *argv[1:]], cwd=ROOT, env=env)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
