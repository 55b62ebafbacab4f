"""SIGKILL of the parent leaves no pool worker (nor resource tracker) behind."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import ROOT
from userplant import env, scenario, write_plant


def _children(pid: int) -> dict[int, str]:
    """{child pid: command line} of a process (from /proc)."""
    out = {}
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
            ppid = int(stat.rsplit(")", 1)[1].split()[1])
            if ppid == pid:
                out[int(d.name)] = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except (OSError, ValueError, IndexError):
            continue
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_sigkill_of_the_parent_takes_the_workers_down(tmp_path):
    write_plant(tmp_path)
    sc = scenario(tmp_path, count=4, duration=120.0)
    e = dict(os.environ, MPLBACKEND="Agg", **env(tmp_path))
    p = subprocess.Popen([sys.executable, "-m", "ulmlpv", "simulate", str(sc), "--jobs", "2", "--no-cache",
                          "--results-dir", str(tmp_path / "res")], cwd=ROOT, env=e,
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.time() + 90
        workers = {}
        while time.time() < deadline and p.poll() is None:
            workers = {k: v for k, v in _children(p.pid).items() if "multiprocessing" in v}
            if sum("spawn_main" in v for v in workers.values()) >= 2:
                break
            time.sleep(0.2)
        assert p.poll() is None and sum("spawn_main" in v for v in workers.values()) >= 2, workers
        time.sleep(1.0)  # let them start computing
        p.send_signal(signal.SIGKILL)
        p.wait(timeout=10)
        deadline = time.time() + 15
        while time.time() < deadline and any(_alive(w) for w in workers):
            time.sleep(0.2)
        survivors = {w: workers[w] for w in workers if _alive(w)}
    finally:
        for w in workers:  # never leave our own test's processes behind, whatever happened
            if _alive(w):
                os.kill(w, signal.SIGKILL)
        if p.poll() is None:
            p.kill()
    assert survivors == {}, survivors
