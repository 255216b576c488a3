"""Where independent work runs: in this process, or in forked processes on the other cores.

The stages take no process decisions: a stage with independent parts (the two halves of the IK,
the checks beside the analysis) takes an ``executor`` and hands it calls with
``executor.submit(fn, *args)``, which returns a :class:`Call`; ``call.result()`` is ``fn``'s value
or raises what ``fn`` raised.

- :class:`SerialExecutor` (the library's default) runs each call at once, here.
- :class:`ForkingExecutor` (the command line's) runs each call in a forked child process: the
  child inherits everything by fork (the cell model, placo's solver, the arrays) and only the
  value crosses back. A child that submits runs its calls inline (no grandchildren), and so does
  a machine with one core or without fork.

Both run every call with BLAS on one thread (:func:`one_blas_thread`): the pipeline already
runs one process per core, and BLAS threads on top of them only compete for the cores.

:func:`run_graph` runs a small dependency graph of named tasks on an executor.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import multiprocessing as mp
import os
import signal
from dataclasses import dataclass
from multiprocessing.connection import wait
from typing import Any, Callable

from threadpoolctl import threadpool_limits

from robotpolish.errors import RobotpolishError


def one_blas_thread():
    """A context in which BLAS (OpenBLAS under numpy and scipy) runs on one thread."""
    return threadpool_limits(limits=1, user_api="blas")


class Call:
    """A submitted call: :meth:`result` waits for its value or raises its exception."""

    def result(self):  # pragma: no cover - interface
        raise NotImplementedError

    def ready(self) -> bool:
        return True

    def cancel(self) -> None:
        """Stop the call if it still runs (the caller failed before it needed the value)."""


class _Done(Call):
    def __init__(self, fn, args):
        try:
            with one_blas_thread():
                self._value, self._error = fn(*args), None
        except Exception as exc:  # noqa: BLE001 - raised at result(), like a forked call's
            self._value, self._error = None, exc

    def result(self):
        if self._error is not None:
            raise self._error
        return self._value


class SerialExecutor:
    """Runs every call at once, in this process."""

    workers = 1

    def submit(self, fn: Callable, *args) -> Call:
        return _Done(fn, args)


def _die_with_parent(parent: int) -> None:
    """Ask Linux to end this child when its parent ends (a parent killed by SIGKILL leaves no
    orphan computing, or blocked on a pipe nobody reads)."""
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or None, use_errno=True)
        libc.prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):  # not Linux: the children are daemons, ended at a normal exit
        return
    if os.getppid() != parent:  # the parent ended before the request
        os._exit(1)


def _child(conn, fn, args, parent):
    # SIGTERM ends a child at once: the parent's handler (raise where the program is) inherited by
    # fork would have it report an error down a pipe nobody reads any more, and block there
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    _die_with_parent(parent)
    try:
        with one_blas_thread():
            conn.send(("ok", fn(*args)))
    except BaseException as exc:  # noqa: BLE001 - handed to the parent, which raises it
        try:
            conn.send(("error", exc))
        except Exception:  # an exception that does not pickle
            conn.send(("error", RobotpolishError(f"{type(exc).__name__}: {exc}")))
    finally:
        conn.close()


class _Forked(Call):
    def __init__(self, ctx, fn, args):
        parent, child = ctx.Pipe(duplex=False)
        self._proc = ctx.Process(target=_child, args=(child, fn, args, os.getpid()), daemon=True)
        self._proc.start()
        child.close()
        self._conn = parent
        self._got = None

    def ready(self) -> bool:
        return self._got is not None or self._conn.poll()

    def result(self):
        if self._got is None:
            try:
                self._got = self._conn.recv()
            except EOFError:
                self._proc.join()
                raise RobotpolishError(f"a worker process stopped (exit status {self._proc.exitcode}); "
                                       "see the message above") from None
            self._proc.join()
        kind, value = self._got
        if kind == "error":
            raise value
        return value

    def cancel(self) -> None:
        if self._proc.is_alive():
            self._proc.terminate()
            self._proc.join()


def can_fork() -> bool:
    """Whether this machine forks and has a second core to give a child."""
    return (os.cpu_count() or 1) >= 2 and "fork" in mp.get_all_start_methods()


class ForkingExecutor:
    """Runs every call in a forked child process (inline in a child, or without fork).

    Making one puts this process's BLAS on one thread as well, for the rest of the process: the
    work done here goes on beside the children, one process per core.
    """

    def __init__(self):
        self._pid = os.getpid()
        self.workers = (os.cpu_count() or 1) if can_fork() else 1
        self._blas = one_blas_thread()  # applied now, for the rest of this process

    def submit(self, fn: Callable, *args) -> Call:
        if self.workers < 2 or os.getpid() != self._pid:
            return _Done(fn, args)
        return _Forked(mp.get_context("fork"), fn, args)


def wait_any(calls: dict[str, Call]) -> str:
    """The name of a finished call among ``calls`` (waits for one)."""
    for name, c in calls.items():
        if not isinstance(c, _Forked) or c._got is not None:
            return name
    conns = {c._conn: name for name, c in calls.items()}
    return conns[wait(list(conns))[0]]


#: the niceness of a background task's child process (:class:`Task`)
BACKGROUND_NICE = 10


def _in_background(fn: Callable) -> Callable:
    """``fn`` that lowers its process's priority first, when it runs in a child process."""
    parent = os.getpid()

    def run(*args):
        if os.getpid() != parent:
            os.nice(BACKGROUND_NICE)
        return fn(*args)

    return run


@dataclass(frozen=True)
class Task:
    """A node of :func:`run_graph`: ``fn(*[value of each name in needs])``.

    ``background``: in a child process, run below the others' priority (the longest chain of
    tasks keeps a core, the others share what is left)."""

    fn: Callable
    needs: tuple[str, ...] = ()
    background: bool = False


def run_graph(tasks: dict[str, Task], executor, done: dict[str, Any] | None = None,
              on_done: Callable[[str, Any], None] | None = None) -> dict[str, Any]:
    """Run ``tasks`` on ``executor``, each once the values it needs exist; returns every value.

    Args:
        done: values already known (their tasks do not run).
        on_done: called here as ``on_done(name, value)`` as each task ends (progress, writing).
    """
    values = dict(done or {})
    pending = {n: t for n, t in tasks.items() if n not in values}
    running: dict[str, Call] = {}

    def start_ready():
        for n in [n for n, t in pending.items() if all(d in values for d in t.needs)]:
            t = pending.pop(n)
            running[n] = executor.submit(_in_background(t.fn) if t.background else t.fn,
                                         *[values[d] for d in t.needs])

    try:
        start_ready()
        while running:
            n = wait_any(running)
            values[n] = running.pop(n).result()
            start_ready()  # what waited for this value starts before on_done does its own work
            if on_done is not None:
                on_done(n, values[n])
        if pending:
            raise ValueError(f"tasks {sorted(pending)} need values nothing makes")
    except BaseException:
        for c in running.values():
            c.cancel()
        raise
    return values
