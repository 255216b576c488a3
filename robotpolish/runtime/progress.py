"""Progress of the long stages on stderr: a tqdm bar on a terminal, one line per stage elsewhere.

    with progress(total=4610, label="IK") as bar:
        solve_toolpath(cell_model, toolpath, progress=bar)   # calls bar(done, total)

On a terminal (and without the ``CI`` environment variable) each stage draws a tqdm bar. Anywhere
else (a pipe, a log file, CI) a stage writes one line as it ends, ``IK: 3.2 s``: its time from its
start (the bar made: by :class:`StageProgress`, at the stage's first report) to its last report,
once its work reaches its total, the next stage starts or it is closed.
A stage that starts over (its count going back) draws a new bar, or writes a line again.
"""

from __future__ import annotations

import os
import sys
import time
from typing import Any, TextIO

from tqdm import tqdm


def draws_bar(stream: TextIO | None = None) -> bool:
    """True when a bar should draw on ``stream`` (default stderr): a terminal, and not CI."""
    stream = sys.stderr if stream is None else stream
    if os.environ.get("CI"):
        return False
    isatty = getattr(stream, "isatty", None)
    try:
        return bool(isatty and isatty())
    except (ValueError, OSError):  # closed stream
        return False


class Progress:
    """One stage: callable ``bar(done, total=None)`` and context manager (see the module docstring).

    Attributes:
        total: units of work; label: the stage's name; active: whether a bar draws (else a line
        at the end); seconds: the stage's time so far [s].
    """

    def __init__(self, total: int, label: str = "", *, stream: TextIO | None = None, interval: float = 0.1,
                 force: bool | None = None):
        self.total = max(0, int(total))
        self.label = label
        self.stream = sys.stderr if stream is None else stream
        self.interval = float(interval)
        self.active = draws_bar(self.stream) if force is None else bool(force)
        self.done = 0
        self._bar: tqdm | None = None
        self._start = time.perf_counter()  # the run's start [s]: made, or started over
        self._last = self._start
        self._reported = False  # a run without reports ends without a line
        self._ended = False  # the run reached its end (its bar closed, its line written)

    @property
    def seconds(self) -> float:
        return self._last - self._start

    def __call__(self, done: int, total: int | None = None) -> None:
        """Report ``done`` units finished (of ``total``, which may change the total)."""
        if total is not None:
            self.total = max(0, int(total))
        restart = int(done) < self.done
        self.done = int(done)
        now = time.perf_counter()
        if restart:
            self._end()  # the run that started over
            self._start, self._ended = now, False
        elif self._ended:  # a report after the end (the total again) changes nothing
            return
        self._last, self._reported = now, True
        if self.active:
            self._draw()
        if self.done >= self.total:
            self._end()

    def _draw(self) -> None:
        if self._bar is None:
            self._bar = tqdm(total=self.total, desc=self.label or None, file=self.stream, mininterval=self.interval,
                             leave=True, dynamic_ncols=True)
        if self._bar.total != self.total:
            self._bar.total = self.total
        self._bar.update(self.done - self._bar.n)

    def _end(self) -> None:
        """End the run: close its bar (which stays, with the run's own time), or write its line."""
        if self._ended or not self._reported:
            return
        self._ended = True
        if self._bar is not None:
            self._bar.close()
            self._bar = None
        elif not self.active:
            label = f"{self.label}: " if self.label else ""
            self.stream.write(f"{label}{self.seconds:.1f} s\n")
            self.stream.flush()

    def close(self) -> None:
        """End the stage: finish the bar's line, or write the stage's line if not yet written."""
        self._end()

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def progress(total: int, label: str = "", **kwargs) -> Progress:
    """A :class:`Progress` of ``total`` units of work (see the module docstring)."""
    return Progress(total, label, **kwargs)


class StageProgress:
    """``callback(stage, done, total)``: one :class:`Progress` per stage label, each ended when
    the next starts (keyword arguments: :class:`Progress`'s)."""

    def __init__(self, **kwargs: Any) -> None:
        self._kwargs = kwargs
        self._stage: Progress | None = None

    def __call__(self, stage: str, done: int, total: int) -> None:
        if self._stage is None or self._stage.label != stage:
            self.close()
            self._stage = Progress(total, stage, **self._kwargs)
        self._stage(done, total)

    def close(self) -> None:
        if self._stage is not None:
            self._stage.close()
            self._stage = None


def stage_progress(**kwargs) -> StageProgress:
    """A stage-labelled progress callback: bars on a terminal, a line per stage elsewhere."""
    return StageProgress(**kwargs)
