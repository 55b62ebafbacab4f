import functools

import pytest

from ulmlpv.experiments.parallel import run_seeds, run_tasks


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


def test_dask_local_cluster_matches_serial():
    pytest.importorskip("dask.distributed")
    serial = run_tasks(FN, TASKS, jobs=1, quiet=True)
    assert run_tasks(FN, TASKS, backend="dask", jobs=2, quiet=True) == serial


def test_unknown_backend():
    from ulmlpv.errors import UsageError

    with pytest.raises(UsageError):
        run_tasks(FN, TASKS, backend="ray")
