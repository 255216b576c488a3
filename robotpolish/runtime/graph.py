"""A small dependency graph of named tasks (:class:`Task`), run on any executor of
:mod:`robotpolish.runtime.executors` (:func:`run_graph`): each task once the values it needs exist,
the longest chain at normal priority, the others below it (``background``) or here (``here``).
"""

from __future__ import annotations

import os
from concurrent.futures import Future
from dataclasses import dataclass
from typing import Any, Callable

from robotpolish.runtime.executors import SerialExecutor, wait_first

__all__ = ["BACKGROUND_NICE", "Task", "run_graph"]


#: the niceness of a background task's child process (:class:`Task`)
BACKGROUND_NICE = 10


def _in_background(fn: Callable) -> Callable:
    """``fn`` that lowers its process's priority first, when it runs in a child of this process
    (a forked call; not here, not in a Ray worker, which other calls reuse)."""
    parent = os.getpid()

    def run(*args):
        if os.getpid() != parent and os.getppid() == parent:
            os.nice(BACKGROUND_NICE)
        return fn(*args)

    return run


@dataclass(frozen=True)
class Task:
    """A node of :func:`run_graph`: ``fn(*[value of each name in needs])``.

    ``background``: in a child process, run below the others' priority (the longest chain of
    tasks keeps a core, the others share what is left). ``here``: run in this process, whatever the
    executor (a cheap join of values made elsewhere, which would otherwise travel to a child and back)."""

    fn: Callable
    needs: tuple[str, ...] = ()
    background: bool = False
    here: bool = False


def run_graph(tasks: dict[str, Task], executor, done: dict[str, Any] | None = None,
              on_done: Callable[[str, Any], None] | None = None) -> dict[str, Any]:
    """Run ``tasks`` on ``executor``, each once the values it needs exist; returns every value.

    Args:
        done: values already known (their tasks do not run).
        on_done: called here as ``on_done(name, value)`` as each task ends (progress, writing).
    """
    values = dict(done or {})
    pending = {n: t for n, t in tasks.items() if n not in values}
    running: dict[str, Future] = {}

    def start_ready():
        for n in [n for n, t in pending.items() if all(d in values for d in t.needs)]:
            t = pending.pop(n)
            where = SerialExecutor() if t.here else executor
            running[n] = where.submit(_in_background(t.fn) if t.background else t.fn, *[values[d] for d in t.needs])

    try:
        start_ready()
        while running:
            first = wait_first(running.values())
            n = next(name for name, f in running.items() if f is first)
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
