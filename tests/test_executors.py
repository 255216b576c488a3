"""robotpolish.runtime.executors: forked and serial calls give the same values and errors; the task graph
runs each task once its inputs exist."""

import os
import time

import numpy as np
import pytest

from robotpolish.errors import CellError
from robotpolish.runtime.executors import BACKGROUND_NICE, ForkingExecutor, SerialExecutor, Task, can_fork, run_graph

EXECUTORS = [SerialExecutor, ForkingExecutor]


def _pid_and_sum(x):
    return os.getpid(), np.asarray(x).sum()


def _fails(key):
    raise CellError("bad value", key=key)


def _nested(executor):
    """A call that submits again from inside a child: it must run there, inline."""
    return os.getpid(), executor.submit(os.getpid).result()


@pytest.mark.parametrize("make", EXECUTORS)
def test_values_and_errors_cross_back(make):
    ex = make()
    pid, total = ex.submit(_pid_and_sum, np.arange(4)).result()
    assert total == 6
    forked = make is ForkingExecutor and can_fork()
    assert (pid != os.getpid()) == forked
    call = ex.submit(_fails, "process.loop_time")
    with pytest.raises(CellError, match="process.loop_time: bad value"):
        call.result()


def test_a_child_does_not_fork_again():
    if not can_fork():
        pytest.skip("no fork or one core here")
    ex = ForkingExecutor()
    child, grandchild = ex.submit(_nested, ex).result()
    assert child != os.getpid() and grandchild == child


@pytest.mark.parametrize("make", EXECUTORS)
def test_graph_runs_tasks_after_what_they_need(make):
    order = []
    tasks = {
        "a": Task(lambda: 2),
        "b": Task(lambda a: a * 10, ("a",)),
        "c": Task(lambda a, b: a + b, ("a", "b")),
        "d": Task(lambda: 5),
    }
    values = run_graph(tasks, make(), on_done=lambda n, v: order.append(n))
    assert values == {"a": 2, "b": 20, "c": 22, "d": 5}
    assert order.index("a") < order.index("b") < order.index("c")
    # a value already known is not computed again
    values = run_graph(tasks, make(), done={"a": 3})
    assert values["c"] == 33


def test_graph_stops_the_others_when_a_task_fails():
    if not can_fork():
        pytest.skip("no fork or one core here")
    tasks = {"slow": Task(lambda: time.sleep(30)), "bad": Task(lambda: _fails("x"))}
    t = time.perf_counter()
    with pytest.raises(CellError):
        run_graph(tasks, ForkingExecutor())
    assert time.perf_counter() - t < 10


def test_graph_refuses_a_task_nothing_feeds():
    with pytest.raises(ValueError, match="need values nothing makes"):
        run_graph({"b": Task(lambda a: a, ("a",))}, SerialExecutor())


@pytest.mark.parametrize("make", EXECUTORS)
def test_a_background_task_runs_below_the_others_in_a_child(make):
    """``Task(background=True)``: its child process is niced by BACKGROUND_NICE, the others and this
    process keep their priority (a serial executor runs it here, unchanged)."""
    here = os.nice(0)
    ex = make()
    got = run_graph({"bg": Task(lambda: os.nice(0), background=True), "fg": Task(lambda: os.nice(0))}, ex)
    forked = isinstance(ex, ForkingExecutor) and ex.workers > 1
    assert got == {"bg": min(here + BACKGROUND_NICE, 19) if forked else here, "fg": here}
    assert os.nice(0) == here
