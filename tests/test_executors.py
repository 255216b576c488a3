"""robotpolish.runtime.executors: serial, forked and Ray calls give the same values and errors through
one interface; the task graph runs each task once its inputs exist."""

import concurrent.futures as cf
import os
import signal
import sys
import threading
import time

import numpy as np
import pytest

from robotpolish.errors import CellError, RobotpolishError
from robotpolish.runtime import heavy
from robotpolish.runtime.executors import (
    ForkingExecutor,
    RayExecutor,
    SerialExecutor,
    can_fork,
    make_executor,
    map_unordered,
)
from robotpolish.runtime.graph import BACKGROUND_NICE, Task, run_graph


def _ray_installed() -> str | None:
    """None when Ray imports, else why not."""
    try:
        heavy.ray()
    except ImportError as exc:
        return f"Ray is not installed (pip install -e '.[sweep]'): {exc}"
    return None


NO_RAY = _ray_installed()


@pytest.fixture(scope="module")
def ray_executor():
    """One local Ray cluster (two CPUs) for this module's tests, shut down after them (the
    workers cannot import this test module: its functions travel by value)."""
    if NO_RAY:
        pytest.skip(NO_RAY)
    heavy.ray().cloudpickle.register_pickle_by_value(sys.modules[__name__])
    ex = RayExecutor(num_cpus=2)
    yield ex
    ex.shutdown()
    assert not heavy.ray().is_initialized()


@pytest.fixture(params=["serial", "fork", "ray"])
def executor(request):
    if request.param == "ray":
        return request.getfixturevalue("ray_executor")
    return SerialExecutor() if request.param == "serial" else ForkingExecutor()


def _pid_and_sum(x):
    return os.getpid(), np.asarray(x).sum()


def _fails(key):
    raise CellError("bad value", key=key)


def _square_late(x):
    time.sleep(1.0 if x == 0 else 0.0)  # long beside a fork on a loaded machine
    return x * x


def _nested(executor):
    """A call that submits again from inside a child: it must run there, inline."""
    return os.getpid(), executor.submit(os.getpid).result()


def test_values_and_errors_cross_back(executor):
    pid, total = executor.submit(_pid_and_sum, np.arange(4)).result()
    assert total == 6
    elsewhere = executor.name == "ray" or (executor.name == "fork" and can_fork())
    assert (pid != os.getpid()) == elsewhere
    call = executor.submit(_fails, "process.loop_time")
    with pytest.raises(CellError, match="process.loop_time: bad value"):
        call.result()
    assert isinstance(call.exception(), CellError)


def test_every_executor_has_the_futures_interface(executor):
    """``submit`` returns a concurrent.futures.Future; ``map`` keeps the order of its inputs, whatever
    order the calls end in; ``workers`` says how many run at once."""
    assert isinstance(executor, cf.Executor) and executor.workers >= 1
    f = executor.submit(_square_late, 3)
    assert isinstance(f, cf.Future) and f.result() == 9 and f.done()
    assert list(executor.map(_square_late, range(5))) == [0, 1, 4, 9, 16]
    got = dict(map_unordered(executor, _square_late, [(x,) for x in range(5)]))
    assert got == {0: 0, 1: 1, 2: 4, 3: 9, 4: 16}


@pytest.mark.skipif(not can_fork(), reason="no fork or one core: ForkingExecutor runs its calls here")
def test_map_unordered_yields_as_calls_end_and_keeps_workers_busy():
    """The slow first call ends last; at most ``workers`` children run at once."""
    ex = ForkingExecutor()
    order = [i for i, _ in map_unordered(ex, _square_late, [(x,) for x in range(4)])]
    assert sorted(order) == [0, 1, 2, 3] and order[-1] == 0
    assert ex.workers == os.cpu_count()


def test_a_child_does_not_fork_again():
    if not can_fork():
        pytest.skip("no fork or one core here")
    ex = ForkingExecutor()
    child, grandchild = ex.submit(_nested, ex).result()
    assert child != os.getpid() and grandchild == child


@pytest.mark.skipif(not can_fork(), reason="no fork or one core here")
def test_cancel_stops_a_forked_call_and_shutdown_refuses_more():
    with ForkingExecutor() as ex:
        f = ex.submit(time.sleep, 30)
        t = time.perf_counter()
        assert f.cancel() and f.cancelled()
        assert time.perf_counter() - t < 5
        with pytest.raises(cf.CancelledError):
            f.result()
    with pytest.raises(RuntimeError, match="after shutdown"):
        ex.submit(os.getpid)


def _big_value(n: int) -> bytes:
    return b"x" * n  # far more than a pipe holds: the child blocks until its parent reads


class _Stop(BaseException):
    pass


def _raise_stop(signum, frame):
    raise _Stop()


