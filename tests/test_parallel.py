"""robotpolish.parallel: forked calls, late inputs, errors, and the inline fallback give the same."""

import os

import numpy as np
import pytest

from robotpolish import parallel
from robotpolish.errors import CellError


def _add_late(x, receive):
    return x + receive(), os.getpid()


def _fails(key):
    raise CellError("bad value", key=key)


@pytest.mark.parametrize("fork", [True, False])
def test_calls_with_a_late_input_and_errors(monkeypatch, fork):
    if not fork:
        monkeypatch.setattr(parallel, "can_fork", lambda: False)
    elif not parallel.can_fork():
        pytest.skip("no fork or one core here")
    job = parallel.start_call(_add_late, np.arange(3), inbox=True)
    job.send(np.ones(3))
    value, pid = parallel.result(job)
    np.testing.assert_array_equal(value, [1, 2, 3])
    assert (pid != os.getpid()) == fork
    with pytest.raises(CellError, match="bad value"):
        parallel.result(parallel.start_call(_fails, "process.loop_time"))


def test_a_waiting_child_can_be_stopped():
    if not parallel.can_fork():
        pytest.skip("no fork or one core here")
    job = parallel.start_call(_add_late, 1, inbox=True)
    job.cancel()
    assert not job._proc.is_alive()
