import contextlib
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

import ulmlpv  # noqa: F401  (before anything loads numpy: ulmlpv.blas_kernel pins OpenBLAS's kernels)

ROOT = Path(__file__).resolve().parents[1]


#: CLI processes the tests started and have not reaped yet (each the leader of its own group).
_RUNNING: set[subprocess.Popen] = set()


def _stop_group(proc: subprocess.Popen, grace: float = 5.0) -> None:
    """SIGTERM to the process group of ``proc``, SIGKILL after ``grace`` seconds, then reap it."""
    try:
        os.killpg(proc.pid, signal.SIGTERM)
        proc.wait(timeout=grace)
    except ProcessLookupError:
        pass
    except subprocess.TimeoutExpired:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()


def run_cli(*args, cwd=None, env=None, timeout=120, input=None):
    """Run ``python -m ulmlpv`` in a subprocess of its own process group: the real exit code,
    stdout and stderr. On a timeout, or when this test process is stopped, the whole group (the
    CLI and its workers) is stopped and reaped."""
    e = dict(os.environ)
    e.setdefault("MPLBACKEND", "Agg")
    e.pop("ULMLPV_RESULTS_DIR", None)
    if env:
        e.update(env)
    cmd = [sys.executable, "-m", "ulmlpv", *map(str, args)]
    proc = subprocess.Popen(cmd, cwd=cwd or ROOT, env=e, stdin=subprocess.PIPE if input is not None else None,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, process_group=0)
    _RUNNING.add(proc)
    try:
        out, err = proc.communicate(input=input, timeout=timeout)
    except BaseException:
        _stop_group(proc)
        raise
    finally:
        _RUNNING.discard(proc)
    return subprocess.CompletedProcess(cmd, proc.returncode, out, err)


def _stop_children_then(previous):
    """A SIGTERM/SIGINT handler: stop every CLI group still running, then what was there before."""

    def handler(signum, frame):
        for proc in list(_RUNNING):
            _stop_group(proc, grace=2.0)
        if callable(previous):
            return previous(signum, frame)
        signal.signal(signum, signal.SIG_DFL)
        os.kill(os.getpid(), signum)

    return handler


def pytest_configure(config):
    """In every test process (xdist workers included): stopping it stops the CLIs it started."""
    if hasattr(os, "killpg"):
        for sig in (signal.SIGTERM, signal.SIGINT):
            signal.signal(sig, _stop_children_then(signal.getsignal(sig)))


@pytest.fixture
def cli():
    return run_cli


@pytest.fixture
def paper_yaml():
    return ROOT / "scenarios" / "paper.yaml"