@pytest.mark.skipif(not can_fork(), reason="no fork or one core here")
def test_a_call_cancelled_as_it_forks_ends_under_the_parents_sigterm_handler():
    """The command line's SIGTERM handler (raise where the program is) is inherited by a fork; a
    cancel sent while the child has not yet replaced it, or once the child writes a value nobody
    will read, must still end the child (the plan's reach screen failing right after the early
    child forked hung here)."""
    seconds: list[float] = []

    def cancels(ex):
        for _ in range(20):
            f = ex.submit(_big_value, 4_000_000)
            t = time.perf_counter()
            assert f.cancel() and f.cancelled() and not f._proc.is_alive()
            seconds.append(time.perf_counter() - t)
            g = ex.submit(_big_value, 4_000_000)
            time.sleep(0.2)  # the child is blocked writing its value
            t = time.perf_counter()
            assert g.cancel() and not g._proc.is_alive()
            seconds.append(time.perf_counter() - t)

    previous = signal.signal(signal.SIGTERM, _raise_stop)
    try:
        with ForkingExecutor() as ex:
            worker = threading.Thread(target=cancels, args=(ex,), daemon=True)
            worker.start()
            worker.join(120)  # a cancel that hangs fails here, not the whole suite
            assert not worker.is_alive(), f"a cancel hung after {len(seconds)} cancels"
    finally:
        signal.signal(signal.SIGTERM, previous)
    assert len(seconds) == 40 and max(seconds) < 4, seconds


def test_make_executor_names_and_refuses(monkeypatch):
    said = []
    assert make_executor("serial", say=said.append).name == "serial" and said == ["engine: serial, in this process"]
    assert make_executor("fork").name == "fork"
    with pytest.raises(RobotpolishError, match="expected auto, ray, fork or serial"):
        make_executor("threads")
    with pytest.raises(RobotpolishError, match="needs --engine ray or auto"):
        make_executor("serial", address="10.0.0.1:6379")

    def no_ray():
        raise ImportError("No module named 'ray'")

    monkeypatch.setattr(heavy, "ray", no_ray)
    with pytest.raises(RobotpolishError, match="Ray is not installed"):
        make_executor("ray")
    said.clear()
    assert make_executor("auto", say=said.append).name == "serial" and "serially" in said[0]


def test_graph_runs_tasks_after_what_they_need(executor):
    order = []
    tasks = {
        "a": Task(lambda: 2),
        "b": Task(lambda a: a * 10, ("a",)),
        "c": Task(lambda a, b: a + b, ("a", "b")),
        "d": Task(lambda: 5),
    }
    values = run_graph(tasks, executor, on_done=lambda n, v: order.append(n))
    assert values == {"a": 2, "b": 20, "c": 22, "d": 5}
    assert order.index("a") < order.index("b") < order.index("c")
    # a value already known is not computed again
    values = run_graph(tasks, executor, done={"a": 3})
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


@pytest.mark.parametrize("make", [SerialExecutor, ForkingExecutor])
def test_a_background_task_runs_below_the_others_in_a_child(make):
    """``Task(background=True)``: its child process is niced by BACKGROUND_NICE, the others and this
    process keep their priority (a serial executor runs it here, unchanged)."""
    here = os.nice(0)
    ex = make()
    got = run_graph({"bg": Task(lambda: os.nice(0), background=True), "fg": Task(lambda: os.nice(0))}, ex)
    forked = isinstance(ex, ForkingExecutor) and ex.workers > 1
    assert got == {"bg": min(here + BACKGROUND_NICE, 19) if forked else here, "fg": here}
    assert os.nice(0) == here


def test_a_background_task_leaves_a_ray_worker_as_it_was(ray_executor):
    """A Ray worker is no child of this process and serves later calls: it is not niced."""
    before = ray_executor.submit(os.nice, 0).result()
    got = run_graph({"bg": Task(lambda: os.nice(0), background=True)}, ray_executor)
    assert got == {"bg": before}


def test_kill_cluster_ends_a_process_tree_and_its_folder_only(tmp_path):
    """ray_cluster.kill_cluster: the given processes and what they forked end (SIGKILL), their
    folder is removed, and a child of this process outside that tree keeps running."""
    import subprocess

    from robotpolish.runtime import ray_cluster

    folder = tmp_path / "rp-ray-test"
    (folder / "logs").mkdir(parents=True)
    tree = subprocess.Popen(["sh", "-c", "sleep 60 & sleep 60 & wait"])
    other = subprocess.Popen(["sleep", "60"])
    try:
        for _ in range(100):  # until the shell has forked both sleeps
            below = ray_cluster.descendants(tree.pid)
            if len(below) == 2:
                break
            time.sleep(0.02)
        assert len(below) == 2 and set(below) <= set(ray_cluster.descendants(os.getpid()))
        t = time.perf_counter()
        assert ray_cluster.kill_cluster({tree.pid}, str(folder)) == []
        assert time.perf_counter() - t < 2 and not folder.exists()
        assert not os.path.exists(f"/proc/{tree.pid}")  # killed, and reaped as this process's child
        assert not any(os.path.exists(f"/proc/{p}") and open(f"/proc/{p}/stat").read().split(") ")[-1][0] != "Z"
                       for p in below)  # killed (init reaps them)
        assert other.poll() is None  # not in the tree: left alone
    finally:
        for p in (tree, other):
            p.kill()
            p.wait()
