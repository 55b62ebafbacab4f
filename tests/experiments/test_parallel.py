import functools
import os

import pytest

from ulmlpv.experiments.parallel import process_pool, run_seeds, run_tasks, run_threaded


def test_run_seeds_by_position():
    a = run_seeds(42, 10)
    assert a == run_seeds(42, 10)
    assert run_seeds(42, 5) == a[:5]  # a run's seed does not depend on how many runs there are
    assert len(set(a)) == 10 and all(0 <= s < 2**63 for s in a)
    assert run_seeds(43, 10) != a


TASKS = list(range(7))
FN = functools.partial(run_seeds, n=3)


def test_pool_matches_serial_in_order():
    serial = run_tasks(FN, TASKS, jobs=1, quiet=True)
    assert run_tasks(FN, TASKS, jobs=2, quiet=True) == serial


def test_threads_match_serial_in_order():
    serial = run_tasks(FN, TASKS, jobs=1, quiet=True)
    assert run_threaded(FN, TASKS, jobs=3, quiet=True) == serial
    assert run_threaded(FN, TASKS, jobs=1, quiet=True) == serial


def test_a_started_pool_serves_run_tasks():
    serial = run_tasks(FN, TASKS, jobs=1, quiet=True)
    with process_pool(2, preload=("ulmlpv.experiments.parallel",)) as pool:
        assert pool is not None
        assert run_tasks(FN, TASKS, jobs=2, quiet=True, pool=pool) == serial
        assert run_tasks(FN, TASKS[:1], jobs=2, quiet=True, pool=pool) == serial[:1]  # one task: here
    with process_pool(1) as none:
        assert none is None


def test_a_preload_that_fails_breaks_the_pool_loudly():
    from ulmlpv.errors import WorkerLost

    with pytest.raises(WorkerLost, match="failed to start"):
        with process_pool(2, preload=("ulmlpv.no_such_module",)) as pool:
            run_tasks(FN, TASKS, jobs=2, quiet=True, pool=pool)


def test_a_worker_that_dies_is_an_error_never_a_hole():
    from ulmlpv.errors import EXIT_NUMERICAL, WorkerLost

    with pytest.raises(WorkerLost, match=r"died after \d of 4 tasks") as err:
        run_tasks(os._exit, [0, 0, 0, 0], jobs=2, quiet=True, label="simulate")  # each worker exits mid-task
    assert err.value.exit_code == EXIT_NUMERICAL and err.value.message.startswith("simulate: ")


def test_dask_local_cluster_matches_serial():
    pytest.importorskip("dask.distributed")
    serial = run_tasks(FN, TASKS, jobs=1, quiet=True)
    assert run_tasks(FN, TASKS, backend="dask", jobs=2, quiet=True) == serial


def test_unknown_backend():
    from ulmlpv.errors import UsageError

    with pytest.raises(UsageError):
        run_tasks(FN, TASKS, backend="ray")


def test_default_jobs_are_the_usable_cores_capped_or_the_environment(monkeypatch):
    from ulmlpv.errors import UsageError
    from ulmlpv.experiments import parallel

    monkeypatch.delenv(parallel.JOBS_ENV, raising=False)
    monkeypatch.setattr(parallel.os, "sched_getaffinity", lambda pid: {0, 1, 2})
    assert parallel.default_jobs() == 3
    monkeypatch.setattr(parallel.os, "sched_getaffinity", lambda pid: set(range(64)))
    assert parallel.default_jobs() == parallel.JOBS_CAP
    monkeypatch.setenv(parallel.JOBS_ENV, "7")
    assert parallel.default_jobs() == 7
    for bad in ("0", "two", "-1", "300"):
        monkeypatch.setenv(parallel.JOBS_ENV, bad)
        with pytest.raises(UsageError, match="ULMLPV_JOBS"):
            parallel.default_jobs()
