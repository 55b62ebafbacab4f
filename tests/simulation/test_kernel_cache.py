"""The compiled loop heals numba's on-disk cache index instead of failing a run."""

import pickle

import pytest

from ulmlpv.simulation.closed_loop import _call_compiled


class _FakeDispatcher:
    """Fails like numba does when its index holds a signature of a vanished kernel, until flushed."""

    def __init__(self, fail_always=False, error=None):
        self.error = error or ReferenceError("underlying object has vanished")
        self.flushed = 0
        self.calls = 0
        self.fail_always = fail_always
        self._cache = self

    def flush(self):
        self.flushed += 1

    def __call__(self, *args):
        self.calls += 1
        if self.fail_always or not self.flushed:
            raise self.error
        return sum(args)


@pytest.mark.parametrize("error", [ReferenceError("underlying object has vanished"),
                                   pickle.UnpicklingError("pickle data was truncated"), EOFError("Ran out of input")])
def test_stale_or_truncated_index_is_flushed_and_the_call_retried(error):
    fn = _FakeDispatcher(error=error)
    assert _call_compiled(fn, 1, 2, 3) == 6
    assert fn.flushed == 1 and fn.calls == 2


def test_a_second_failure_is_not_hidden():
    fn = _FakeDispatcher(fail_always=True)
    with pytest.raises(ReferenceError):
        _call_compiled(fn, 1)
    assert fn.flushed == 1
