"""A one-line progress bar on stderr, for the long stages (IK over thousands of poses).

    with progress(total=4610, label="IK") as bar:
        solve_toolpath(cell_model, toolpath, progress=bar)   # calls bar(done, total)

The bar draws only when stderr is a terminal and the ``CI`` environment variable is not set;
otherwise every call is a no-op, so logs and piped output stay clean. It redraws at most every
``interval`` seconds and finishes the line (newline) when the context exits.
"""

from __future__ import annotations

import os
import sys
import time
from typing import TextIO

BAR_WIDTH = 30  # characters


def enabled(stream: TextIO | None = None) -> bool:
    """True when a progress bar should draw on ``stream`` (default stderr): a TTY and not CI."""
    stream = sys.stderr if stream is None else stream
    if os.environ.get("CI"):
        return False
    isatty = getattr(stream, "isatty", None)
    try:
        return bool(isatty and isatty())
    except (ValueError, OSError):  # closed stream
        return False


class Progress:
    """Callable ``bar(done, total=None)`` and context manager drawing ``label [####....] 42 % done/total``.

    Attributes:
        total: number of units of work; label: text before the bar; active: whether it draws.
    """

    def __init__(self, total: int, label: str = "", *, stream: TextIO | None = None, interval: float = 0.1,
                 force: bool | None = None):
        self.total = max(0, int(total))
        self.label = label
        self.stream = sys.stderr if stream is None else stream
        self.interval = float(interval)
        self.active = enabled(self.stream) if force is None else bool(force)
        self.done = 0
        self._last = -float("inf")
        self._drawn = False

    def __call__(self, done: int, total: int | None = None) -> None:
        """Report ``done`` units finished (of ``total``, which may change the total)."""
        if total is not None:
            self.total = max(0, int(total))
        self.done = int(done)
        if not self.active:
            return
        now = time.monotonic()
        if now - self._last >= self.interval or self.done >= self.total:
            self._last = now
            self._draw()

    def line(self) -> str:
        """The bar's text for the current state."""
        frac = min(1.0, self.done / self.total) if self.total else 1.0
        n = int(round(frac * BAR_WIDTH))
        label = f"{self.label} " if self.label else ""
        return f"{label}[{'#' * n}{'.' * (BAR_WIDTH - n)}] {100 * frac:3.0f} % {self.done}/{self.total}"

    def _draw(self) -> None:
        self.stream.write("\r" + self.line() + "\x1b[K")
        self.stream.flush()
        self._drawn = True

    def close(self) -> None:
        """Finish the line (only if something was drawn)."""
        if self.active and self._drawn:
            self._draw()
            self.stream.write("\n")
            self.stream.flush()
            self._drawn = False

    def __enter__(self) -> "Progress":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def progress(total: int, label: str = "", **kwargs) -> Progress:
    """A :class:`Progress` bar for ``total`` units of work (see the module docstring)."""
    return Progress(total, label, **kwargs)


class StageProgress:
    """``callback(stage, done, total)``: one bar per stage label, each finished when the next starts."""

    def __init__(self, **kwargs):
        self._kwargs = kwargs
        self._bar: Progress | None = None

    def __call__(self, stage: str, done: int, total: int) -> None:
        if self._bar is None or self._bar.label != stage:
            self.close()
            self._bar = Progress(total, stage, **self._kwargs)
        self._bar(done, total)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None


def stage_progress(**kwargs) -> StageProgress:
    """A stage-labelled progress callback (quiet unless stderr is a terminal outside CI)."""
    return StageProgress(**kwargs)
