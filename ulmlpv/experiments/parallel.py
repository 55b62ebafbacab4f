"""Running independent tasks: serially, on a local process pool, or on Dask distributed.

Results come back in task order whatever the backend or the number of workers, and
every task's randomness comes from :func:`run_seeds` (one root seed split *by position*),
so a run's result never depends on completion order: ``--jobs 1``, ``--jobs 4`` and Dask
give identical numbers.

``fn`` must be a module-level function and the tasks plain data (they cross process
boundaries). Pool workers exit when their parent dies, however it dies (SIGKILL
included): :func:`_worker_init` asks Linux for ``PR_SET_PDEATHSIG`` and starts a watchdog
thread that polls the parent pid (every other OS, and a parent thread that exits).
"""

from __future__ import annotations

import ctypes
import importlib
import logging
import multiprocessing as mp
import os
import signal
import socket
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from typing import Any
from urllib.parse import urlsplit

import numpy as np
from rich.progress import (
    BarColumn,
    Progress,
    ProgressColumn,
    Task,
    TaskProgressColumn,
    TextColumn,
    TimeElapsedColumn,
)
from rich.text import Text

from ulmlpv.errors import UsageError, WorkerLost
from ulmlpv.experiments import live
from ulmlpv.experiments.runs import LOGGER

BACKENDS = ("process", "dask")
#: The most workers a command starts by default (each synthesis worker holds about 0.4 GB).
JOBS_CAP = 4
#: The environment variable that sets the default number of workers instead.
JOBS_ENV = "ULMLPV_JOBS"


def default_jobs() -> int:
    """The workers a command uses when ``--jobs`` (``jobs=``) is not given: ``$ULMLPV_JOBS``, else the
    cores this process may run on (``os.sched_getaffinity``), at most :data:`JOBS_CAP`.

    Results do not depend on it: runs are seeded by position and syntheses are deterministic.

    Raises
    ------
    UsageError
        ``$ULMLPV_JOBS`` that is not a whole number from 1 to 256.
    """
    env = os.environ.get(JOBS_ENV)
    if env is not None:
        if not env.strip().isdigit() or not 1 <= int(env) <= 256:
            raise UsageError(f"${JOBS_ENV} = {env!r}: expected a whole number of workers from 1 to 256")
        return int(env)
    try:
        cores = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cores = os.cpu_count() or 1
    return max(1, min(cores, JOBS_CAP))
#: How often a worker's watchdog checks that its parent is alive (s).
WATCHDOG_PERIOD = 0.5
_PR_SET_PDEATHSIG = 1  # linux/prctl.h


def _worker_init(parent_pid: int, preload: tuple[str, ...] = (), live_board: str | None = None) -> None:
    """Make a pool worker die with its parent, post to the parent's live board, then import ``preload``
    (initializer of every pool process).

    The kernel's parent-death signal covers a SIGKILLed parent at once, even while the
    worker is busy in compiled code; the watchdog thread is the portable fallback
    (it needs the GIL, so it acts between compiled calls).
    """
    if sys.platform.startswith("linux"):
        try:
            ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
        except (OSError, AttributeError):
            pass
    if os.getppid() != parent_pid:  # the parent died before the signal was armed
        os._exit(1)

    def watch():
        while True:
            time.sleep(WATCHDOG_PERIOD)
            if os.getppid() != parent_pid:
                os._exit(1)

    threading.Thread(target=watch, name="ulmlpv-parent-watchdog", daemon=True).start()
    live.attach(live_board)
    for module in preload:
        importlib.import_module(module)


def _ready() -> int:
    """A task that only starts a worker (its initializer does the work)."""
    return os.getpid()


@contextmanager
def process_pool(jobs: int, preload: tuple[str, ...] = ()) -> Iterator[ProcessPoolExecutor | None]:
    """A spawn-context pool of ``jobs`` workers, started now, for :func:`run_tasks` (``pool=``).

    Starting the workers before the tasks are known lets their start-up (a fresh
    interpreter importing ``preload``: about a second for the design modules) overlap the
    parent's own work, e.g. the syntheses' pre-checks. Yields None for ``jobs <= 1``.

    Parameters
    ----------
    jobs : int
        Workers.
    preload : tuple of str
        Modules every worker imports as it starts.
    """
    if jobs <= 1:
        yield None
        return
    with ProcessPoolExecutor(max_workers=jobs, mp_context=mp.get_context("spawn"), initializer=_worker_init,
                             initargs=(os.getpid(), tuple(preload), _board())) as ex:
        for _ in range(jobs):  # a submit with no idle worker starts one
            ex.submit(_ready)
        yield ex


def run_seeds(root: int, n: int) -> list[int]:
    """n independent 63-bit seeds derived from ``root`` by position (SeedSequence.spawn)."""
    children = np.random.SeedSequence(int(root)).spawn(n)
    return [int(c.generate_state(2, np.uint64)[0] >> np.uint64(1)) for c in children]


