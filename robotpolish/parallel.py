"""Work in a second process (fork): both cores of a small machine, for stages that are independent.

:func:`start_call` forks a process that runs ``fn(*args)``; :func:`result` waits for its value
and returns it, or raises the exception it raised. The child inherits everything by fork (the
cell model, placo's solver, the arrays): only the arguments' references and the value cross.
Where fork is not available, or the machine has one core, the call runs inline instead, with
the same result.
"""

from __future__ import annotations

import os

from .errors import RobotpolishError


def _call_into(conn, fn, args):
    try:
        conn.send(("ok", fn(*args)))
    except BaseException as exc:  # noqa: BLE001 - handed to the parent, which raises it
        conn.send(("error", exc))
    finally:
        conn.close()


def can_fork() -> bool:
    import multiprocessing as mp

    return (os.cpu_count() or 1) >= 2 and "fork" in mp.get_all_start_methods()


def start_call(fn, *args):
    """Start ``fn(*args)`` in a forked process; :func:`result` returns its value (or raises its
    error). Inline where fork is not available or there is one core."""
    import multiprocessing as mp

    if not can_fork():
        try:
            return ("value", fn(*args))
        except Exception as exc:  # raised by result(), as from a process
            return ("error", exc)
    ctx = mp.get_context("fork")
    parent, child = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_call_into, args=(child, fn, args), daemon=True)
    proc.start()
    child.close()
    return ("proc", proc, parent)


def result(job):
    """The value of a :func:`start_call` job (waits for it), or the exception it raised."""
    if job[0] == "value":
        return job[1]
    if job[0] == "error":
        raise job[1]
    _, proc, conn = job
    try:
        kind, value = conn.recv()
    except EOFError:
        proc.join()
        raise RobotpolishError(f"a worker process stopped (exit status {proc.exitcode}); see the message above") from None
    proc.join()
    if kind == "error":
        raise value
    return value
