"""The closed-loop runs of a stage, batched where the plant allows it.

A stage's runs are :class:`~ulmlpv.experiments.tasks.SimTask` values (see
:func:`ulmlpv.experiments.tasks.simulate_task`).
On the built-in vehicle with the local backend, the runs of one controller go through
:func:`ulmlpv.simulation.simulate_batch` in chunks: the scenario is validated, the designs
loaded and the controller packed once per chunk instead of once per run, and the chunks are
spread over ``jobs`` threads of this process (the compiled loop releases the GIL; worker
processes would each import the package and load the loop again, and pickle every logged
series back). A user plant, whose ``step`` is Python, or the Dask backend, runs task by task
in worker processes through :func:`ulmlpv.experiments.parallel.run_tasks`.

Both routes give identical numbers: a run depends only on (plant, controller, profile,
noise seed), and the batched loop is the same compiled code as a single run (tested).
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import numba

from ulmlpv.experiments.parallel import run_tasks, run_threaded
from ulmlpv.experiments.profiles import make_profile
from ulmlpv.experiments.tasks import SimTask, simulate_task, summarise_run, task_setup
from ulmlpv.simulation.closed_loop import simulate_batch
from ulmlpv.vehicle.scenario import build_vehicle

#: Runs per chunk at most: one set-up serves them all, and the logged arrays of a chunk stay
#: small (16 x 120 s x 100 Hz x 18 columns = 28 MB).
CHUNK = 16


def run_simulations(tasks: Sequence[SimTask], *, backend: str = "process", jobs: int = 1,
                    scheduler: str | None = None, label: str = "runs", quiet: bool = False) -> list[dict]:
    """Summaries of ``tasks``, in task order, batched where possible.

    Parameters
    ----------
    tasks : sequence of SimTask
        The runs.
    backend : {"process", "dask"}
        The parallel engine (:func:`~ulmlpv.experiments.parallel.run_tasks`); batching needs "process".
    jobs : int
        Workers; with the local backend and the built-in vehicle the chunks (not the single
        runs) are spread over this many threads, else over worker processes.
    scheduler : str, optional
        Dask scheduler address (``tcp://host:port``).
    label : str
        Name of the progress line.
    quiet : bool
        No progress on stderr.

    Returns
    -------
    list of dict
        One :func:`~ulmlpv.experiments.tasks.summarise_run` summary per task.
    """
    tasks = list(tasks)
    if backend != "process" or not tasks or not all(_batchable(t) for t in tasks):
        return run_tasks(simulate_task, tasks, backend=backend, jobs=jobs, scheduler=scheduler,
                         label=label, quiet=quiet)
    groups: dict[tuple, list[int]] = {}
    for i, t in enumerate(tasks):
        groups.setdefault(_group_key(t), []).append(i)
    # enough chunks to keep every worker busy, each at most CHUNK runs
    size = max(1, min(CHUNK, -(-len(tasks) // max(1, jobs))))
    chunks = [c for index in groups.values() for c in even_chunks(index, size)]
    results = run_threaded(simulate_chunk, [[tasks[i] for i in c] for c in chunks], jobs=jobs, label=label,
                           quiet=quiet)
    out: list[dict | None] = [None] * len(tasks)
    for c, summaries in zip(chunks, results):
        for i, summary in zip(c, summaries):
            out[i] = summary
    return out


def even_chunks(index: list[int], size: int) -> list[list[int]]:
    """``index`` in as few chunks of at most ``size`` as possible, of equal length to within one.

    20 runs at size 16 become 10 + 10, not 16 + 4: a thread is not left with a long last chunk
    while the others idle.

    Parameters
    ----------
    index : list of int
        Task indices of one group.
    size : int
        Largest chunk (>= 1).
    """
    n = len(index)
    k = -(-n // size)
    base, extra = divmod(n, k) if k else (0, 0)
    bounds = [0]
    for i in range(k):
        bounds.append(bounds[-1] + base + (1 if i < extra else 0))
    return [index[a:b] for a, b in zip(bounds[:-1], bounds[1:])]


def simulate_chunk(tasks: Sequence[SimTask], threads: int = 1) -> list[dict]:
    """Run tasks that share scenario, nominal model, designs and controller as one batch
    (safe on several threads at once: every run has its own state and log arrays).

    Parameters
    ----------
    tasks : sequence of SimTask
        Tasks of one controller on one scenario (same scenario JSON, nominal and designs).
    threads : int
        numba threads for the batch; > 1 runs it under ``numba.prange`` (the stages use 1 and
        spread whole chunks over threads instead: chunks of different controllers, and of
        different lengths, then share the cores).
    """
    name = tasks[0].controller
    sc, ctrl, actuation = task_setup(tasks[0])
    profiles = [make_profile(sc, t.profile) for t in tasks]
    seeds = [t.noise_seed for t in tasks]
    veh = build_vehicle(sc, seed=seeds[0])  # compiled path: noise comes from each run's seed
    results = batch_runs(veh, ctrl, profiles, seeds, sc.simulation.plant_dt, threads, actuation)
    return [summarise_run(r, p, name, t.keep_series) for r, p, t in zip(results, profiles, tasks)]


def batch_runs(veh, ctrl, profiles, seeds, dt: float, threads: int = 1, actuation=None):
    """:func:`ulmlpv.simulation.closed_loop.simulate_batch` on ``threads`` numba threads (1: the sequential loop).

    Parameters
    ----------
    veh : Vehicle
        The built-in truth plant.
    ctrl : KernelController
        The run-time controller.
    profiles : list of Profile
        One reference profile per run.
    seeds : list of int
        One noise seed per run.
    dt : float
        Plant time step (s).
    threads : int
        numba threads; the thread count is restored afterwards.
    actuation : ndarray, optional
        The actuation layer's parameter vector.
    """
    if threads <= 1:
        return simulate_batch(veh, ctrl, profiles, seeds=seeds, dt=dt, actuation=actuation)
    before = numba.get_num_threads()
    numba.set_num_threads(threads)
    try:
        return simulate_batch(veh, ctrl, profiles, seeds=seeds, dt=dt, parallel=True, actuation=actuation)
    finally:
        numba.set_num_threads(before)


def _batchable(task: SimTask) -> bool:
    """The compiled batch needs the built-in vehicle, unchanged (no robustness ``truth`` case)."""
    vehicle = task.scenario.get("vehicle", {})
    return not vehicle.get("plant") and not task.truth


def _group_key(task: SimTask):
    """Tasks with the same key share one set-up (the same scenario object, nominal, designs and controller)."""
    return (id(task.scenario), task.nominal, tuple(sorted(task.synth_dirs.items())), task.controller)


class Stopwatch:
    """Named wall-clock timings of a stage's phases, for its summary (seconds)."""

    def __init__(self):
        self.seconds: dict[str, float] = {}
        self._t = time.perf_counter()

    def lap(self, name: str) -> None:
        """Add the time since the last lap to the phase ``name``.

        Parameters
        ----------
        name : str
            The phase (``runs``, ``write``, ``figures``, ...); laps of one name add up.
        """
        now = time.perf_counter()
        self.seconds[name] = round(self.seconds.get(name, 0.0) + now - self._t, 4)
        self._t = now

    def timings(self, runs: list[dict]) -> dict:
        """The phase timings (s) with the cost per run and the real-time factor of the runs.

        Parameters
        ----------
        runs : list of dict
            The stage's run summaries (their ``duration_s``).
        """
        t = dict(self.seconds)
        simulated = sum(float(r.get("duration_s", 0.0)) for r in runs)
        t["per_run"] = round(t.get("runs", 0.0) / max(len(runs), 1), 4)
        if simulated > 0:
            t["real_time_factor"] = round(simulated / max(t.get("runs", 0.0), 1e-9), 1)
        return t