def _board() -> str | None:
    """The command's live board as a worker's initializer argument."""
    folder = live.current()
    return None if folder is None else str(folder)


class _LiveColumn(ProgressColumn):
    """The newest post of the running designs (:mod:`ulmlpv.experiments.live`), read at each refresh."""

    def __init__(self, folder):
        super().__init__()
        self.folder = folder

    def render(self, task: Task) -> Text:
        return Text(live.newest(self.folder) or "", style="dim", no_wrap=True, overflow="ellipsis")


class _Progress:
    """A progress line on stderr (rich when stderr is a terminal, with the live board's newest post)."""

    def __init__(self, total: int, label: str, quiet: bool):
        self.total, self.label, self.quiet = total, label, quiet
        self.done = 0
        self._t0 = time.perf_counter()
        self._last = 0.0
        self._rich = None
        if not quiet and sys.stderr.isatty():
            folder = live.current()
            if folder is None:
                self._rich = Progress(transient=True)
            else:  # a short bar leaves the width to the designs' live post
                self._rich = Progress(TextColumn("{task.description}"), BarColumn(bar_width=12),
                                      TaskProgressColumn(), TimeElapsedColumn(), _LiveColumn(folder), transient=True)
            self._rich.start()
            self._task = self._rich.add_task(label, total=total)

    def step(self) -> None:
        self.done += 1
        if self.quiet:
            return
        if self._rich is not None:
            self._rich.update(self._task, completed=self.done)
            return
        now = time.perf_counter()
        if now - self._last > 5.0 or self.done == self.total:
            self._last = now
            logging.getLogger(LOGGER).info(f"{self.label}: {self.done}/{self.total} ({now - self._t0:.1f} s)")

    def close(self) -> None:
        if self._rich is not None:
            self._rich.stop()


def run_tasks(
    fn: Callable[[Any], Any],
    tasks: Sequence[Any],
    *,
    backend: str = "process",
    jobs: int = 1,
    scheduler: str | None = None,
    label: str = "runs",
    quiet: bool = False,
    pool: ProcessPoolExecutor | None = None,
    on_result: Callable[[int, Any], None] | None = None,
) -> list[Any]:
    """``[fn(t) for t in tasks]``, possibly in parallel, in task order.

    Parameters
    ----------
    backend : {"process", "dask"}
        ``process``: serial for ``jobs == 1``, else a spawn-context process pool.
        ``dask``: a ``dask.distributed`` client on ``scheduler`` (``tcp://host:port``),
        or a local cluster of ``jobs`` single-threaded worker processes.

    Parameters
    ----------
    fn : callable
        A module-level function of one task.
    tasks : sequence
        Plain-data tasks.
    jobs : int
        Workers (1: serial in this process).
    scheduler : str, optional
        Dask scheduler address (``tcp://host:port``).
    label : str
        Name of the progress line.
    quiet : bool
        No progress on stderr.
    pool : ProcessPoolExecutor, optional
        Workers already started (:func:`process_pool`); used for ``backend="process"`` and
        more than one task instead of a pool of its own.
    on_result : callable, optional
        ``on_result(index, result)``, called in this thread as each task's result arrives
        (process backend), so the caller can use it while the others still run.
    """
    if backend not in BACKENDS:
        raise UsageError(f"unknown backend {backend!r}; choose one of {', '.join(BACKENDS)}")
    tasks = list(tasks)
    prog = _Progress(len(tasks), label, quiet)
    try:
        if backend == "dask":
            return _run_dask(fn, tasks, jobs, scheduler, prog)
        if pool is not None and len(tasks) > 1:
            return _collect(pool, fn, tasks, prog, on_result)
        if jobs <= 1 or len(tasks) <= 1:
            return _serial(fn, tasks, prog, on_result)
        return _run_pool(fn, tasks, jobs, prog, on_result)
    finally:
        prog.close()


def run_threaded(fn: Callable[[Any], Any], tasks: Sequence[Any], *, jobs: int = 1, label: str = "runs",
                 quiet: bool = False) -> list[Any]:
    """``[fn(t) for t in tasks]`` on ``jobs`` threads of this process, in task order.

    For work that spends its time in compiled code that releases the GIL (the closed loops
    are ``nogil``): no worker process to start, no module to import again, no result to
    pickle back. The tasks need not be plain data.

    Parameters
    ----------
    fn : callable
        A function of one task; it must be safe to run on several threads at once.
    tasks : sequence
        The tasks.
    jobs : int
        Threads (1: in this thread).
    label : str
        Name of the progress line.
    quiet : bool
        No progress on stderr.
    """
    tasks = list(tasks)
    prog = _Progress(len(tasks), label, quiet)
    try:
        if jobs <= 1 or len(tasks) <= 1:
            return _serial(fn, tasks, prog)
        with ThreadPoolExecutor(max_workers=min(jobs, len(tasks)), thread_name_prefix="ulmlpv-run") as ex:
            return _collect(ex, fn, tasks, prog)
    finally:
        prog.close()


