"""Work in other processes (fork): both cores of a small machine, for stages that are independent.

:func:`start_call` forks a process that runs ``fn(*args)``; :func:`result` waits for its value
and returns it, or raises the exception it raised. The child inherits everything by fork (the
cell model, placo's solver, the arrays): only the value crosses back. With ``inbox=True`` the
child also gets a ``receive()`` callable as its last argument: it blocks until the parent hands
over a late input with :meth:`Job.send` (for work that can start before all of its inputs exist).

Where fork is not available, or the machine has one core, the call runs inline instead (at
:func:`result`, after any :meth:`Job.send`), with the same result.
"""

from __future__ import annotations

import os

from .errors import RobotpolishError


def can_fork() -> bool:
    import multiprocessing as mp

    return (os.cpu_count() or 1) >= 2 and "fork" in mp.get_all_start_methods()


def _call_into(conn, fn, args):
    try:
        conn.send(("ok", fn(*args)))
    except BaseException as exc:  # noqa: BLE001 - handed to the parent, which raises it
        conn.send(("error", exc))
    finally:
        conn.close()


class Job:
    """A call running in a forked process (or deferred, inline): see :func:`start_call`."""

    def __init__(self, fn, args, inbox: bool = False):
        self._fn, self._args, self._inbox = fn, tuple(args), inbox
        self._proc = self._conn = self._send_conn = None
        self._sent = []
        if not can_fork():
            return
        import multiprocessing as mp

        ctx = mp.get_context("fork")
        parent, child = ctx.Pipe(duplex=False)
        if inbox:
            receive_end, self._send_conn = ctx.Pipe(duplex=False)
            args = (*self._args, receive_end.recv)
        else:
            args = self._args
        self._proc = ctx.Process(target=_call_into, args=(child, fn, args), daemon=True)
        self._proc.start()
        child.close()
        self._conn = parent

    def send(self, value) -> None:
        """Hand ``value`` to the child's ``receive()`` (``inbox=True`` jobs)."""
        if not self._inbox:
            raise ValueError("this job has no inbox")
        if self._proc is None:
            self._sent.append(value)
        else:
            self._send_conn.send(value)

    def result(self):
        """The call's value (waits for it), or the exception it raised."""
        if self._proc is None:
            if self._inbox:
                sent = iter(self._sent)
                return self._fn(*self._args, lambda: next(sent))
            return self._fn(*self._args)
        try:
            kind, value = self._conn.recv()
        except EOFError:
            self._proc.join()
            raise RobotpolishError(f"a worker process stopped (exit status {self._proc.exitcode}); "
                                   "see the message above") from None
        self._proc.join()
        if kind == "error":
            raise value
        return value


    def cancel(self) -> None:
        """Stop the child if it still runs (the parent failed before it needed the value)."""
        if self._proc is not None and self._proc.is_alive():
            self._proc.terminate()
            self._proc.join()


def start_call(fn, *args, inbox: bool = False) -> Job:
    """Start ``fn(*args)`` (``fn(*args, receive)`` with ``inbox``) in a forked process."""
    return Job(fn, args, inbox)


def result(job: Job):
    """The value of a :func:`start_call` job (waits for it), or the exception it raised."""
    return job.result()