def _run_pool(fn, tasks, jobs, prog, on_result=None):
    with ProcessPoolExecutor(max_workers=min(jobs, len(tasks)), mp_context=mp.get_context("spawn"),
                             initializer=_worker_init, initargs=(os.getpid(), (), _board())) as ex:
        return _collect(ex, fn, tasks, prog, on_result)


def _serial(fn, tasks, prog, on_result=None):
    """The tasks one after the other in this thread."""
    out = []
    for i, t in enumerate(tasks):
        out.append(fn(t))
        if on_result is not None:
            on_result(i, out[-1])
        prog.step()
    return out


def _collect(ex, fn, tasks, prog, on_result=None):
    """Submit every task to the executor ``ex`` and gather the results in task order."""
    out: list[Any] = [None] * len(tasks)
    futs = {ex.submit(fn, t): i for i, t in enumerate(tasks)}
    try:
        for f in as_completed(futs):
            out[futs[f]] = f.result()
            if on_result is not None:
                on_result(futs[f], out[futs[f]])
            prog.step()
    except BrokenProcessPool as exc:
        for f in futs:
            f.cancel()
        raise _lost(prog, str(exc)) from None
    except BaseException:
        for f in futs:
            f.cancel()
        raise
    return out


def _lost(prog: _Progress, why: str = "") -> WorkerLost:
    """The error of a pool whose worker died (a hole in the results is never returned)."""
    return WorkerLost(f"{prog.label}: a worker process died after {prog.done} of {prog.total} tasks (killed by a "
                      f"signal, out of memory, or it failed to start){f': {why}' if why else ''}",
                      hint="what finished is cached: rerun to continue; with less memory, fewer --jobs")


#: Address schemes of a Dask scheduler that :func:`check_scheduler` can probe.
SCHEDULER_SCHEMES = ("tcp", "tls")
#: How long the pre-flight waits for a scheduler's port to answer (s).
SCHEDULER_PROBE_S = 5.0


def check_scheduler(address: str, backend: str) -> None:
    """``--scheduler`` checked before any work: with the Dask backend, well formed, and answering.

    Parameters
    ----------
    address : str
        ``tcp://host:port`` (or ``tls://``).
    backend : str
        The ``--backend`` it goes with.

    Raises
    ------
    UsageError
        (exit 2) a scheduler without the Dask backend, a malformed address, or a port that
        does not accept a connection within :data:`SCHEDULER_PROBE_S` - naming the address.
    """
    if backend != "dask":
        raise UsageError(f"--scheduler {address}: only the Dask backend uses a scheduler",
                         hint="add --backend dask, or drop --scheduler")
    try:
        parts = urlsplit(address)
        host, port = parts.hostname, parts.port
    except ValueError as exc:
        raise UsageError(f"--scheduler {address}: not an address ({exc})", hint="tcp://host:port") from None
    if parts.scheme not in SCHEDULER_SCHEMES or not host or port is None:
        raise UsageError(f"--scheduler {address}: not a scheduler address",
                         hint=f"{'|'.join(SCHEDULER_SCHEMES)}://host:port, e.g. tcp://127.0.0.1:8786")
    try:
        socket.create_connection((host, port), timeout=SCHEDULER_PROBE_S).close()
    except OSError as exc:
        why = "no answer" if isinstance(exc, TimeoutError) else (exc.strerror or str(exc))
        raise UsageError(f"--scheduler {address}: cannot reach it ({why} within {SCHEDULER_PROBE_S:g} s)",
                         hint="start it with: dask scheduler --port PORT") from None


def _run_dask(fn, tasks, jobs, scheduler, prog):
    try:
        from dask.distributed import Client, LocalCluster
        from dask.distributed import as_completed as dask_completed
    except ImportError:
        raise UsageError(
            "the dask backend needs the optional extra: pip install 'ulmlpv[dask]'"
        ) from None
    cluster = None
    if scheduler:
        try:
            client = Client(scheduler, timeout="20s")
        except Exception as exc:  # an endpoint that is not Dask fails in many ways (even a MemoryError)
            raise UsageError(f"--scheduler {scheduler}: no Dask scheduler answered there "
                             f"({type(exc).__name__}: {str(exc)[:200]})",
                             hint="check the address; start one with: dask scheduler --port PORT") from None
    else:
        cluster = LocalCluster(n_workers=max(1, jobs), threads_per_worker=1, processes=True,
                               dashboard_address=None)
        client = Client(cluster)
    try:
        futs = client.map(fn, tasks, pure=False)
        index = {f.key: i for i, f in enumerate(futs)}
        out: list[Any] = [None] * len(tasks)
        for f in dask_completed(futs):
            try:
                out[index[f.key]] = f.result()
            except Exception as exc:  # KilledWorker: Dask retried the task on other workers and gave up
                if type(exc).__name__ != "KilledWorker":
                    raise
                raise _lost(prog, str(exc)) from None
            prog.step()
        return out
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
